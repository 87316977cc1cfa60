"""The verification suite: each item is one run of a case with an analytic expectation.

Tolerances (relative unless stated):
- elastic Hertz quantities (max overlap, max force, contact duration) and restitution: 1 %;
- linear (hooke) contact duration with no tension (contact.linear_no_tension): 1 %;
- oblique impact, gross-sliding branch (tan >= 1.2 x 3.5 mu (1+e)): 2 % on the tangential
  rebound and spin, because the tangential spring needs part of the contact to reach the
  Coulomb cap; below the sliding limit the spin must respect the Coulomb bound within 1 %;
- incline accelerations: 2 % (fitted on the velocity after the contact has settled);
  'stays' cases: final speed below 1 % of the free-sliding speed g sin(theta) t (a bound);
- oblique impacts below the sliding limit: two bounds, and the engines' spin and tangential
  rebound agree with each other within 1 % (rows of their own, check `agree`).

Each row says which kind of check it is (granbench.verify.checks): equal, upper_bound,
lower_bound, drift or agree.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from granbench import contact
from granbench.engines.base import Engine
from granbench.errors import GranbenchError, InputError
from granbench.params import validate
from granbench.pipeline import run_case
from granbench.verify import measure, physics
from granbench.verify.cases import (
    GRAVITY,
    ImpactParams,
    InclineParams,
    impact_context,
    impact_expected,
    incline_context,
)
from granbench.verify.checks import (
    AGREE,
    DRIFT,
    LAW_GAP,
    UPPER,
    Check,
    Row,
    agreement,
    judge,
)


@dataclass(frozen=True)
class Item:
    name: str
    case: str
    params: Any
    checks: tuple[Check, ...]
    agree: tuple[str, ...] = ()  # quantities with no analytic answer: engines must agree


def _const(x: float) -> Callable[[dict[str, float]], float]:
    return lambda _m: x


GLASS = dict(radius_m=0.01, young_pa=4.8e10, poisson=0.2, density_kg_m3=2800.0)
ALUMINIUM = dict(radius_m=0.1, young_pa=7.0e10, poisson=0.3, density_kg_m3=2699.0)
ALUMINA = dict(radius_m=0.0025, young_pa=3.8e11, poisson=0.23, density_kg_m3=4000.0)
OBLIQUE_MU, OBLIQUE_E, OBLIQUE_VN = 0.092, 0.98, 3.9
HOLD_RATIO = 0.01  # a body that holds ends slower than 1 % of the free-sliding speed
AGREE_TOL = 0.01  # engines on a law with no analytic answer: within 1 % of each other
TWIN = "/"  # the label of an engine run in another history than its own: engine/history


def _elastic(p: ImpactParams) -> tuple[Check, ...]:
    exp = impact_expected(p)
    return tuple(Check(q, _const(exp[q]), 0.01) for q in ("delta_max", "force_max",
                                                          "contact_time"))


def _items() -> list[Item]:
    items: list[Item] = []
    p1 = ImpactParams(geometry="pair", **GLASS, speed_m_s=10.0)
    items.append(Item("co1-hertz-pair", "impact", p1, _elastic(p1)))
    p2 = ImpactParams(geometry="wall", **ALUMINIUM, speed_m_s=0.2)
    items.append(Item("co2-hertz-wall", "impact", p2, _elastic(p2)))
    for model in ("hertz", "hooke"):
        # Chung & Ooi go down to e = 0.2; LIGGGHTS 3.8 refuses coefficientRestitution <= 0.05,
        # which limits contacts that never pull to e >= 0.214, so the lowest case is 0.25
        for e in (0.25, 0.4, 0.6, 0.8, 1.0):
            # strong damping needs fine steps: at dt = t_c/200 e=0.2 comes out 2 % low
            p = ImpactParams(geometry="wall", model=model, **GLASS, speed_m_s=1.0,
                             restitution=e, timestep_fraction=0.0005)
            checks = [Check("restitution", _const(e), 0.01)]
            if model == "hooke":
                checks.append(Check("contact_time", _const(impact_expected(p)["contact_time"]),
                                    0.01))
            items.append(Item(f"co3-{model}-e{e:.2f}", "impact", p, tuple(checks)))
    limit = 3.5 * OBLIQUE_MU * (1 + OBLIQUE_E)
    for tan in (0.2, 0.4, 1.0, 1.5, 2.0):
        p = ImpactParams(geometry="wall", **ALUMINA, restitution=OBLIQUE_E,
                         friction=OBLIQUE_MU, speed_m_s=OBLIQUE_VN,
                         tangential_speed_m_s=tan * OBLIQUE_VN)
        # the rigid-body answer is written with the run's own normal restitution
        if tan >= 1.2 * limit:
            checks = (
                Check("vt_out", lambda m, t=tan: t - OBLIQUE_MU * (1 + m["restitution"]), 0.02),
                Check("omega_r", lambda m: 2.5 * OBLIQUE_MU * (1 + m["restitution"]), 0.02),
            )
            agree: tuple[str, ...] = ()
        else:
            # no slip for part of the contact: only bounds are analytic (the spin cannot exceed
            # the gross-sliding value, the tangential speed cannot grow); the Mindlin no-slip
            # law is the same everywhere, so the values themselves must agree across engines
            checks = (Check("omega_r", lambda m: 2.5 * OBLIQUE_MU * (1 + m["restitution"]),
                            0.01, UPPER),
                      Check("vt_out", _const(tan), 0.0, UPPER))
            agree = ("omega_r", "vt_out")
        items.append(Item(f"co4-tan{tan:.1f}", "impact", p, checks, agree))

    def sin_cos(theta: float) -> tuple[float, float]:
        r = math.radians(theta)
        return math.sin(r), math.cos(r)

    s, c = sin_cos(10.0)
    items.append(Item("incline-sphere-rolls", "incline", InclineParams(theta_deg=10.0),
                      (Check("acceleration", _const(5 / 7 * GRAVITY * s), 0.02),)))
    s, c = sin_cos(50.0)
    items.append(Item("incline-sphere-slips", "incline", InclineParams(theta_deg=50.0),
                      (Check("acceleration", _const(GRAVITY * (s - 0.3 * c)), 0.02),)))
    rr = dict(friction=0.5, rolling_friction=0.2)
    items.append(Item("incline-rolling-friction-holds", "incline",
                      InclineParams(theta_deg=8.0, **rr),
                      (Check("final_speed_ratio", _const(HOLD_RATIO), 0.0, UPPER),)))
    s, c = sin_cos(20.0)
    items.append(Item("incline-rolling-friction-rolls", "incline",
                      InclineParams(theta_deg=20.0, **rr),
                      (Check("acceleration", _const(5 / 7 * GRAVITY * (s - 0.2 * c)), 0.02),)))
    # held by its rolling friction (tan 4 deg < 0.2), the sphere rocks: its slow mode couples
    # the tangential spring and epsd2's rolling spring k_r = k_t R^2; without that spring (or
    # with the older epsd k_r = 2.25 k_n mu_r^2 R^2) its period is several times longer
    rock = InclineParams(theta_deg=4.0, friction=0.5, rolling_friction=0.2, duration_s=0.01)
    items.append(Item("incline-rolling-stiffness-rocks", "incline", rock,
                      (Check("rocking_period", _const(contact.rocking_period(
                          rock.radius_m, rock.density_kg_m3, rock.young_pa, rock.poisson,
                          contact.damping_ratio("hertz", rock.restitution), rock.theta_deg,
                          GRAVITY)), 0.02),)))
    items.append(Item("incline-pair-holds", "incline", InclineParams(body="pair", theta_deg=12.0),
                      (Check("final_speed_ratio", _const(HOLD_RATIO), 0.0, UPPER),)))
    s, c = sin_cos(25.0)
    items.append(Item("incline-pair-slides", "incline", InclineParams(body="pair", theta_deg=25.0),
                      (Check("acceleration", _const(GRAVITY * (s - 0.3 * c)), 0.02),)))
    items.append(Item("gas-energy", "gas", physics.GasParams(),
                      (Check("energy_drift", _const(0.0), 1e-4, DRIFT),)))
    col = physics.ColumnParams()
    items.append(Item("column-static-overlaps", "column", col, tuple(
        Check(f"overlap_{i}", _const(float(x)), 0.01)
        for i, x in enumerate(physics.column_expected(col)))))
    return items


ITEMS = _items()


def item_names() -> list[str]:
    return [i.name for i in ITEMS]


def item(name: str) -> Item:
    return next(i for i in ITEMS if i.name == name)


def measure_item(item: Item, tables: dict) -> dict[str, float]:
    df = tables["particles"]
    if item.case == "impact":
        return measure.impact_quantities(df, item.params.geometry)
    if item.case == "gas":
        energy = physics.gas_energy(df, item.params)
        return {"energy_drift": float(np.abs(energy / energy.iloc[0] - 1.0).max())}
    if item.case == "column":
        return {f"overlap_{i}": float(x)
                for i, x in enumerate(physics.column_overlaps(df))}
    m = measure.incline_motion(df)
    if any(c.quantity == "rocking_period" for c in item.checks):
        m["rocking_period"] = measure.rocking_period(df)
    free = GRAVITY * math.sin(math.radians(item.params.theta_deg)) * m["duration"]
    m["final_speed_ratio"] = abs(m["final_speed"]) / free if free > 0 else abs(m["final_speed"])
    return m


def context_for(item: Item) -> tuple[dict, dict]:
    """The deck context and the input tables of an item."""
    p = validate(item.params)
    if item.case == "impact":
        return impact_context(p), {}
    if item.case == "incline":
        return incline_context(p), {}
    if item.case == "gas":
        grains = physics.gas_grains(p)
        return physics.gas_context(p, grains), {"grains": grains}
    return physics.column_context(p), {"grains": physics.column_grains(p)}


def _measure_run(engine: Engine, item: Item, rundir: Path, timeout_s: float
                 ) -> tuple[dict[str, float], str]:
    """The measured quantities of one run, or ({}, why there are none)."""
    context, inputs = context_for(item)
    try:
        result, tables = run_case(engine, item.case, context, rundir, timeout_s,
                                  params=asdict(item.params), inputs=inputs)
    except InputError as exc:  # the engine cannot represent this case: a failed check
        return {}, f"refused: {exc}"
    if not result.ok:
        return {}, f"{result.status.value}: {result.message}"
    try:
        return measure_item(item, tables), ""
    except GranbenchError as exc:
        return {}, f"measurement failed: {exc}"


def check_rows(item: Item, engine: str, measured: dict[str, float], note: str) -> list[Row]:
    """One row per analytic check of an item on one engine (failed when nothing was
    measured)."""
    rows: list[Row] = []
    for check in item.checks:
        if measured:
            expected = check.expected(measured)
            value = measured[check.quantity]
            rel, limit, ok = judge(check, value, expected)
        else:
            expected, value, rel, limit, ok = None, None, None, None, False
        rows.append(Row(item.name, check.quantity, engine, check.check, value, expected, limit,
                        rel, ok, check.tolerance, check.tolerance_kind, note=note))
    return rows


def agree_rows(item: Item, measured: dict[str, dict[str, float]], notes: dict[str, str],
               history: dict[str, str] | None = None) -> list[Row]:
    """Per engine pair and agree quantity of an item: the two values within AGREE_TOL.
    `measured` maps engine -> its quantities ({} when its run failed, with `notes[engine]`).
    `history` maps engine -> its tangential history: only engines that keep the same one are
    held to AGREE_TOL; a pair on different ones (the total and incremental Mindlin springs
    are different laws: 3 % apart on the oblique impact, granbench.reference.contacts) gets a
    law_gap row, reported and never judged."""
    rows: list[Row] = []
    engines = sorted(measured)
    history = history or {}
    for i, a in enumerate(engines):
        for b in engines[i + 1:]:
            ha, hb = history.get(a, "total"), history.get(b, "total")
            if ha != hb:
                if TWIN in a or TWIN in b:  # a twin run is a partner on its law, no more
                    continue
                for q in item.agree:
                    va, vb = measured[a].get(q), measured[b].get(q)
                    if va is not None and vb is not None:
                        rows.append(Row(item.name, q, a, LAW_GAP, va, vb, None,
                                        agreement(va, vb, AGREE_TOL)[0], True, AGREE_TOL,
                                        against=b, note=f"{ha} vs {hb} Mindlin history"))
                continue
            for q in item.agree:
                va, vb = measured[a].get(q), measured[b].get(q)
                if va is None or vb is None:
                    why = "; ".join(f"{e}: {notes[e] or 'no value'}" for e in (a, b)
                                    if measured[e].get(q) is None)
                    rows.append(Row(item.name, q, a, AGREE, va, vb, None, None, False,
                                    AGREE_TOL, against=b, note=why))
                    continue
                rel, ok = agreement(va, vb, AGREE_TOL)
                rows.append(Row(item.name, q, a, AGREE, va, vb, None, rel, ok, AGREE_TOL,
                                against=b))
    return rows


def run_suite(engines: Iterable[Engine], workdir: Path, names: Iterable[str] | None = None,
              on_row: Callable[[Row], None] | None = None) -> list[Row]:
    """Every selected item on every engine, then the rows across engines: agree for each pair
    on the same Mindlin history, law_gap for pairs on different ones (none with a single
    engine). An engine that keeps more than one history runs the items with agree
    quantities once more in each other engine's (label `engine/history`)."""
    engines = list(engines)
    wanted = set(names) if names else None
    items = [i for i in ITEMS if not wanted or i.name in wanted]
    rows: list[Row] = []
    runs: dict[str, dict[str, dict[str, float]]] = {i.name: {} for i in items}
    notes: dict[str, dict[str, str]] = {i.name: {} for i in items}

    def emit(row: Row) -> None:
        rows.append(row)
        if on_row:
            on_row(row)

    for engine in engines:
        for item in items:
            measured, note = _measure_run(engine, item, workdir / engine.name / item.name,
                                          300.0)
            runs[item.name][engine.name], notes[item.name][engine.name] = measured, note
            for row in check_rows(item, engine.name, measured, note):
                emit(row)
    history = {e.name: e.descriptor.tangential_history[0] for e in engines}
    for item in items:
        if not item.agree:
            continue
        if isinstance(item.params, ImpactParams):
            # an engine that keeps more than one history (the reference DEM) runs once more
            # in each other engine's, so that every engine has a partner on its own law
            for e in engines:
                for h in sorted(set(history.values()) - {history[e.name]}):
                    if h not in e.descriptor.tangential_history:
                        continue
                    label = f"{e.name}{TWIN}{h}"
                    twin = replace(item, params=replace(item.params, tangential_history=h))
                    measured, note = _measure_run(e, twin, workdir / e.name / f"{item.name}-{h}",
                                                  300.0)
                    runs[item.name][label], notes[item.name][label] = measured, note
                    history[label] = h
        for row in agree_rows(item, runs[item.name], notes[item.name], history):
            emit(row)
    return rows
