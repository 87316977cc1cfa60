"""The Amontons-Coulomb line drawn with the friction the plate has on the mobile bed, measured
by a drag study, against a slider study's outcomes (`granbench findings SLIDER --drag DRAG`).

A plate whose friction on the bed is mu(P*) slides on a slope theta where tan theta > mu(P*):
for Delta-theta < Delta-theta_c(P*) = theta_a - atan(mu(P*)). The drag study measures mu(P*)
on the same material, plate and bed preparation, horizontal and at a steady speed (a kinetic
friction: a plate at rest may hold a little more). The line is interpolated in log10 P*
between the drag study's P* (mean over packings, 95 % t interval carried through atan), and
not extrapolated beyond them. Every decided slider run is then on the sliding side of it or
not, and the counts say how far this one number (no rim, no track) explains the diagram.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench.study.analysis import decided


def mu_at(curve: pd.DataFrame, p_star: float) -> tuple[float, float, float]:
    """(mu, lo, hi) of the drag curve at p_star, linear in log10 P*; NaN outside its range."""
    c = curve.dropna(subset=["mu_mean"]).sort_values("p_star")
    if not len(c) or not c.p_star.min() <= p_star <= c.p_star.max():
        return math.nan, math.nan, math.nan
    x = np.log10(c.p_star.to_numpy(float))
    at = math.log10(p_star)
    return tuple(float(np.interp(at, x, c[k].to_numpy(float)))
                 for k in ("mu_mean", "mu_lo", "mu_hi"))


def mobile_line(runs: pd.DataFrame, curve: pd.DataFrame, theta_a: float) -> dict[str, Any]:
    """Per P* of the slider study: mu from the drag curve, Delta-theta_c with its interval,
    and the decided runs on each side (slid / of)."""
    dec = decided(runs)
    rows, agree, total = [], 0, 0
    for p, g in dec.groupby("p_star", sort=True):
        mu, lo, hi = mu_at(curve, float(p))
        row = {"p_star": float(p), "mu": mu, "mu_lo": lo, "mu_hi": hi}
        if not math.isfinite(mu):
            rows.append({**row, "delta_theta_c_deg": math.nan})
            continue
        # a higher friction stops the plate further from theta_a: the interval flips
        dt = {k: theta_a - math.degrees(math.atan(m))
              for k, m in (("c", mu), ("lo", hi), ("hi", lo))}
        slides = g.delta_theta_deg.astype(float) < dt["c"]
        slid = g.outcome == "slid"
        n_in, n_out = int(slides.sum()), int((~slides).sum())
        s_in, s_out = int((slid & slides).sum()), int((slid & ~slides).sum())
        agree += s_in + (n_out - s_out)
        total += n_in + n_out
        rows.append({**row, "delta_theta_c_deg": dt["c"], "lo": dt["lo"], "hi": dt["hi"],
                     "runs_inside": n_in, "slid_inside": s_in, "runs_beyond": n_out,
                     "slid_beyond": s_out})
    return {"theta_a_deg": theta_a, "rows": rows, "runs": total, "agree": agree,
            "agree_fraction": agree / total if total else math.nan}


def mobile_lines(m: dict[str, Any]) -> list[str]:
    out = [f"Amontons-Coulomb with the mobile-bed friction mu(P*) of the drag study "
           f"(slides for dtheta < theta_a - atan mu): {m['agree']} of {m['runs']} decided runs "
           "on the side it predicts"]
    for r in m["rows"]:
        if not math.isfinite(r["delta_theta_c_deg"]):
            out.append(f"  P* {r['p_star']:g}: outside the drag study's P*")
            continue
        out.append(f"  P* {r['p_star']:g}: mu {r['mu']:.3f} [{r['mu_lo']:.3f}, "
                   f"{r['mu_hi']:.3f}] -> slides for dtheta < {r['delta_theta_c_deg']:.1f} "
                   f"[{r['lo']:.1f}, {r['hi']:.1f}] deg; slid {r['slid_inside']} of "
                   f"{r['runs_inside']} inside, {r['slid_beyond']} of {r['runs_beyond']} beyond")
    return out


def from_studies(slider: Path, drag: Path, theta_a: float) -> dict[str, Any]:
    """mobile_line() of a slider study directory against a drag study directory."""
    from granbench.errors import InputError
    from granbench.study.friction import mu_curve
    from granbench.study.store import Store

    if json.loads((drag / "study.json").read_text()).get("scene") != "drag":
        raise InputError("--drag", f"{drag} is not a drag study")
    curve = mu_curve(Store(drag).table("drag"))
    return mobile_line(Store(slider).table("slider"), curve, theta_a)
