"""Engine comparison of one study directory whose records come from several engines.

Per grid point and engine: the study's measured quantity with an interval (slider: sliding
probability, Wilson 95 %; point-load: threshold P*; drag: mu; both the mean over packings with
its 95 % t interval, runs that decided nothing counted apart). Per point and pair of engines an
agreement flag:

- proportions (slider): two-sided Fisher exact test of the two engines' slid/ok counts, agree
  when p >= 0.05 (exact at the few packings a study has, where a normal two-proportion test
  is not valid); whether the Wilson intervals overlap is reported beside it;
- means (point-load, drag): Welch's t test (scipy), agree when p >= 0.05; not testable (agree
  empty) with fewer than two packings on either side.

Slider studies are also tested over the whole grid at once (granbench.study.agreement): one
logistic regression of the decided outcomes on Delta-theta and log10 P* with an engine term, its
likelihood-ratio p-value, each engine's effect as a shift in degrees of Delta-theta with an
interval, and the smallest shift this study could have detected (80 % power at alpha 0.05,
simulated from the fitted model: granbench.study.power).

Also theta_a per engine (mean with a t interval, spread over packings), the paired difference
per packing between engines, and wall time per engine and kind (median per run, total).
Sliding probabilities count decided runs only (slid or stopped); undecided and bed_failed runs
are counted beside them.
"""

from __future__ import annotations

import base64
import html
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
from scipy import stats

from granbench import html_page
from granbench.errors import InputError
from granbench.scenes import registry
from granbench.study import agreement, figures, mean_agreement, power
from granbench.study.analysis import wilson
from granbench.study.mean_agreement import mean_sentence
from granbench.study.spec import tilt_kind
from granbench.study.store import Store

ALPHA = 0.05
NOT_DECIDED = ("undecided", "bed_failed")
# the quantity compared per scene: (column, label), from the scenes' registry
QUANTITY = {s.name: s.quantity for s in registry.SCENES.values() if s.quantity}


@dataclass(frozen=True)
class Comparison:
    kind: str
    keys: list[str]
    value: str  # the compared column of `points`
    points: pd.DataFrame  # keys, engine, n, value, value_lo, value_hi, failed, agree
    agreement: pd.DataFrame  # keys, engine_a, engine_b, value_a, value_b, p_value, agree
    theta_a: pd.DataFrame  # engine, packings, mean, mean_lo, mean_hi, std, min, max (deg)
    timing: pd.DataFrame  # engine, kind, runs, ok, failed, median_wall_s, total_wall_s
    versions: dict[str, str]
    grid_test: pd.DataFrame = field(default_factory=pd.DataFrame)  # per engine vs baseline
    theta_pairs: pd.DataFrame = field(default_factory=pd.DataFrame)  # per engine pair
    outcomes: pd.DataFrame = field(default_factory=pd.DataFrame)  # decided/undecided/... counts
    mean_test: pd.DataFrame = field(default_factory=pd.DataFrame)  # means: whole-grid offsets


def fisher_exact(k1: int, n1: int, k2: int, n2: int) -> float:
    """Two-sided Fisher exact p-value of k1/n1 against k2/n2 (tables at most as likely as
    the observed one)."""
    if n1 == 0 or n2 == 0:
        return math.nan
    total, slid = n1 + n2, k1 + k2
    denom = math.comb(total, slid)

    def prob(x: int) -> float:
        return math.comb(n1, x) * math.comb(n2, slid - x) / denom

    observed = prob(k1)
    support = range(max(0, slid - n2), min(slid, n1) + 1)
    return min(1.0, sum(p for x in support if (p := prob(x)) <= observed * (1 + 1e-9)))


def main_kind(store: Store) -> str:
    """The study's scene: study.json's, else the most frequent kind of record but tilt."""
    spec = store.root / "study.json"
    if spec.exists():
        return str(json.loads(spec.read_text())["scene"])
    kinds = pd.Series([r["kind"] for r in store.records()
                       if r["kind"] in registry.swept()])
    if not len(kinds):
        raise ValueError(f"{store.root}: no runs to compare")
    return str(kinds.value_counts().index[0])


def point_keys(store: Store, kind: str) -> list[str]:
    return sorted({k for r in store.records() if r["kind"] == kind for k in r.get("point", {})})


def _proportions(runs: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """phi over decided runs per point and engine; undecided and bed_failed beside it."""
    rows = []
    outcome = runs.get("outcome", pd.Series("", index=runs.index)).fillna("")
    runs = runs.assign(outcome=outcome)
    for point, g in runs.groupby(keys + ["engine"], sort=True):
        ok = g[g.status == "ok"]
        decided = ok[ok.outcome.isin(agreement.DECIDED)]
        n, k = len(decided), int((decided.outcome == "slid").sum())
        lo, hi = wilson(k, n)
        rows.append({**dict(zip(keys + ["engine"], point, strict=True)), "n": n, "slid": k,
                     "phi": k / n if n else math.nan, "phi_lo": lo, "phi_hi": hi,
                     "undecided": int((ok.outcome == "undecided").sum()),
                     "bed_failed": int((ok.outcome == "bed_failed").sum()),
                     "failed": len(g) - len(ok)})
    return pd.DataFrame(rows)


def grid_test(runs: pd.DataFrame, tilts: pd.DataFrame | None = None, n_sim: int = 200,
              seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The whole-grid regression of a slider study: one row per engine against the baseline
    (LR test of all engine terms, shift in degrees with intervals, the smallest shift this
    design detects with 80 % power at alpha 0.05); and the outcome counts per engine. With
    tilt runs the packing's theta_a is a covariate (granbench.study.agreement)."""
    decided, counts = agreement.decided_runs(runs)
    if tilts is not None:
        decided = agreement.with_theta_a(decided, tilts)
    fit = agreement.fit_grid(decided, baseline="reference")
    if fit is None:
        return pd.DataFrame(), counts
    truth = power.fit_truth(decided)
    detect = math.nan
    if truth is not None:
        detect = power.detectable_shift(truth, decided, n_sim=n_sim, seed=seed,
                                        resolution=0.1)
    out = fit.shifts.assign(lr_stat=fit.lr_stat, lr_df=fit.lr_df, lr_p=fit.lr_p,
                            robust_p=fit.robust_p,
                            agree=None if fit.lr_p != fit.lr_p else bool(fit.lr_p >= ALPHA),
                            n_decided=fit.n, theta_a_term=fit.terms.theta_a,
                            b_delta_theta=fit.params.get("delta_theta", math.nan),
                            separated=fit.separated, detectable_shift_deg=detect,
                            power_sims=n_sim if truth is not None else 0)
    return out, counts


def _decided(ok: pd.DataFrame) -> pd.DataFrame:
    """The ok runs that decided something: a run that did not (a drag with no steady state,
    a layer that failed before loading) may still carry a number, never to be averaged."""
    return ok[~ok.outcome.isin(NOT_DECIDED)] if "outcome" in ok else ok


def _means(runs: pd.DataFrame, keys: list[str], value: str) -> pd.DataFrame:
    rows = []
    for point, g in runs.groupby(keys + ["engine"], sort=True):
        ok = _decided(g[g.status == "ok"])
        n_undecided = int((g.status == "ok").sum()) - len(ok)
        v = pd.to_numeric(ok.get(value, pd.Series(dtype=float)), errors="coerce")
        v = v[v.abs() < math.inf]
        mean = v.mean()
        se = v.std(ddof=1) / math.sqrt(len(v)) if len(v) > 1 else math.nan
        # 95 % t interval: with 3-6 packings a normal quantile would be a third too narrow
        half = float(stats.t.ppf(0.975, len(v) - 1)) * se if se == se else 0.0
        rows.append({**dict(zip(keys + ["engine"], point, strict=True)), "n": len(v),
                     value: mean, f"{value}_std": v.std(ddof=1) if len(v) > 1 else math.nan,
                     f"{value}_se": se, f"{value}_lo": mean - half,
                     f"{value}_hi": mean + half,
                     "undecided": n_undecided, "failed": int((g.status != "ok").sum())})
    return pd.DataFrame(rows)


def _pairs(points: pd.DataFrame, keys: list[str], value: str) -> pd.DataFrame:
    rows = []
    for point, g in points.groupby(keys, sort=True):
        values = point if isinstance(point, tuple) else (point,)
        by = {r["engine"]: r for r in g.to_dict("records")}
        for a, b in itertools.combinations(sorted(by), 2):
            ra, rb = by[a], by[b]
            overlap = ra[f"{value}_lo"] <= rb[f"{value}_hi"] and \
                rb[f"{value}_lo"] <= ra[f"{value}_hi"]
            if value == "phi":
                p = fisher_exact(ra["slid"], ra["n"], rb["slid"], rb["n"])
                agree = bool(p >= ALPHA) if p == p else None
                test = "Fisher exact"
            else:  # Welch's t test on the two engines' means (unequal spreads)
                testable = min(ra["n"], rb["n"]) > 1 and ra[f"{value}_std"] + rb[
                    f"{value}_std"] > 0
                p = float(stats.ttest_ind_from_stats(
                    ra[value], ra[f"{value}_std"], ra["n"], rb[value], rb[f"{value}_std"],
                    rb["n"], equal_var=False).pvalue) if testable else math.nan
                agree = bool(p >= ALPHA) if testable else None
                test = "Welch t" if testable else "n < 2: not testable"
            rows.append({**dict(zip(keys, values, strict=True)), "engine_a": a,
                         "engine_b": b, f"{value}_a": ra[value], f"{value}_b": rb[value],
                         "n_a": ra["n"], "n_b": rb["n"], "test": test, "p_value": p,
                         "intervals_overlap": bool(overlap), "agree": agree})
    return pd.DataFrame(rows)


def compare_tables(store: Store, kind: str | None = None, n_sim: int = 200) -> Comparison:
    """Per point and engine, per point and engine pair, the whole-grid test (slider), theta_a
    and wall time per engine. `n_sim`: simulated studies per power evaluation."""
    kind = kind or main_kind(store)
    keys = point_keys(store, kind)
    runs = store.table(kind)
    if not len(runs):
        raise InputError("DIR", f"{store.root}: no {kind} runs recorded yet")
    value = QUANTITY.get(kind, ("phi", ""))[0]
    if value == "phi":
        points = _proportions(runs, keys)
    else:
        # the threshold P* of a point-load run is a summary value, not the grid's
        points = _means(runs, [k for k in keys if k != value], value)
        keys = [k for k in keys if k != value]
    pairs = _pairs(points, keys, value)
    flags = (pairs.groupby(keys).agree.agg(lambda a: None if a.isna().all()
                                           else bool(a.dropna().all()))
             if len(pairs) else pd.Series(dtype=object, name="agree"))
    points = points.merge(flags.rename("agree").reset_index(), on=keys, how="left") \
        if len(flags) else points.assign(agree=None)
    tilts = store.table(tilt_kind(kind))
    grid, outcomes = grid_test(runs, tilts, n_sim) if value == "phi" else (pd.DataFrame(),
                                                                          pd.DataFrame())
    mean_test = pd.DataFrame()
    if value != "phi":
        ok = _decided(runs[runs.status == "ok"])
        mean_test = mean_agreement.mean_grid_test(ok, keys, value, baseline="reference",
                                                  paired=mean_agreement.paired_beds(ok))
    every = pd.concat([runs.assign(kind=kind), tilts.assign(kind=tilt_kind(kind))]
                      if len(tilts) else [runs.assign(kind=kind)], ignore_index=True)
    timing = []
    for (engine, k), g in every.groupby(["engine", "kind"], sort=True):
        timing.append({"engine": engine, "kind": k, "runs": len(g),
                       "ok": int((g.status == "ok").sum()), "failed": int((g.status != "ok")
                                                                        .sum()),
                       "median_wall_s": float(g.wall_s.median()),
                       "total_wall_s": float(g.wall_s.sum())})
    for engine, g in every.groupby("engine", sort=True):
        timing.append({"engine": engine, "kind": "all", "runs": len(g),
                       "ok": int((g.status == "ok").sum()),
                       "failed": int((g.status != "ok").sum()),
                       "median_wall_s": float(g.wall_s.median()),
                       "total_wall_s": float(g.wall_s.sum())})
    versions = {e: ", ".join(sorted({str(v) for v in g.engine_version if v}))
                for e, g in every.groupby("engine")}
    return Comparison(kind, keys, value, points, pairs, agreement.theta_a_table(tilts),
                      pd.DataFrame(timing), versions, grid, agreement.theta_a_pairs(tilts),
                      outcomes, mean_test)


def _table(df: pd.DataFrame) -> str:
    return df.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="")


def grid_sentence(g: pd.DataFrame) -> str:
    """The whole-grid test in one sentence (plain text)."""
    r = g.iloc[0]
    if r.separated:
        return (f"Whole grid, {int(r.n_decided)} decided runs: the outcomes are perfectly "
                "separated by the model's terms (too few runs for it), so the likelihood has "
                "no maximum: no verdict and no shift.")
    verdict = "agree" if r.lr_p >= ALPHA else "disagree"
    shifts = "; ".join(f"{e.engine} - {e.baseline}: {e.shift_deg:+.2f} deg "
                       f"[{e.shift_lo:+.2f}, {e.shift_hi:+.2f}]" for e in g.itertuples())
    if r.b_delta_theta != r.b_delta_theta:
        shifts = "none in degrees (the grid has one Delta-theta)"
    detect = r.detectable_shift_deg
    can = (f"this design detects a shift of {detect:.2f} deg with 80 % power"
           if detect == detect and detect < math.inf else
           "the smallest detectable shift could not be simulated (no usable fit)")
    given = " and each packing's theta_a" if r.theta_a_term else ""
    robust = f" (bed-robust Wald p = {r.robust_p:.3g})" if r.robust_p == r.robust_p else ""
    return (f"Whole grid, {int(r.n_decided)} decided runs, logistic in Delta-theta, log10 P*"
            f"{given}: likelihood-ratio test of the engine terms chi2 = {r.lr_stat:.2f} "
            f"(df {int(r.lr_df)}), p = {r.lr_p:.3g}{robust}: the engines {verdict} at alpha "
            f"{ALPHA}. Engine effect as a Delta-theta shift (95 %, delta method): {shifts}. "
            f"At alpha {ALPHA} {can}.")


def _grid_html(c: Comparison) -> str:
    if len(c.mean_test):
        return (f"<h3>Whole-grid test</h3><p>{html.escape(mean_sentence(c.mean_test, c.value))}"
                "</p>" + _table(c.mean_test))
    if not len(c.grid_test):
        return ""
    return (f"<h3>Whole-grid test</h3><p>{html.escape(grid_sentence(c.grid_test))}</p>"
            + _table(c.grid_test) + "<p>Outcomes per engine (only decided runs enter):</p>"
            + _table(c.outcomes))


def section(c: Comparison, png: Path) -> str:
    """The comparison as an HTML fragment with the figure inlined (data URI)."""
    label = QUANTITY.get(c.kind, (c.value, c.value))[1]
    img = base64.b64encode(png.read_bytes()).decode()
    testable = c.agreement.agree.notna().sum() if len(c.agreement) else 0
    agree = int(c.agreement.agree.eq(True).sum()) if len(c.agreement) else 0
    engines = "; ".join(f"{html.escape(e)} {html.escape(v)}" for e, v in c.versions.items())
    rule = ("two-sided Fisher exact test on slid/ok counts, agree when p &ge; 0.05"
            if c.value == "phi" else "Welch's t test on the two engines' runs, agree when "
            "p &ge; 0.05")
    theta = _table(c.theta_a) if len(c.theta_a) else "<p>theta_a fixed by the study " \
        "file (no tilt runs)</p>"
    if len(c.theta_pairs):
        theta += "<p>Paired by packing (a - b): paired t test and Wilcoxon signed-rank.</p>" \
            + _table(c.theta_pairs)
    return f"""<h2>Engine comparison: {html.escape(label)}</h2>
<p>Engines: {engines}.</p>{_grid_html(c)}
<p>Agreement per point and engine pair: {rule}. {agree} of {testable}
testable comparisons agree.</p>
<img alt="engine comparison" src="data:image/png;base64,{img}">
<h3>Per grid point and engine</h3>{_table(c.points)}
<h3>Per grid point and engine pair</h3>{_table(c.agreement)}
<h3>Avalanche angle per engine [deg]</h3>{theta}
<h3>Wall time per engine</h3>{_table(c.timing)}"""


def write_compare(root: Path, c: Comparison | None = None) -> Path:
    """root/compare/: index.html (self-contained), compare.png, points.csv, agreement.csv,
    theta_a.csv, timing.csv; slider studies also grid_test.csv and outcomes.csv, the others
    mean_test.csv; with tilts of several engines theta_a_pairs.csv. Returns the page's path."""
    root = Path(root)
    c = c or compare_tables(Store(root))
    out = root / "compare"
    out.mkdir(exist_ok=True)
    for name, df in (("points", c.points), ("agreement", c.agreement),
                     ("theta_a", c.theta_a), ("timing", c.timing), ("grid_test", c.grid_test),
                     ("outcomes", c.outcomes), ("theta_a_pairs", c.theta_pairs),
                     ("mean_test", c.mean_test)):
        if len(df) or name in ("points", "agreement", "theta_a", "timing"):
            df.to_csv(out / f"{name}.csv", index=False)
    engines = ", ".join(c.versions)
    png = figures.compare_figure(c.points, c.keys, c.value,
                                 f"{root.name}: {c.kind} on {engines}", out / "compare.png")
    title = f"{root.name}: engine comparison ({c.kind}; {engines})"
    (out / "index.html").write_text(html_page.page(title, section(c, png)))
    return out / "index.html"
