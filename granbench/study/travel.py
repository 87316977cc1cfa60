"""How far slider plates travel before they stop, and what that means for l*: a run is `slid`
once it has moved l* d, so every stopped plate stopped before l* by construction and the
stopping distances alone cannot say whether l* decides the outcome. Three measures that can:
the plates still moving near l* that still stop before it (`travel`), phi read at shorter
travels from each run's distance (`phi_by_travel`), and the rate of stopping per d of travel
with what it implies at the paper's criterion, a slide over its box's length
(`stopping_rate`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from granbench.study.analysis import decided, wilson
from granbench.study.text import num

PAPER_BOX_M = 0.29  # the paper's box length: a slide "over the box length" is its criterion
START_D = 2.0  # the stopping rate is counted from here on (the deposition's own settling
               # stops plates in their first d)


LATE = 0.8  # "still moving near l*": past this fraction of l*
STILL_STOPPING = 0.05  # l* decides outcomes when fewer than this of the plates moving past
                       # LATE l* still stop before l* (the same rate beyond it would mislabel)


def travel(runs: pd.DataFrame, l_star: float) -> dict[str, Any]:
    """How far stopped plates travelled before stopping, and whether l* is long enough to
    decide the outcome. The percentiles of the stopping distances cannot say it: a plate that
    reaches l* is called slid, so every stopped plate stopped before l* by construction. What
    can: of the plates still moving at LATE l* (those that stopped beyond it, and those that
    slid), the fraction that stopped before l* (`late_fraction`, Wilson 95 %). Stopping
    distances that end well before l* give about 0. `l_star_ok` is True when the whole
    interval is below STILL_STOPPING, False when the fraction itself is not, and None when
    too few plates passed to say (the interval straddles it)."""
    dec = decided(runs)
    if "distance_d" not in dec:  # nothing to judge l* by
        dec = dec.iloc[0:0]
    stopped = dec[dec.outcome == "stopped"]
    dist = stopped.distance_d.astype(float) if "distance_d" in stopped else pd.Series([])
    moving = dist[dist > 0.1]  # plates that moved at all (more than 0.1 d)
    q95 = float(np.percentile(moving, 95)) if len(moving) else math.nan
    late = int((dist >= LATE * l_star).sum())
    passed = late + int((dec.outcome == "slid").sum())
    frac = late / passed if passed else math.nan
    lo, hi = wilson(late, passed) if passed else (math.nan, math.nan)
    return {"stopped": int(len(stopped)), "moved_then_stopped": int(len(moving)),
            "q95_d": q95, "max_d": float(moving.max()) if len(moving) else math.nan,
            "l_star_d": l_star, "late_from_d": LATE * l_star, "passed_late": passed,
            "late_stops": late, "late_fraction": frac, "late_lo": lo, "late_hi": hi,
            "l_star_ok": (None if not passed or frac < STILL_STOPPING <= hi else
                          bool(hi < STILL_STOPPING))}


TRAVEL_FRACTIONS = (0.5, 0.75, 1.0)


def phi_by_travel(runs: pd.DataFrame, l_star: float) -> list[dict[str, Any]]:
    """phi per Delta-theta row (its decided runs pooled over P*) as it would read with a
    shorter l*: a run slid l if it travelled l d (a stopped plate's distance is final, a slid
    one passed every l <= l*), so how much phi depends on where l* is put, from the runs
    themselves."""
    dec = decided(runs)
    if not len(dec) or "distance_d" not in dec:
        return []
    out = []
    for dt, g in dec.groupby("delta_theta_deg", sort=True):
        dist = np.where(g.outcome == "slid", np.inf, g.distance_d.astype(float))
        out.append({"delta_theta_deg": float(dt), "n": int(len(g)),
                    "slid": {f"{f * l_star:g}": int(np.sum(dist >= f * l_star))
                             for f in TRAVEL_FRACTIONS},
                    "phi": {f"{f * l_star:g}": float(np.mean(dist >= f * l_star))
                            for f in TRAVEL_FRACTIONS}})
    return out


def stopping_rate(runs: pd.DataFrame, l_star: float, diameter_m: float,
                  start_d: float = START_D) -> list[dict[str, Any]]:
    """Per Delta-theta row: of the decided plates that moved beyond start_d, the stops per d
    of travel (maximum likelihood for a constant rate: stops / distance travelled beyond
    start_d, the slid plates counted to l*, exact Poisson 95 % interval), the same from l*/2
    on (a constant rate gives the same), and phi extrapolated to the paper's box length L:
    phi(start_d) exp(-rate (L - start_d)), an extrapolation that assumes the rate stays
    constant beyond l* (`assumes`)."""
    dec = decided(runs)
    if not len(dec) or "distance_d" not in dec or l_star <= start_d:
        return []
    box_d = PAPER_BOX_M / diameter_m
    out = []
    for dt, g in dec.groupby("delta_theta_deg", sort=True):
        dist = np.where(g.outcome == "slid", l_star, g.distance_d.astype(float))
        stop = (g.outcome == "stopped").to_numpy()
        row: dict[str, Any] = {"delta_theta_deg": float(dt), "n": int(len(g)),
                               "start_d": start_d, "box_d": box_d}
        for key, frm in (("", start_d), ("_late", max(start_d, 0.5 * l_star))):
            on = dist > frm
            k, expo = int((stop & on).sum()), float((dist[on] - frm).sum())
            rate = k / expo if expo > 0 else math.nan
            lo = (stats.chi2.ppf(0.025, 2 * k) / (2 * expo) if k else 0.0) if expo > 0 \
                else math.nan
            hi = stats.chi2.ppf(0.975, 2 * k + 2) / (2 * expo) if expo > 0 else math.nan
            row.update({f"moving{key}": int(on.sum()), f"stops{key}": k,
                        f"exposure_d{key}": expo, f"rate{key}": rate, f"rate_lo{key}": lo,
                        f"rate_hi{key}": hi})
        moving = row["moving"] / len(g)
        span = box_d - start_d
        if row["moving"] == 0:  # no plate got past start_d: none crosses the box either
            box = (0.0, 0.0, 0.0)
        else:
            box = tuple(moving * math.exp(-row[k] * span) for k in ("rate", "rate_hi",
                                                                    "rate_lo"))
        # the interval is the rate's alone: the binomial spread of `moving` and the
        # correlation of runs on one packing are not in it, and the rate is pooled over P*
        row.update({"phi_box": box[0], "phi_box_lo": box[1], "phi_box_hi": box[2],
                    "assumes": "a constant stopping rate per d beyond l*, pooled over P*"})
        out.append(row)
    return out


def travel_lines(f: dict[str, Any]) -> list[str]:
    """The travel findings as plain text lines."""
    out: list[str] = []
    v = f["travel"]
    out.append(f"travel of plates that stopped: 95 % within {num(v['q95_d'])} d (max "
               f"{num(v['max_d'])} d, {v['moved_then_stopped']} plates) against l* "
               f"{v['l_star_d']:g} d; of the {v['passed_late']} plates still moving at "
               f"{v['late_from_d']:g} d, {v['late_stops']} ({num(v['late_fraction'], '.0%')} "
               f"[{num(v['late_lo'], '.0%')}, {num(v['late_hi'], '.0%')}]) stopped before l*: "
               + ("l* decides the outcomes" if v["l_star_ok"] else
                  f"too few plates to say whether l* decides the outcomes (the interval "
                  f"must lie under {STILL_STOPPING:.0%})" if v["l_star_ok"] is None else
                  "l* is too short to decide them (plates still stop near it; "
                  f"allowed: under {STILL_STOPPING:.0%})"))
    if f.get("phi_by_travel"):
        out.append("phi per Delta-theta (decided runs pooled over P*) if l* were shorter, from "
                   "the travel of each run:")
        for r in f["phi_by_travel"]:
            out.append(f"  dtheta {r['delta_theta_deg']:g}: " + ", ".join(
                f"{v:.2f} at {k} d" for k, v in r["phi"].items()) + f" ({r['n']} runs)")
    rows = f.get("stopping_rate") or []
    if rows:
        out.append(f"stopping rate per d of travel beyond {rows[0]['start_d']:g} d (constant-"
                   "rate fit, exact 95 % interval; the same from l*/2 on), and phi at the "
                   f"paper's box length, {rows[0]['box_d']:.0f} d, IF the rate stays constant "
                   "beyond l*:")
        for r in rows:
            out.append(f"  dtheta {r['delta_theta_deg']:g}: {r['stops']} stops in "
                       f"{r['exposure_d']:.0f} d: {num(r['rate'])} [{num(r['rate_lo'])}, "
                       f"{num(r['rate_hi'])}] per d (from l*/2: {num(r['rate_late'])} "
                       f"[{num(r['rate_lo_late'])}, {num(r['rate_hi_late'])}]); phi at "
                       f"{r['box_d']:.0f} d {num(r['phi_box'], '.2g')} "
                       f"[{num(r['phi_box_lo'], '.2g')}, {num(r['phi_box_hi'], '.2g')}]")
    return out
