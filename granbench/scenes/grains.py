"""Grain material and numerics shared by every scene (SI)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from granbench import contact
from granbench.params import param

GRAVITY = 9.81


def engine_seed(seed: int) -> int:
    """The seed-th prime above 10000: LIGGGHTS accepts only primes > 10000 as seeds, users
    count packings 0, 1, 2, ..."""
    n, found = 10001, -1
    while True:
        if all(n % k for k in range(2, int(math.isqrt(n)) + 1)):
            found += 1
            if found == seed:
                return n
        n += 2


@dataclass(frozen=True)
class GrainParams:
    """Glass beads and the contact numerics used with them."""

    diameter_m: float = param(2.2e-3, "mean grain diameter d", unit="m", lo=1e-5, hi=0.1)
    polydispersity: float = param(1.2, "r_max / r_min (uniform in radius)", lo=1.0, hi=3.0)
    density_kg_m3: float = param(2500.0, "grain density rho", unit="kg/m3", lo=1.0, hi=1e5)
    young_pa: float = param(1e7, "Young's modulus E (softened glass)", unit="Pa", lo=1e4,
                            hi=1e12)
    poisson: float = param(0.25, "Poisson ratio nu", lo=0.0, hi=0.5, hi_open=True)
    restitution: float = param(0.5, "normal restitution e", lo=0.0, hi=1.0, lo_open=True)
    friction: float = param(0.5, "grain-grain and grain-wall sliding friction mu", lo=0.0,
                            hi=10.0)
    rolling_friction: float = param(0.1, "rolling friction mu_r (0 = off)", lo=0.0, hi=10.0)
    model: str = param("hertz", "normal contact law", choices=("hertz", "hooke"))
    # 0.2: theta_a on YADE and on LIGGGHTS at 20 deg/s is within 1-2 % of dt 0.05 up to 0.3
    # (granbench bench accuracy --scene tilt), and contacts keep their restitution within 1 %
    # (t_c/20 for impacts at sqrt(g d) on the default beads); 0.3 is the trusted limit
    timestep_fraction: float = param(0.2, "dt / Rayleigh time step of the smallest grain",
                                     lo=1e-4, hi=0.3)
    # 0.25: LIGGGHTS' cost is flat from 0.1 to 0.5 d and 1.33x at 1 d (bench.skips_bench);
    # the pair lists are exact at any skin, only the cost changes
    skin_d: float = param(0.25, "neighbour-list skin: pairs closer than contact + skin are "
                          "listed, the list is rebuilt when a grain has moved skin/2 (LIGGGHTS "
                          "neighbor, YADE verletDist = skin/2 per bound, the reference's list)",
                          unit="d", lo=0.02, hi=2.0)
    seed: int = param(0, "packing number (0, 1, 2, ...)", lo=0, hi=100000)

    @property
    def r_min(self) -> float:
        """Radii uniform in [r_min, r_max] with mean d/2 and r_max/r_min = polydispersity."""
        return self.diameter_m / (1.0 + self.polydispersity)

    @property
    def r_max(self) -> float:
        return self.r_min * self.polydispersity

    @property
    def dt(self) -> float:
        return self.timestep_fraction * contact.rayleigh_time_step(
            self.r_min, self.density_kg_m3, self.young_pa, self.poisson)

    def material_context(self) -> dict:
        """The engine-contract material keys (docs/engine-contract.md)."""
        m = contact.sphere_mass(self.diameter_m / 2, self.density_kg_m3)
        e_eff = contact.effective_modulus(self.young_pa, self.poisson)
        v_char = math.sqrt(GRAVITY * self.diameter_m)  # grain speeds in slow granular flow
        r_eff = self.diameter_m / 4
        kn = 16.0 / 15.0 * math.sqrt(r_eff) * e_eff * (
            15.0 * (m / 2) * v_char**2 / (16.0 * math.sqrt(r_eff) * e_eff)) ** 0.2
        return {
            "model": self.model, "density": self.density_kg_m3, "young": self.young_pa,
            "poisson": self.poisson, "restitution": self.restitution, "friction": self.friction,
            "damping_ratio": contact.damping_ratio(self.model, self.restitution),
            "rolling_friction": self.rolling_friction, "wall_young": self.young_pa,
            "wall_poisson": self.poisson, "hooke_kn": kn, "hooke_kn_wall": 2 * kn,
            "char_velocity": v_char, "gravity": GRAVITY, "dt": self.dt,
            "skin": self.skin_d * self.diameter_m,
            "seed": engine_seed(self.seed),
        }
