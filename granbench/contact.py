"""Analytic contact mechanics: the answers the verification cases are checked against.

All SI. Formulas: Hertz (Johnson 1985), linear spring-dashpot with restitution-derived damping,
and the Rayleigh time step. References: Chung & Ooi 2011 (Granular Matter 13:643); the anchor
values in the project's engine notes.
"""

from __future__ import annotations

import functools
import math

import numpy as np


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


# --- restitution of damped contacts -------------------------------------------------------
# Engines differ in how restitution becomes damping and in whether the normal force may turn
# attractive at the end of a contact ("tension"). granbench defines e as the measured ratio of
# rebound to impact normal speed of a contact whose force never pulls (no tension), and hands
# every engine the damping that gives exactly that e under its own force law.


def linear_no_tension(e: float) -> dict[str, float]:
    """Damping ratio zeta giving restitution e for a linear spring-dashpot whose force is
    clamped at zero, and the contact time (overlap > 0) in units of 1/omega0.

    With delta = (v0/wd) exp(-zeta w0 t) sin(wd t), the force k delta + gamma delta' vanishes
    at tan(wd t_f) = -2 zeta sqrt(1-zeta^2) / (1 - 2 zeta^2); the bodies then leave with
    speed |delta'(t_f)| and the overlap closes after a further delta(t_f)/|delta'(t_f)|.
    """
    if e >= 1.0:
        return {"zeta": 0.0, "contact_time_w0": math.pi}

    def rebound(zeta: float) -> tuple[float, float]:
        s = math.sqrt(1.0 - zeta**2)
        # first zero of the force after the overlap peaked (wd t_f in (0, pi))
        phase = math.atan2(2.0 * zeta * s, -(1.0 - 2.0 * zeta**2))
        t_f = phase / s
        decay = math.exp(-zeta * t_f)
        delta = decay * math.sin(phase) / s
        speed = decay * (math.cos(phase) - zeta * math.sin(phase) / s)
        return -speed, t_f + delta / max(-speed, 1e-300)

    lo, hi = 0.0, 1.0 - 1e-9  # underdamped only: e >= 0.1353 (zeta -> 1)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if rebound(mid)[0] > e:
            lo = mid
        else:
            hi = mid
    zeta = 0.5 * (lo + hi)
    e_reached, t_c = rebound(zeta)
    if abs(e_reached - e) > 1e-9:
        raise ValueError(f"restitution {e} is below what a no-tension linear contact can give")
    return {"zeta": zeta, "contact_time_w0": t_c}


def linear_restitution_with_tension(zeta: float) -> float:
    """e of a linear spring-dashpot whose force may pull at the end: exp(-pi zeta/sqrt(1-z^2))."""
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))


def hertz_restitution(beta: float, tension: bool = False, steps: int = 4000) -> float:
    """Restitution of a Hertz contact with LIGGGHTS-style damping
    F = kn delta + gamma_n delta',  kn = 4/3 E* sqrt(R* delta),
    gamma_n = 2 sqrt(5/6) beta sqrt(Sn m*),  Sn = 2 E* sqrt(R* delta),
    which in units of the impact scales is x'' = -x^1.5 - sqrt(5) beta x^0.25 x' (the result
    does not depend on speed, size or stiffness). RK4 until the overlap closes, or until the
    force vanishes when tension is not allowed (the bodies then fly apart at that speed).
    """
    if beta <= 0:
        return 1.0
    c = math.sqrt(5.0) * beta

    def acc(x: float, v: float) -> float:
        xp = max(x, 0.0)
        return -(xp**1.5) - c * xp**0.25 * v

    h = 4.0 / steps
    x, v = 0.0, 1.0
    for _ in range(20 * steps):
        k1x, k1v = v, acc(x, v)
        k2x, k2v = v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v)
        x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if x <= 0.0 or (not tension and v < 0 and acc(x, v) >= 0.0):
            return -v
    return 0.0  # still stuck together after 80 time units: no rebound


@functools.lru_cache(maxsize=256)
def hertz_beta_for(e: float, tension: bool = False) -> float:
    """The damping beta (as in hertz_restitution) that gives restitution e."""
    if e >= 1.0:
        return 0.0
    lo, hi = 0.0, 1.0
    while hertz_restitution(hi, tension) > e:
        hi *= 2.0
        if hi > 1e3:
            raise ValueError(f"restitution {e} is out of reach of damped Hertz contacts")
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        if hertz_restitution(mid, tension) > e:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def damping_ratio(model: str, e: float) -> float:
    """The normal damping ratio beta that gives restitution e with no tension, in LIGGGHTS'
    convention: gamma_n = 2 beta sqrt(m* kn) (hooke), 2 sqrt(5/6) beta sqrt(Sn m*) (hertz).
    Engines receive this number; each adapter maps it to its own keyword."""
    if model == "hooke":
        return linear_no_tension(e)["zeta"]
    return hertz_beta_for(round(e, 12), False)


def restitution_keyword_for(beta: float) -> float:
    """The coefficientRestitution from which LIGGGHTS derives beta (it inverts
    beta = -ln e / sqrt(ln^2 e + pi^2))."""
    return 1.0 if beta <= 0 else linear_restitution_with_tension(beta)


def rocking_period(radius: float, density: float, E: float, nu: float, beta: float,
                   theta_deg: float, gravity: float = 9.81) -> float:
    """Period [s] of the slow rocking mode of a Hertz-Mindlin sphere held on a plane of its
    own material tilted by theta (tan theta below the rolling friction), with LIGGGHTS' epsd2
    rolling spring k_r = k_t R^2 against the wall and its tangential dashpot
    gamma_t = 2 sqrt(5/6) beta sqrt(k_t m).

    Two degrees of freedom, the centre's x and the rotation phi (u = R phi): the tangential
    spring stretches by x - u, the rolling spring turns by phi; k_t = 8 G* sqrt(R delta) at the
    static overlap under m g cos theta. The slow mode of M q'' + C q' + K q = 0 (damped; its
    frequency is the imaginary part of the state matrix's eigenvalue) depends on k_r: without
    the rolling spring its frequency is zero."""
    m = sphere_mass(radius, density)
    e_eff = effective_modulus(E, nu, E, nu)
    g_eff = effective_shear_modulus(E, nu, E, nu)
    weight = m * gravity * math.cos(math.radians(theta_deg))
    delta = (3.0 * weight / (4.0 * e_eff * math.sqrt(radius))) ** (2.0 / 3.0)
    kt = 8.0 * g_eff * math.sqrt(radius * delta)
    ct = 2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(kt * m)
    mass = np.diag([m, 0.4 * m])  # coordinates (x, u = R phi): I / R^2 = 2/5 m
    stretch = np.array([[1.0, -1.0], [-1.0, 1.0]])
    k = kt * stretch + np.diag([0.0, kt])  # + the rolling spring k_r phi^2 = k_t u^2
    c = ct * stretch
    minv = np.linalg.inv(mass)
    state = np.block([[np.zeros((2, 2)), np.eye(2)], [-minv @ k, -minv @ c]])
    omega = np.abs(np.linalg.eigvals(state).imag)
    slow = float(np.min(omega[omega > 0.0]))
    return 2.0 * math.pi / slow
