"""The engines' agreement in one table, from the comparison studies (granbench.study.compare):
per engine and measured quantity, the engine's value with its interval and its offset from
the baseline engine (the reference where it ran) with the interval and the whole-grid
p-value that the comparison computed.

Quantities, by the kind of study directory:
- slider: theta_a [deg] of the tilt runs (mean over packings, t interval; offset: the paired
  difference per packing), and the phi shift [deg of Delta-theta] of the whole-grid logistic
  regression (value and offset coincide: it is a shift against the baseline);
- point-load: theta_a of the layers (point-tilt), and the threshold P* (mean over the grid's
  points; offset: the whole-grid mean test, OLS with a point term and bed-clustered errors);
- drag: mu, likewise.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from granbench.study.compare import Comparison, compare_tables
from granbench.study.store import Store

COLUMNS = ["quantity", "unit", "study", "engine", "baseline", "n", "value", "lo", "hi",
           "offset", "offset_lo", "offset_hi", "grid_p"]
NAMES = {"phi": "phi shift", "p_star": "point-load threshold P*", "mu": "drag mu"}
THETA = {"slider": "theta_a (3D tilt)", "point-load": "theta_a (2D layer)"}


def _theta_rows(c: Comparison, study: str, baseline: str) -> list[dict[str, Any]]:
    rows = []
    pairs = c.theta_pairs
    for r in c.theta_a.itertuples():
        row = {"quantity": THETA.get(c.kind, "theta_a"), "unit": "deg", "study": study,
               "engine": r.engine, "baseline": baseline, "n": int(r.packings),
               "value": r.mean_deg, "lo": r.mean_lo, "hi": r.mean_hi}
        if r.engine != baseline and len(pairs):
            sign, hit = 1.0, pairs[(pairs.engine_a == r.engine) & (pairs.engine_b == baseline)]
            if not len(hit):  # stored as (baseline - engine)
                sign, hit = -1.0, pairs[(pairs.engine_a == baseline)
                                        & (pairs.engine_b == r.engine)]
            if len(hit):
                h = hit.iloc[0]
                lo, hi = sorted((sign * h.diff_lo, sign * h.diff_hi))
                row.update(offset=sign * h.mean_diff_deg, offset_lo=lo, offset_hi=hi,
                           grid_p=h.t_p)
        rows.append(row)
    return rows


def _shift_rows(c: Comparison, study: str) -> list[dict[str, Any]]:
    rows = []
    if len(c.grid_test):  # the baseline: the shifts are against it
        g = c.grid_test.iloc[0]
        rows.append({"quantity": NAMES["phi"], "unit": "deg", "study": study,
                     "engine": g.baseline, "baseline": g.baseline, "n": int(g.n_decided),
                     "value": 0.0})
    for r in c.grid_test.itertuples():
        rows.append({"quantity": NAMES["phi"], "unit": "deg", "study": study,
                     "engine": r.engine, "baseline": r.baseline, "n": int(r.n_decided),
                     "value": r.shift_deg, "lo": r.shift_lo, "hi": r.shift_hi,
                     "offset": r.shift_deg, "offset_lo": r.shift_lo, "offset_hi": r.shift_hi,
                     "grid_p": r.lr_p})
    return rows


def _mean_rows(c: Comparison, study: str, baseline: str) -> list[dict[str, Any]]:
    """Per engine: the mean over grid points of the point means (every engine on the same
    points), with the offset from the whole-grid mean test."""
    rows = []
    value = c.value
    test = c.mean_test.set_index("engine") if len(c.mean_test) else pd.DataFrame()
    for engine, g in c.points.groupby("engine", sort=True):
        v = g[value].astype(float).dropna()
        row: dict[str, Any] = {"quantity": NAMES.get(value, value), "unit": "",
                               "study": study, "engine": engine, "baseline": baseline,
                               "n": int(g.n.sum()), "value": float(v.mean()) if len(v)
                               else math.nan}
        if engine in test.index:
            t = test.loc[engine]
            row.update(offset=t.offset, offset_lo=t.offset_lo, offset_hi=t.offset_hi,
                       grid_p=t.f_p)
        rows.append(row)
    return rows


def table_of(root: Path) -> pd.DataFrame:
    """The rows of one comparison study directory."""
    c = compare_tables(Store(root))
    engines = sorted(c.points.engine.unique()) if len(c.points) else []
    baseline = "reference" if "reference" in engines else (engines[0] if engines else "")
    study = Path(root).name
    rows = _theta_rows(c, study, baseline)
    rows += _shift_rows(c, study) if c.value == "phi" else _mean_rows(c, study, baseline)
    return pd.DataFrame(rows, columns=COLUMNS)


def agreement_table(roots: list[Path]) -> pd.DataFrame:
    parts = [table_of(r) for r in roots]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=COLUMNS)


def _num(x: float, fmt: str = ".3g") -> str:
    """3 significant digits, but a tenth for numbers of 10 and more (angles in degrees)."""
    if x != x:
        return "-"
    return f"{x:.1f}" if abs(x) >= 10 and fmt == ".3g" else f"{x:{fmt}}"


def _interval(v: float, lo: float, hi: float) -> str:
    if v != v:
        return "-"
    return _num(v) + ("" if lo != lo else f" [{_num(lo)}, {_num(hi)}]")


def markdown(df: pd.DataFrame) -> str:
    """One row per quantity and engine: its value and its offset from the baseline."""
    out = ["| quantity | study | engine | value [95 %] | offset from the baseline [95 %] | "
           "whole-grid p |", "|---|---|---|---|---|---|"]
    for r in df.itertuples():
        unit = f" {r.unit}" if r.unit else ""
        off = ("(baseline)" if r.engine == r.baseline else
               _interval(r.offset, r.offset_lo, r.offset_hi) + unit)
        out.append(f"| {r.quantity} | {r.study} | {r.engine} | "
                   f"{_interval(r.value, r.lo, r.hi)}{unit} | {off} | {_num(r.grid_p, '.2g')} |")
    return "\n".join(out) + "\n"


def markdown_wide(df: pd.DataFrame) -> str:
    """One row per quantity and study, one column per engine: theta_a as its value with its
    interval, the others as the offset from the baseline (whose cell says so); the whole-grid
    p last."""
    engines = sorted(df.engine.unique())
    head = "| quantity (study) | " + " | ".join(engines) + " | whole-grid p |"
    out = [head, "|---|" + "---|" * (len(engines) + 1)]
    for (q, study), g in df.groupby(["quantity", "study"], sort=False):
        g = g.set_index("engine")
        theta = str(q).startswith("theta_a")
        unit = f" {g.unit.iloc[0]}" if g.unit.iloc[0] else ""
        cells = []
        for e in engines:
            if e not in g.index:
                cells.append("-")
                continue
            r = g.loc[e]
            value = _interval(r.value, r.lo, r.hi) + unit
            if theta and e != r.baseline and r.offset == r.offset:
                value += (f"; paired {_signed(r.offset, r.offset_lo, r.offset_hi)} (p "
                          f"{_num(r.grid_p, '.2g')})")
            elif not theta:
                value = ("0 (baseline)" if e == r.baseline and str(q) == NAMES["phi"] else
                         f"{_num(r.value)} (baseline)" if e == r.baseline else
                         _signed(r.offset, r.offset_lo, r.offset_hi) + unit)
            cells.append(value)
        ps = g.grid_p.dropna() if not theta else g.grid_p.iloc[:0]
        label = f"{q} ({study})" + ("" if theta else ", offset from the baseline")
        p = _num(ps.iloc[0], ".2g") if len(ps) else "-"
        out.append(f"| {label} | " + " | ".join(cells) + f" | {p} |")
    return "\n".join(out) + "\n"


def _signed(v: float, lo: float, hi: float) -> str:
    if v != v:
        return "-"
    return f"{v:+.3g}" + ("" if lo != lo else f" [{_num(lo)}, {_num(hi)}]")
