"""Do the engines agree over the whole slider grid at once?

One logistic regression (statsmodels GLM, binomial family, logit link) of the outcome of every
decided run (slid = 1, stopped = 0) on Delta-theta, log10 P* (and its square when the grid has
three P* or more: phi(P*) has a maximum at P*_s) and one indicator per engine but the baseline:

    logit P(slid) = b0 + b_dt Delta-theta + b_p log10 P* [+ b_pp (log10 P*)^2]
                    [+ b_a (theta_a - mean theta_a)] + c_e

The packing's own avalanche angle theta_a (from its tilt run) enters when the study measured
it: on small beds theta_a scatters by several degrees between packings and the outcome follows
the absolute slope theta_a - Delta-theta (b_a = -b_dt). Without the term, runs on one bed are
strongly alike and a test that counts them as independent rejects a true null far too often;
with it the bed-robust and the model standard errors agree. The shift c_e / b_dt is then the
engines' difference at equal Delta-theta and equal theta_a; how the engines' theta_a differ is
compared separately (`theta_a_table`, `theta_a_pairs`).

- agreement of all engines: likelihood-ratio test of the engine terms (chi2, df = engines - 1),
  and a Wald test of the same terms with the bed-robust covariance (from 10 beds on);
- the engine effect as a shift in degrees: c_e / b_dt. Engine e at Delta-theta slides as often
  as the baseline at Delta-theta + shift. Interval: the delta method on the model covariance,
  and the same with a covariance robust to runs on one bed being alike (clustered by engine and
  packing; given from 10 beds on);
- theta_a per engine (mean, t interval over packings) and per engine pair the paired difference
  over the packings both measured (paired t test with its interval, Wilcoxon signed-rank).

Undecided and bed_failed runs are not outcomes: they are counted and left out.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import stats
from statsmodels.tools.sm_exceptions import PerfectSeparationWarning

LEVEL = 0.95
MIN_CLUSTERS = 10  # below this a cluster-robust covariance is not worth reporting
DECIDED = ("slid", "stopped")


def decided_runs(runs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The decided runs (status ok, outcome slid or stopped) with y = slid, and per engine the
    counts of decided, undecided, bed_failed and failed runs."""
    outcome = runs.get("outcome", pd.Series("", index=runs.index)).fillna("")
    ok = runs.status == "ok"
    keep = ok & outcome.isin(DECIDED)
    counts = pd.DataFrame({"engine": runs.engine, "decided": keep,
                           "undecided": ok & (outcome == "undecided"),
                           "bed_failed": ok & (outcome == "bed_failed"),
                           "failed": ~ok}).groupby("engine", sort=True).sum().reset_index()
    out = runs[keep].assign(y=(outcome[keep] == "slid").astype(float))
    return out.reset_index(drop=True), counts


@dataclass(frozen=True)
class Terms:
    """Which covariates the grid can identify."""

    dtheta: bool
    logp: bool
    logp2: bool
    theta_a: bool = False
    theta_a_centre: float = 0.0

    @staticmethod
    def of(df: pd.DataFrame) -> Terms:
        n_dt = df.delta_theta_deg.nunique()
        n_p = df.p_star.nunique() if "p_star" in df else 0
        ta = df.theta_a_deg.astype(float) if "theta_a_deg" in df else pd.Series(dtype=float)
        has_ta = bool(len(ta)) and ta.notna().all() and ta.nunique() >= 2
        return Terms(n_dt >= 2, n_p >= 2, n_p >= 3, has_ta, float(ta.mean()) if has_ta else 0.0)


def covariates(df: pd.DataFrame, terms: Terms) -> np.ndarray:
    """Columns: constant, Delta-theta, log10 P*, (log10 P*)^2, theta_a - its mean, as the
    terms allow."""
    cols = [np.ones(len(df))]
    if terms.dtheta:
        cols.append(df.delta_theta_deg.to_numpy(float))
    if terms.logp:
        x = np.log10(df.p_star.to_numpy(float))
        cols.append(x)
        if terms.logp2:
            cols.append(x * x)
    if terms.theta_a:
        cols.append(df.theta_a_deg.to_numpy(float) - terms.theta_a_centre)
    return np.column_stack(cols)


def engine_columns(engine: np.ndarray, engines: list[str]) -> np.ndarray:
    """One indicator per engine but the first (the baseline)."""
    return np.column_stack([(engine == e).astype(float) for e in engines[1:]]) \
        if len(engines) > 1 else np.empty((len(engine), 0))


def fit_logit(y: np.ndarray, x: np.ndarray, groups: np.ndarray | None = None):
    """The GLM fit and whether it met perfect separation (coefficients then run away)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PerfectSeparationWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        model = sm.GLM(y, x, family=sm.families.Binomial())
        res = model.fit() if groups is None else model.fit(cov_type="cluster",
                                                            cov_kwds={"groups": groups})
        _ = res.llf  # computed on first use: inside, so that its overflow warnings stay here
    separated = any(issubclass(w.category, PerfectSeparationWarning) for w in caught)
    return res, separated


def lr_test(y: np.ndarray, base: np.ndarray, extra: np.ndarray) -> tuple[float, int, float]:
    """Likelihood-ratio statistic, df and p-value of the `extra` columns. Perfect separation
    of the full model (its likelihood has no maximum) gives p = NaN: no verdict."""
    if extra.shape[1] == 0 or y.min() == y.max():
        return 0.0, extra.shape[1], 1.0
    full, separated = fit_logit(y, np.column_stack([base, extra]))
    reduced, _ = fit_logit(y, base)
    stat = max(0.0, 2.0 * (full.llf - reduced.llf))
    p = math.nan if separated else float(stats.chi2.sf(stat, extra.shape[1]))
    return stat, extra.shape[1], p


def ratio_interval(params: np.ndarray, cov: np.ndarray, i: int, j: int,
                   level: float = LEVEL) -> tuple[float, float, float]:
    """params[i] / params[j] with its delta-method interval (gradient [1/b, -a/b^2])."""
    a, b = params[i], params[j]
    if not b:
        return math.nan, math.nan, math.nan
    grad = np.array([1.0 / b, -a / b**2])
    sub = cov[np.ix_([i, j], [i, j])]
    se = math.sqrt(max(float(grad @ sub @ grad), 0.0))
    z = stats.norm.ppf(0.5 + level / 2)
    r = a / b
    return r, r - z * se, r + z * se


@dataclass(frozen=True)
class GridFit:
    engines: list[str]  # the baseline first
    terms: Terms
    n: int  # decided runs fitted
    params: dict[str, float]  # const, delta_theta, log10_p, log10_p_sq, engine[e]
    lr_stat: float
    lr_df: int
    lr_p: float
    robust_p: float  # Wald test of the engine terms, bed-robust covariance (NaN: < 10 beds)
    separated: bool  # perfect separation: coefficients and shifts are not estimable
    shifts: pd.DataFrame  # engine, baseline, coef, coef_se, shift_deg, lo, hi, robust_lo/hi

    @property
    def baseline(self) -> str:
        return self.engines[0]


def param_names(terms: Terms, engines: list[str]) -> list[str]:
    names = ["const"] + ["delta_theta"] * terms.dtheta + ["log10_p"] * terms.logp \
        + ["log10_p_sq"] * terms.logp2 + ["theta_a"] * terms.theta_a
    return names + [f"engine[{e}]" for e in engines[1:]]


def with_theta_a(decided: pd.DataFrame, tilts: pd.DataFrame) -> pd.DataFrame:
    """Decided runs with their packing's theta_a (the ok tilt of the same engine and seed);
    unchanged when some run has none (then the model goes without the term)."""
    if not len(tilts) or "theta_a_deg" not in tilts:
        return decided
    ta = tilts[tilts.status == "ok"].groupby(["engine", "seed"]).theta_a_deg.first()
    out = decided.drop(columns=["theta_a_deg"], errors="ignore").merge(
        ta.reset_index(), on=["engine", "seed"], how="left")
    return out if out.theta_a_deg.notna().all() else decided


def fit_grid(decided: pd.DataFrame, baseline: str | None = None) -> GridFit | None:
    """The regression on decided runs (columns engine, seed, delta_theta_deg, p_star, y and,
    optionally, theta_a_deg); None without two engines or without both outcomes."""
    engines = sorted(decided.engine.unique())
    if baseline in engines:
        engines = [baseline] + [e for e in engines if e != baseline]
    if len(engines) < 2 or decided.y.nunique() < 2:
        return None
    terms = Terms.of(decided)
    base = covariates(decided, terms)
    extra = engine_columns(decided.engine.to_numpy(), engines)
    y = decided.y.to_numpy(float)
    x = np.column_stack([base, extra])
    res, separated = fit_logit(y, x)
    stat, df, p = lr_test(y, base, extra)
    beds = pd.factorize(decided.engine.astype(str) + "/" + decided.seed.astype(str))[0]
    robust, robust_p = None, math.nan
    if beds.max() + 1 >= MIN_CLUSTERS:
        robust, _ = fit_logit(y, x, groups=beds)
        r = np.zeros((extra.shape[1], x.shape[1]))
        r[:, base.shape[1]:] = np.eye(extra.shape[1])
        robust_p = float(robust.wald_test(r, scalar=True).pvalue)
    names = param_names(terms, engines)
    params, cov = np.asarray(res.params), np.asarray(res.cov_params())
    rows = []
    for k, e in enumerate(engines[1:]):
        i = base.shape[1] + k
        row = {"engine": e, "baseline": engines[0], "coef": params[i],
               "coef_se": math.sqrt(cov[i, i]), "shift_deg": math.nan, "shift_lo": math.nan,
               "shift_hi": math.nan, "robust_lo": math.nan, "robust_hi": math.nan}
        if terms.dtheta and not separated:
            row["shift_deg"], row["shift_lo"], row["shift_hi"] = ratio_interval(params, cov,
                                                                                i, 1)
            if robust is not None:
                _, row["robust_lo"], row["robust_hi"] = ratio_interval(
                    params, np.asarray(robust.cov_params()), i, 1)
        rows.append(row)
    return GridFit(engines, terms, len(y), dict(zip(names, map(float, params), strict=True)),
                   stat, df, p, robust_p, separated, pd.DataFrame(rows))


def theta_a_table(tilts: pd.DataFrame, level: float = LEVEL) -> pd.DataFrame:
    """Per engine: packings, mean, t interval of the mean, std, min, max [deg], failed."""
    rows = []
    for engine, g in (tilts.groupby("engine", sort=True) if len(tilts) else []):
        t = g[g.status == "ok"].theta_a_deg.astype(float).dropna()
        lo = hi = math.nan
        if len(t) > 1 and t.std(ddof=1) > 0:
            lo, hi = stats.ttest_1samp(t, 0.0).confidence_interval(level)
        elif len(t) > 1:
            lo = hi = float(t.mean())
        rows.append({"engine": engine, "packings": len(t), "mean_deg": t.mean(),
                     "mean_lo": lo, "mean_hi": hi,
                     "std_deg": t.std(ddof=1) if len(t) > 1 else math.nan,
                     "min_deg": t.min(), "max_deg": t.max(),
                     "failed": int((g.status != "ok").sum())})
    return pd.DataFrame(rows)


def theta_a_pairs(tilts: pd.DataFrame, level: float = LEVEL) -> pd.DataFrame:
    """Per engine pair, over the packings both measured: the difference a - b [deg] (mean,
    paired t interval and p-value, Wilcoxon signed-rank p-value, largest |difference|)."""
    if not len(tilts):
        return pd.DataFrame()
    ok = tilts[tilts.status == "ok"]
    wide = ok.pivot_table(index="seed", columns="engine", values="theta_a_deg",
                          aggfunc="first")
    rows = []
    for a, b in itertools.combinations(sorted(wide.columns), 2):
        both = wide[[a, b]].dropna()
        d = (both[a] - both[b]).to_numpy(float)
        row = {"engine_a": a, "engine_b": b, "pairs": len(d),
               "mean_diff_deg": d.mean() if len(d) else math.nan, "diff_lo": math.nan,
               "diff_hi": math.nan, "t_p": math.nan, "wilcoxon_p": math.nan,
               "max_abs_diff_deg": np.abs(d).max() if len(d) else math.nan}
        if len(d) > 1 and d.std(ddof=1) > 0:
            t = stats.ttest_rel(both[a], both[b])
            ci = t.confidence_interval(level)
            row.update(diff_lo=ci.low, diff_hi=ci.high, t_p=float(t.pvalue))
        if len(d) > 0 and np.any(d != 0):
            row["wilcoxon_p"] = float(stats.wilcoxon(d).pvalue)
        rows.append(row)
    return pd.DataFrame(rows)
