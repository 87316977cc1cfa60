"""From records to the paper's quantities: sliding probability with Wilson intervals, P*_s
(the P* of maximum sliding) with a bootstrap interval, the point-load threshold curve and
the ant-mass scale P* ~ m^(1/3)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

# The paper's ant data (its fig. 6): capture is most likely around 2 mg, which it matches with
# the minimum of stability at P*_s ~ 0.6; with scale-invariant ants P* ~ m^(1/3).
ANT_MASS_REF_MG = 2.0
ANT_P_STAR_REF = 0.6


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


# Slider outcomes (granbench.scenes.slider): only slid and stopped runs are decided; a run whose
# time ran out while the plate moved (undecided) or whose bed failed by itself says nothing
# about the slider's stability and is counted apart, never as stopped.
DECIDED = ("slid", "stopped")


def decided(table: pd.DataFrame) -> pd.DataFrame:
    """The ok runs with a decided outcome (slid or stopped)."""
    if "outcome" not in table:
        return table.iloc[0:0]
    return table[(table.status == "ok") & table.outcome.isin(DECIDED)]


def sliding_probability(table: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """phi = slid / decided runs per grid point, with the Wilson interval; the undecided,
    bed_failed and failed (engine) runs counted beside."""
    rows = []
    if "outcome" not in table:
        table = table.assign(outcome="")
    for point, g in table.groupby(keys, sort=True):
        ok = g[g.status == "ok"]
        dec = ok[ok.outcome.isin(DECIDED)]
        n, k = len(dec), int((dec.outcome == "slid").sum())
        lo, hi = wilson(k, n)
        values = point if isinstance(point, tuple) else (point,)
        rows.append({**dict(zip(keys, values, strict=True)), "n": n, "slid": k,
                     "phi": k / n if n else math.nan, "phi_lo": lo, "phi_hi": hi,
                     "undecided": int((ok.outcome == "undecided").sum()),
                     "bed_failed": int((ok.outcome == "bed_failed").sum()),
                     "failed": int((g.status != "ok").sum())})
    return pd.DataFrame(rows)


def flat_rows(phi: pd.DataFrame) -> set[tuple[str, float]]:
    """(engine, Delta-theta) rows of a sliding_probability table (engine "" when it has no
    engine column) whose phi is the same at every decided P*: no maximum to locate."""
    phi = phi.dropna(subset=["phi"])
    engines = phi.engine if "engine" in phi else pd.Series("", index=phi.index)
    n = phi.groupby([engines, phi.delta_theta_deg]).phi.nunique()
    return {key for key, count in n.items() if count == 1}


def peak_log_p(x: np.ndarray, phi: np.ndarray) -> tuple[float, bool]:
    """log10 P* of the maximum of phi(x) on a grid x = log10 P* (sorted): the vertex of the
    parabola through the largest value and its two neighbours, kept between them. Ties take the
    middle one of the tied points. Returns (x_s, at_edge); NaN when nothing slid."""
    ok = np.isfinite(phi)
    x, phi = x[ok], phi[ok]
    if not len(phi) or phi.max() <= 0.0:
        return math.nan, False
    ties = np.flatnonzero(phi == phi.max())
    j = int(ties[len(ties) // 2])
    if j == 0 or j == len(x) - 1:
        return float(x[j]), True
    (x0, x1, x2), (y0, y1, y2) = x[j - 1:j + 2], phi[j - 1:j + 2]
    den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
    if den == 0.0:  # a flat top of three points: its middle
        return float(x1), False
    xv = x1 - 0.5 * ((x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)) / den
    return float(min(max(xv, x0), x2)), False


def outcome_matrix(g: pd.DataFrame, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per packing (row) and grid P* (column): decided runs and slid runs (0/1 counts)."""
    ok = decided(g)
    seeds = np.sort(ok.seed.unique())
    n = np.zeros((len(seeds), len(xs)))
    k = np.zeros_like(n)
    si = {s: i for i, s in enumerate(seeds)}
    xi = {float(v): i for i, v in enumerate(xs)}
    for s, p, out in zip(ok.seed, ok.p_star, ok.outcome, strict=True):
        n[si[s], xi[float(p)]] += 1
        k[si[s], xi[float(p)]] += out == "slid"
    return n, k


def p_star_s(table: pd.DataFrame, n_boot: int = 1000, level: float = 0.95,
             seed: int = 0) -> pd.DataFrame:
    """P*_s, the P* of maximum sliding probability, at each Delta-theta, with an interval.

    Estimator: phi(log10 P*) per Delta-theta from the ok runs, then the vertex of the parabola
    through the grid maximum and its two neighbours (`peak_log_p`), so P*_s can fall between
    grid values. Interval: bootstrap over packings: the seeds are resampled with replacement
    (a packing keeps all its runs, since runs on one bed are not independent), the estimator
    is recomputed on each of `n_boot` resamples and the central `level` percentiles of log10
    P*_s are taken. A maximum on the first or last grid P* is flagged `at_edge` (the true
    P*_s may lie beyond the grid: its interval is then only a bound). Resamples in which
    nothing slid give no P*_s and are left out (their share: `boot_empty`).
    """
    rng = np.random.default_rng(seed)
    if "outcome" not in table:  # every run failed: no run has an outcome
        table = table.assign(outcome="")
    rows = []
    for dt, g in table.groupby("delta_theta_deg", sort=True):
        ps = np.sort(g.p_star.astype(float).unique())
        xs = np.log10(ps)
        n, k = outcome_matrix(g, ps)
        with np.errstate(invalid="ignore", divide="ignore"):
            phi = k.sum(0) / n.sum(0)
        x_s, edge = peak_log_p(xs, phi)
        row = {"delta_theta_deg": float(dt), "p_star_s": 10 ** x_s, "p_star_s_lo": math.nan,
               "p_star_s_hi": math.nan, "phi_max": float(np.nanmax(phi)) if np.isfinite(phi).any()
               else math.nan, "at_edge": edge, "packings": len(n), "boot_empty": math.nan}
        if len(n) and math.isfinite(x_s):
            w = rng.multinomial(len(n), np.full(len(n), 1.0 / len(n)), size=n_boot)
            with np.errstate(invalid="ignore", divide="ignore"):
                phis = (w @ k) / (w @ n)
            boot = np.array([peak_log_p(xs, f)[0] for f in phis])
            good = boot[np.isfinite(boot)]
            tail = 50.0 * (1.0 - level)
            if len(good):
                lo, hi = np.percentile(good, [tail, 100.0 - tail])
                row.update(p_star_s_lo=10 ** lo, p_star_s_hi=10 ** hi)
            row["boot_empty"] = 1.0 - len(good) / n_boot
        rows.append(row)
    return pd.DataFrame(rows)


def t_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Student-t interval of the mean of x (nan with fewer than 2 values)."""
    from scipy import stats

    x = np.asarray(x, float)
    if x.size < 2:
        return math.nan, math.nan
    half = stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean() - half), float(x.mean() + half)


def threshold_curve(table: pd.DataFrame) -> pd.DataFrame:
    """Point-load scene: the threshold P* at each Delta-theta over packings (mean, standard
    deviation, 95 % t interval, median, min, max of the destabilized runs) and per
    Delta-theta the ok runs, those that reached the criterion before p_star_max
    (`destabilized`) and those whose slope had moved by the criterion before any load
    (`bed_failed`: counted, never a threshold)."""
    if "p_star" not in table:  # every run failed: no summary
        table = table.assign(p_star=math.nan)
    rows = []
    for dt, g in table.groupby("delta_theta_deg", sort=True):
        ok = g[g.status == "ok"]
        failed_bed = (ok.outcome == "bed_failed") if "outcome" in ok else pd.Series(
            False, index=ok.index)
        flag = ok.get("destabilized", pd.Series(True, index=ok.index)).astype(bool)
        p = ok.p_star.astype(float)[flag & ~failed_bed & np.isfinite(ok.p_star.astype(float))]
        lo, hi = t_interval(p.to_numpy())
        rows.append({"delta_theta_deg": float(dt), "ok": len(ok), "destabilized": len(p),
                     "bed_failed": int(failed_bed.sum()),
                     "p_star_mean": p.mean(), "p_star_std": p.std(ddof=1) if len(p) > 1 else
                     0.0 if len(p) else math.nan, "p_star_lo": lo, "p_star_hi": hi,
                     "p_star_median": p.median(),
                     "p_star_min": p.min(), "p_star_max": p.max(),
                     "failed": int((g.status != "ok").sum())})
    return pd.DataFrame(rows)


def ant_mass_mg(p_star: float | np.ndarray, p_ref: float = ANT_P_STAR_REF,
                m_ref_mg: float = ANT_MASS_REF_MG) -> float | np.ndarray:
    """The ant mass [mg] with the same P* for a scale-invariant ant (P* ~ m^(1/3)), scaled so
    that P* = p_ref is m_ref_mg (the paper: the capture maximum, 2 mg, at P*_s ~ 0.6)."""
    return m_ref_mg * (np.asarray(p_star, float) / p_ref) ** 3
