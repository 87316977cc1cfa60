"""The heavy end of mu(P*) measured again on a longer bed, against the drag study.

Heavy plates dig in over their first 10-20 d, so on a bed just long enough for 30 d of
measurement many of their runs never settle (`undecided`). A second drag study of the same
material, plate and speed on a longer bed, with a longer start-up before the measurement,
measures them after the dig-in. This module puts the two side by side:

- per P* of the longer study: mu on each bed with its 95 % t interval and the steady runs,
  and their difference with Welch's interval (scipy; the beds are separate pours, so nothing
  is paired);
- the heavy side of the minimum on the longer bed alone: its heaviest P* against its lowest
  mean, paired over its packings (friction.ends, one-sided);
- whether every P* of the longer study has `packings` steady runs.

Only the bed's length and the measurement's start, length, windows and time limit may differ
between the two studies; anything else would make it another material or drive."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd
from scipy import stats

from granbench.study import friction
from granbench.study.text import num

FREE = {"length_d", "transient_d", "measure_d", "n_windows", "max_time_s"}


def _welch(x: pd.Series, y: pd.Series) -> tuple[float, float, float]:
    """(low, high, two-sided p) of mean(y) - mean(x); nan with fewer than 2 on a side."""
    if len(x) < 2 or len(y) < 2:
        return math.nan, math.nan, math.nan
    test = stats.ttest_ind(y, x, equal_var=False)
    ci = test.confidence_interval(0.95)
    return float(ci.low), float(ci.high), float(test.pvalue)


def bed_comparison(short: pd.DataFrame, long: pd.DataFrame, packings: int,
                   grid: list[float] | None = None) -> dict[str, Any]:
    """The two beds per P* of the longer study, and its own heavy side (see the module).
    grid: the longer study's P* values, so that a point with no run yet counts as not steady
    (default: the P* its records have)."""
    a, b = friction.mu_curve(short), friction.mu_curve(long)
    gs, gl = friction.steady(short), friction.steady(long)
    rows = []
    missing = sorted(set(map(float, grid or [])) - set(b.p_star.astype(float)))
    for r in b.itertuples():
        x = gs[gs.p_star == r.p_star].mu.astype(float)
        y = gl[gl.p_star == r.p_star].mu.astype(float)
        sa = a[a.p_star == r.p_star]
        lo, hi, p = _welch(x, y)
        rows.append({"p_star": float(r.p_star), "mu_long": float(r.mu_mean),
                     "lo_long": float(r.mu_lo), "hi_long": float(r.mu_hi), "n_long": int(r.n),
                     "undecided_long": int(r.undecided), "failed_long": int(r.failed),
                     "mu_short": float(sa.mu_mean.iloc[0]) if len(sa) else math.nan,
                     "n_short": int(sa.n.iloc[0]) if len(sa) else 0,
                     "undecided_short": int(sa.undecided.iloc[0]) if len(sa) else 0,
                     "difference": (float(y.mean() - x.mean()) if len(x) and len(y)
                                    else math.nan),
                     "lo": lo, "hi": hi, "p": p})
    ends = friction.ends(long)
    heavy = {k: ends.get(k, math.nan) for k in
             ("p_star_lowest", "mu_lowest", "p_star_heavy", "mu_heavy", "excess_heavy",
              "n_heavy", "p_heavy_higher")}
    # friction.ends puts p = 1 where there is nothing to test: no p-value is reported then
    heavy["testable"] = bool(heavy["n_heavy"] >= 2
                             and heavy["p_star_lowest"] != heavy["p_star_heavy"])
    if not heavy["testable"]:
        heavy["p_heavy_higher"] = math.nan
    heavy["higher"] = bool(heavy["testable"] and heavy["p_heavy_higher"] < 0.05)
    return {"rows": rows, "heavy": heavy, "packings": packings, "missing_p_star": missing,
            "all_steady": bool(rows and not missing
                               and all(r["n_long"] >= packings for r in rows)),
            "engine_hours": float(long.wall_s.sum() / 3600.0)}


def from_studies(root: Path, longer: Path) -> dict[str, Any]:
    """bed_comparison() of two drag study directories (live or packed); InputError when
    `longer` is not a drag study or differs from `root` in more than FREE."""
    from granbench.errors import InputError
    from granbench.scenes.drag import DragParams
    from granbench.study.store import Store

    specs = {}
    for path in (root, longer):
        spec = json.loads((path / "study.json").read_text())
        if spec["scene"] != "drag":
            raise InputError("--longer", f"{path}: not a drag study (it runs {spec['scene']})")
        specs[path] = spec
    engines = [sorted(spec.get("engines") or [spec["engine"]]) for spec in specs.values()]
    if engines[0] != engines[1] or set(specs[longer]["grid"]) != {"p_star"}:
        raise InputError("--longer", f"{longer} must sweep p_star only on the same engines "
                         f"as {root} ({', '.join(engines[0])})")
    defaults = DragParams()
    # unset keys take the scene's defaults, so that two files that leave them out agree
    fa, fb = ({k: spec.get("fixed", {}).get(k, getattr(defaults, k, None))
               for k in set(specs[root].get("fixed", {})) | set(specs[longer].get("fixed", {}))
               | FREE} for spec in specs.values())
    differ = sorted(k for k in set(fa) - FREE if fa[k] != fb[k])
    if differ:
        raise InputError("--longer", f"{longer} is not the same drag on a longer bed: "
                         f"{', '.join(differ)} differ (only {', '.join(sorted(FREE))} may)")
    if float(fb["length_d"]) <= float(fa["length_d"]):
        raise InputError("--longer", f"{longer}: its bed (length_d {fb['length_d']:g}) is "
                         f"not longer than {root}'s ({fa['length_d']:g})")
    long = Store(longer).table("drag")
    if not len(long):
        raise InputError("--longer", f"{longer}: no drag runs recorded yet")
    out = bed_comparison(Store(root).table("drag"), long, int(specs[longer]["repeats"]),
                         list(specs[longer]["grid"]["p_star"]))
    out.update({"study": specs[longer]["name"], "length_d": float(fb["length_d"]),
                "short_length_d": float(fa["length_d"]),
                "transient_d": float(fb["transient_d"]), "measure_d": float(fb["measure_d"])})
    return out


def longer_lines(f: dict[str, Any]) -> list[str]:
    """The comparison as plain text lines."""
    out = [f"on a longer bed ({f['study']}: {f['length_d']:g} d instead of "
           f"{f['short_length_d']:g} d, {num(f['transient_d'])} d of start-up, then "
           f"{num(f['measure_d'])} d; {f['engine_hours']:.2f} engine-hours): mu per P*, "
           "longer bed against this one (Welch's 95 % interval of the difference; both "
           "means are over the runs that settled, which on the shorter bed may be the plates "
           "that dug in least):"]
    for r in f["rows"]:
        out.append(f"  P* {r['p_star']:g}: {num(r['mu_long'])} [{num(r['lo_long'])}, "
                   f"{num(r['hi_long'])}] steady {r['n_long']} (undecided "
                   f"{r['undecided_long']}) against {num(r['mu_short'])} steady "
                   f"{r['n_short']} (undecided {r['undecided_short']}): "
                   f"{r['difference']:+.3f} [{num(r['lo'])}, {num(r['hi'])}]")
    h = f["heavy"]
    if h["testable"]:
        out.append(f"heavy side on the longer bed (one-sided paired t over {h['n_heavy']} "
                   f"packings): P* {num(h['p_star_heavy'])} +{num(h['excess_heavy'])} above "
                   f"the lowest mean at P* {num(h['p_star_lowest'])} (p "
                   f"{num(h['p_heavy_higher'])}): "
                   + ("higher" if h["higher"] else "not shown higher"))
    else:
        out.append(f"heavy side on the longer bed: cannot be tested ({h['n_heavy']} packings "
                   f"steady at both P* {num(h['p_star_heavy'])} and the lowest mean's P* "
                   f"{num(h['p_star_lowest'])})")
    out.append(f"every P* steady on {f['packings']} packings: "
               + ("yes" if f["all_steady"] else "no")
               + (f" (no runs yet at P* {', '.join(f'{p:g}' for p in f['missing_p_star'])})"
                  if f["missing_p_star"] else ""))
    return out
