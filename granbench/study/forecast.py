"""How many more runs an adaptive study will take: its design replayed to the end many times,
the runs not made yet drawn from the current estimates.

A (point, packing) with a record keeps its outcome; any other is drawn slid with the point's
shrunk estimate (k + 1/2) / (n + 1), or for a point with no decided run yet (a bisected one)
the estimate interpolated in log P* between its row's points. Packings without a tilt, runs
that will fail or come out undecided or bed_failed are not foreseen: a forecast, not a promise.
The draws are seeded, so the same records give the same forecast.
"""

from __future__ import annotations

import functools
import math
import random
from dataclasses import dataclass
from typing import Any

import numpy as np

from granbench.study import sampling

Known = dict[tuple[sampling.PointKey, int], str]  # (point, packing) -> outcome of its record


@dataclass(frozen=True)
class Forecast:
    runs_now: int  # runs the design has settled
    final_median: float
    final_p10: float
    final_p90: float
    replays: int

    @property
    def more_median(self) -> float:
        return self.final_median - self.runs_now


def known_outcomes(records: list[dict[str, Any]], kind: str, engine: str) -> Known:
    """The outcomes the design sees in a study's records of one engine (failed: "failed")."""
    out: Known = {}
    for r in records:
        if r.get("kind") != kind or r.get("engine") != engine:
            continue
        key = (sampling.key_of(r["point"]), int(r["params"]["seed"]))
        out[key] = sampling.outcome_of(r)
    return out


def _estimate(p: sampling.PointKey, tallies: dict[sampling.PointKey, sampling.Tally]) -> float:
    t = tallies.get(p)
    if t is not None and t.n:
        return (t.k + 0.5) / (t.n + 1.0)
    d = dict(p)
    row = sorted((float(dict(q)[sampling.P_KEY]), u) for q, u in tallies.items() if u.n and all(
        v == d[k] for k, v in q if k != sampling.P_KEY))
    if not row or sampling.P_KEY not in d:
        return 0.5
    xs = [math.log10(x) for x, _ in row]
    ys = [(u.k + 0.5) / (u.n + 1.0) for _, u in row]
    return float(np.interp(math.log10(float(d[sampling.P_KEY])), xs, ys))


def forecast(design: sampling.Design, grid: list[dict[str, Any]], known: Known,
             replays: int = 40, seed: int = 0) -> Forecast:
    """The design's final runs over `replays` replays (median, 10th and 90th percentile)."""
    now = sampling.replay(design, grid, lambda p, s: known.get((p, s)))
    seen: dict[sampling.PointKey, sampling.Tally] = {}  # every record, the current round's too
    for (p, _s), o in sorted(known.items()):
        seen.setdefault(p, sampling.Tally()).add(o)
    estimate = functools.cache(lambda p: _estimate(p, seen))
    finals = []
    for rep in range(replays):
        rng = random.Random(seed * 100003 + rep)
        drawn: Known = {}

        def outcome(p: sampling.PointKey, s: int, rng=rng, drawn=drawn) -> str:
            if (p, s) in known:
                return known[(p, s)]
            if (p, s) not in drawn:
                drawn[(p, s)] = "slid" if rng.random() < estimate(p) \
                    else "stopped"
            return drawn[(p, s)]
        finals.append(sampling.replay(design, grid, outcome).runs)
    lo, mid, hi = np.percentile(finals, [10, 50, 90])
    return Forecast(now.runs, float(mid), float(lo), float(hi), replays)
