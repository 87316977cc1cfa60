"""Scenes `bed` and `tilt` (docs/engine-contract.md, "Scenes (bed, tilt)") from a context and
the grains table next to the deck; `slider` (granbench.reference.slider) starts from build().

Geometry: box x in [0, lx], y in [0, ly], base wall z = 0; lateral = periodic (x, y periodic
cell) or walls (four plane walls of the wall material). No top wall. Frozen grains are never
integrated but touch the others (infinite mass in their contacts, as LIGGGHTS' freeze group).

Kinetic energy in both scenes is the translational one, sum 1/2 m v^2 (LIGGGHTS' thermo `ke`),
so the settling and avalanche series mean the same in every engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench.errors import InputError
from granbench.reference import cases
from granbench.reference.simulation import Outcome, Simulation
from granbench.reference.walls import PlaneWall

SCENES = ("bed", "tilt")
REQUIRED = cases.REQUIRED + ("lateral", "lx", "ly", "lz", "grains_file")


@dataclass
class SceneSetup:
    sim: Simulation
    grains: dict[str, np.ndarray]
    steps: int
    check_every: int


def translational_ke(sim: Simulation) -> float:
    p = sim.p
    return float(0.5 * np.dot(sim.mass_g, np.einsum("ij,ij->j", p.v, p.v)))


def _walls(lateral: str, lx: float, ly: float, law) -> tuple[list[PlaneWall], list[bool]]:
    walls = [cases.base_wall(law)]
    if lateral == "periodic":
        return walls, [True, True, False]
    if lateral != "walls":
        raise InputError("lateral", f"{lateral!r} is not allowed; allowed: one of periodic, "
                         "walls")
    for point, normal in (((0, 0, 0), (1, 0, 0)), ((lx, 0, 0), (-1, 0, 0)),
                          ((0, 0, 0), (0, 1, 0)), ((0, ly, 0), (0, -1, 0))):
        walls.append(PlaneWall(np.array(point, float), np.array(normal, float), law))
    return walls, [False, False, False]


def build(ctx: dict[str, Any], deck_dir: Path, gravity, natoms_key: str = "natoms"
          ) -> SceneSetup:
    """The grains table's simulation. natoms_key: the context key holding its grain count
    (the slider's natoms also counts the plate, created later: it checks n_grains)."""
    cases.require(ctx, REQUIRED + (natoms_key,))
    pair_law, wall_law = cases.laws(ctx)
    p, grains = cases.grains_particles(ctx, deck_dir)
    if p.n != int(ctx[natoms_key]):
        raise InputError(natoms_key, f"{ctx[natoms_key]!r} does not match the grains table "
                         f"({p.n})")
    lx, ly = float(ctx["lx"]), float(ctx["ly"])
    walls, periodic = _walls(ctx["lateral"], lx, ly, wall_law)
    box_lo, box_hi = list(map(float, ctx["box_lo"])), list(map(float, ctx["box_hi"]))
    if periodic[0]:
        box_lo[:2], box_hi[:2] = [0.0, 0.0], [lx, ly]  # the periodic cell
    dt = cases.choose_dt(ctx, p, pair_law, walls, 0.0)
    skin = float(cases.get(ctx, "skin"))  # GrainParams.skin_d
    sim = Simulation(p, pair_law, dt, walls=walls, gravity=gravity, box_lo=box_lo,
                     box_hi=box_hi, periodic=periodic, skin=skin, ke_max=float(ctx["ke_max"]))
    return SceneSetup(sim, grains, int(ctx["steps"]), max(1, int(ctx["check_every"])))


def step_checked(sim: Simulation) -> str:
    try:
        with np.errstate(all="ignore"):
            sim.step()
    except FloatingPointError as exc:
        return f"{exc} at step {sim.nstep}"
    return ""


def rest(sim: Simulation, steps: int, every: int, ctx: dict[str, Any]) -> str:
    """`steps` checked steps at constant gravity; prints the smallest kinetic energy
    (translational + rotational) sampled at the checks, per grain in m g d
    (granbench.scenes.rest: a diagnostic). A reason when a check fails, else ''."""
    low = math.inf
    for s in range(1, steps + 1):
        reason = step_checked(sim)
        if not reason and (s % every == 0 or s == steps):
            reason = sim.check()
            low = min(low, sim.p.kinetic_energy())
        if reason:
            return reason
    if steps > 0 and "rest_ke_unit" in ctx:
        print(f"GRANBENCH_REST_KE {low / float(ctx['rest_ke_unit'])!r}", flush=True)
    return ""


def settle(sim: Simulation, steps: int, every: int, min_steps: int, ke_settled: float
           ) -> tuple[Outcome, pd.DataFrame]:
    """Step until the kinetic energy is below ke_settled (checked every `every` steps, not
    before min_steps) or `steps` ran out; the (time, ke) samples of the checks."""
    times, kes = [0.0], [translational_ke(sim)]
    outcome = Outcome("ok", "", steps)
    for s in range(1, steps + 1):
        reason = step_checked(sim)
        if not reason and (s % every == 0 or s == steps):
            reason = sim.check()
            times.append(sim.time)
            kes.append(translational_ke(sim))
            if not reason and s >= min_steps and kes[-1] < ke_settled:
                outcome = Outcome("ok", f"settled at step {s}", s)
                break
        if reason:
            outcome = Outcome("unstable", reason, s)
            break
    return outcome, pd.DataFrame({"time": times, "ke": kes})


def run_bed(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    """Settle under gravity; stop early (after min_steps) once KE < ke_settled."""
    setup = build(ctx, deck_dir, cases.tilted_gravity(float(ctx["gravity"]), 0.0))
    sim, every = setup.sim, setup.check_every
    outcome, series = settle(sim, setup.steps, every, int(cases.get(ctx, "min_steps")),
                             float(cases.get(ctx, "ke_settled")))
    p = sim.p
    grains = pd.DataFrame({"id": p.ids, "x": p.x[0], "y": p.x[1], "z": p.x[2],
                           "vx": p.v[0], "vy": p.v[1], "vz": p.v[2], "radius": p.radius})
    return outcome, {"grains": grains, "series": series}


def run_tilt(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    """Tilt gravity at rate_deg_s; sample (time, theta, ke, surface_disp) every sample_every
    steps; stop once the surface grains moved avalanche_disp down-slope on average."""
    g = float(ctx["gravity"])
    theta0 = float(cases.get(ctx, "theta_start_deg"))
    rate = float(cases.get(ctx, "rate_deg_s"))
    gravity = np.zeros(3)
    relax_steps = int(ctx.get("relax_steps", 0))
    t_relax = relax_steps * float(ctx["dt"])

    def gravity_at(t: float) -> np.ndarray:  # in place: called once per step
        th = math.radians(theta0 + rate * max(0.0, t - t_relax))
        gravity[0], gravity[2] = g * math.sin(th), -g * math.cos(th)
        return gravity

    setup = build(ctx, deck_dir, gravity_at)
    sim = setup.sim
    sample = max(1, int(cases.get(ctx, "sample_every")))
    threshold = float(cases.get(ctx, "avalanche_disp"))
    surface = setup.grains["surface"] & ~sim.p.frozen
    if not surface.any():
        raise InputError("grains_file", "no grain has surface = 1 (tilt needs surface grains)")
    # the bed creeps when gravity turns to theta_start at once: let it before measuring
    reason = rest(sim, relax_steps, setup.check_every, ctx)
    if reason:
        return Outcome("unstable", reason, sim.nstep), {}
    x0 = sim.unwrapped_x(0)[surface].copy()

    def disp() -> float:
        return float((sim.unwrapped_x(0)[surface] - x0).mean())

    rows = [(0.0, theta0, translational_ke(sim), 0.0)]
    outcome = Outcome("ok", "", setup.steps)
    for s in range(1, setup.steps + 1):
        reason = step_checked(sim)
        if not reason and (s % setup.check_every == 0 or s == setup.steps):
            reason = sim.check()
        if reason:
            outcome = Outcome("unstable", reason, s)
            break
        if s % sample == 0 or s == setup.steps:
            t = sim.time - t_relax
            rows.append((t, theta0 + rate * t, translational_ke(sim), disp()))
            if rows[-1][3] > threshold:
                outcome = Outcome("ok", f"avalanche at step {s}", s)
                break
    series = pd.DataFrame(rows, columns=["time", "theta_deg", "ke", "surface_disp"])
    return outcome, {"series": series}


def run(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    """The bed and tilt cases (the slider and drag cases build on this module:
    reference.slider, reference.drag)."""
    if ctx.get("case") == "bed":
        return run_bed(ctx, deck_dir)
    return run_tilt(ctx, deck_dir)
