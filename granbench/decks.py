"""What a deck is handed: one typed dataclass per case family (SI units). Every context that
reaches an engine is checked against its family here (pipeline.run_case): a key missing, a
key no family defines, or a value of the wrong kind is refused in one line before anything
is rendered. docs/engine-contract.md says what each key means to a deck; this module says
which keys a deck of each case gets and what kind they are.

The families: the analytic cases (impact, incline, gas, column), the 3D packed-bed decks (bed,
tilt, slider, drag) and the 2D layer decks (point_bed, point_load)."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from granbench.errors import InputError


@dataclass(frozen=True, kw_only=True)
class Deck:
    """Every deck: its case, the contract words (granbench.contract), the contact law and
    materials, gravity and the run's control."""

    case: str
    domain: str  # contract word: packed_bed | layer_2d | periodic_cube | free
    plate: bool  # contract word: a rigid slider plate is part of the deck
    writes: list[str]  # contract word: the tables the run leaves
    series_columns: list[str]  # contract word: the series' columns ([] without a series)
    natoms: int
    dt: float  # [s]
    steps: int
    check_every: int  # steps between the deck's stability checks
    ke_max: float  # [J] kinetic energy above which the run is unstable
    box_lo: list[float]  # [m] the check box every centre must stay in
    box_hi: list[float]  # [m]
    seed: int  # engine RNG seed (prime > 10000)
    model: str  # "hertz" | "hooke"
    density: float  # [kg/m3]
    young: float  # [Pa]
    poisson: float
    restitution: float
    damping_ratio: float  # beta giving `restitution` (docs/engine-contract.md)
    friction: float
    rolling_friction: float
    wall_young: float  # [Pa]
    wall_poisson: float
    hooke_kn: float  # [N/m] sphere-sphere
    hooke_kn_wall: float  # [N/m] sphere-wall
    char_velocity: float  # [m/s] LIGGGHTS hooke's characteristic velocity
    gravity: float  # [m/s2] magnitude
    theta_deg: float  # [deg] gravity's tilt
    # tests only: the reference DEM runs a time step above its stability limit
    unsafe_skip_dt_check: bool = field(default=False, metadata={"omit_default": True})

    def as_context(self) -> dict[str, Any]:
        """The keys a template (or the reference DEM) reads."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if not (f.metadata.get("omit_default") and getattr(self, f.name) == f.default)}


@dataclass(frozen=True, kw_only=True)
class Analytic(Deck):
    """The verification cases: bodies of one radius, frames dumped every dump_every steps."""

    radius: float  # [m]
    dump_every: int


@dataclass(frozen=True, kw_only=True)
class Impact(Analytic):
    geometry: str  # "pair" | "wall"
    gap: float  # [m]
    speed: float  # [m/s]
    tangential_speed: float  # [m/s]
    # the Mindlin history: "native" (the engine's own), "total" or "incremental" (an engine
    # refuses one it cannot keep: engines/<name>.toml tangential_history)
    tangential_history: str = field(default="native", metadata={"omit_default": True})


@dataclass(frozen=True, kw_only=True)
class Incline(Analytic):
    body: str  # "sphere" | "pair"


@dataclass(frozen=True, kw_only=True)
class Gas(Analytic):
    grains_file: str
    lbox: float  # [m] periodic cube edge


@dataclass(frozen=True, kw_only=True)
class Column(Analytic):
    grains_file: str


@dataclass(frozen=True, kw_only=True)
class Grains(Deck):
    """A deck of many grains read from grains_file in a box lx x ly x lz [m]."""

    grains_file: str
    lateral: str  # "periodic" | "walls"
    lx: float  # [m]
    ly: float  # [m]
    lz: float  # [m]
    skin: float  # [m] neighbour-list skin


@dataclass(frozen=True, kw_only=True)
class Bed(Grains):
    ke_settled: float  # [J] settled below this total KE (after min_steps)
    min_steps: int


@dataclass(frozen=True, kw_only=True)
class Tilt(Grains):
    avalanche_disp: float  # [m]
    rate_deg_s: float  # [deg/s]
    relax_steps: int
    rest_ke_unit: float  # [J]
    sample_every: int
    theta_start_deg: float  # [deg]


@dataclass(frozen=True, kw_only=True)
class Plated(Grains):
    """A bed with the slider plate (read from slider_file) deposited on it."""

    n_grains: int
    n_slider: int
    relax_steps: int
    sample_every: int
    slider_file: str
    slider_friction: float  # plate-grain contact friction
    slider_mass: float  # [kg]
    slider_radius: float  # [m] of the plate's spheres
    slider_x0: float  # [m]
    slider_y0: float  # [m]
    slider_z0: float  # [m]


@dataclass(frozen=True, kw_only=True)
class Slider(Plated):
    bed_fail_disp: float  # [m]
    incline_rest_steps: int
    incline_steps: int
    rest_ke_unit: float  # [J]
    slide_limit: float  # [m]
    stop_distance: float  # [m]
    stop_steps: int
    theta_start_deg: float  # [deg]


@dataclass(frozen=True, kw_only=True)
class Drag(Plated):
    drag_distance: float  # [m]
    drag_steps: int
    drive_speed: float  # [m/s]
    settle_steps: int
    slider_weight: float  # [N]


@dataclass(frozen=True, kw_only=True)
class Layer(Grains):
    """A 2D layer of disks of thickness `thickness` [m] (dimension 2)."""

    dimension: int
    thickness: float  # [m]


@dataclass(frozen=True, kw_only=True)
class LayerBed(Layer):
    ke_settled: float  # [J]
    min_steps: int


@dataclass(frozen=True, kw_only=True)
class LayerLoad(Layer):
    approach_steps: int
    criterion_deg: float  # [deg]
    fit_ids: list[int]
    fit_x0: float  # [m]
    fit_z0: float  # [m]
    force_rate: float  # [N/s] per loaded disk
    ke_relaxed: float  # [J]
    load_ids: list[int]
    relax_check_every: int
    relax_min_steps: int
    relax_steps: int
    sample_every: int
    theta_start_deg: float  # [deg]
    tilt_rate_deg_s: float  # [deg/s]


FAMILIES: dict[str, type[Deck]] = {
    "impact": Impact, "incline": Incline, "gas": Gas, "column": Column, "bed": Bed,
    "tilt": Tilt, "slider": Slider, "drag": Drag, "point_bed": LayerBed,
    "point_load": LayerLoad}


def _kind_ok(value: Any, hint: Any) -> bool:
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint in (str, bool):
        return isinstance(value, hint)
    if typing.get_origin(hint) is list:
        (item,) = typing.get_args(hint)
        return isinstance(value, (list, tuple)) and all(_kind_ok(v, item) for v in value)
    return True


def deck(case: str, context: Mapping[str, Any]) -> Deck:
    """The typed deck of `case` from a context (its `case` key may be left out)."""
    if case not in FAMILIES:
        raise InputError("case", f"{case!r} is no deck; allowed: " + ", ".join(FAMILIES))
    cls = FAMILIES[case]
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {"case": case, **context}
    for key in values:
        if key not in fields:
            raise InputError(f"context.{key}", f"not a key of a {case} deck; allowed: "
                             + ", ".join(sorted(fields)))
    for name, f in fields.items():
        if name not in values and f.default is dataclasses.MISSING:
            raise InputError(f"context.{name}", f"missing from the {case} deck's context")
        if name in values and not _kind_ok(values[name], hints[name]):
            raise InputError(f"context.{name}", f"{values[name]!r} is not a "
                             f"{getattr(hints[name], '__name__', hints[name])}")
    if values["case"] != case:
        raise InputError("context.case", f"{values['case']!r} in a {case} deck")
    return cls(**values)
