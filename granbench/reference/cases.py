"""Simulations for the verification cases from an engine-contract context
(docs/engine-contract.md): `impact` (pair | wall) and `incline` (sphere | pair).

Extra keys the reference understands (optional): `dt_fraction` (dt = fraction x critical
step, used when `dt` is absent), `skin` [m], `unsafe_skip_dt_check` (bool, tests only: run
a too-large dt to see it go unstable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from granbench.errors import InputError
from granbench.reference import particles, timestep
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.simulation import Simulation
from granbench.reference.walls import PlaneWall

CASES = ("impact", "incline")
REQUIRED = ("natoms", "ke_max", "box_lo", "box_hi", "steps", "dump_every", "check_every",
            "model", "radius", "density", "young", "poisson", "restitution", "friction",
            "wall_young", "wall_poisson", "hooke_kn", "hooke_kn_wall", "gravity", "theta_deg")


@dataclass
class Setup:
    sim: Simulation
    steps: int
    dump_every: int
    check_every: int


def _get(ctx: dict[str, Any], key: str) -> Any:
    if key not in ctx:
        raise InputError(key, "missing from the deck")
    return ctx[key]


def laws(ctx: dict[str, Any]) -> tuple[ContactLaw, ContactLaw]:
    model = _get(ctx, "model")
    if model not in ("hertz", "hooke"):
        raise InputError("model", f"{model!r} is not allowed; allowed: one of hertz, hooke")
    grain = Material(float(ctx["young"]), float(ctx["poisson"]))
    wall = Material(float(ctx["wall_young"]), float(ctx["wall_poisson"]))
    e, mu = float(ctx["restitution"]), float(ctx["friction"])
    mu_r = float(ctx.get("rolling_friction", 0.0))
    pair = ContactLaw.between(model, grain, grain, e, mu, mu_r, kn=float(ctx["hooke_kn"]))
    plane = ContactLaw.between(model, grain, wall, e, mu, mu_r, kn=float(ctx["hooke_kn_wall"]))
    return pair, plane


def build(ctx: dict[str, Any]) -> Setup:
    case = ctx.get("case")
    if case not in CASES:
        raise InputError("case", f"{case!r} is not allowed; allowed: one of {', '.join(CASES)}")
    for key in REQUIRED:
        _get(ctx, key)
    r, rho = float(ctx["radius"]), float(ctx["density"])
    pair_law, wall_law = laws(ctx)
    g = float(ctx["gravity"])
    th = math.radians(float(ctx["theta_deg"]))
    gravity = g * np.array([math.sin(th), 0.0, -math.cos(th)])
    rigid: list[list[int]] = []
    walls: list[PlaneWall] = []
    if case == "impact":
        geometry = _get(ctx, "geometry")
        gap, speed = float(_get(ctx, "gap")), float(_get(ctx, "speed"))
        if geometry == "pair":
            x = np.array([[-(r + gap / 2), r + gap / 2], [0, 0], [0, 0]], dtype=float)
            v = np.array([[speed, -speed], [0, 0], [0, 0]], dtype=float)
            v_ref, pairings_n = 2 * speed, 2
        elif geometry == "wall":
            vt = float(ctx.get("tangential_speed", 0.0))
            x = np.array([[0.0], [0.0], [r + gap]])
            v = np.array([[vt], [0.0], [-speed]])
            walls.append(PlaneWall(np.zeros(3), np.array([0, 0, 1.0]), wall_law))
            v_ref, pairings_n = speed, 1
        else:
            raise InputError("geometry", f"{geometry!r} is not allowed; allowed: one of pair, "
                             "wall")
    else:
        body = _get(ctx, "body")
        walls.append(PlaneWall(np.zeros(3), np.array([0, 0, 1.0]), wall_law))
        if body == "sphere":
            x, pairings_n = np.array([[0.0], [0.0], [r]]), 1
        elif body == "pair":
            x, pairings_n = np.array([[-r, r], [0.0, 0.0], [r, r]]), 1
            rigid.append([0, 1])
        else:
            raise InputError("body", f"{body!r} is not allowed; allowed: one of sphere, pair")
        v, v_ref = None, 0.0
    p = particles.spheres(x, r, rho, v=v)
    if p.n != int(ctx["natoms"]):
        raise InputError("natoms", f"{ctx['natoms']!r} does not match the case ({p.n})")
    m = float(p.mass.min())
    pairings = timestep.standard_pairings(pair_law, [w.law for w in walls], r, m, pairings_n)
    dt_crit = timestep.critical_time_step(pair_law.model, r, rho, float(ctx["young"]),
                                          float(ctx["poisson"]), pairings, v_ref)
    if "dt" in ctx:
        dt = float(ctx["dt"])
        if not ctx.get("unsafe_skip_dt_check", False):
            timestep.check_time_step(dt, dt_crit)
    else:
        dt = timestep.from_fraction(ctx.get("dt_fraction", 0.1), dt_crit)
    sim = Simulation(p, pair_law, dt, walls=walls, gravity=gravity, box_lo=ctx["box_lo"],
                     box_hi=ctx["box_hi"], skin=float(ctx.get("skin", 0.1 * r)), rigid=rigid,
                     ke_max=float(ctx["ke_max"]))
    return Setup(sim, int(ctx["steps"]), int(ctx["dump_every"]), int(ctx["check_every"]))
