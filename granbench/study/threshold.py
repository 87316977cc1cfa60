"""The point-load threshold against Delta-theta from a point-load study's records (the
paper's fig. 5(a), the DEM lower threshold): the curve over packings with intervals, its trend
(Spearman's rank correlation of each run's threshold P* with Delta-theta, scipy: the paper's
threshold falls towards the avalanche angle, i.e. rises with Delta-theta), the layers' own
avalanche angles and packing fractions (point-tilt runs) and the runs whose slope had moved
before any load (bed_failed: counted, never a threshold)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from granbench.study.analysis import t_interval, threshold_curve
from granbench.study.text import num


def thresholds(runs: pd.DataFrame) -> pd.DataFrame:
    """The ok runs that destabilized under load on a layer that had not moved before it."""
    if "p_star" not in runs:
        return runs.iloc[0:0]
    ok = runs[(runs.status == "ok") & np.isfinite(runs.p_star.astype(float))]
    if "destabilized" in ok:
        ok = ok[ok.destabilized.astype(bool)]
    if "outcome" in ok:
        ok = ok[ok.outcome != "bed_failed"]
    return ok


def trend(runs: pd.DataFrame) -> dict[str, Any]:
    """Spearman's rho of threshold P* against Delta-theta over the runs, its two-sided p and
    whether the threshold rises with Delta-theta (falls towards theta_a) at p < 0.05."""
    t = thresholds(runs)
    if len(t) < 3 or t.delta_theta_deg.nunique() < 2:
        return {"n": int(len(t)), "rho": math.nan, "p": math.nan, "falls_towards_theta_a": False}
    r = stats.spearmanr(t.delta_theta_deg.astype(float), t.p_star.astype(float))
    return {"n": int(len(t)), "rho": float(r.statistic), "p": float(r.pvalue),
            "falls_towards_theta_a": bool(r.statistic > 0 and r.pvalue < 0.05)}


def layers(tilts: pd.DataFrame) -> dict[str, Any]:
    """The layers' avalanche angles (point-tilt) and packing fractions over packings."""
    ok = tilts[tilts.status == "ok"] if len(tilts) else tilts
    theta = ok.theta_a_deg.astype(float).dropna() if "theta_a_deg" in ok else pd.Series([])
    lo, hi = t_interval(theta.to_numpy())
    phi = ok.packing_fraction.astype(float) if "packing_fraction" in ok else pd.Series([])
    failed = int((ok.outcome == "bed_failed").sum()) if "outcome" in ok else 0
    # where the 0.05 deg criterion fired with no load, before the layer flowed (theta_a)
    creep = (ok.theta_creep_deg.astype(float).dropna() if "theta_creep_deg" in ok
             else pd.Series([], dtype=float))
    return {"packings": int(len(theta)), "theta_a_deg": float(theta.mean()) if len(theta)
            else math.nan, "theta_a_sd": float(theta.std(ddof=1)) if len(theta) > 1 else
            math.nan, "lo": lo, "hi": hi, "packing_fraction": float(phi.mean()) if len(phi)
            else math.nan, "bed_failed": failed,
            "theta_creep_deg": float(creep.mean()) if len(creep) else math.nan}


def point_findings(runs: pd.DataFrame, tilts: pd.DataFrame) -> dict[str, Any]:
    """JSON keys `curve`, `trend`, `layers`, `counts`."""
    ok = runs[runs.status == "ok"]
    outcome = ok.outcome if "outcome" in ok else pd.Series("destabilized", index=ok.index)
    return {"curve": threshold_curve(runs).to_dict("records"), "trend": trend(runs),
            "layers": layers(tilts),
            "counts": {"runs": int(len(runs)), "failed": int((runs.status != "ok").sum()),
                       "engine_hours": float((runs.wall_s.sum() + (tilts.wall_s.sum() if
                                                                  len(tilts) else 0.0)) / 3600),
                       **{k: int((outcome == k).sum())
                          for k in ("destabilized", "stable", "bed_failed")}}}


def from_study(root: Path) -> dict[str, Any]:
    from granbench.errors import InputError
    from granbench.study.spec import tilt_kind
    from granbench.study.store import Store

    spec = json.loads((root / "study.json").read_text())
    store = Store(root)
    runs = store.table(spec["scene"])
    if not len(runs):
        raise InputError("DIR", f"{root}: no point-load runs recorded yet")
    out = point_findings(runs, store.table(tilt_kind(spec["scene"])))
    out["theta_a"] = spec.get("theta_a")
    out["closed"] = closed(store, spec["scene"], spec.get("bed_fail_runs", 0))
    return out


def closed(store: Any, scene: str, bed_fail_runs: int) -> list[dict[str, Any]]:
    """The grid points the study closed (study.bed_fail_runs): their runs were mostly
    bed_failed, so they got no more packings (the runner's own rule,
    study.execute.closed_tallies), in grid order."""
    from granbench.study.execute import closed_tallies

    if not bed_fail_runs:
        return []
    records = store.records()
    out = []
    for engine in sorted({r.get("engine") for r in records}):
        for point, t in sorted(closed_tallies(records, scene, bed_fail_runs, engine).items()):
            out.append({**dict(point), "runs": t.runs, "bed_failed": t.bed})
    return out


def point_lines(f: dict[str, Any]) -> list[str]:
    c, la, t = f["counts"], f["layers"], f["trend"]
    out = [f"point-load: {c['runs']} runs, {c['destabilized']} destabilized, {c['stable']} "
           f"stable up to p_star_max, {c['bed_failed']} bed_failed (slope moved before any "
           f"load), {c['failed']} failed; {c['engine_hours']:.2f} engine-hours with the "
           "tilts (sum of run wall times, layers included)"]
    if la["packings"]:
        out.append(f"layers (point-tilt): theta_a {num(la['theta_a_deg'], '.2f')} deg "
                   f"[{num(la['lo'], '.2f')}, {num(la['hi'], '.2f')}], sd "
                   f"{num(la['theta_a_sd'], '.2f')} over {la['packings']} packings; area "
                   f"fraction {num(la['packing_fraction'])}; the 0.05 deg criterion fired "
                   f"with no load at {num(la.get('theta_creep_deg', math.nan), '.2f')} deg "
                   "(creep)")
    else:
        out.append(f"theta_a fixed by the study file: {f.get('theta_a')} deg")
    out.append("threshold P* per Delta-theta (mean, 95 % t interval over packings):")
    for r in f["curve"]:
        out.append(f"  dtheta {r['delta_theta_deg']:g}: {num(r['p_star_mean'])} "
                   f"[{num(r['p_star_lo'])}, {num(r['p_star_hi'])}] n {r['destabilized']} of "
                   f"{r['ok']} (bed_failed {r['bed_failed']})")
    for c in f.get("closed", []):
        out.append("closed: " + ", ".join(f"{k} {v:g}" for k, v in c.items()
                                         if k not in ("runs", "bed_failed"))
                   + f" after {c['runs']} runs, {c['bed_failed']} bed_failed (no threshold; "
                   "no more packings)")
    out.append(f"trend (paper: the threshold falls towards theta_a): Spearman rho "
               f"{num(t['rho'])}, p {num(t['p'])} over {t['n']} runs: "
               f"{'reproduced' if t['falls_towards_theta_a'] else 'not shown'}")
    return out
