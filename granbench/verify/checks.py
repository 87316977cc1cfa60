"""What a verification check checks, how it is judged, and how its row is printed.

Five kinds, each judged and printed its own way, so that a one-sided bound can never be read as
an equality that passed:

- ``equal``: value = expected within ``tolerance`` (relative |v-e|/|e|, or absolute);
  printed ``= expected +-tol`` with its error;
- ``upper_bound`` / ``lower_bound``: value <= bound (1 + tolerance) / value >= bound
  (1 - tolerance); printed ``value <= limit`` with no relative error (a bound row has none);
- ``drift``: a conserved quantity's largest relative change, value <= tolerance;
- ``agree``: two engines' values of a quantity with no analytic answer agree within
  ``tolerance``, relative to their mean magnitude (a row per pair of engines on one law);
- ``law_gap``: the same difference between two engines on different laws (the total and
  incremental Mindlin histories): reported, never judged (printed ``info``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

EQUAL, UPPER, LOWER, DRIFT, AGREE = "equal", "upper_bound", "lower_bound", "drift", "agree"
LAW_GAP = "law_gap"
KINDS = (EQUAL, UPPER, LOWER, DRIFT, AGREE, LAW_GAP)
ACROSS = (AGREE, LAW_GAP)  # rows made across engines, not per run
ONE_SIDED = (UPPER, LOWER, DRIFT)  # no relative error: only the side of the limit counts


@dataclass(frozen=True)
class Check:
    quantity: str
    expected: Callable[[dict[str, float]], float]  # the value or the bound; may use the run's
    tolerance: float
    check: str = EQUAL
    tolerance_kind: str = "rel"  # equal only: "rel" or "abs"

    def __post_init__(self) -> None:
        per_run = tuple(k for k in KINDS if k not in ACROSS)
        if self.check not in per_run:
            raise ValueError(f"check {self.check!r}: expected one of {per_run}")
        if self.tolerance_kind not in ("rel", "abs"):
            raise ValueError(f"tolerance_kind {self.tolerance_kind!r}: expected rel or abs")


@dataclass
class Row:
    case: str
    quantity: str
    engine: str
    check: str
    value: float | None
    expected: float | None  # equal: the answer; bounds: the bound; agree: the other engine's
    limit: float | None  # what the value is compared with (bounds, drift), slack included
    rel_error: float | None  # equal (relative) and agree only
    passed: bool
    tolerance: float
    tolerance_kind: str = "rel"
    against: str = ""  # agree: the other engine
    note: str = ""

    def __post_init__(self) -> None:
        if self.check not in KINDS:
            raise ValueError(f"check {self.check!r}: expected one of {KINDS}")
        if self.check in ONE_SIDED and self.rel_error is not None:
            raise ValueError(f"a {self.check} row has no relative error")
        if self.check in ACROSS and not self.against:
            raise ValueError(f"an {self.check} row names the engine it is compared with")

    def as_json(self) -> dict:
        return asdict(self)


def judge(check: Check, value: float, expected: float
          ) -> tuple[float | None, float | None, bool]:
    """(relative error or None, limit or None, passed) of one measured value."""
    tol = check.tolerance
    if check.check == UPPER:
        limit = expected + abs(expected) * tol
        return None, limit, value <= limit + 1e-12 * abs(limit)
    if check.check == LOWER:
        limit = expected - abs(expected) * tol
        return None, limit, value >= limit - 1e-12 * abs(limit)
    if check.check == DRIFT:
        return None, tol, abs(value) <= tol
    if check.tolerance_kind == "abs":
        return None, None, abs(value - expected) <= tol
    rel = abs(value - expected) / abs(expected) if expected else None
    return rel, None, rel is not None and rel <= tol


def agreement(a: float, b: float, tolerance: float) -> tuple[float, bool]:
    """Relative difference of two engines' values (to their mean magnitude) and whether it is
    within tolerance."""
    scale = 0.5 * (abs(a) + abs(b))
    rel = abs(a - b) / scale if scale else 0.0
    return rel, rel <= tolerance


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.6g}"


def _target(row: Row) -> str:
    """What the value was held against, written as the comparison it is."""
    if row.value is None and row.expected is None and row.limit is None:
        return "-"
    if row.check == UPPER:
        return f"<= {_num(row.limit)}"
    if row.check == LOWER:
        return f">= {_num(row.limit)}"
    if row.check == DRIFT:
        return f"<= {row.tolerance:.3g}"
    if row.check == LAW_GAP:
        return f"vs {_num(row.expected)} (other law)"
    tol = f"{100 * row.tolerance:.3g} %" if row.tolerance_kind == "rel" else f"{row.tolerance:g}"
    return f"= {_num(row.expected)} +-{tol}"  # equal, and agree (the other engine's value)


COLUMNS = (("case", 30), ("quantity", 18), ("engine", 30), ("check", 11), ("value", 12),
           ("test", 24), ("rel.err", 9))


def header() -> str:
    cells = [f"{name:{w}s}" if name in ("case", "quantity", "engine", "check", "test")
             else f"{name:>{w}s}" for name, w in COLUMNS]
    return " ".join(cells) + "  pass"


def line(row: Row) -> str:
    """One printed row. A one-sided check shows its limit and no relative error."""
    engine = f"{row.engine} vs {row.against}" if row.check in ACROSS else row.engine
    rel = "-" if row.check in ONE_SIDED else _num(row.rel_error)
    cells = (f"{row.case:30s}", f"{row.quantity:18s}", f"{engine:30s}", f"{row.check:11s}",
             f"{_num(row.value):>12s}", f"{_target(row):24s}", f"{rel:>9s}")
    verdict = "info" if row.check == LAW_GAP else ("yes" if row.passed else "NO")
    return " ".join(cells) + f"  {verdict}" + (
        f"  ({row.note})" if row.note else "")
