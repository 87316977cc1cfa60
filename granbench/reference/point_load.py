"""Scene point-load (2D) (docs/engine-contract.md, "Scene point-load (2D)"): cases
`point_bed` (pour and settle disks) and `point_load` (tilt gravity at once, relax, push
`load_ids` along the tilted gravity with F(t) = force_rate t, follow the surface slope).

The contract's tables live in the x-z plane (y = 0); here a disk's 2D coordinates are
(x, z): x[0] = x, x[1] = z. Disks of thickness t have mass rho pi r^2 t and inertia
1/2 m r^2 (as LIGGGHTS' and YADE's 2D disks: measured on a rolling disk). The walls
(base z = 0, sides x = 0 and x = lx) share the wall material, so the pairs and walls take
the fused 2D path (granbench.reference.fused2d) when rolling friction is 0.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench.errors import InputError
from granbench.reference import cases, inputs, particles
from granbench.reference.scenes import settle, step_checked, translational_ke
from granbench.reference.simulation import Outcome, Simulation
from granbench.reference.walls import PlaneWall

CASES = ("point_bed", "point_load")
REQUIRED = cases.REQUIRED + ("lx", "lz", "thickness", "grains_file")
LOAD_REQUIRED = ("relax_steps", "sample_every", "force_rate", "load_ids", "fit_ids",
                 "criterion_deg")


def _build(ctx: dict[str, Any], deck_dir: Path, gravity: np.ndarray
           ) -> tuple[Simulation, dict[str, np.ndarray]]:
    cases.require(ctx, REQUIRED)
    if int(ctx.get("dimension", 2)) != 2:
        raise InputError("dimension", f"{ctx['dimension']!r} is not allowed; allowed: 2")
    pair_law, wall_law = cases.laws(ctx)
    g = inputs.read_grains(inputs.grains_path(ctx, deck_dir))
    x = np.vstack([g["x"], g["z"]])
    v = np.vstack([g["vx"], g["vz"]]) if "vx" in g else None
    p = particles.disks(x, g["radius"], float(ctx["density"]), float(ctx["thickness"]), v=v)
    if p.n != int(ctx["natoms"]):
        raise InputError("natoms", f"{ctx['natoms']!r} does not match the grains table "
                         f"({p.n})")
    lx = float(ctx["lx"])
    walls = [PlaneWall(np.zeros(2), np.array([0.0, 1.0]), wall_law),
             PlaneWall(np.zeros(2), np.array([1.0, 0.0]), wall_law),
             PlaneWall(np.array([lx, 0.0]), np.array([-1.0, 0.0]), wall_law)]
    lo, hi = list(map(float, ctx["box_lo"])), list(map(float, ctx["box_hi"]))
    dt = cases.choose_dt(ctx, p, pair_law, walls, 0.0)
    skin = float(cases.get(ctx, "skin"))  # GrainParams.skin_d
    sim = Simulation(p, pair_law, dt, walls=walls, gravity=gravity, box_lo=[lo[0], lo[2]],
                     box_hi=[hi[0], hi[2]], skin=skin, ke_max=float(ctx["ke_max"]))
    return sim, g


def _gravity(ctx: dict[str, Any], theta_deg: float) -> np.ndarray:
    th = math.radians(theta_deg)
    g = float(ctx["gravity"])
    return np.array([g * math.sin(th), -g * math.cos(th)])


def _advance(sim: Simulation, check_every: int) -> str:
    """One step; the stability check every check_every steps. '' or the failure reason."""
    return step_checked(sim) or (sim.check() if sim.nstep % check_every == 0 else "")


def run_bed(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    """Settle under g (0, -g); stop early (after min_steps) once KE < ke_settled."""
    sim, _ = _build(ctx, deck_dir, _gravity(ctx, 0.0))
    steps, every = int(ctx["steps"]), max(1, int(ctx["check_every"]))
    outcome, series = settle(sim, steps, every, int(cases.get(ctx, "min_steps")),
                             float(cases.get(ctx, "ke_settled")))
    if outcome.status != "ok":
        return outcome, {}
    p = sim.p
    zero = np.zeros(p.n)
    grains = pd.DataFrame({"id": p.ids, "x": p.x[0], "y": zero, "z": p.x[1], "vx": p.v[0],
                           "vy": zero, "vz": p.v[1], "radius": p.radius})
    return outcome, {"grains": grains, "series": series}


def _index(ids: list, n: int, key: str) -> np.ndarray:
    idx = np.asarray(ids, dtype=np.int64) - 1
    if idx.size == 0 or idx.min() < 0 or idx.max() >= n:
        raise InputError(key, f"ids must be a non-empty list within 1..{n}")
    return idx


def run_load(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    """Gravity at theta at once; relax relax_steps; then F(t) = force_rate t on each loaded
    grain along the tilted gravity; sample (time, load, slope_deg, ke); stop once the fitted
    slope moved more than criterion_deg from its value at t = 0. With tilt_rate_deg_s > 0,
    gravity also turns at that rate from t = 0 (the layer's own tilt)."""
    cases.require(ctx, LOAD_REQUIRED)
    g_vec = _gravity(ctx, float(ctx["theta_deg"]))
    sim, _ = _build(ctx, deck_dir, g_vec)
    if int(ctx.get("approach_steps", 0)) > 0:
        sim.gravity = _gravity(ctx, float(ctx.get("theta_start_deg", 0.0)))
    p = sim.p
    load = _index(ctx["load_ids"], p.n, "load_ids")
    fit = _index(ctx["fit_ids"], p.n, "fit_ids")
    if fit.size < 2:
        raise InputError("fit_ids", "the slope fit needs at least 2 grains")
    unit = g_vec / np.linalg.norm(g_vec)  # true vertical, downwards
    rate, dt = float(ctx["force_rate"]), sim.dt
    relax, steps = int(ctx["relax_steps"]), int(ctx["steps"])
    sample, every = max(1, int(ctx["sample_every"])), max(1, int(ctx["check_every"]))
    crit = float(ctx["criterion_deg"])
    # relax: at least relax_min_steps, then until KE < ke_relaxed (checked every
    # relax_check_every steps), at most relax_steps
    min_relax = int(ctx.get("relax_min_steps", relax))
    ke_relaxed = float(ctx.get("ke_relaxed", math.inf))
    relax_every = max(1, int(ctx.get("relax_check_every", every)))

    def slope() -> float:
        x, z = p.x[0, fit], p.x[1, fit]
        xc = x - x.mean()
        return math.degrees(math.atan(float(np.dot(xc, z - z.mean()) / np.dot(xc, xc))))

    tilted = (slope(), translational_ke(sim))  # the slope when gravity turned
    approach = int(ctx.get("approach_steps", 0))
    if approach > 0:  # gravity turns from theta_start_deg to theta_deg over approach steps
        theta, start = float(ctx["theta_deg"]), float(ctx.get("theta_start_deg", 0.0))
        sim.gravity = lambda t: _gravity(ctx, start + (theta - start) * min(t / (approach * dt),
                                                                             1.0))
        for k in range(1, approach + 1):
            reason = _advance(sim, every)
            if reason:
                return Outcome("unstable", f"during the approach: {reason}", k), {}
        sim.gravity = g_vec
    arrived = (slope(), translational_ke(sim))  # on arrival at theta, before the rest
    s = 0
    for s in range(1, relax + 1):
        reason = _advance(sim, every)
        if reason:
            return Outcome("unstable", f"during relaxation: {reason}", s), {}
        if s >= min_relax and s % relax_every == 0 and translational_ke(sim) < ke_relaxed:
            break
    s0 = slope()
    before = s + approach
    rows = (([(-before * dt, 0.0, *tilted)] if before else [])
            + ([(-s * dt, 0.0, *arrived)] if approach > 0 and s > 0 else [])
            + [(0.0, 0.0, s0, translational_ke(sim))])
    tilt_rate = float(ctx.get("tilt_rate_deg_s", 0.0))
    if tilt_rate > 0.0:  # the layer's own tilt: gravity turns at tilt_rate from t = 0
        t_start, theta = sim.time, float(ctx["theta_deg"])
        sim.gravity = lambda t: _gravity(ctx, theta + tilt_rate * max(t - t_start, 0.0))
    outcome = Outcome("ok", "", steps)
    for s in range(1, steps + 1):
        # the force at the step's end time, as LIGGGHTS' addforce evaluates it there
        p.ext_force[:, load] = (rate * s * dt) * unit[:, None]
        reason = _advance(sim, every)
        if reason:
            outcome = Outcome("unstable", reason, s)
            break
        if s % sample == 0 or s == steps:
            rows.append((s * dt, rate * s * dt * load.size, slope(), translational_ke(sim)))
            if abs(rows[-1][2] - s0) > crit:
                outcome = Outcome("ok", f"destabilized at step {s}", s)
                break
    if outcome.status == "ok" and s == steps:
        reason = sim.check()
        if reason:
            outcome = Outcome("unstable", reason, s)
    series = pd.DataFrame(rows, columns=["time", "load", "slope_deg", "ke"])
    return outcome, {"series": series}


def run(ctx: dict[str, Any], deck_dir: Path) -> tuple[Outcome, dict[str, pd.DataFrame]]:
    if ctx.get("case") == "point_bed":
        return run_bed(ctx, deck_dir)
    return run_load(ctx, deck_dir)
