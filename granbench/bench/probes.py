"""The small cases the stability benchmark runs, as engine-contract contexts.

- `box`: a packed, frictionless bed of a few hundred polydisperse grains (periodic sides, flat
  base) relaxing at rest for a fixed number of steps (the `bed` case with early stopping off).
  Friction and rolling resistance are off so that only the normal springs act and the
  linearised network (granbench.bench.theory.network_step) is the exact stability limit.
  The packing is prepared once (cached under $GRANBENCH_CACHE/beds) and handed to every
  engine, so all engines start from the same state.
- `gas`: the elastic gas of the verification suite (granbench.verify.physics), any dt.
- `column`: the resting column of the verification suite, any Young's modulus.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench import contact
from granbench.engines.base import Engine
from granbench.errors import GranbenchError
from granbench.pipeline import run_case
from granbench.runner import RunStatus
from granbench.scenes import bed as bed_scene
from granbench.scenes.grains import GRAVITY
from granbench.verify import physics


@dataclass
class Probe:
    """One run to make: case, context and input tables."""

    case: str
    context: dict[str, Any]
    inputs: dict[str, pd.DataFrame] = field(default_factory=dict)


@dataclass
class Outcome:
    status: str
    message: str
    wall_s: float
    tables: dict[str, pd.DataFrame]


def box_params(size: str, model: str) -> bed_scene.BedParams:
    """quick: 4 x 4 x 3 d (about 60 grains); full: 6 x 6 x 4 d (about 200)."""
    dims = {"quick": (4.0, 4.0, 3.0), "full": (6.0, 6.0, 4.0)}[size]
    return bed_scene.BedParams(length_d=dims[0], width_d=dims[1], depth_d=dims[2],
                               friction=0.0, rolling_friction=0.0, base="flat",
                               lateral="periodic", restitution=0.5, model=model,
                               timestep_fraction=0.3, settle_ke_ratio=1e-4,
                               max_settle_s=0.6, relax_s=0.03)


def prepare_box(size: str, workdir: Path) -> pd.DataFrame:
    """The packed bed (Hertz; cached): poured by LIGGGHTS when installed (seconds), else by
    the reference engine (a minute)."""
    from granbench.engines import get_engine
    from granbench.scenes.bed import prepare_bed

    engine = get_engine("liggghts")
    if engine.find() is None:
        engine = get_engine("reference")
    res = prepare_bed(engine, box_params(size, "hertz"), workdir / f"prepare-{size}", 1800.0)
    res.run.raise_for_status()
    return res.tables["bed"]


def box_context(p: bed_scene.BedParams, bed: pd.DataFrame, dt: float, steps: int
                ) -> dict[str, Any]:
    """`bed` case from the packed state: fixed step count, no early stop, dt as given."""
    ctx = bed_scene.bed_context(p, bed)
    # checks every 5 steps: a YADE periodic cell hangs inside one step once a blown-up grain
    # is astronomically far away, so the deck must see the blow-up early
    ctx.update(dt=dt, steps=steps, min_steps=steps, ke_settled=0.0,
               check_every=max(1, min(5, steps // 20)))
    return ctx


def box_units(p: bed_scene.BedParams) -> dict[str, float]:
    """Step scales of the box: Rayleigh step of the smallest grain, linear contact time of the
    lightest pair (hooke), and the pair critical steps (Hertz at v = sqrt(g d))."""
    from granbench.bench import theory

    mat = p.material_context()
    beta = mat["damping_ratio"]
    m_eff = contact.sphere_mass(p.r_min, p.density_kg_m3) / 2
    out = {"rayleigh": contact.rayleigh_time_step(p.r_min, p.density_kg_m3, p.young_pa,
                                                  p.poisson)}
    w0 = math.sqrt(mat["hooke_kn"] / m_eff)
    out["contact_time"] = math.pi / (w0 * math.sqrt(1.0 - beta**2)) if p.model == "hooke" \
        else contact.hertz_impact(p.r_min / 2, m_eff, contact.effective_modulus(
            p.young_pa, p.poisson), math.sqrt(GRAVITY * p.diameter_m))["contact_time"]
    if p.model == "hooke":
        out["pair"] = theory.linear_pair_step(p.r_min, p.density_kg_m3, mat["hooke_kn"], beta)
    else:
        out["pair"] = theory.hertz_pair_step(p.r_min, p.density_kg_m3, p.young_pa, p.poisson,
                                             math.sqrt(GRAVITY * p.diameter_m), beta)
    return out


def gas_params(size: str, **kw: Any) -> physics.GasParams:
    return replace(physics.GasParams(n_side=3 if size == "quick" else 4), **kw)


def gas_probe(p: physics.GasParams, dt: float | None = None, steps: int | None = None,
              dumps: int = 100) -> Probe:
    grains = physics.gas_grains(p)
    ctx = physics.gas_context(p, grains)
    if dt is not None:
        ctx["dt"] = dt
    if steps is not None:
        ctx["steps"] = steps
    ctx["dump_every"] = max(1, ctx["steps"] // dumps)
    ctx["check_every"] = max(1, ctx["steps"] // 20)
    return Probe("gas", ctx, {"grains": grains})


def gas_contact_time(p: physics.GasParams) -> float:
    """Hertz contact time at the fastest approach (the gas' dt unit)."""
    ctx = physics.gas_context(p, physics.gas_grains(p))
    return ctx["dt"] / p.timestep_fraction


def gas_drift(tables: dict[str, pd.DataFrame], p: physics.GasParams) -> float:
    """max |E(t)/E(0) - 1| over the dumped frames."""
    energy = physics.gas_energy(tables["particles"], p)
    return float(np.abs(energy / energy.iloc[0] - 1.0).max())


def column_probe(p: physics.ColumnParams, periods: float = 60.0) -> Probe:
    """The resting column run for `periods` periods of its slowest mode (enough to settle
    at e = 0.3 for every modulus), at dt = timestep_fraction x Rayleigh step."""
    ctx = physics.column_context(p)
    grains = physics.column_grains(p)
    settled = grains.assign(z=grains.z - np.cumsum(physics.column_expected(p)))
    slow = _slowest_period(settled, ctx)
    steps = max(200, math.ceil(periods * slow / ctx["dt"]))
    ctx.update(steps=steps, dump_every=max(1, steps // 50), check_every=max(1, steps // 20))
    return Probe("column", ctx, {"grains": grains})


def _slowest_period(settled: pd.DataFrame, ctx: dict[str, Any]) -> float:
    from granbench.bench import theory

    mat = theory.Material.of(ctx)
    c = theory.find_contacts(settled, touch=1e-9)
    n = len(settled)
    stiff = np.zeros((n, n))
    for a, b, k in zip(c.i, c.j, mat.stiffness(c.r_eff, c.overlap, wall=False), strict=True):
        stiff[a, a] += k
        stiff[b, b] += k
        stiff[a, b] -= k
        stiff[b, a] -= k
    for a, k in zip(c.wall_i, mat.stiffness(settled.radius.to_numpy()[c.wall_i],
                                            c.wall_overlap, wall=True), strict=True):
        stiff[a, a] += k
    m = contact.sphere_mass(float(settled.radius.iloc[0]), mat.density)
    w2 = np.linalg.eigvalsh(stiff / m)
    return 2.0 * math.pi / math.sqrt(max(float(w2[0]), 1e-300))


def run_probe(engine: Engine, probe: Probe, rundir: Path, timeout_s: float = 900.0) -> Outcome:
    """Run one probe; the reference is told to run a dt above its own refusal limit (it
    refuses dt > its critical estimate before running, which is what a sweep must cross)."""
    ctx = dict(probe.context)
    if engine.name == "reference":
        ctx["unsafe_skip_dt_check"] = True
    t0 = time.perf_counter()
    try:
        result, tables = run_case(engine, probe.case, ctx, rundir, timeout_s,
                                  inputs=probe.inputs)
    except GranbenchError as exc:
        return Outcome("refused", str(exc), time.perf_counter() - t0, {})
    status = result.status.value
    if result.status is RunStatus.OK:
        return Outcome(status, result.message, result.wall_s, tables)
    return Outcome(status, result.message, result.wall_s, {})
