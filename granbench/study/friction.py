"""Drag friction mu(P*) from a drag study's records: the curve over packings (steady runs
only), where its minimum is (with a bootstrap interval over packings, against the paper's
P*_s ~ 0.6), whether it is a minimum at all (both ends higher, one-sided paired t-tests over
the packings, scipy), the start-up transient and the plate's sinkage measured from the runs'
per-d profiles, and whether halving the drag speed moves mu (`speed_check`).

A run recorded before drag runs had an outcome counts as steady when it has a finite mu."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from granbench.study.analysis import peak_log_p, t_interval
from granbench.study.text import num

PAPER = {"p_star_s": 0.6}
# The quasi-static margin, fixed in advance: halving the speed may move mu by less than this.
# 0.01 is under a third of the shallowest side of the measured minimum (mu at P* 0.05 is
# 0.035 above the lowest mean), so a speed effect within it cannot make or unmake the minimum.
SPEED_MARGIN_MU = 0.01
STEADY = "steady"
CURVE_COLUMNS = ["p_star", "n", "undecided", "failed", "mu_mean", "mu_spread", "mu_lo", "mu_hi",
                 "mu_min", "mu_max"]


def steady(table: pd.DataFrame) -> pd.DataFrame:
    """The ok runs with a steady drag and a finite mu."""
    if "mu" not in table or "p_star" not in table:
        return table.iloc[0:0]
    ok = table[(table.status == "ok") & np.isfinite(table.mu.astype(float))]
    if "outcome" in ok:
        ok = ok[ok.outcome.fillna(STEADY) == STEADY]
    return ok


def mu_curve(table: pd.DataFrame) -> pd.DataFrame:
    """mu per P* over packings: mean, standard deviation (the spread over packings; with one
    packing the run's mu_window_std), 95 % t interval of the mean, and per P* the runs that
    were undecided (no steady state) or failed."""
    if "mu" not in table or "p_star" not in table:
        return pd.DataFrame(columns=CURVE_COLUMNS)
    good = steady(table)
    rows = []
    for p, g in table.groupby("p_star", sort=True):
        mu = good[good.p_star == p].mu.to_numpy(float)
        ok = g[g.status == "ok"]
        spread = (float(mu.std(ddof=1)) if mu.size > 1 else
                  float(good[good.p_star == p].get("mu_window_std", pd.Series([math.nan]))
                        .iloc[0]) if mu.size == 1 else math.nan)
        lo, hi = t_interval(mu)
        rows.append({"p_star": float(p), "n": int(mu.size), "undecided": int(len(ok) - mu.size),
                     "failed": int(len(g) - len(ok)),
                     "mu_mean": float(mu.mean()) if mu.size else math.nan,
                     "mu_spread": spread, "mu_lo": lo, "mu_hi": hi,
                     "mu_min": float(mu.min()) if mu.size else math.nan,
                     "mu_max": float(mu.max()) if mu.size else math.nan})
    return pd.DataFrame(rows, columns=CURVE_COLUMNS)


def minimum_of(p_star: np.ndarray, mu: np.ndarray) -> tuple[float, bool]:
    """P* of the smallest mu: the vertex of the parabola in log10 P* through the smallest
    mean and its two neighbours (analysis.peak_log_p on -mu). (nan, False) without data."""
    ok = np.isfinite(mu)
    if not ok.any():
        return math.nan, False
    x = np.log10(np.asarray(p_star, float)[ok])
    y = np.asarray(mu, float)[ok]
    xs, edge = peak_log_p(x, y.max() - y + 1e-12)
    return 10 ** xs, edge


def mu_at(curve: pd.DataFrame, p_star: float) -> float:
    """The curve's mean mu interpolated in log10 P* (nan outside it or without data)."""
    c = curve.dropna(subset=["mu_mean"]).sort_values("p_star")
    if not len(c) or not math.isfinite(p_star):
        return math.nan
    return float(np.interp(math.log10(p_star), np.log10(c.p_star.to_numpy(float)),
                           c.mu_mean.to_numpy(float)))


def _matrix(good: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(grid P*, packings x P* array of mu, nan where a packing has no steady run)."""
    m = good.pivot_table(index="seed", columns="p_star", values="mu", aggfunc="mean")
    m = m.reindex(columns=sorted(m.columns))
    return m.columns.to_numpy(float), m.to_numpy(float)


def minimum(table: pd.DataFrame, n_boot: int = 2000, seed: int = 0) -> dict[str, Any]:
    """The minimum of mu(P*) with a percentile bootstrap interval over packings (whole
    packings resampled with replacement: the same bed carries every P*), how often the
    resampled minimum sits on the grid's edge, and against the paper's P*_s ~ 0.6."""
    good = steady(table)
    if not len(good):
        return {"p_star_min": math.nan, "lo": math.nan, "hi": math.nan, "at_edge": False,
                "edge_fraction": math.nan, "mu_min": math.nan, "packings": 0,
                "paper": PAPER["p_star_s"]}
    xs, m = _matrix(good)
    means = _nanmean(m, 0)
    p_min, edge = minimum_of(xs, means)
    rng = np.random.default_rng(seed)
    boot, edges = [], 0
    for _ in range(n_boot):
        rows = m[rng.integers(0, len(m), len(m))]
        b = _nanmean(rows, 0)
        pb, eb = minimum_of(xs, b)
        if math.isfinite(pb):
            boot.append(pb)
            edges += eb
    lo, hi = (10 ** np.percentile(np.log10(boot), [2.5, 97.5]) if boot else (math.nan,) * 2)
    mu_min = mu_at(pd.DataFrame({"p_star": xs, "mu_mean": means}), p_min)
    return {"p_star_min": float(p_min), "lo": float(lo), "hi": float(hi), "at_edge": bool(edge),
            "edge_fraction": edges / len(boot) if boot else math.nan, "mu_min": mu_min,
            "packings": int(len(m)), "paper": PAPER["p_star_s"],
            "paper_inside": bool(lo <= PAPER["p_star_s"] <= hi) if boot else False}


def ends(table: pd.DataFrame) -> dict[str, Any]:
    """Is the smallest mean mu a minimum? mu at the lightest and at the heaviest P* against
    the P* of the smallest mean, paired over the packings that have both (one-sided paired t
    test that the end is higher). The minimum is picked from the same data, so the p-values
    are optimistic: they say whether the dip is there, not how surprising it is."""
    good = steady(table)
    out: dict[str, Any] = {"bounded": False}
    if not len(good):
        return out
    xs, m = _matrix(good)
    means = _nanmean(m, 0)
    j = int(np.nanargmin(means))
    out.update({"p_star_lowest": float(xs[j]), "mu_lowest": float(means[j])})
    for side, k in (("light", 0), ("heavy", len(xs) - 1)):
        both = np.isfinite(m[:, k]) & np.isfinite(m[:, j])
        diff = m[both, k] - m[both, j]
        p = (1.0 if k == j or diff.size < 2 else
             float(stats.ttest_rel(m[both, k], m[both, j], alternative="greater").pvalue))
        out.update({f"p_star_{side}": float(xs[k]), f"mu_{side}": float(means[k]),
                    f"excess_{side}": float(diff.mean()) if diff.size else math.nan,
                    f"n_{side}": int(diff.size), f"p_{side}_higher": p})
    out["bounded"] = bool(out["p_light_higher"] < 0.05 and out["p_heavy_higher"] < 0.05)
    return out


def _nanmean(a: np.ndarray, axis: int) -> np.ndarray:
    """nanmean without the warning for all-nan slices (they give nan)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(a, axis=axis)


def _stack(rows: list[np.ndarray]) -> np.ndarray:
    n = max(len(r) for r in rows)
    return np.vstack([np.pad(r, (0, n - len(r)), constant_values=math.nan) for r in rows])


def _profile(value: Any) -> np.ndarray | None:
    if not isinstance(value, (list, tuple)) or not len(value):
        return None
    return np.asarray([math.nan if v is None else v for v in value], float)


def transient(table: pd.DataFrame, tol: float = 0.1, smooth_d: int = 3, hold_d: int = 5,
              tail_d: int = 10) -> list[dict[str, Any]]:
    """Per P*: the start-up transient measured from the per-d profiles. Each run's profile is
    divided by its own mu, averaged over the runs and smoothed over `smooth_d` d (one run's
    per-d values follow the bed's undulation, +-20 %); the transient is the first travel from
    which the next `hold_d` d all lie within `tol` of 1 (nan if none). Also the plate's height
    change over the last `tail_d` d of travel against the drag start, in d and per P* d.
    Every ok run counts here, undecided ones too: they are the ones still in their start-up."""
    if "mu" not in table or "p_star" not in table:
        return []
    good = table[(table.status == "ok") & np.isfinite(table.mu.astype(float))]
    rows = []
    for p, g in good.groupby("p_star", sort=True):
        mus, sinks, late = [], [], []
        for r in g.itertuples():
            m, z = _profile(getattr(r, "mu_profile", None)), _profile(
                getattr(r, "sink_profile_d", None))
            if m is not None:
                mus.append(m / float(r.mu))
                late.append(float(np.nanmean(m[len(m) // 2:])))
            if z is not None:
                sinks.append(z)
        if not mus:
            continue
        mean = _nanmean(_stack(mus), 0)
        smooth = np.convolve(mean, np.ones(smooth_d) / smooth_d, mode="valid")
        ok = np.abs(smooth - 1.0) <= tol
        starts = [k for k in range(len(ok) - hold_d + 1) if ok[k:k + hold_d].all()]
        row: dict[str, Any] = {"p_star": float(p), "runs": len(mus),
                               "transient_d": float(starts[0]) if starts else math.nan,
                               "startup_ratio": float(np.nanmean(mean[:2])),
                               # mu over the second half of the travel: a plate that digs in
                               # has not reached its steady mu at the window's start
                               "mu_second_half": float(np.mean(late))}
        if sinks:
            per_run = _nanmean(_stack(sinks)[:, -tail_d:], 1)
            row.update({"height_change_d": float(np.nanmean(per_run)),
                        "sink_ratio": float(-np.nanmean(per_run) / p)})
        rows.append(row)
    return rows


def speed_check(fast: pd.DataFrame, slow: pd.DataFrame, margin: float = SPEED_MARGIN_MU
                ) -> list[dict[str, Any]]:
    """Per P* in both studies: mu at the study's speed and at the slower one, and their
    difference with a 95 % interval: paired over the packings both have (the same bed under
    the same plate path, so the bed's own undulation cancels), Welch's otherwise.

    `verdict` is an equivalence test (two one-sided tests at 5 %: the 90 % interval of the
    difference inside +- `margin`), so that a check on two packings cannot pass for want of
    data: `within` (quasi-static shown; it wins over a significant but smaller change),
    `moved` when the 95 % interval excludes 0, `inconclusive` otherwise. `bound` is the
    largest change the 90 % interval leaves possible: the smallest margin the data could have
    shown. `pairs_needed` is how many packings in both would show `within` at this paired
    spread and mean difference (None when no number would: |difference| >= margin).

    Against mu's own interval, the criterion "halving the speed changes mu by less than its
    interval": `mu_half` is the half-width of mu's 95 % interval at the study's speed,
    `below_mu_half` whether |difference| is smaller, and `shown_below_mu_half` whether the
    change's 90 % interval lies inside +- mu_half (the same equivalence test with that
    margin: a point estimate below it from two noisy pairs shows nothing)."""
    a = mu_curve(fast)
    ga, gb = steady(fast), steady(slow)
    rows = []
    for p in sorted(set(ga.p_star) & set(gb.p_star)):
        x = ga[ga.p_star == p].groupby("seed").mu.mean()
        y = gb[gb.p_star == p].groupby("seed").mu.mean()
        both = sorted(set(x.index) & set(y.index))
        ra = a[a.p_star == p].iloc[0]
        lo = hi = lo90 = hi90 = math.nan
        needed = None
        if len(both) >= 2:
            diff_per = y[both].to_numpy() - x[both].to_numpy()
            diff = float(diff_per.mean())
            lo, hi = t_interval(diff_per)
            lo90, hi90 = t_interval(diff_per, 0.90)
            needed = _pairs_needed(diff, float(diff_per.std(ddof=1)), margin)
            kind = "paired"
        else:
            diff = float(y.mean() - x.mean())
            kind = "welch"
            if len(x) > 1 and len(y) > 1:
                test = stats.ttest_ind(y, x, equal_var=False)
                ci, ci90 = test.confidence_interval(0.95), test.confidence_interval(0.90)
                lo, hi, lo90, hi90 = (float(ci.low), float(ci.high), float(ci90.low),
                                      float(ci90.high))
        verdict = _verdict(lo, hi, lo90, hi90, margin)
        half = float(ra.mu_hi - ra.mu_lo) / 2
        rows.append({"mu_half": half, "below_mu_half": bool(abs(diff) < half),
                     "shown_below_mu_half": _verdict(lo, hi, lo90, hi90, half) == "within",
                     "p_star": float(p), "mu": float(ra.mu_mean), "n": int(len(x)),
                     "mu_slow": float(y.mean()), "n_slow": int(len(y)), "test": kind,
                     "pairs": len(both), "difference": diff, "lo": lo, "hi": hi,
                     "lo90": lo90, "hi90": hi90, "margin": margin,
                     "bound": max(abs(lo90), abs(hi90)), "pairs_needed": needed,
                     "verdict": verdict, "within": verdict == "within"})
    return rows


def _verdict(lo: float, hi: float, lo90: float, hi90: float, margin: float) -> str:
    if math.isfinite(lo90) and math.isfinite(hi90) and -margin < lo90 and hi90 < margin:
        return "within"
    if math.isfinite(lo) and math.isfinite(hi) and (lo > 0.0 or hi < 0.0):
        return "moved"
    return "inconclusive"


def _pairs_needed(diff: float, spread: float, margin: float, most: int = 200) -> int | None:
    """The fewest pairs whose 90 % interval around `diff` at paired standard deviation
    `spread` lies inside +- margin."""
    if abs(diff) >= margin or not math.isfinite(spread):
        return None
    for n in range(2, most + 1):
        if abs(diff) + stats.t.ppf(0.95, n - 1) * spread / math.sqrt(n) < margin:
            return n
    return None


def drag_findings(runs: pd.DataFrame, diameter_m: float, slower: pd.DataFrame | None = None,
                  speed: float | None = None, slower_speed: float | None = None
                  ) -> dict[str, Any]:
    """The paper's drag claims as statistics: JSON keys `curve`, `minimum`, `ends`, `track`
    (the plate's depth below the bed surface at the end of the drag per P* d), `transient`
    and, given the records of the same study at a lower speed, `speed`."""
    from granbench.study.findings import track_fit

    good = steady(runs)
    out: dict[str, Any] = {
        "counts": {"runs": int(len(runs)), "steady": int(len(good)),
                   "undecided": int(((runs.status == "ok").sum()) - len(good)),
                   "failed": int((runs.status != "ok").sum()),
                   "engine_hours": float(runs.wall_s.sum() / 3600.0)},
        "curve": mu_curve(runs).to_dict("records"), "minimum": minimum(runs),
        "ends": ends(runs), "track": track_fit(good, diameter_m),
        "transient": transient(runs), "speed_sqrt_gd": speed}
    if slower is not None:
        rows = speed_check(runs, slower)
        out["speed"] = {"slower_sqrt_gd": slower_speed, "rows": rows,
                        "all_within": bool(rows and all(r["within"] for r in rows))}
    return out


def from_study(root: Path, slower: Path | None = None) -> dict[str, Any]:
    """drag_findings() of a drag study directory (live or packed), with `slower` the same
    study at a lower drag speed; d and the speeds from the study files (scene defaults)."""
    from granbench.errors import InputError
    from granbench.scenes.drag import DragParams
    from granbench.study.store import Store

    def load(path: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
        spec = json.loads((path / "study.json").read_text())
        if spec["scene"] != "drag":
            raise InputError("DIR", f"{path}: not a drag study (it runs {spec['scene']})")
        runs = Store(path).table("drag")
        if not len(runs):
            raise InputError("DIR", f"{path}: no drag runs recorded yet")
        return runs, {**spec.get("fixed", {})}

    defaults = DragParams()
    runs, fixed = load(root)
    slow, slow_fixed = load(slower) if slower is not None else (None, {})
    if slower is not None:
        free = {"speed_sqrt_gd", "max_time_s"}
        differ = sorted(k for k in set(fixed) | set(slow_fixed) - free
                        if k not in free and fixed.get(k) != slow_fixed.get(k))
        if differ:
            raise InputError("--slower", f"{slower} is not the same drag at another speed: "
                             f"{', '.join(differ)} differ (only speed_sqrt_gd and max_time_s "
                             "may)")
    return drag_findings(runs, float(fixed.get("diameter_m", defaults.diameter_m)), slow,
                         float(fixed.get("speed_sqrt_gd", defaults.speed_sqrt_gd)),
                         float(slow_fixed.get("speed_sqrt_gd", defaults.speed_sqrt_gd))
                         if slower is not None else None)


def drag_lines(f: dict[str, Any]) -> list[str]:
    """The drag findings as plain text lines beside the paper's values."""
    c = f["counts"]
    out = [f"drag at V = {num(f.get('speed_sqrt_gd'))} sqrt(g d): {c['runs']} runs, "
           f"{c['steady']} steady, {c['undecided']} undecided, {c['failed']} failed; "
           f"{c['engine_hours']:.2f} engine-hours (sum of run wall times, beds included)"]
    out.append("mu per P* (mean, 95 % t interval over packings):")
    for r in f["curve"]:
        out.append(f"  P* {r['p_star']:g}: {num(r['mu_mean'])} [{num(r['mu_lo'])}, "
                   f"{num(r['mu_hi'])}] n {r['n']} (undecided {r['undecided']})")
    m = f["minimum"]
    out.append(f"minimum of mu at P* {num(m['p_star_min'])} [{num(m['lo'])}, {num(m['hi'])}] "
               f"(bootstrap over {m['packings']} packings; at the grid edge in "
               f"{num(m['edge_fraction'], '.0%')}) against the paper's {m['paper']:g}")
    e = f["ends"]
    if "p_star_lowest" in e:
        out.append(f"is it a minimum (one-sided paired t, ends above the lowest mean at P* "
                   f"{e['p_star_lowest']:g}): lightest P* {e['p_star_light']:g} +"
                   f"{num(e['excess_light'])} (p {num(e['p_light_higher'])}), heaviest P* "
                   f"{e['p_star_heavy']:g} +{num(e['excess_heavy'])} (p "
                   f"{num(e['p_heavy_higher'])}): {'a minimum' if e['bounded'] else 'not shown'}"
                   + ("; the lowest mean is at an end of the grid: that side cannot be tested"
                      if e["p_star_lowest"] in (e["p_star_light"], e["p_star_heavy"]) else ""))
    t = f["track"]
    out.append(f"plate depth below the surface / (P* d): {num(t['ratio'])} [{num(t['lo'])}, "
               f"{num(t['hi'])}] over {t['n']} runs (paper 0.4; bounds 0.12-1.7)")
    out.append("start-up transient (the ok runs' mean profile, 3 d smoothing, within 10 % "
               "of mu for 5 d from), mu over the first 2 d / mu, plate height change during "
               "the drag:")
    for r in f["transient"]:
        out.append(f"  P* {r['p_star']:g}: {num(r['transient_d'])} d; start-up "
                   f"{num(r['startup_ratio'])}; mu over the second half "
                   f"{num(r['mu_second_half'])}; height {r.get('height_change_d', math.nan):+.3f}"
                   f" d ({r['runs']} runs)")
    s = f.get("speed")
    if s:
        m = s["rows"][0]["margin"] if s["rows"] else SPEED_MARGIN_MU
        out.append(f"speed halved to {num(s['slower_sqrt_gd'])} sqrt(g d): quasi-static "
                   f"(within) if the 90 % interval of the change lies inside +-{m:g} (two "
                   "one-sided tests), moved if the 95 % interval excludes 0, else "
                   "inconclusive:")
        for r in s["rows"]:
            need = r["pairs_needed"]
            out.append(f"  P* {r['p_star']:g}: {num(r['mu'])} -> {num(r['mu_slow'])} "
                       f"({r['difference']:+.3f}, 95 % [{num(r['lo'])}, {num(r['hi'])}], 90 % "
                       f"[{num(r['lo90'])}, {num(r['hi90'])}] {r['test']}, {r['pairs']} "
                       f"packings in both): {r['verdict'].upper()}"
                       + ("" if r["verdict"] == "within" else
                          f"; about {need} packings in both would show it if this spread "
                          "and difference held" if need else "; the difference itself is "
                          "beyond the margin")
                       + f"; against mu's 95 % half-width {num(r['mu_half'])}: "
                       + ("smaller, shown (90 % interval inside)" if r["shown_below_mu_half"]
                          else "smaller, not shown (90 % interval wider)"
                          if r["below_mu_half"] else "not smaller"))
    return out
