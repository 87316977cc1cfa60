"""Simulations for the verification cases from an engine-contract context
(docs/engine-contract.md): `impact` (pair | wall), `incline` (sphere | pair), `gas` (periodic
cube, grains table with velocities) and `column` (grains table on the z = 0 wall).

Extra keys the reference understands (optional): `dt_fraction` (dt = fraction x critical
step, used when `dt` is absent), `skin` [m], `unsafe_skip_dt_check` (bool, tests only: run
a too-large dt to see it go unstable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from granbench.contract import TANGENTIAL_HISTORIES
from granbench.errors import InputError
from granbench.reference import inputs, particles, timestep
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.simulation import Simulation
from granbench.reference.walls import PlaneWall

CASES = ("impact", "incline", "gas", "column")
REQUIRED = ("natoms", "ke_max", "box_lo", "box_hi", "steps", "check_every", "model",
            "density", "young", "poisson", "damping_ratio", "friction", "wall_young",
            "wall_poisson", "hooke_kn", "hooke_kn_wall", "gravity", "theta_deg")


@dataclass
class Setup:
    sim: Simulation
    steps: int
    dump_every: int
    check_every: int


def get(ctx: dict[str, Any], key: str) -> Any:
    if key not in ctx:
        raise InputError(key, "missing from the deck")
    return ctx[key]


def require(ctx: dict[str, Any], keys: tuple[str, ...]) -> None:
    for key in keys:
        get(ctx, key)


def laws(ctx: dict[str, Any]) -> tuple[ContactLaw, ContactLaw]:
    """Grain-grain and grain-wall laws. Damping is the context's damping_ratio (granbench
    solved it for the no-tension force law the reference integrates)."""
    model = get(ctx, "model")
    if model not in ("hertz", "hooke"):
        raise InputError("model", f"{model!r} is not allowed; allowed: one of hertz, hooke")
    beta = float(get(ctx, "damping_ratio"))
    if not 0.0 <= beta < 1.0:
        raise InputError("damping_ratio", f"{beta!r} is not allowed; allowed: [0, 1)")
    grain = Material(float(ctx["young"]), float(ctx["poisson"]))
    wall = Material(float(ctx["wall_young"]), float(ctx["wall_poisson"]))
    mu = float(ctx["friction"])
    mu_r = float(ctx.get("rolling_friction", 0.0))
    history = ctx.get("tangential_history", "native")
    history = "total" if history == "native" else history  # LIGGGHTS' form
    if history not in TANGENTIAL_HISTORIES:
        raise InputError("tangential_history", f"{history!r} is not allowed; allowed: one of "
                         + ", ".join(TANGENTIAL_HISTORIES))
    pair = ContactLaw.between(model, grain, grain, beta, mu, mu_r, kn=float(ctx["hooke_kn"]),
                              tangential=history)
    plane = ContactLaw.between(model, grain, wall, beta, mu, mu_r,
                               kn=float(ctx["hooke_kn_wall"]), tangential=history)
    return pair, plane


def tilted_gravity(g: float, theta_deg: float) -> np.ndarray:
    th = math.radians(theta_deg)
    return g * np.array([math.sin(th), 0.0, -math.cos(th)])


def choose_dt(ctx: dict[str, Any], p: particles.Particles, pair_law: ContactLaw,
              walls: list[PlaneWall], v_ref: float) -> float:
    """The context's dt, refused (InputError) above the critical step; or dt_fraction."""
    r_min, m_min = float(p.radius.min()), float(p.mass.min())
    pairings = timestep.standard_pairings(pair_law, [w.law for w in walls], r_min, m_min, p.n)
    dt_crit = timestep.critical_time_step(pair_law.model, r_min, float(ctx["density"]),
                                          float(ctx["young"]), float(ctx["poisson"]),
                                          pairings, v_ref)
    if "dt" in ctx:
        dt = float(ctx["dt"])
        if not ctx.get("unsafe_skip_dt_check", False):
            timestep.check_time_step(dt, dt_crit)
        return dt
    return timestep.from_fraction(ctx.get("dt_fraction", 0.1), dt_crit)


def base_wall(law: ContactLaw) -> PlaneWall:
    return PlaneWall(np.zeros(3), np.array([0, 0, 1.0]), law)


def _two_body(ctx: dict[str, Any], case: str, wall_law: ContactLaw
              ) -> tuple[particles.Particles, list[PlaneWall], list[list[int]], float]:
    """impact / incline: particles, walls, rigid bodies and the reference speed."""
    r, rho = float(get(ctx, "radius")), float(ctx["density"])
    rigid: list[list[int]] = []
    walls: list[PlaneWall] = []
    v = None
    if case == "impact":
        geometry = get(ctx, "geometry")
        gap, speed = float(get(ctx, "gap")), float(get(ctx, "speed"))
        if geometry == "pair":
            x = np.array([[-(r + gap / 2), r + gap / 2], [0, 0], [0, 0]], dtype=float)
            v = np.array([[speed, -speed], [0, 0], [0, 0]], dtype=float)
            v_ref = 2 * speed
        elif geometry == "wall":
            vt = float(ctx.get("tangential_speed", 0.0))
            x = np.array([[0.0], [0.0], [r + gap]])
            v = np.array([[vt], [0.0], [-speed]])
            walls.append(base_wall(wall_law))
            v_ref = speed
        else:
            raise InputError("geometry", f"{geometry!r} is not allowed; allowed: one of pair, "
                             "wall")
    else:
        body = get(ctx, "body")
        walls.append(base_wall(wall_law))
        if body == "sphere":
            x = np.array([[0.0], [0.0], [r]])
        elif body == "pair":
            x = np.array([[-r, r], [0.0, 0.0], [r, r]])
            rigid.append([0, 1])
        else:
            raise InputError("body", f"{body!r} is not allowed; allowed: one of sphere, pair")
        v_ref = 0.0
    return particles.spheres(x, r, rho, v=v), walls, rigid, v_ref


def grains_particles(ctx: dict[str, Any], deck_dir: Path) -> tuple[particles.Particles,
                                                                   dict[str, np.ndarray]]:
    """Spheres from the grains table (velocities when the table has vx vy vz)."""
    g = inputs.read_grains(inputs.grains_path(ctx, deck_dir))
    x = np.vstack([g["x"], g["y"], g["z"]])
    v = np.vstack([g["vx"], g["vy"], g["vz"]]) if "vx" in g else None
    p = particles.spheres(x, g["radius"], float(ctx["density"]), v=v)
    p.frozen[:] = g["frozen"]
    return p, g


def build(ctx: dict[str, Any], deck_dir: Path = Path(".")) -> Setup:
    case = ctx.get("case")
    if case not in CASES:
        raise InputError("case", f"{case!r} is not allowed; allowed: one of {', '.join(CASES)}")
    require(ctx, REQUIRED + ("dump_every",))
    pair_law, wall_law = laws(ctx)
    gravity = tilted_gravity(float(ctx["gravity"]), float(ctx["theta_deg"]))
    box_lo, box_hi = list(ctx["box_lo"]), list(ctx["box_hi"])
    periodic = None
    rigid: list[list[int]] = []
    skin = None
    if case in ("impact", "incline"):
        p, walls, rigid, v_ref = _two_body(ctx, case, wall_law)
    elif case == "gas":
        p, _ = grains_particles(ctx, deck_dir)
        lbox = float(get(ctx, "lbox"))
        walls, periodic = [], [True] * 3
        box_lo, box_hi = [0.0] * 3, [lbox] * 3  # the periodic cell itself
        speed = np.sqrt((p.v**2).sum(axis=0))
        v_ref = 2.0 * float(speed.max(initial=0.0))
        # fast grains: a wide skin keeps rebuilds rare; 64 grains make the list cheap
        skin = 0.5 * float(p.radius.min())
    else:  # column
        p, _ = grains_particles(ctx, deck_dir)
        walls, v_ref = [base_wall(wall_law)], 0.0
    if p.n != int(ctx["natoms"]):
        raise InputError("natoms", f"{ctx['natoms']!r} does not match the case ({p.n})")
    dt = choose_dt(ctx, p, pair_law, walls, v_ref)
    if skin is None:
        skin = float(ctx.get("skin", 0.1 * float(p.radius.min())))
    sim = Simulation(p, pair_law, dt, walls=walls, gravity=gravity, box_lo=box_lo,
                     box_hi=box_hi, periodic=periodic, skin=skin, rigid=rigid,
                     ke_max=float(ctx["ke_max"]))
    return Setup(sim, int(ctx["steps"]), int(ctx["dump_every"]), int(ctx["check_every"]))
