"""The paper's claims about the stability diagram as statistics with intervals, from a slider
study's records (`granbench findings DIR`).

- window: per Delta-theta, phi at the lightest and at the heaviest P* against the grid maximum,
  each with a one-sided exact test (Fisher's, scipy) that it is lower. The maximum is picked
  from the same data, so the p-values are optimistic: they say whether the dip is there, not
  how surprising it is.
- p_star_s: the P* of maximum sliding (analysis.p_star_s) with its bootstrap interval against
  the paper's 0.6.
- track: the track depth of decided runs against P* d, a least-squares slope through the origin
  (statsmodels OLS, 95 % interval) against the paper's 0.4 and the bounds it quotes (0.12 for
  an intruder in static beads, 1.7 for an Archimedean material of density 0.6 rho).
- rim: per Delta-theta the measured arrest P* (where phi falls back through `level` above the
  maximum, interpolated in log10 P*; bootstrap over packings) against the rim model, as
  published (cos theta sin theta) and as derived from the paper's own F_d > T (tan theta).
- amontons: where the Amontons-Coulomb slider with the glued-bed friction stops sliding
  (Delta-theta_c = theta_a - atan(mu)), and the sliding seen beyond it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench.study import rim
from granbench.study.analysis import (
    decided,
    flat_rows,
    outcome_matrix,
    p_star_s,
    sliding_probability,
)
from granbench.study.text import num
from granbench.study.travel import phi_by_travel, stopping_rate, travel, travel_lines
from granbench.study.window import ALPHA, row_test

PAPER = {"p_star_s": 0.6, "track_ratio": 0.4, "track_bounds": (0.12, 1.7),
         "glued_friction": 0.40, "theta_a_deg": 29.0, "level": 0.4}


def window(phi: pd.DataFrame) -> list[dict[str, Any]]:
    rows = []
    for dt, g in phi.dropna(subset=["phi"]).groupby("delta_theta_deg", sort=True):
        g = g.sort_values("p_star").reset_index(drop=True)
        top, *ps = row_test([int(k) for k in g.slid], [int(n) for n in g.n])
        t = g.iloc[top]
        row: dict[str, Any] = {"delta_theta_deg": float(dt), "p_star_max": float(t.p_star),
                               "phi_max": float(t.phi), "n_max": int(t.n)}
        for side, r, p in (("light", g.iloc[0], ps[0]), ("heavy", g.iloc[-1], ps[1])):
            row.update({f"p_star_{side}": float(r.p_star), f"phi_{side}": float(r.phi),
                        f"n_{side}": int(r.n), f"p_{side}_lower": p})
        row["bounded"] = bool(row["p_light_lower"] < ALPHA and row["p_heavy_lower"] < ALPHA)
        rows.append(row)
    return rows


def track(runs: pd.DataFrame, diameter_m: float) -> dict[str, Any]:
    """depth / d = c P*: c by least squares through the origin over decided runs."""
    return track_fit(decided(runs), diameter_m)


def track_fit(dec: pd.DataFrame, diameter_m: float) -> dict[str, Any]:
    """depth / d = c P* over the runs given: c by least squares through the origin
    (statsmodels OLS, 95 % interval) against the paper's 0.4 and its bounds."""
    import statsmodels.api as sm

    if "track_depth_m" not in dec or len(dec) < 2:
        return {"n": int(len(dec)), "ratio": math.nan, "lo": math.nan, "hi": math.nan}
    y = dec.track_depth_m.astype(float) / diameter_m
    x = dec.p_star.astype(float)
    fit = sm.OLS(y.to_numpy(), x.to_numpy()[:, None]).fit()
    lo, hi = fit.conf_int()[0]
    per = (pd.DataFrame({"p_star": x, "depth_d": y}).groupby("p_star").depth_d
           .agg(["mean", "std", "count"]).reset_index())
    return {"n": int(len(dec)), "ratio": float(fit.params[0]), "lo": float(lo),
            "hi": float(hi), "paper": PAPER["track_ratio"], "paper_bounds":
            list(PAPER["track_bounds"]), "within_bounds": bool(
                PAPER["track_bounds"][0] <= fit.params[0] <= PAPER["track_bounds"][1]),
            "per_p_star": per.to_dict("records")}


def track_difference(runs: pd.DataFrame, key: str, diameter_m: float) -> list[dict[str, Any]]:
    """Per P*, the decided runs' track depth [d] at the two values of `key`: means, their
    ratio, Welch's t test (scipy) of the difference."""
    from scipy import stats

    dec = decided(runs)
    a, b = sorted(dec[key].unique())
    rows = []
    for p, g in dec.groupby("p_star", sort=True):
        da = g[g[key] == a].track_depth_m.to_numpy(float) / diameter_m
        db = g[g[key] == b].track_depth_m.to_numpy(float) / diameter_m
        if not len(da) or not len(db):
            continue
        test = (stats.ttest_ind(db, da, equal_var=False) if min(len(da), len(db)) > 1
                and (da.std() + db.std()) > 0 else None)
        lo = hi = math.nan
        if test is not None and (da > 0).all():  # bootstrap over the runs of both sides
            ci = stats.bootstrap((da, db), lambda x, y: np.mean(y) / np.mean(x),
                                 vectorized=False, n_resamples=2000, method="percentile",
                                 random_state=np.random.default_rng(0)).confidence_interval
            lo, hi = float(ci.low), float(ci.high)
        rows.append({"p_star": float(p), key: [float(a), float(b)], "n": [len(da), len(db)],
                     "depth_d": [float(da.mean()), float(db.mean())],
                     "ratio": float(db.mean() / da.mean()) if da.mean() > 0 else math.nan,
                     "ratio_lo": lo, "ratio_hi": hi,
                     "welch_p": float(test.pvalue) if test is not None else math.nan})
    return rows


def _arrest_log_p(xs: np.ndarray, phi: np.ndarray, level: float) -> tuple[float, str]:
    """log10 P* where phi falls back through `level` above its maximum: (x, kind) with kind
    'crossing', 'above_grid' (never falls: a lower bound at the grid's top) or 'none'."""
    ok = np.isfinite(phi)
    xs, phi = xs[ok], phi[ok]
    if not len(phi) or phi.max() < level:
        return math.nan, "none"
    j = int(np.argmax(phi))
    for i in range(j + 1, len(phi)):
        if phi[i] < level:
            f = (phi[i - 1] - level) / (phi[i - 1] - phi[i])
            return float(xs[i - 1] + f * (xs[i] - xs[i - 1])), "crossing"
    return float(xs[-1]), "above_grid"


def rim_arrest(runs: pd.DataFrame, theta_a: float, l_over_d: float, level: float,
               n_boot: int = 1000, seed: int = 0) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    dec = decided(runs)
    rows = []
    for dt, g in dec.groupby("delta_theta_deg", sort=True):
        ps = np.sort(g.p_star.astype(float).unique())
        xs = np.log10(ps)
        n, k = outcome_matrix(g, ps)  # packings x P*
        packings = len(n)
        with np.errstate(invalid="ignore", divide="ignore"):
            x, kind = _arrest_log_p(xs, k.sum(0) / n.sum(0), level)
            w = rng.multinomial(packings, np.full(packings, 1 / packings), size=n_boot)
            boot = np.array([_arrest_log_p(xs, f, level)[0] for f in (w @ k) / (w @ n)])
        boot = boot[np.isfinite(boot)]
        theta = theta_a - float(dt)
        row: dict[str, Any] = {"delta_theta_deg": float(dt), "kind": kind,
                               "arrest_p_star": 10 ** x if math.isfinite(x) else math.nan,
                               "lo": math.nan, "hi": math.nan}
        if len(boot):
            row["lo"], row["hi"] = (10 ** v for v in np.percentile(boot, [2.5, 97.5]))
        if 0 < theta < theta_a:
            pub = rim.arrest_p_star(theta, theta_a, l_over_d)
            row.update(rim_published=pub, rim_derived=pub / math.cos(math.radians(theta)) ** 2)
        rows.append(row)
    return rows


def amontons(phi: pd.DataFrame, theta_a: float, mu: float) -> dict[str, Any]:
    dt_c = theta_a - math.degrees(math.atan(mu))
    beyond = phi[(phi.delta_theta_deg > dt_c) & (phi.n > 0)]
    return {"mu_glued": mu, "theta_a_deg": theta_a, "delta_theta_c_deg": dt_c,
            "paper_delta_theta_c_deg": PAPER["theta_a_deg"]
            - math.degrees(math.atan(PAPER["glued_friction"])),
            "points_beyond": int(len(beyond)), "slid_beyond": int(beyond.slid.sum()),
            "runs_beyond": int(beyond.n.sum())}


def findings(runs: pd.DataFrame, theta_a: float, sigma_star: float, mu: float | None,
             diameter_m: float, l_star: float = 10.0, level: float = PAPER["level"]
             ) -> dict[str, Any]:
    """Every claim of the stability diagram (module docstring); `runs` is the store's slider
    table, theta_a the mean measured avalanche angle [deg]."""
    keys = ["delta_theta_deg", "p_star"]
    phi = sliding_probability(runs, keys)
    ps = p_star_s(runs)
    ps_rows = []
    flat = flat_rows(phi)
    for r in ps.itertuples():
        inside = (bool(r.p_star_s_lo <= PAPER["p_star_s"] <= r.p_star_s_hi)
                  if math.isfinite(r.p_star_s_lo) else None)
        ps_rows.append({"delta_theta_deg": r.delta_theta_deg, "p_star_s": r.p_star_s,
                        "lo": r.p_star_s_lo, "hi": r.p_star_s_hi, "at_edge": bool(r.at_edge),
                        # phi the same at every decided P*: no maximum to locate
                        "flat": ("", r.delta_theta_deg) in flat,
                        "paper": PAPER["p_star_s"], "paper_inside": inside})
    counts = {c: int(phi[c].sum()) for c in ("n", "undecided", "bed_failed", "failed")}
    return {"theta_a_deg": theta_a, "sigma_star": sigma_star, "level": level,
            "counts": counts, "window": window(phi), "p_star_s": ps_rows,
            "track": track(runs, diameter_m), "travel": travel(runs, l_star),
            "phi_by_travel": phi_by_travel(runs, l_star),
            "stopping_rate": stopping_rate(runs, l_star, diameter_m),
            "rim": rim_arrest(runs, theta_a, math.sqrt(sigma_star), level),
            "amontons": amontons(phi, theta_a, mu) if mu is not None else None}


def from_study(root: Path) -> dict[str, Any]:
    """findings() of a study directory (live or packed): theta_a is the mean of the ok tilt
    runs (or the study's number), Sigma*, d and the slider's contact friction come from the
    study file with the scene's defaults; the Amontons line is drawn only for the contact
    friction whose glued-bed friction was measured (scenes/slider.py)."""
    from granbench.errors import InputError
    from granbench.scenes.slider import GLUED_BED_FRICTION, SliderParams
    from granbench.study.store import Store

    try:
        spec = json.loads((root / "study.json").read_text())
    except FileNotFoundError:
        raise InputError("DIR", f"{root} is not a study directory (no study.json)") from None
    if spec["scene"] != "slider":
        raise InputError("DIR", f"{root}: findings are for slider studies (this one runs "
                         f"{spec['scene']})")
    store = Store(root)
    runs = store.table("slider")
    if not len(runs):
        raise InputError("DIR", f"{root}: no slider runs recorded yet")
    tilts = store.table("tilt")
    ok = tilts[tilts.status == "ok"].theta_a_deg.astype(float) if len(tilts) else pd.Series([])
    if spec.get("theta_a") == "tilt":
        theta_a = float(np.nanmean(ok)) if len(ok) else math.nan
    else:
        theta_a = float(spec["theta_a"])
    defaults = SliderParams()
    fixed = spec.get("fixed", {})
    contact = float(fixed.get("slider_friction", defaults.slider_friction))
    diameter = float(fixed.get("diameter_m", defaults.diameter_m))

    def of(sub: pd.DataFrame, friction: float) -> dict[str, Any]:
        return findings(sub, theta_a, float(fixed.get("sigma_star", defaults.sigma_star)),
                        GLUED_BED_FRICTION if friction == defaults.slider_friction else None,
                        diameter, float(fixed.get("l_star", defaults.l_star)))
    # a grid that sweeps more than Delta-theta and P* (a stiffness, a friction) gets its
    # findings per value: pooled over them the window or the tracks would mix materials
    swept = sorted(set(spec.get("grid", {})) - {"delta_theta_deg", "p_star"})
    if swept:
        out: dict[str, Any] = {"theta_a_deg": theta_a, "swept": swept, "by": []}
        for values, sub in runs.groupby(swept, sort=True):
            at = dict(zip(swept, values if isinstance(values, tuple) else (values,),
                          strict=True))
            out["by"].append({"values": at, **of(sub, float(at.get("slider_friction",
                                                                    contact)))})
        if len(swept) == 1 and len(out["by"]) == 2:
            out["track_difference"] = track_difference(runs, swept[0], diameter)
    else:
        out = of(runs, contact)
    if len(tilts):
        out["theta_a_spread_deg"] = float(ok.std(ddof=1)) if len(ok) > 1 else math.nan
        out["packings"] = int(len(ok))
    out["cost"] = cost(runs, tilts)
    return out


def cost(runs: pd.DataFrame, tilts: pd.DataFrame) -> dict[str, Any]:
    """Engine-hours (sums of the runs' wall times, one core each) and where they went: the
    tilts that measure theta_a, and the slider runs by outcome class."""
    ok = runs[runs.status == "ok"]
    outcome = ok.outcome if "outcome" in ok else pd.Series("", index=ok.index)
    by = {str(k): float(v) / 3600 for k, v in ok.wall_s.groupby(outcome).sum().items()}
    tilt_h = float(tilts.wall_s.sum()) / 3600 if len(tilts) else 0.0
    failed_h = float(runs[runs.status != "ok"].wall_s.sum()) / 3600
    out = {"engine_hours": float(runs.wall_s.sum()) / 3600 + tilt_h, "tilt_hours": tilt_h,
           "tilts": int(len(tilts)), "slider_runs": int(len(runs)),
           "hours_by_outcome": by, "failed_hours": failed_h,
           "median_run_s": float(runs.wall_s.median()) if len(runs) else math.nan}
    # the engines' own CPU time, where the records carry it (records from before it was
    # measured do not): wall time overstates CPU when engines outnumber the cores
    every = pd.concat([runs, tilts], ignore_index=True) if len(tilts) else runs
    cpu = pd.to_numeric(every["cpu_s"], errors="coerce") if "cpu_s" in every else None
    if cpu is not None and cpu.notna().any():
        has = cpu.notna()
        out.update(cpu_hours=float(cpu[has].sum()) / 3600, cpu_runs=int(has.sum()),
                   cpu_runs_wall_hours=float(every.wall_s[has].sum()) / 3600)
    return out


def lines(f: dict[str, Any]) -> list[str]:
    """The findings as plain text lines, claim by claim, beside the paper's value (per value
    of the swept keys when the grid sweeps more than Delta-theta and P*)."""
    if "by" not in f:
        return _lines(f)
    out = [f"findings per value of {', '.join(f['swept'])} (theta_a "
           f"{num(f['theta_a_deg'], '.2f')} deg):"]
    for g in f["by"]:
        out.append(", ".join(f"{k} = {v:g}" for k, v in g["values"].items()) + ":")
        out += ["  " + line for line in _lines(g)]
    for r in f.get("track_difference", []):
        (key,) = f["swept"]
        out.append(f"track depth at P* {r['p_star']:g}: {r['depth_d'][0]:.3g} d ({key} "
                   f"{r[key][0]:g}, {r['n'][0]} runs) against {r['depth_d'][1]:.3g} d "
                   f"({r[key][1]:g}, {r['n'][1]} runs): ratio {num(r['ratio'], '.2f')} "
                   f"[{num(r['ratio_lo'], '.2f')}, {num(r['ratio_hi'], '.2f')}], "
                   f"Welch p {num(r['welch_p'], '.2g')}")
    k = f.get("cost")
    if k:
        out.append(_cost_line(k))
    return out


def _cost_line(k: dict[str, Any]) -> str:
    where = ", ".join(f"{o} {h:.2f}" for o, h in sorted(k["hours_by_outcome"].items()))
    return (f"cost: {k['engine_hours']:.2f} engine-hours (one core per run): "
            f"{k['tilts']} tilts {k['tilt_hours']:.2f}; {k['slider_runs']} slider runs "
            f"(median {num(k['median_run_s'], '.0f')} s) by outcome: {where}"
            + (f"; failed {k['failed_hours']:.2f}" if k["failed_hours"] else "")
            + (f"; CPU {k['cpu_hours']:.2f} h over the {k['cpu_runs']} runs that measured it "
               f"(their wall time {num(k['cpu_runs_wall_hours'], '.2f')} h)"
               if k.get("cpu_runs") else ""))


def _lines(f: dict[str, Any]) -> list[str]:
    c = f["counts"]
    out = [f"theta_a {num(f['theta_a_deg'], '.2f')} deg (sd over packings "
           f"{num(f.get('theta_a_spread_deg'), '.2f')}), Sigma* {f['sigma_star']:g}; decided "
           f"runs {c['n']}, undecided {c['undecided']}, bed_failed {c['bed_failed']}, "
           f"failed {c['failed']}"]
    out.append("window (paper: bounded; one-sided Fisher p that the end is below the max):")
    for w in f["window"]:
        out.append(f"  dtheta {w['delta_theta_deg']:g}: phi {w['phi_light']:.2f} at P* "
                   f"{w['p_star_light']:g} (p {w['p_light_lower']:.3g}), max {w['phi_max']:.2f}"
                   f" at {w['p_star_max']:g}, {w['phi_heavy']:.2f} at {w['p_star_heavy']:g} "
                   f"(p {w['p_heavy_lower']:.3g}): {'bounded' if w['bounded'] else 'not shown'}")
    out.append("P*_s (paper 0.6):")
    for r in f["p_star_s"]:
        if r.get("flat"):
            out.append(f"  dtheta {r['delta_theta_deg']:g}: no maximum (phi the same at every "
                       "decided P*)")
            continue
        out.append(f"  dtheta {r['delta_theta_deg']:g}: {num(r['p_star_s'])} "
                   f"[{num(r['lo'])}, {num(r['hi'])}]{' at grid edge' if r['at_edge'] else ''}")
    t = f["track"]
    out.append(f"track depth / (P* d): {num(t['ratio'])} [{num(t['lo'])}, {num(t['hi'])}] over "
               f"{t['n']} runs (paper 0.4; bounds 0.12-1.7)")
    out += travel_lines(f)
    out.append("rim arrest P* (measured | rim model published, derived with tan theta):")
    for r in f["rim"]:
        meas = (f"{num(r['arrest_p_star'])} [{num(r['lo'])}, {num(r['hi'])}]"
                if r["kind"] == "crossing" else
                f"not reached up to P* {num(r['arrest_p_star'])}" if r["kind"] == "above_grid"
                else "no sliding to arrest")
        out.append(f"  dtheta {r['delta_theta_deg']:g}: {meas} | "
                   f"{num(r.get('rim_published'))}, {num(r.get('rim_derived'))}")
    a = f.get("amontons")
    if a:
        out.append(f"Amontons-Coulomb (mu {a['mu_glued']:g}): slides for dtheta < "
                   f"{a['delta_theta_c_deg']:.2f} deg (paper {a['paper_delta_theta_c_deg']:.2f});"
                   f" beyond it {a['slid_beyond']} of {a['runs_beyond']} decided runs slid")
    k = f.get("cost")
    if k:
        out.append(_cost_line(k))
    return out
