"""The two verification scenes and their parameters.

`impact`: two equal spheres head-on, or one sphere onto a plane wall (normal or oblique).
`incline`: a sphere or a rigid pair of spheres resting on a plane under tilted gravity.

Parameters are SI dataclasses validated by granbench.params; `context()` derives everything a
deck needs (time step, step counts, stiffnesses, stability bounds) so every engine receives the
same numbers (docs/engine-contract.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from granbench import contact, contract
from granbench.errors import InputError
from granbench.params import param

SEED = 10007  # LIGGGHTS wants primes > 10000; the cases are deterministic anyway
GRAVITY = 9.81


@dataclass(frozen=True)
class ImpactParams:
    """A sphere pair or sphere-wall impact (gravity off)."""

    geometry: str = param("pair", "two spheres head-on, or one sphere onto the z=0 plane",
                          choices=("pair", "wall"))
    model: str = param("hertz", "normal contact law", choices=("hertz", "hooke"))
    radius_m: float = param(0.01, "sphere radius R", unit="m", lo=1e-6, hi=10.0)
    young_pa: float = param(4.8e10, "Young's modulus E", unit="Pa", lo=1e3, hi=1e13)
    poisson: float = param(0.2, "Poisson ratio nu", lo=0.0, hi=0.5, hi_open=True)
    density_kg_m3: float = param(2800.0, "density rho", unit="kg/m3", lo=1.0, hi=1e5)
    restitution: float = param(1.0, "normal restitution e", lo=0.0, hi=1.0, lo_open=True)
    friction: float = param(0.0, "sliding friction mu", lo=0.0, hi=10.0)
    speed_m_s: float = param(10.0, "normal approach speed of each body", unit="m/s",
                             lo=1e-4, hi=1e3)
    tangential_speed_m_s: float = param(0.0, "tangential speed (wall only)", unit="m/s",
                                        lo=0.0, hi=1e4)
    wall_stiffness_ratio: float = param(1000.0, "wall E / sphere E (large = rigid plane)",
                                        lo=0.01, hi=1e6)
    timestep_fraction: float = param(0.005, "dt / contact time; the contact must be resolved "
                                     "by 10 steps at least", lo=1e-5, hi=0.1)
    char_velocity_m_s: float = param(0.0, "hooke: speed at which kn matches Hertz (0 = the "
                                     "impact speed)", unit="m/s", lo=0.0, hi=1e3)
    tangential_history: str = param("native", "Mindlin no-slip history: the engine's own, a "
                                    "displacement times the current kt (total: LIGGGHTS, "
                                    "LAMMPS) or the elastic force grown increment by "
                                    "increment (incremental: YADE)",
                                    choices=("native", "total", "incremental"))

    def check(self) -> None:
        if self.geometry == "pair" and self.tangential_speed_m_s > 0:
            raise InputError("tangential_speed_m_s", "allowed only with geometry=wall")


@dataclass(frozen=True)
class InclineParams:
    """A sphere or a rigid sphere pair released at rest on the z=0 plane, gravity tilted."""

    body: str = param("sphere", "free sphere, or two touching spheres as one rigid body",
                      choices=("sphere", "pair"))
    model: str = param("hertz", "normal contact law", choices=("hertz", "hooke"))
    theta_deg: float = param(10.0, "plane inclination theta", unit="deg", lo=0.0, hi=80.0)
    radius_m: float = param(1e-3, "sphere radius R", unit="m", lo=1e-5, hi=1.0)
    young_pa: float = param(5e7, "Young's modulus E", unit="Pa", lo=1e3, hi=1e13)
    poisson: float = param(0.25, "Poisson ratio nu", lo=0.0, hi=0.5, hi_open=True)
    density_kg_m3: float = param(2500.0, "density rho", unit="kg/m3", lo=1.0, hi=1e5)
    restitution: float = param(0.5, "normal restitution e", lo=0.0, hi=1.0, lo_open=True)
    friction: float = param(0.3, "sphere-plane sliding friction mu", lo=0.0, hi=10.0)
    rolling_friction: float = param(0.0, "rolling friction mu_r (0 = off)", lo=0.0, hi=10.0)
    duration_s: float = param(0.1, "simulated time", unit="s", lo=1e-3, hi=10.0)
    timestep_fraction: float = param(0.1, "dt / Rayleigh time step", lo=1e-4, hi=0.5)


def _hooke_kn(r_eff: float, m_eff: float, e_eff: float, v_char: float) -> float:
    """LIGGGHTS' hooke stiffness: the Hertz stiffness at characteristic speed v_char,
    kn = 16/15 sqrt(R*) E* (15 m* v^2 / (16 sqrt(R*) E*))^(1/5); passed to every engine."""
    return 16.0 / 15.0 * math.sqrt(r_eff) * e_eff * (
        15.0 * m_eff * v_char**2 / (16.0 * math.sqrt(r_eff) * e_eff)) ** 0.2


def impact_effective(p: ImpactParams) -> dict[str, float]:
    """R*, m*, E* and the relative normal speed of the impact."""
    m = contact.sphere_mass(p.radius_m, p.density_kg_m3)
    if p.geometry == "pair":
        return {"r_eff": p.radius_m / 2, "m_eff": m / 2, "v_rel": 2 * p.speed_m_s,
                "e_eff": contact.effective_modulus(p.young_pa, p.poisson), "mass": m}
    e_wall = p.young_pa * p.wall_stiffness_ratio
    return {"r_eff": p.radius_m, "m_eff": m, "v_rel": p.speed_m_s, "mass": m,
            "e_eff": contact.effective_modulus(p.young_pa, p.poisson, e_wall, p.poisson)}


def impact_expected(p: ImpactParams) -> dict[str, float]:
    """Analytic contact quantities for this impact (elastic Hertz, or damped linear)."""
    eff = impact_effective(p)
    if p.model == "hertz":
        return contact.hertz_impact(eff["r_eff"], eff["m_eff"], eff["e_eff"], eff["v_rel"])
    k = _kn_for(p, eff)
    w0 = math.sqrt(k / eff["m_eff"])
    return {"contact_time": contact.linear_no_tension(p.restitution)["contact_time_w0"] / w0}


def _kn_for(p: ImpactParams, eff: dict[str, float]) -> float:
    v_char = p.char_velocity_m_s or eff["v_rel"]
    return _hooke_kn(eff["r_eff"], eff["m_eff"], eff["e_eff"], v_char)


def impact_context(p: ImpactParams) -> dict[str, Any]:
    eff = impact_effective(p)
    m, r = eff["mass"], p.radius_m
    t_c = contact.hertz_impact(eff["r_eff"], eff["m_eff"], eff["e_eff"], eff["v_rel"])[
        "contact_time"]
    if p.model == "hooke":
        t_c = max(t_c, impact_expected(p)["contact_time"])
    dt = p.timestep_fraction * t_c
    gap = 0.1 * eff["v_rel"] * t_c  # reached in a tenth of a contact time
    t_end = gap / eff["v_rel"] + 3.0 * t_c
    steps = int(math.ceil(t_end / dt))
    v_char = p.char_velocity_m_s or eff["v_rel"]
    # kn for the other geometry too, so a template never computes stiffness itself
    pair_eff = contact.effective_modulus(p.young_pa, p.poisson)
    wall_eff = contact.effective_modulus(p.young_pa, p.poisson,
                                         p.young_pa * p.wall_stiffness_ratio, p.poisson)
    n = 2 if p.geometry == "pair" else 1
    ke0 = 0.5 * m * (p.speed_m_s**2 + p.tangential_speed_m_s**2) * n
    span = 10 * r + (p.speed_m_s + p.tangential_speed_m_s) * t_end * 2
    ctx = {
        "case": "impact", **contract.words("free", ("particles",)), "geometry": p.geometry,
        "model": p.model, "natoms": n,
        "radius": r, "density": p.density_kg_m3, "young": p.young_pa, "poisson": p.poisson,
        "restitution": p.restitution, "friction": p.friction, "rolling_friction": 0.0,
        "damping_ratio": contact.damping_ratio(p.model, p.restitution),
        "wall_young": p.young_pa * p.wall_stiffness_ratio, "wall_poisson": p.poisson,
        "hooke_kn": _hooke_kn(r / 2, m / 2, pair_eff, v_char),
        "hooke_kn_wall": _hooke_kn(r, m, wall_eff, v_char),
        "char_velocity": v_char, "gravity": 0.0, "theta_deg": 0.0,
        "speed": p.speed_m_s, "tangential_speed": p.tangential_speed_m_s, "gap": gap,
        "dt": dt, "steps": steps, "dump_every": 1, "check_every": max(1, steps // 20),
        # a rebound can never gain energy: 10 % slack covers the elastic energy stored mid-step
        "ke_max": 1.1 * ke0 + 1e-300,
        "box_lo": [-span, -span, -r if p.geometry == "wall" else -span],
        "box_hi": [span, span, span],
        "seed": SEED,
    }
    if p.tangential_history != "native":  # only then: the engine's own needs no key
        ctx["tangential_history"] = p.tangential_history
    return ctx


def incline_context(p: InclineParams) -> dict[str, Any]:
    r, rho = p.radius_m, p.density_kg_m3
    m = contact.sphere_mass(r, rho)
    dt = p.timestep_fraction * contact.rayleigh_time_step(r, rho, p.young_pa, p.poisson)
    steps = int(math.ceil(p.duration_s / dt))
    n = 2 if p.body == "pair" else 1
    wall_young = p.young_pa  # same material: the plane is made of the grains' glass
    v_char = 1.0  # hooke: Hertz-equivalent stiffness at 1 m/s
    pair_eff = contact.effective_modulus(p.young_pa, p.poisson)
    wall_eff = contact.effective_modulus(p.young_pa, p.poisson, wall_young, p.poisson)
    run = 0.5 * GRAVITY * p.duration_s**2 + 10 * r
    v_max = GRAVITY * p.duration_s
    return {
        "case": "incline", **contract.words("free", ("particles",)), "body": p.body,
        "model": p.model, "natoms": n,
        "radius": r, "density": rho, "young": p.young_pa, "poisson": p.poisson,
        "restitution": p.restitution, "friction": p.friction,
        "damping_ratio": contact.damping_ratio(p.model, p.restitution),
        "rolling_friction": p.rolling_friction, "wall_young": wall_young,
        "wall_poisson": p.poisson,
        "hooke_kn": _hooke_kn(r / 2, m / 2, pair_eff, v_char),
        "hooke_kn_wall": _hooke_kn(r, m, wall_eff, v_char),
        "char_velocity": v_char, "gravity": GRAVITY, "theta_deg": p.theta_deg,
        "dt": dt, "steps": steps, "dump_every": max(1, steps // 400),
        "check_every": max(1, steps // 20),
        # free fall for the whole run bounds the kinetic energy (translation + spin)
        "ke_max": 2.0 * n * m * v_max**2 + 1e-300,
        "box_lo": [-run, -10 * r - run, -r], "box_hi": [run, 10 * r + run, 10 * r + run],
        "seed": SEED,
    }
