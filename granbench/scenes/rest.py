"""The resting-energy check every tilt and slider deck applies to its rest at theta_start.

Under constant gravity a bed of dissipative contacts can only lose energy, so while it rests
its kinetic energy (translational + rotational) decays by orders of magnitude. A time step
too large for the rotational (tangential and rolling) contact modes keeps it at a floor
instead: the integration heats the bed, which then creeps, compacts and fails early, while
every overlap stays ordinary. Measured on the small LIGGGHTS tilt and slider beds
(bench/results/stability.json, `overstep`): the smallest KE sampled during the rest, per
grain in m g d, is <= 3.1e-8 at the trusted step (0.2 Rayleigh) and >= 9.4e-6 at 3x (0.6);
the max overlap is 0.6-0.9 % of d at every step, so it separates nothing.
"""

from __future__ import annotations

from typing import Any

from granbench import contact
from granbench.scenes.grains import GRAVITY, GrainParams

# the bound on the rest's smallest KE per grain, in m g d (m: the mean grain's mass): ~16x
# above the largest trusted-step value measured and ~19x below the smallest at 3x
REST_KE_RATIO = 5e-7


def rest_keys(p: GrainParams, n_grains: int) -> dict[str, Any]:
    """The deck keys of the check: bound ratio, its unit (J) and the bound on the total KE."""
    m = contact.sphere_mass(p.diameter_m / 2, p.density_kg_m3)
    unit = m * GRAVITY * p.diameter_m * n_grains
    return {"rest_ke_ratio": REST_KE_RATIO, "rest_ke_unit": unit,
            "rest_ke_max": REST_KE_RATIO * unit}
