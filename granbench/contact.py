"""Analytic contact mechanics: the answers the verification cases are checked against.

All SI. Formulas: Hertz (Johnson 1985), linear spring-dashpot with restitution-derived damping,
and the Rayleigh time step. References: Chung & Ooi 2011 (Granular Matter 13:643); the anchor
values in the project's engine notes.
"""

from __future__ import annotations

import math


def effective_modulus(E1: float, nu1: float, E2: float | None = None, nu2: float | None = None
                      ) -> float:
    """E* [Pa] = 1 / ((1-nu1^2)/E1 + (1-nu2^2)/E2); E2=None means the same material,
    E2=inf a rigid counterface."""
    if E2 is None:
        E2, nu2 = E1, nu1
    inv2 = 0.0 if math.isinf(E2) else (1.0 - nu2**2) / E2
    return 1.0 / ((1.0 - nu1**2) / E1 + inv2)


def effective_shear_modulus(E1: float, nu1: float, E2: float | None = None,
                            nu2: float | None = None) -> float:
    """G* [Pa] = 1 / ((2-nu1)/G1 + (2-nu2)/G2) with G = E / (2 (1+nu)) (Mindlin)."""
    if E2 is None:
        E2, nu2 = E1, nu1
    G1 = E1 / (2 * (1 + nu1))
    inv2 = 0.0 if math.isinf(E2) else (2 - nu2) / (E2 / (2 * (1 + nu2)))
    return 1.0 / ((2 - nu1) / G1 + inv2)


def effective(a: float, b: float | None) -> float:
    """a b / (a + b) for radii or masses; b=None (a wall) gives a."""
    return a if b is None or math.isinf(b) else a * b / (a + b)


def hertz_impact(R_eff: float, m_eff: float, E_eff: float, v: float) -> dict[str, float]:
    """Elastic Hertz impact at relative normal speed v [m/s].

    delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5)      [m]
    F_max     = 4/3 E* sqrt(R*) delta_max^(3/2)           [N]
    t_c       = 2.868 (m*^2 / (R* E*^2 v))^(1/5)          [s]
    """
    delta = (15.0 * m_eff * v**2 / (16.0 * E_eff * math.sqrt(R_eff))) ** 0.4
    force = 4.0 / 3.0 * E_eff * math.sqrt(R_eff) * delta**1.5
    t_c = 2.868265 * (m_eff**2 / (R_eff * E_eff**2 * v)) ** 0.2
    return {"delta_max": delta, "force_max": force, "contact_time": t_c}


def linear_damping_ratio(e: float) -> float:
    """zeta giving a linear spring-dashpot restitution e = exp(-pi zeta / sqrt(1 - zeta^2))."""
    if e >= 1.0:
        return 0.0
    ln = math.log(e)
    return -ln / math.sqrt(math.pi**2 + ln**2)


def linear_contact_time(k: float, m_eff: float, e: float) -> float:
    """t_c [s] = pi / sqrt(k/m* - (gamma/2m*)^2), gamma = 2 zeta sqrt(m* k)."""
    zeta = linear_damping_ratio(e)
    omega0 = math.sqrt(k / m_eff)
    return math.pi / (omega0 * math.sqrt(1.0 - zeta**2))


def rayleigh_time_step(radius: float, density: float, E: float, nu: float) -> float:
    """dt_R [s] = pi r sqrt(rho/G) / (0.1631 nu + 0.8766), G = E/(2(1+nu))."""
    G = E / (2.0 * (1.0 + nu))
    return math.pi * radius * math.sqrt(density / G) / (0.1631 * nu + 0.8766)


def sphere_mass(radius: float, density: float) -> float:
    return 4.0 / 3.0 * math.pi * radius**3 * density


def sphere_inertia(radius: float, density: float) -> float:
    """Moment of inertia [kg m^2] of a solid sphere, 2/5 m r^2."""
    return 0.4 * sphere_mass(radius, density) * radius**2


def oblique_impact_walton(tan_theta_in: float, mu: float, e: float) -> dict[str, float]:
    """Rigid-body answer for a solid sphere hitting a wall, tangential speed Vt, normal speed Vn
    (tan_theta_in = Vt/Vn), Coulomb friction mu, normal restitution e.

    Gross sliding throughout the contact when tan_theta_in >= 3.5 mu (1 + e) (Chung & Ooi test
    4): the tangential impulse is then mu (1 + e) m Vn, so per unit Vn
      vt_out = tan_theta_in - mu (1 + e),   omega R = 2.5 mu (1 + e).
    Below the limit, a rigid sphere leaves rolling: vt_out = omega R = 5/7 tan_theta_in. Elastic
    tangential springs make the real answer oscillate about that line, so only the sliding branch
    has a tight analytic value.
    """
    limit = 3.5 * mu * (1.0 + e)
    if tan_theta_in >= limit:
        vt_out = tan_theta_in - mu * (1.0 + e)
        omega_r = 2.5 * mu * (1.0 + e)
    else:
        vt_out = omega_r = 5.0 / 7.0 * tan_theta_in
    return {"vt_out": vt_out, "omega_r": omega_r, "sliding": tan_theta_in >= limit,
            "limit": limit}
