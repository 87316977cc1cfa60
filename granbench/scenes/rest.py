"""Over-stepped scene runs: refused above the trusted step, and the resting energy they show.

At 3-4x the default time step (timestep_fraction 0.6-0.8) tilt and slider runs used to come
back `ok` with wrong physics. No cheap in-deck quantity separates them from trusted runs
(measured on the small LIGGGHTS scenes, bench/results/stability.json `overstep`,
docs/rest-check.md):
- the max overlap is 0.6-0.9 % of d while the bed rests at every step from 0.2 to 0.8;
- the smallest kinetic energy while the bed rests at theta_start (printed by every tilt and
  slider deck as GRANBENCH_REST_KE, per grain in m g d) is 2e-13 at 0.2 and 1.6e-5 at 0.6 on
  one tilt bed, but on the slider's 0.1 s rest it is 3.1e-8, 7.7e-6 and 5.5e-6 at 0.2 on
  three packings (the bed still creeping) against 1.3e-5 at 0.4 and 5.6e-5 at 0.6.
So run_scene refuses a timestep_fraction above the field's range (0.3, where theta_a and the
restitution are within 1-2 % of dt 0.05: granbench.scenes.grains) instead, with the one-line
InputError the command line already gives (exit 2).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from granbench import contact
from granbench.params import check_field
from granbench.scenes.grains import GRAVITY, GrainParams


def check_timestep(p: Any) -> None:
    """InputError (field, allowed range) when p's timestep_fraction is above its range; the
    CLI and study files check it already, this is the Python API's guard."""
    if dataclasses.is_dataclass(p) and hasattr(p, "timestep_fraction"):
        field = next(f for f in dataclasses.fields(p) if f.name == "timestep_fraction")
        check_field(field, p.timestep_fraction)


def rest_keys(p: GrainParams, n_grains: int) -> dict[str, Any]:
    """The deck key of the resting-energy print: m g d (mean grain) x the grains, in J."""
    m = contact.sphere_mass(p.diameter_m / 2, p.density_kg_m3)
    return {"rest_ke_unit": m * GRAVITY * p.diameter_m * n_grains}
