"""Materials and contact models: one physical meaning, mapped to each engine's keywords.

The mapping (documented in README "Same parameters, same physics"):

| physical parameter        | LIGGGHTS                              | YADE                                   |
|---------------------------|---------------------------------------|----------------------------------------|
| Young's modulus E [Pa]    | youngsModulus peratomtype             | FrictMat young                         |
| Poisson ratio nu          | poissonsRatio peratomtype             | FrictMat poisson                       |
| restitution e             | coefficientRestitution peratomtypepair| MindlinPhys en / CundallStrack betan   |
| sliding friction mu       | coefficientFriction peratomtypepair   | FrictMat frictionAngle = atan(mu)      |
| rolling friction mu_r     | coefficientRollingFriction (epsd2)    | CohFrictMat etaRoll (momentRotationLaw)|
| density rho [kg/m3]       | create_atoms/insert density           | FrictMat density                       |

Each engine adapter converts from these dataclasses; nothing else picks keywords.
"""

from __future__ import annotations

from dataclasses import dataclass

from granbench.params import param

CONTACT_MODELS = ("hertz", "hooke")


@dataclass(frozen=True)
class Material:
    """An elastic-frictional grain or wall material (SI)."""

    young_pa: float = param(5.0e7, "Young's modulus E", unit="Pa", lo=1e3, hi=1e13)
    poisson: float = param(0.25, "Poisson ratio nu", lo=0.0, hi=0.5, hi_open=True)
    density_kg_m3: float = param(2500.0, "density rho", unit="kg/m3", lo=1.0, hi=1e5,
                                 lo_open=True)
    restitution: float = param(0.9, "normal coefficient of restitution e", lo=0.0, hi=1.0,
                               lo_open=True)
    friction: float = param(0.5, "sliding (Coulomb) friction mu", lo=0.0, hi=10.0)
    rolling_friction: float = param(0.0, "rolling friction mu_r (0 = off)", lo=0.0, hi=10.0)
