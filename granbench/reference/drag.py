"""Scene `drag` (docs/engine-contract.md, case `drag`): the slider plate dragged along +x at an
imposed velocity on a horizontal prepared bed, the drive force recorded.

Order, as the LIGGGHTS and YADE decks: the bed alone rests `relax_steps`; the plate is created
as in the slider scene (granbench.reference.slider.with_plate: at rest, lifted by the bed's
rise under its footprint); it settles `settle_steps` with its x velocity held at 0; then its x
velocity is held at drive_speed until it travelled drag_distance. The drive is a rigid body
whose x velocity is reset after every kick (DrivenBody): its y, z motion and its rotations stay
free. The drive force is minus the x sum of the other forces on the members (gravity has no x
component here); each sample holds its mean over the sampling interval, and the vertical
contact force (the z sum plus the weight) likewise.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench.errors import InputError
from granbench.reference import cases, scenes
from granbench.reference.output import DRAG_SERIES as SERIES
from granbench.reference.rigid import RigidBody
from granbench.reference.simulation import Outcome, Simulation
from granbench.reference.slider import footprint_top, read_plate, with_plate

REQUIRED = ("n_grains", "slider_file", "slider_mass", "slider_friction", "slider_x0",
            "slider_y0", "slider_z0", "relax_steps", "settle_steps", "drag_steps",
            "sample_every", "drive_speed", "drag_distance")


@dataclasses.dataclass
class DrivenBody(RigidBody):
    """A rigid body whose x velocity is imposed: every kick ends with vel[0] = speed."""

    speed: float = 0.0

    def kick(self, f: np.ndarray, t: np.ndarray, x: np.ndarray, h: float) -> None:
        super().kick(f, t, x, h)
        self.vel[0] = self.speed


def driven(body: RigidBody, speed: float) -> DrivenBody:
    fields = {f.name: getattr(body, f.name) for f in dataclasses.fields(RigidBody)}
    out = DrivenBody(**fields, speed=speed)
    out.vel = out.vel.copy()
    out.vel[0] = speed
    return out


def _steps(sim: Simulation, n: int, every: int, on_step=None) -> tuple[str, int]:
    """n checked steps; on_step(s) after each (s = 1..n): True stops. (reason, steps done)."""
    for s in range(1, n + 1):
        reason = scenes.step_checked(sim)
        if not reason and (s % every == 0 or s == n):
            reason = sim.check()
        if reason:
            return reason, s
        if on_step is not None and on_step(s):
            return "", s
    return "", n


def run_drag(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    cases.require(ctx, REQUIRED)
    if float(ctx.get("theta_deg", 0.0)) != 0.0:
        raise InputError("theta_deg", f"{ctx['theta_deg']!r}: the drag bed is horizontal; "
                         "allowed: 0")
    speed = float(ctx["drive_speed"])
    if not speed > 0.0:
        raise InputError("drive_speed", f"{speed!r} is not allowed; allowed: > 0 m/s")
    setup = scenes.build(ctx, deck_dir, cases.tilted_gravity(float(ctx["gravity"]), 0.0),
                         natoms_key="n_grains")
    plate, mass, (x0, y0, z0), (hx, hy) = read_plate(ctx, deck_dir)
    bed, every = setup.sim, setup.check_every
    n = bed.p.n
    relax, settle = int(ctx["relax_steps"]), int(ctx["settle_steps"])
    drag_steps, sample = int(ctx["drag_steps"]), max(1, int(ctx["sample_every"]))
    distance = float(ctx["drag_distance"])
    empty = {"series": pd.DataFrame(columns=list(SERIES))}

    top0 = footprint_top(bed, n, x0, y0, hx, hy)
    reason, done = _steps(bed, relax, every)
    if reason:
        return Outcome("unstable", reason, done), empty
    top = footprint_top(bed, n, x0, y0, hx, hy)
    lift = max(0.0, top - top0) if math.isfinite(top0) else 0.0
    sim = with_plate(bed, plate, np.array([x0, y0, z0 + lift]), mass,
                     float(ctx["slider_friction"]))
    body = driven(sim.bodies[0], 0.0)
    sim.bodies[0] = body
    sel, first = body.sel, int(body.members[0])
    weight = mass * float(ctx["gravity"])
    dt = float(ctx["dt"])
    acc = np.zeros(2)  # drive x force and vertical contact force, summed over the interval
    t0_step = sim.nstep + settle  # the drag starts there (time 0)

    def row(mean: np.ndarray) -> tuple[float, ...]:
        c = body.com + sim.unwrap[:, first]  # unwrapped by the members' periodic shifts
        return ((sim.nstep - t0_step) * dt, *c.tolist(), *body.vel.tolist(), *mean.tolist())

    rows = [row(np.zeros(2))]

    def on_step(s: int) -> bool:
        f = sim.f[:, sel].sum(axis=1)  # contacts + gravity (vertical)
        acc[0] -= f[0]
        acc[1] += f[2] + weight
        if s % sample:
            return False
        rows.append(row(acc / sample))
        acc[:] = 0.0
        return False

    reason, s = _steps(sim, settle, every, on_step)
    if reason:
        return Outcome("unstable", reason, relax + s), {"series": _table(rows)}
    body.speed = speed
    body.vel[0] = speed
    body.place(sim.p)
    x_start = rows[-1][1]

    def on_drag(s: int) -> bool:
        on_step(s)
        return s % sample == 0 and rows[-1][1] - x_start >= distance

    reason, s = _steps(sim, drag_steps, every, on_drag)
    steps = relax + settle + s
    if reason:
        return Outcome("unstable", reason, steps), {"series": _table(rows)}
    return Outcome("ok", f"dragged {distance:.6g} m at step {steps}", steps), {
        "series": _table(rows)}


def _table(rows: list[tuple[float, ...]]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=list(SERIES))
