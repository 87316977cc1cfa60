"""What the scene-level accuracy benchmark sweeps: per scene quantity, the base parameters
(the benchmark's bed or layer and the shipped numerics) and the knobs with their values and the
value taken as the converged reference.

A knob is PAIRED when it only changes the stage after the packing exists (the time step of the
tilt or load run, the tilt rate, the loading rate): every value then runs on the seed's one
packing prepared with the base numerics. Otherwise (Young's modulus, restitution, bed or layer
size) the packing itself changes and is prepared anew with that value.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from granbench.params import validate
from granbench.scenes.drag import DragParams
from granbench.scenes.point_load import PointLoadParams
from granbench.scenes.slider import SliderParams
from granbench.scenes.tilt import TiltParams

TARGET = 0.01  # relative error
COST_TARGET = 1.5  # the shipped default may cost at most this times the cheapest good value
PAPER_DISKS, PAPER_WIDTH_D = 4000, 100.0  # the paper's 2D layer (its aspect is kept)


def layer_width_d(n_disks: float) -> float:
    """Box width [d] that gives n disks the paper's layer aspect (4000 disks, 100 d wide), so
    that the layer-size knob scales depth and width together, towards the paper's layer."""
    return round(PAPER_WIDTH_D * math.sqrt(n_disks / PAPER_DISKS), 1)


@dataclass(frozen=True)
class Knob:
    name: str  # the parameter field varied
    values: tuple[Any, ...]  # cheapest first is not required: the summary sorts by cost
    reference: Any  # converged value (or, for a sensitivity knob, the default itself)
    paired: bool
    coupled: Callable[[Any], dict[str, Any]] | None = None  # other fields that follow it

    def overrides(self, value: Any) -> dict[str, Any]:
        extra = self.coupled(value) if self.coupled else {}
        return {self.name: value, **extra}


@dataclass(frozen=True)
class SceneSpec:
    scene: str  # "tilt" | "point-load" (granbench.scenes.run.run_scene's names)
    quantity: str  # the summary key measured
    base: Any  # validated TiltParams / PointLoadParams
    knobs: tuple[Knob, ...]

    def params(self, seed: int, knob: Knob | None = None, value: Any = None) -> Any:
        """The base parameters on packing `seed`, with knob = value when a knob is given."""
        changes = knob.overrides(value) if knob is not None else {}
        return validate(dataclasses.replace(self.base, seed=seed, **changes))

    def default(self, knob: Knob) -> Any:
        return getattr(self.base, knob.name)

    def bed_size(self) -> dict[str, Any]:
        b = self.base
        if self.scene != "point-load":
            return {"length_d": b.length_d, "width_d": b.width_d, "depth_d": b.depth_d,
                    "diameter_m": b.diameter_m, "n_grains_poured": b.n_grains()}
        return {"n_disks": b.n_disks, "width_d": b.width_d, "diameter_m": b.diameter_m}


def _width(n: Any) -> dict[str, Any]:
    return {"width_d": layer_width_d(n)}


# Full configuration. The tilt bed is small (8 x 6 x 4 d, ~190 grains of 2.2 mm: a run costs
# ~13 s of one core per simulated second) so that 6 seeds of every knob fit in about 45 min.
# Its theta_a scatters over 25-34 deg between packings. The tilt keeps the shipped start at
# 15 deg: starting at 18 deg moved theta_a by -1.7, -2.1 and +0.7 deg on 3 packings.
TILT_BASE = dict(length_d=8.0, width_d=6.0, depth_d=4.0)
# 300 disks at the paper's aspect (27.4 d wide, ~11 d deep); Delta-theta = 10 deg below the
# input theta_a = 26 (theta = 16 deg): the small layer still settles ~1 deg when gravity
# turns, and closer to theta_a it would creep into the load stage.
POINT_BASE = dict(n_disks=300, width_d=layer_width_d(300), delta_theta_deg=10.0)

# the skin changes only the cost (the pair lists are exact at any skin): its reference is the
# default, and a value that moves the quantity shows the runs' own chaos, not an error
SKIN_KNOB = Knob("skin_d", (0.1, 0.25, 0.5, 1.0), 0.25, paired=True)
TILT_KNOBS = (
    Knob("timestep_fraction", (0.3, 0.2, 0.1, 0.05), 0.05, paired=True),
    Knob("rate_deg_s", (40.0, 20.0, 10.0, 5.0), 5.0, paired=True),
    # the start angle is protocol, not numerics, but it moved theta_a by up to 2 deg when
    # probed: the lowest start (furthest from the avalanche) is the reference
    Knob("theta_start_deg", (18.0, 15.0, 10.0), 10.0, paired=True),
    Knob("young_pa", (1e6, 3e6, 1e7, 3e7), 3e7, paired=False),
    Knob("restitution", (0.3, 0.5, 0.7), 0.5, paired=False),  # sensitivity: ref = default
    # sensitivity too: does dropping the rolling-resistance model change theta_a?
    Knob("rolling_friction", (0.0, 0.05, 0.1), 0.1, paired=False),
    Knob("depth_d", (3.0, 4.0, 6.0), 6.0, paired=False),
    Knob("width_d", (4.0, 6.0, 9.0), 9.0, paired=False),
    SKIN_KNOB,
)
POINT_KNOBS = (
    Knob("timestep_fraction", (0.3, 0.2, 0.1, 0.05), 0.05, paired=True),
    Knob("p_star_rate", (80.0, 40.0, 20.0, 10.0), 10.0, paired=True),
    Knob("n_disks", (150, 300, 600), 600, paired=False, coupled=_width),
    SKIN_KNOB,
)

# Drag mu and the slider's travel: the small beds of the scene tests (6 mm grains, 8 x 6 x 3 d
# and 12 x 8 x 3 d, Sigma* = 9, E = 5e6 Pa). The drag is fast (0.2 sqrt(g d), the
# plate travels 3.5 d); the slider sits 3 deg below an input theta_a of 30 deg, where on these
# beds it stops after a few d on some packings and slides past l* = 10 d on others, so its
# travel (capped at l*) has a large spread between packings.
DRAG_BASE = dict(length_d=8.0, width_d=6.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6,
                 sigma_star=9.0, p_star=0.6, speed_sqrt_gd=0.2, transient_d=0.5, measure_d=3.0,
                 max_time_s=1.5, n_windows=3, lap_ok=True)
SLIDER_BASE = dict(length_d=12.0, width_d=8.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6,
                   sigma_star=9.0, max_time_s=0.5, theta_a_deg=30.0, shallow_ok=True,
                   l_star=6.0)
DT_KNOB = Knob("timestep_fraction", (0.3, 0.2, 0.1, 0.05), 0.05, paired=True)
# the bed knobs (new packing per value) of both: stiffness up to 2e7 Pa (the overlap rule's
# side), restitution as sensitivity, a deeper bed
BED_KNOBS = (Knob("young_pa", (2e6, 5e6, 2e7), 2e7, paired=False),
             Knob("restitution", (0.3, 0.5, 0.7), 0.5, paired=False),
             Knob("depth_d", (3.0, 4.5, 6.0), 6.0, paired=False))
# and a wider bed (the plate's side is 3 d: the narrowest box is twice that)
DRAG_KNOBS = (DT_KNOB, Knob("speed_sqrt_gd", (0.4, 0.2, 0.1), 0.1, paired=True), *BED_KNOBS,
              Knob("width_d", (6.0, 9.0, 12.0), 12.0, paired=False), SKIN_KNOB)
# the slider's travel had not converged at 0.05 on 2 of 4 packings: one step finer
SLIDER_KNOBS = (Knob("timestep_fraction", (0.3, 0.2, 0.1, 0.05, 0.025), 0.025, paired=True),
                *BED_KNOBS, Knob("width_d", (8.0, 12.0, 16.0), 16.0, paired=False), SKIN_KNOB)

# Quick configuration (the test): tiny beds of soft 6 mm grains (theta_a ~40 deg on 65
# grains, hence the high give-up angle), a later start and a faster tilt, coarse steps, two
# values of one paired knob per quantity (its default and the reference), 2 seeds.
QUICK_TILT_BASE = dict(length_d=6.0, width_d=4.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6,
                       theta_start_deg=20.0, rate_deg_s=20.0, theta_max_deg=60.0,
                       timestep_fraction=0.2)
QUICK_POINT_BASE = dict(n_disks=120, width_d=12.0, delta_theta_deg=10.0, relax_s=0.05,
                        timestep_fraction=0.2, p_star_rate=50.0)
QUICK_TILT_KNOBS = (Knob("timestep_fraction", (0.2, 0.1), 0.1, paired=True),)
QUICK_POINT_KNOBS = (Knob("p_star_rate", (50.0, 25.0), 25.0, paired=True),)

FULL_SEEDS, QUICK_SEEDS = 6, 2


def specs(size: str, scenes: list[str]) -> list[SceneSpec]:
    """The scene specs of a configuration ("full" | "quick"), for scenes in `scenes`."""
    quick = size == "quick"
    out = []
    if "tilt" in scenes:
        base = validate(TiltParams(**(QUICK_TILT_BASE if quick else TILT_BASE)))
        out.append(SceneSpec("tilt", "theta_a_deg", base,
                             QUICK_TILT_KNOBS if quick else TILT_KNOBS))
    if "point-load" in scenes:
        base = validate(PointLoadParams(**(QUICK_POINT_BASE if quick else POINT_BASE)))
        out.append(SceneSpec("point-load", "p_star", base,
                             QUICK_POINT_KNOBS if quick else POINT_KNOBS))
    if "drag" in scenes and not quick:
        out.append(SceneSpec("drag", "mu", validate(DragParams(**DRAG_BASE)), DRAG_KNOBS))
    if "slider" in scenes and not quick:
        out.append(SceneSpec("slider", "distance_d", validate(SliderParams(**SLIDER_BASE)),
                             SLIDER_KNOBS))
    for spec in out:  # the shipped default must be one of the swept values
        for knob in spec.knobs:
            if spec.default(knob) not in knob.values or knob.reference not in knob.values:
                raise ValueError(f"{spec.scene} {knob.name}: default {spec.default(knob)} "
                                 f"and reference {knob.reference} must be among {knob.values}")
    return out
