"""Adaptive sampling of a slider study: packings go where the sliding probability is uncertain.

Round 0 gives `first_repeats` packings (seeds 0 ..) to every grid point. Each later round gives
`first_repeats` more packings to every point whose Wilson interval at `confidence` still
contains one of the iso-levels, up to `max_repeats` per point, and (with `refine`) first
packings to new P* points at the geometric mean of neighbours whose estimates lie on either
side of a level. It stops when no point asks for more, or when `max_runs` is spent.

Opt-in rules (off by default, so existing studies replay unchanged): `step = "fewest"`
gives a point only the fewest packings that could decide it; `resolution` stops a point whose
interval still contains a level once its half-width is that narrow, unless it has the largest
estimate of its row (whether phi reaches the level there at all rests on that point);
`bracket_repeats` gives both ends of a final bracket (neighbours on either side of a level
that bisection no longer splits) at least that many packings, decided or not: the iso-line is
interpolated between them, and a side read from 3 packings is often the wrong one.
`window_alpha` serves the paper's first claim rather than the iso-line: a row's lightest and
heaviest points and its largest estimate get packings while the one-sided test that an end
lies below the top is not yet at that p but would be at the current estimates with
`max_repeats` packings each (an end already at 0 of 4 is decided against the level, yet
0 of 4 against 3 of 4 is only p = 0.07).

Everything here is a pure function of the outcomes already known: `replay` rebuilds the
rounds from the start each time, and a round's tasks depend only on the outcomes of the rounds
before it, never on the order in which runs finished. A killed study therefore resumes into
exactly the runs it would have made, and a Dask cluster makes the same runs as local threads.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from scipy import stats

DECIDED = ("slid", "stopped")  # run outcomes that count in phi; others are settled, not decided
P_KEY = "p_star"
REFINE_DEPTH = 2  # new P* gaps no finer than the grid's finest gap / 2**REFINE_DEPTH

PointKey = tuple[tuple[str, Any], ...]  # a point as sorted (key, value) pairs: hashable
Task = tuple[PointKey, int]  # (point, seed)
# outcome of (point, seed): "slid" / "stopped", another string for a settled run that decided
# nothing (failed, undecided, bed_failed, skipped), None for a run not recorded yet
OutcomeFn = Callable[[PointKey, int], str | None]


@dataclass(frozen=True)
class Design:
    levels: tuple[float, ...] = (0.4,)
    confidence: float = 0.95
    first_repeats: int = 4
    max_repeats: int = 16  # packings per point at most (the study's `repeats`)
    max_runs: int = 10 ** 9  # runs of the study's scene per engine
    refine: bool = False
    step: str = "first_repeats"  # or "fewest": the fewest packings that could decide a point
    resolution: float = 0.0  # an undecided point stops at this Wilson half-width (0: never)
    # (except the largest estimate of its row)
    bracket_repeats: int = 0  # packings at least of a final bracket's ends (0: none)
    edge_resolution: float = 0.0  # once nothing else asks for packings, more go next to a
    # fitted crossing whose interval is wider than +- this [decades of P*] (0: never)
    bed_fail_runs: int = 0  # a point with at least this many runs, most of them bed_failed
    # (Wilson lower bound of the fraction above 1/2), gets no more packings (0: never)
    window_alpha: float = 0.0  # the ends of a row and its top get packings while the window
    # test (window.row_test) is above this p and could still fall below it (0: never)

    def first_pass(self, n_points: int) -> int:
        return n_points * self.first_repeats


@dataclass
class Tally:
    runs: int = 0  # settled runs (seeds 0 .. runs-1 given)
    n: int = 0  # decided runs
    k: int = 0  # slid
    bed: int = 0  # bed_failed: the bed moved by itself before the slider could say anything

    @property
    def phi(self) -> float:
        return self.k / self.n if self.n else math.nan

    def add(self, outcome: str | None) -> None:
        """Count one settled run of this outcome (None: a run that gave none, e.g. failed)."""
        self.runs += 1
        if outcome in DECIDED:
            self.n += 1
            self.k += outcome == "slid"
        self.bed += outcome == "bed_failed"


@dataclass
class Plan:
    """Where a study stands: the current round, its tasks, what is left of it."""

    round: int
    tasks: list[Task]  # every task of the current round
    todo: list[Task]  # those not settled yet (empty: finished)
    runs: int  # settled runs over every round
    tallies: dict[PointKey, Tally]
    reason: str = ""  # why it finished: "decided", "cap", "budget"
    refined: list[PointKey] = field(default_factory=list)  # points added by bisection

    @property
    def finished(self) -> bool:
        return not self.todo

    def undecided(self, design: Design) -> list[PointKey]:
        return [p for p, t in self.tallies.items()
                if not decided(t, design) and not bed_fails(t, design)]

    def bed_fails(self, design: Design) -> list[PointKey]:
        return [p for p, t in self.tallies.items() if bed_fails(t, design)]


def outcome_of(record: dict[str, Any]) -> str:
    """What a stored run says to the design: its outcome, "failed" for a run whose status is
    not ok, "undecided" for an ok run without one."""
    if record["status"] != "ok":
        return "failed"
    return str((record.get("summary") or {}).get("outcome", "undecided"))


def key_of(point: dict[str, Any]) -> PointKey:
    return tuple(sorted(point.items()))


@functools.lru_cache(maxsize=65536)
def interval(k: int, n: int, confidence: float) -> tuple[float, float]:
    """Wilson score interval (scipy); (0, 1) without a decided run."""
    if n == 0:
        return 0.0, 1.0
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def decided(t: Tally, design: Design) -> bool:
    """Whether the point's interval lies wholly on one side of every level."""
    lo, hi = interval(t.k, t.n, design.confidence)
    return all(not lo <= level <= hi for level in design.levels)


def bed_fails(t: Tally, design: Design) -> bool:
    """Whether a point is closed because its bed fails: at least `bed_fail_runs` runs, and
    the Wilson lower bound (at `confidence`) of their bed_failed fraction above 1/2. Such a
    point decides little per packing, whatever its phi; it gets no more of them."""
    return bool(design.bed_fail_runs) and t.runs >= design.bed_fail_runs and interval(
        t.bed, t.runs, design.confidence)[0] > 0.5


def fewest_more(t: Tally, design: Design) -> int:
    """The fewest more packings after which the point could be decided (all of them slid, or
    all stopped), at most `first_repeats`."""
    for m in range(1, design.first_repeats):
        if decided(Tally(t.runs + m, t.n + m, t.k + m), design) or decided(
                Tally(t.runs + m, t.n + m, t.k), design):
            return m
    return design.first_repeats


def resolved(t: Tally, design: Design) -> bool:
    """Whether an undecided point's interval is narrower than +- `resolution`: its phi is
    known well enough although it lies near a level."""
    lo, hi = interval(t.k, t.n, design.confidence)
    return (hi - lo) / 2 <= design.resolution


def row_tops(points: list[PointKey], tallies: dict[PointKey, Tally]) -> set[PointKey]:
    """The points with the largest estimate of their row (ties: all of them)."""
    out: set[PointKey] = set()
    for row in _rows(points).values():
        have = [p for p in row if tallies[p].n]
        if have:
            top = max(tallies[p].phi for p in have)
            out |= {p for p in have if tallies[p].phi == top}
    return out


def _closeness(t: Tally, design: Design) -> float:
    """Distance of phi from the nearest level in standard errors (smaller: more uncertain);
    the estimate is shrunk ((k + 1/2) / (n + 1)) so that 0/n and n/n have a finite error."""
    p = (t.k + 0.5) / (t.n + 1.0)
    se = math.sqrt(p * (1.0 - p) / (t.n + 1.0))
    return min(abs(p - level) for level in design.levels) / se


def _rows(points: Iterable[PointKey]) -> dict[PointKey, list[PointKey]]:
    """Points grouped by every key but P*, each group sorted by P*."""
    rows: dict[PointKey, list[PointKey]] = {}
    for p in points:
        rows.setdefault(tuple(kv for kv in p if kv[0] != P_KEY), []).append(p)
    return {r: sorted(ps, key=lambda p: dict(p)[P_KEY]) for r, ps in rows.items()}


def min_log_gap(grid: Iterable[PointKey]) -> float:
    """The finest bisection allowed: the grid's finest log10 P* gap / 2**REFINE_DEPTH."""
    values = sorted({float(dict(p)[P_KEY]) for p in grid})
    gaps = [math.log10(b / a) for a, b in zip(values, values[1:], strict=False)]
    return min(gaps) / 2 ** REFINE_DEPTH if gaps else math.inf


def _with_p(p: PointKey, value: float) -> PointKey:
    return tuple((k, value if k == P_KEY else v) for k, v in p)


def _brackets(points: list[PointKey], tallies: dict[PointKey, Tally], design: Design):
    """Neighbours in a row (P* order) whose estimates lie on either side of a level, with
    their P* and the phi change across them."""
    for row in _rows(points).values():
        for a, b in zip(row, row[1:], strict=False):
            ta, tb = tallies[a], tallies[b]
            if not (ta.n and tb.n):
                continue
            lo, hi = sorted((ta.phi, tb.phi))
            if any(lo < level <= hi for level in design.levels):
                yield a, b, float(dict(a)[P_KEY]), float(dict(b)[P_KEY]), hi - lo


def final_ends(points: list[PointKey], tallies: dict[PointKey, Tally], design: Design,
               min_gap: float) -> set[PointKey]:
    """Both ends of every bracket that bisection no longer splits (without `refine`: of every
    bracket): the iso-line is interpolated between them."""
    return {q for a, b, pa, pb, _ in _brackets(points, tallies, design)
            if not design.refine or math.log10(pb / pa) / 2 < min_gap for q in (a, b)}


def bisections(points: list[PointKey], tallies: dict[PointKey, Tally], design: Design,
               min_gap: float) -> list[tuple[float, PointKey]]:
    """New P* points, each with the phi change across its pair (larger first): the geometric
    mean of neighbours in a row whose estimates lie on either side of a level, as long as
    the halves stay at least `min_gap` decades wide. Rounded to 4 significant digits."""
    known = set(points)
    out = []
    for a, _b, pa, pb, change in _brackets(points, tallies, design):
        if math.log10(pb / pa) / 2 < min_gap:
            continue
        mid = _with_p(a, float(f"{math.sqrt(pa * pb):.4g}"))
        if mid not in known and pa < dict(mid)[P_KEY] < pb:
            out.append((change, mid))
            known.add(mid)
    return sorted(out, key=lambda c: -c[0])


def superseded(points: list[PointKey], tallies: dict[PointKey, Tally], design: Design,
                n_grid: int) -> set[PointKey]:
    """Points a bisection has made redundant: next to a refined point, yet no longer one end
    of a pair of neighbours on either side of a level (the crossing is localized closer)."""
    refined = set(points[n_grid:])
    bracket: set[PointKey] = set()
    near: set[PointKey] = set()
    for row in _rows(points).values():
        for a, b in zip(row, row[1:], strict=False):
            if a in refined or b in refined:
                near |= {a, b}
            ta, tb = tallies[a], tallies[b]
            if ta.n and tb.n:
                lo, hi = sorted((ta.phi, tb.phi))
                if any(lo < level <= hi for level in design.levels):
                    bracket |= {a, b}
    return near - bracket


def wide_edges(points: list[PointKey], tallies: dict[PointKey, Tally], design: Design
               ) -> list[PointKey]:
    """The points on either side of every fitted crossing (edgefit.diagram_crossings at the
    design's confidence) whose interval is wider than +- `edge_resolution`, below their cap;
    widest first."""
    from granbench.study.edgefit import diagram_crossings

    rows = {r: [p for p in row if tallies[p].n] for r, row in _rows(points).items()}
    data = {r: ([math.log10(dict(p)[P_KEY]) for p in row], [tallies[p].k for p in row],
                [tallies[p].n for p in row]) for r, row in rows.items() if row}
    out: list[tuple[float, PointKey]] = []
    for level in design.levels:
        fit = diagram_crossings(data, level, design.confidence).crossings
        for r, edges in fit.items():
            xs = data[r][0]
            for e in edges:
                half = (e.hi - e.lo) / 2
                if not half > design.edge_resolution:
                    continue
                left = [i for i, x in enumerate(xs) if x <= e.x]
                right = [i for i, x in enumerate(xs) if x > e.x]
                near = ([left[-1]] if left else []) + ([right[0]] if right else [])
                out += [(-half, rows[r][i]) for i in near
                        if tallies[rows[r][i]].runs < design.max_repeats
                        and not bed_fails(tallies[rows[r][i]], design)]
    seen: set[PointKey] = set()
    return [p for _, p in sorted(out, key=lambda o: o[0])
            if not (p in seen or seen.add(p))]


def window_points(points: list[PointKey], tallies: dict[PointKey, Tally], design: Design
                  ) -> set[PointKey]:
    """The ends and tops of the rows whose window test could still be decided at
    `window_alpha` (window.could_show), below their cap and not closed as bed_fails."""
    from granbench.study.window import could_show, top_index

    out: set[PointKey] = set()
    for row in _rows(points).values():
        have = [p for p in row if tallies[p].n]
        if len(have) < 2:
            continue
        top = have[top_index([tallies[p].k for p in have], [tallies[p].n for p in have])]
        tt = tallies[top]
        for end in {have[0], have[-1]} - {top}:
            te = tallies[end]
            if could_show(te.k, te.n, tt.k, tt.n, design.max_repeats, design.window_alpha):
                out |= {q for q in (end, top) if tallies[q].runs < design.max_repeats
                        and not bed_fails(tallies[q], design)}
    return out


def next_round(design: Design, points: list[PointKey], tallies: dict[PointKey, Tally],
               used: int, min_gap: float, n_grid: int | None = None
               ) -> tuple[list[Task], list[PointKey], str]:
    """The next round's tasks and new points from the tallies of the rounds so far, or no
    tasks and the reason to stop. Under a short budget the most uncertain points go first
    (new points count as the most uncertain), ties in the order of `points`."""
    wants: list[tuple[float, int, PointKey, int]] = []  # (priority, order, point, more)
    capped = 0
    n_grid = len(points) if n_grid is None else n_grid
    dropped = superseded(points, tallies, design, n_grid) if design.refine else set()
    ends = final_ends(points, tallies, design, min_gap) if design.bracket_repeats else set()
    tops = row_tops(points, tallies) if design.resolution else set()
    window = window_points(points, tallies, design) if design.window_alpha else set()
    for i, p in enumerate(points):
        t = tallies[p]
        if t.n == 0 or (p in dropped and p not in window) or bed_fails(t, design):
            continue  # (no decided run after a pass: it will not learn)
        short = design.bracket_repeats - t.runs if p in ends else 0  # packings it lacks
        if p in window:
            short = max(short, min(design.first_repeats, design.max_repeats - t.runs))
        undecided = not decided(t, design)
        if not (undecided or short > 0):
            continue
        if t.runs >= design.max_repeats or (undecided and p not in tops | window
                                            and resolved(t, design)):
            capped += 1
            continue
        more = 0 if not undecided else fewest_more(t, design) if design.step == "fewest" \
            else design.first_repeats
        more = min(design.first_repeats, max(more, short), design.max_repeats - t.runs)
        wants.append((_closeness(t, design), i, p, more))
    new = bisections(points, tallies, design, min_gap) if design.refine else []
    for j, (_change, p) in enumerate(new):
        wants.append((-1.0, len(points) + j, p, min(design.first_repeats,
                                                     design.max_repeats)))
    if not wants and design.edge_resolution:
        wants = [(-1.0, j, p, min(design.first_repeats, design.max_repeats - tallies[p].runs))
                 for j, p in enumerate(wide_edges(points, tallies, design))]
    if not wants:
        return [], [], "cap" if capped else "decided"
    budget = design.max_runs - used
    if budget <= 0:
        return [], [], "budget"
    tasks: list[Task] = []
    added: list[PointKey] = []
    for _prio, _order, p, more in sorted(wants, key=lambda w: (w[0], w[1])):
        start = tallies[p].runs if p in tallies else 0
        take = min(more, budget - len(tasks))
        if take <= 0:
            break
        tasks += [(p, s) for s in range(start, start + take)]
        if p not in tallies:
            added.append(p)
    return tasks, added, ""


def replay(design: Design, grid: list[dict[str, Any]], outcome: OutcomeFn) -> Plan:
    """Rebuild the rounds from the outcomes known so far: the first round with a run not yet
    settled is the current one (its `todo`); when every round is settled the plan is
    finished and says why."""
    points = [key_of(p) for p in grid]
    tallies = {p: Tally() for p in points}
    gap = min_log_gap(points) if design.refine and all(
        P_KEY in dict(p) for p in points) else math.inf
    # packing by packing: a first pass cut short covers the whole grid with fewer packings
    tasks: list[Task] = [(p, s) for s in range(design.first_repeats) for p in points]
    refined: list[PointKey] = []
    used, r = 0, 0
    while True:
        results = [(task, outcome(*task)) for task in tasks]
        todo = [task for task, o in results if o is None]
        if todo:
            return Plan(r, tasks, todo, used + len(tasks) - len(todo), tallies,
                        refined=refined)
        for (p, _seed), o in results:
            tallies[p].add(o)
        used += len(tasks)
        tasks, added, reason = next_round(design, points, tallies, used, gap, len(grid))
        if not tasks:
            return Plan(r, [], [], used, tallies, reason, refined)
        for p in added:
            points.append(p)
            tallies[p] = Tally()
        refined += added
        r += 1


def as_point(p: PointKey) -> dict[str, Any]:
    return dict(p)
