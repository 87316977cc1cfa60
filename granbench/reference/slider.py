"""Scene `slider` (docs/engine-contract.md, case `slider`): a rigid plate of spheres put at rest
on a prepared bed under gravity tilted to theta, followed until it slid or stopped.

Order, as the LIGGGHTS and YADE decks: gravity g (sin theta, 0, -cos theta) at theta_start_deg
for `incline_rest_steps` (bed only); the reference x of the `surface` grains is taken there;
theta then turns linearly to theta_deg over `incline_steps` (the force at step s uses theta(s),
as LIGGGHTS' equal-style gravity), the bed relaxes `relax_steps` at theta; then the plate is
created (slider_x0 + x, slider_y0 + y, slider_z0 + z), lifted by as much as the highest grain
top under its footprint rose since the end of the rest, so it never starts inside a grain.
Every sample holds bed_disp, the mean periodic-unwrapped x displacement of the surface grains
since the reference (0 when none is flagged). At each sample, in this order: slid (slide_limit),
bed failed (bed_disp > bed_fail_disp), then the anchor and the stop criterion.

The plate is ONE rigid body (granbench.reference.rigid) of total mass slider_mass: equal point
masses at the sphere centres (each member's own inertia 0), as the other decks set it. In its
contacts a member counts with the whole body mass (damping mass m M/(m + M), M for a frozen
grain), as LIGGGHTS' fix rigid. Its spheres never touch each other. Plate-grain friction is
exactly slider_friction (not the smaller of two materials' values); grains keep `friction`
among themselves; the rolling law (mu_r, epsd2) is the grains' on every pair.

Creating the plate means a new Simulation (bed + plate) that takes over the bed's contact
history (Simulation.adopt_history): the bed's springs hold it on the slope across the switch.
Time 0 of the series is the creation. The time step is the one checked for the bed: a plate
sphere is a member of a body far heavier than a grain, so a plate-grain contact (R* = d/6,
m* >= m_grain) lasts longer than a grain-grain one (R* = d/4, m* = m_grain/2).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench.errors import InputError
from granbench.reference import cases, inputs, particles, scenes
from granbench.reference.output import SLIDER_SERIES as SERIES
from granbench.reference.simulation import Outcome, Simulation

REQUIRED = ("n_grains", "slider_file", "slider_mass", "slider_friction", "slider_x0",
            "slider_y0", "slider_z0", "relax_steps", "sample_every", "slide_limit",
            "stop_distance", "stop_steps", "theta_start_deg", "incline_rest_steps",
            "incline_steps", "bed_fail_disp")
GRAIN, PLATE = 0, 1  # particle kinds for the pair friction table


def footprint_top(sim: Simulation, n: int, x0: float, y0: float, hx: float, hy: float
                  ) -> float:
    """Highest grain top z + r among grains 0..n-1 whose centre lies under the footprint
    |x - x0| < hx, |y - y0| < hy (nearest periodic image); -inf when none."""
    p = sim.p
    d = p.x[:2, :n] - np.array([[x0], [y0]])
    if sim.periodic.any():
        sim.nl.minimum_image(d)
    under = (np.abs(d[0]) < hx) & (np.abs(d[1]) < hy)
    return float((p.x[2, :n] + p.radius[:n])[under].max(initial=-math.inf))


def with_plate(bed: Simulation, plate: dict[str, np.ndarray], at: np.ndarray, mass: float,
               mu_plate: float) -> Simulation:
    """Bed + plate (spheres at `at` + table offsets, at rest, one rigid body of `mass`), with
    the bed's state and contact history; plate-grain friction mu_plate."""
    b = bed.p
    n, k = b.n, plate["radius"].size
    off = np.vstack([plate["x"], plate["y"], plate["z"]])
    x = np.hstack([b.x, at[:, None] + off])
    v = np.hstack([b.v, np.zeros((3, k))])
    w = np.hstack([b.w, np.zeros((3, k))])
    density = float(b.mass[0] / (4.0 / 3.0 * math.pi * b.radius[0] ** 3))
    p = particles.spheres(x, np.concatenate([b.radius, plate["radius"]]), density, v=v, w=w)
    p.frozen[:n] = b.frozen
    # equal point masses: slider_mass / k each, no own inertia (the body's tensor is then
    # the sum of m d d terms, as the LIGGGHTS and YADE decks build it)
    p.mass[n:] = mass / k
    p.inertia[n:] = 0.0
    kind = np.full(n + k, GRAIN)
    kind[n:] = PLATE
    mu = bed.law.friction
    table = np.array([[mu, mu_plate], [mu_plate, mu]])  # plate-plate: excluded anyway
    sim = Simulation(p, bed.law, bed.dt, walls=bed.walls, gravity=bed.gravity,
                     box_lo=bed.box_lo, box_hi=bed.box_hi, periodic=bed.periodic,
                     skin=bed.nl.skin, rigid=[list(range(n, n + k))], ke_max=bed.ke_max,
                     kind=kind, friction_by_kind=table)
    sim.adopt_history(bed)
    return sim


def _relax(sim: Simulation, steps: int, every: int) -> str:
    for s in range(1, steps + 1):
        reason = scenes.step_checked(sim)
        if not reason and (s % every == 0 or s == steps):
            reason = sim.check()
        if reason:
            return reason
    return ""


def incline_theta(start: float, theta: float, rest: int, incline: int) -> Callable[[int], float]:
    """theta [deg] at step s: start until `rest`, then linear to theta over `incline` steps
    (0: at once at step `rest`), the LIGGGHTS deck's formula."""
    def at(s: int) -> float:
        if incline > 0:
            frac = 1.0 if s >= rest + incline else max(0, s - rest) / incline
        else:
            frac = 1.0 if s >= rest else 0.0
        return start + (theta - start) * frac
    return at


def step_gravity(g: float, theta_at: Callable[[int], float], dt: float
                 ) -> Callable[[float], np.ndarray]:
    """Gravity as a function of the simulation time, through the step number t / dt."""
    out = np.zeros(3)

    def at(t: float) -> np.ndarray:  # in place: called once per step
        th = math.radians(theta_at(round(t / dt)))
        out[0], out[2] = g * math.sin(th), -g * math.cos(th)
        return out
    return at


def read_plate(ctx: dict[str, Any], deck_dir: Path
               ) -> tuple[dict[str, np.ndarray], float, tuple[float, float, float],
                          tuple[float, float]]:
    """The plate table, its mass, its start (slider_x0/y0/z0) and the half extents of its
    footprint (the slider and drag decks share these keys)."""
    plate = inputs.read_slider(inputs.grains_path(ctx, deck_dir, "slider_file"))
    if "n_slider" in ctx and int(ctx["n_slider"]) != plate["radius"].size:
        raise InputError("n_slider", f"{ctx['n_slider']!r} does not match the slider table "
                         f"({plate['radius'].size})")
    mass = float(ctx["slider_mass"])
    if not mass > 0.0:
        raise InputError("slider_mass", f"{mass!r} is not allowed; allowed: > 0 kg")
    start = tuple(float(ctx[f"slider_{c}0"]) for c in "xyz")
    r_max = float(plate["radius"].max())
    half = (0.5 * float(np.ptp(plate["x"])) + r_max, 0.5 * float(np.ptp(plate["y"])) + r_max)
    return plate, mass, start, half  # type: ignore[return-value]


def run_slider(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    cases.require(ctx, REQUIRED)
    g, theta = float(ctx["gravity"]), float(ctx["theta_deg"])
    start = float(ctx["theta_start_deg"])
    setup = scenes.build(ctx, deck_dir, cases.tilted_gravity(g, start), natoms_key="n_grains")
    plate, mass, (x0, y0, z0), (hx, hy) = read_plate(ctx, deck_dir)
    bed, every = setup.sim, setup.check_every
    n = bed.p.n
    rest, incline = int(ctx["incline_rest_steps"]), int(ctx["incline_steps"])
    pre = rest + incline + int(ctx["relax_steps"])  # bed-only steps before the plate
    bed.gravity = step_gravity(g, incline_theta(start, theta, rest, incline), bed.dt)
    empty = {"series": pd.DataFrame(columns=list(SERIES))}

    reason = scenes.rest(bed, rest, every, ctx)
    if reason:
        return Outcome("unstable", reason, bed.nstep), empty
    surface = setup.grains["surface"] & ~bed.p.frozen
    x_ref = bed.unwrapped_x(0)[surface].copy()
    top0 = footprint_top(bed, n, x0, y0, hx, hy)
    reason = _relax(bed, pre - rest, every)
    if reason:
        return Outcome("unstable", reason, bed.nstep), empty
    top = footprint_top(bed, n, x0, y0, hx, hy)
    lift = max(0.0, top - top0) if math.isfinite(top0) else 0.0
    bed.gravity = cases.tilted_gravity(g, theta)  # the plate's simulation keeps theta
    sim = with_plate(bed, plate, np.array([x0, y0, z0 + lift]), mass,
                     float(ctx["slider_friction"]))
    body = sim.bodies[0]
    first = int(body.members[0])

    def bed_disp() -> float:
        if not surface.any():
            return 0.0
        return float((sim.unwrapped_x(0)[:n][surface] - x_ref).mean())

    def sample() -> tuple[float, ...]:
        # the body's centre of mass, unwrapped by its members' periodic shifts (whole cells)
        c = body.com + sim.unwrap[:, first]
        return (sim.time, *c.tolist(), *body.vel.tolist(), bed_disp())

    follow = int(ctx["steps"]) - pre
    sample_every = max(1, int(ctx["sample_every"]))
    slide_limit, stop_distance = float(ctx["slide_limit"]), float(ctx["stop_distance"])
    fail_disp = float(ctx["bed_fail_disp"])
    stop_steps = int(ctx["stop_steps"])
    rows = [sample()]
    x_start = rows[0][1]
    # the anchor: where and when the plate last moved more than stop_distance from the previous
    # one (creation counts); stopped once it stayed that close to it for stop_steps steps
    anchor, anchor_step = np.array(rows[0][1:4]), 0
    outcome = Outcome("ok", "", pre + follow)
    for s in range(1, follow + 1):
        reason = scenes.step_checked(sim)
        if not reason and (s % every == 0 or s == follow):
            reason = sim.check()
        if reason:
            outcome = Outcome("unstable", reason, pre + s)
            break
        if s % sample_every and s != follow:
            continue
        rows.append(sample())
        # the criteria at samples only, as the other decks (their chunked runs), in their order
        if rows[-1][1] - x_start >= slide_limit:
            outcome = Outcome("ok", f"slid at step {pre + s}", pre + s)
            break
        if rows[-1][-1] > fail_disp:
            outcome = Outcome("ok", f"bed failed at step {pre + s}", pre + s)
            break
        pos = np.array(rows[-1][1:4])
        if float((pos - anchor) @ (pos - anchor)) > stop_distance**2:
            anchor, anchor_step = pos, s
        elif s - anchor_step >= stop_steps:
            outcome = Outcome("ok", f"stopped at step {pre + s}", pre + s)
            break
    return outcome, {"series": pd.DataFrame(rows, columns=list(SERIES))}
