"""The critical time step, and the refusal of a step above it before anything runs.

  hertz: dt_crit = min(dt_Rayleigh(r_min), t_c,Hertz(v_ref) / 5)
         dt_R = pi r sqrt(rho/G) / (0.1631 nu + 0.8766), G = E / (2 (1 + nu));
         t_c = 2.868 (m*^2 / (R* E*^2 v_ref))^(1/5) for the stiffest, lightest pairing
         (particle-particle and each wall); v_ref = the largest relative speed the setup
         expects (0 = gravity-driven: the Rayleigh step alone).
  hooke: dt_crit = t_c,lin / 5, t_c,lin = pi / (omega0 sqrt(1 - beta^2)), omega0 =
         sqrt(k/m*), for the stiffest, lightest pairing (the no-tension contact is shorter
         still, so this is the safe side). Velocity Verlet on a linear spring is stable up
         to 2/omega (= 0.64 t_c); 5 steps per contact keeps a margin of 3.
A run uses dt = fraction * dt_crit (fraction in (0, 1]) or an explicit dt <= dt_crit.
"""

from __future__ import annotations

import math

from granbench import contact
from granbench.errors import InputError
from granbench.reference.contacts import ContactLaw

STEPS_PER_CONTACT = 5.0


def critical_time_step(model: str, r_min: float, density: float, young: float, poisson: float,
                       pairings: list[tuple[ContactLaw, float, float]], v_ref: float = 0.0
                       ) -> float:
    """The largest allowed dt [s] (see module doc). `pairings`: (law, R*, m*) of the
    lightest, stiffest contact of each kind in use (particle-particle, each wall)."""
    limits = []
    if model == "hertz":
        limits.append(contact.rayleigh_time_step(r_min, density, young, poisson))
        if v_ref > 0.0:
            for law, r_eff, m_eff in pairings:
                t_c = contact.hertz_impact(r_eff, m_eff, law.e_star, v_ref)["contact_time"]
                limits.append(t_c / STEPS_PER_CONTACT)
    else:
        for law, _r_eff, m_eff in pairings:
            omega0 = math.sqrt(law.kn / m_eff)
            t_c = math.pi / (omega0 * math.sqrt(1.0 - law.damping**2))
            limits.append(t_c / STEPS_PER_CONTACT)
    return min(limits) if limits else math.inf


def standard_pairings(pair_law: ContactLaw, wall_laws: list[ContactLaw], r_min: float,
                      m_min: float, n: int) -> list[tuple[ContactLaw, float, float]]:
    """Particle-particle (R*=r/2, m*=m/2, when there are 2+ particles) and walls (r, m)."""
    out = [(pair_law, r_min / 2, m_min / 2)] if n > 1 else []
    return out + [(law, r_min, m_min) for law in wall_laws]


def check_time_step(dt: float, dt_crit: float, field: str = "dt") -> float:
    """dt itself, or InputError (one line naming the field and the allowed range)."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0.0 < dt <= dt_crit):
        raise InputError(field, f"{dt!r} s is not allowed; allowed: a number in "
                         f"(0, {dt_crit:.6g}] s (the critical time step)")
    return float(dt)


def from_fraction(fraction: float, dt_crit: float, field: str = "dt_fraction") -> float:
    if not (isinstance(fraction, (int, float)) and 0.0 < fraction <= 1.0):
        raise InputError(field, f"{fraction!r} is not allowed; allowed: a number in (0, 1] "
                         f"(dt / critical time step {dt_crit:.6g} s)")
    return fraction * dt_crit
