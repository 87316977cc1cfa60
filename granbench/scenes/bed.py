"""Scene `bed`: pour polydisperse beads into a box, let them settle, level, measure.

Pouring is the fall of a loose lattice cloud (packing.loose_cloud, the same for every engine)
under gravity onto the z = 0 base; the engine stops when the kinetic energy per grain falls
below `settle_ke_ratio` m g d. granbench then levels the bed at `depth_d` d, freezes the base
layer when base = rough, and measures the packing fraction in the bulk and the surface height.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from granbench import contact, contract
from granbench.engines.base import Engine
from granbench.errors import InputError
from granbench.params import param
from granbench.pipeline import run_case
from granbench.scenes import packing
from granbench.scenes.grains import GRAVITY, GrainParams
from granbench.scenes.stage import (
    Scene,
    SceneResult,
    Stage,
    bed_engine_param,
    pouring_engine,
    prepare,
)

# the series the bed deck writes while it settles: time [s], kinetic energy [J]
BED_SERIES = ("time", "ke")


@dataclass(frozen=True)
class BedParams(GrainParams):
    """Box in grain diameters: length along the slope (x), width (y), bed depth (z)."""

    length_d: float = param(20.0, "box length L/d (down-slope, x)", lo=4.0, hi=2000.0)
    width_d: float = param(10.0, "box width W/d (y)", lo=4.0, hi=2000.0)
    depth_d: float = param(6.0, "bed depth after leveling H/d", lo=2.0, hi=200.0)
    lateral: str = param("periodic", "lateral boundaries", choices=("periodic", "walls"))
    base: str = param("rough", "rough = bottom layer of frozen grains; flat = bare wall",
                      choices=("rough", "flat"))
    settle_ke_ratio: float = param(1e-5, "settled when KE per grain < this x m g d", lo=1e-12,
                                   hi=1.0)
    max_settle_s: float = param(2.0, "longest settling time", unit="s", lo=1e-3, hi=100.0)
    relax_s: float = param(0.05, "settling again after leveling (0 = skip)", unit="s", lo=0.0,
                           hi=10.0)
    # The pour sets the packing fraction: poured with the contact law (friction and rolling
    # friction as they are) beds pack at 0.54-0.56; poured lubricated (pour_friction, no rolling
    # friction: a common DEM preparation) 0.606 at 0.2 and 0.629 at 0.05 (one 30 x 12 x 16 d
    # packing each, LIGGGHTS). Every later stage (tilt, slider, drag) uses the contact law.
    pour: str = param("contact", "pour protocol: contact = poured and relaxed with the contact "
                      "law; lubricated = with pour_friction and no rolling friction (denser)",
                      choices=("contact", "lubricated"))
    pour_friction: float = param(0.2, "grain friction while pouring (pour = lubricated)",
                                 lo=0.0, hi=10.0)
    mobile_depth_d: float = param(0.0, "freeze grains deeper than this below the surface, in d "
                                  "(0 = only the rough base is frozen)", lo=0.0, hi=200.0)
    # Paired beds: with one engine pouring for all, packing k is the same bed on every engine
    # and a comparison of engines differs by the engine alone (each engine's own pour gave
    # theta_a up to 8.6 deg apart on one packing number). The bed reaches the other engines
    # as the grains table, without contact history, exactly as a cached bed reaches its own.
    bed_engine: str = bed_engine_param("bed")

    @property
    def lx(self) -> float:
        return self.length_d * self.diameter_m

    @property
    def ly(self) -> float:
        return self.width_d * self.diameter_m

    def n_grains(self) -> int:
        """Enough grains to fill depth_d + 1.5 d at packing fraction 0.6 (the excess is
        leveled off)."""
        r_mean = self.diameter_m / 2
        v_mean = 4 / 3 * math.pi * r_mean**3 * (1 + (self.polydispersity - 1) ** 2
                                                  / (self.polydispersity + 1) ** 2)
        return math.ceil(0.6 * self.lx * self.ly * (self.depth_d + 1.5) * self.diameter_m
                         / v_mean)

    def check(self) -> None:
        if self.n_grains() > 200_000:
            raise InputError("length_d", f"box holds {self.n_grains()} grains; at most 200000")


def initial_grains(p: BedParams) -> pd.DataFrame:
    return packing.loose_cloud(p.n_grains(), p.lx, p.ly, p.r_min, p.r_max, p.seed,
                               z0=0.0)


def pour_material(p: BedParams) -> dict[str, Any]:
    """The material keys of the pour and its relaxation (the `pour` protocol)."""
    if p.pour == "lubricated":
        return dataclasses.replace(p, friction=p.pour_friction,
                                   rolling_friction=0.0).material_context()
    return p.material_context()


def bed_context(p: BedParams, grains: pd.DataFrame) -> dict[str, Any]:
    d = p.diameter_m
    lz = float((grains.z + grains.radius).max()) + 2 * d
    m = contact.sphere_mass(d / 2, p.density_kg_m3)
    fall = math.sqrt(2 * lz / GRAVITY)
    steps = math.ceil(p.max_settle_s / p.dt)
    v_max = GRAVITY * fall * 2
    return {
        "case": "bed", **contract.words("packed_bed", ("grains", "series"), BED_SERIES),
        **pour_material(p), "natoms": len(grains),
        "lateral": p.lateral, "lx": p.lx, "ly": p.ly, "lz": lz,
        "box_lo": [-d if p.lateral == "walls" else -1e9, -d if p.lateral == "walls" else -1e9,
                   -d],
        "box_hi": [p.lx + d if p.lateral == "walls" else 1e9,
                   p.ly + d if p.lateral == "walls" else 1e9, lz + d],
        "theta_deg": 0.0, "steps": steps, "check_every": max(1, round(0.01 / p.dt)),
        "min_steps": math.ceil(fall / p.dt),
        "ke_settled": p.settle_ke_ratio * m * GRAVITY * d * len(grains),
        "ke_max": len(grains) * m * v_max**2, "grains_file": "grains.txt",
    }


def level_bed(p: BedParams, settled: pd.DataFrame) -> pd.DataFrame:
    """Level at depth_d d; for a rough base, freeze the bottom layer; with mobile_depth_d,
    also freeze every grain whose centre lies deeper than that below the leveled surface (the
    grains a slider or an avalanche at the surface never moves: they cost steps, not physics)."""
    d = p.diameter_m
    bed = packing.level(settled, p.depth_d * d)
    if p.base == "rough":
        bed = packing.freeze_base(bed, d)
    if p.mobile_depth_d > 0:
        deep = bed.z < packing.surface_height(bed, p.lx, p.ly, d) - p.mobile_depth_d * d
        bed = bed.assign(frozen=bed.frozen | deep)
    return bed


def measure_bed(p: BedParams, bed: pd.DataFrame) -> dict[str, float]:
    """Packing fraction between 1.5 d above the base and 1.5 d below the surface (the middle
    half of the bed when it is thinner than 6 d: the slab must not vanish)."""
    d = p.diameter_m
    h = packing.surface_height(bed, p.lx, p.ly, d)
    lo, hi = min(1.5 * d, h / 4), max(h - 1.5 * d, 3 * h / 4)
    phi = packing.packing_fraction(bed, p.lx, p.ly, lo, hi)
    return {"packing_fraction": phi, "surface_height_m": h, "n_grains": float(len(bed))}


def finish_bed(p: BedParams, settled: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, float]]:
    """Level, freeze the base, measure: the prepared bed and its summary."""
    bed = level_bed(p, settled)
    return bed, measure_bed(p, bed)


def relax_context(p: BedParams, bed: pd.DataFrame) -> dict[str, Any]:
    """A second `bed` run on the leveled bed: leveling leaves a surface that creeps; without
    this the tilt scene's displacement criterion measures that creep as if it were motion."""
    ctx = bed_context(p, bed)
    ctx["min_steps"] = math.ceil(p.relax_s / p.dt)
    ctx["steps"] = max(ctx["steps"], ctx["min_steps"])
    return ctx


def _make_bed(engine: Engine, p: BedParams, outdir: Path, timeout_s: float, nprocs: int
              ) -> SceneResult:
    """Pour and settle, level, relax: the engine runs of a bed not prepared yet."""
    grains = initial_grains(p)
    run, tables = run_case(engine, "bed", bed_context(p, grains), outdir / "bed", timeout_s,
                           nprocs, params=dataclasses.asdict(p), inputs={"grains": grains})
    if not run.ok:
        return SceneResult("bed", run)
    settled = tables["grains"].merge(grains[["id", "frozen"]], on="id")
    bed = level_bed(p, settled)
    if p.relax_s > 0:
        run, relaxed = run_case(engine, "bed", relax_context(p, bed), outdir / "bed-relax",
                                timeout_s, nprocs, params=dataclasses.asdict(p),
                                inputs={"grains": bed})
        if not run.ok:
            return SceneResult("bed", run)
        bed = relaxed["grains"].merge(bed[["id", "frozen"]], on="id")
        tables = {**tables, "relax_series": relaxed["series"]}
    return SceneResult("bed", run, measure_bed(p, bed), {"bed": bed, **tables})


# the fields that shape a bed (its cache key); bed_engine picks who makes it instead
BED_FIELDS = tuple(f.name for f in dataclasses.fields(BedParams) if f.name != "bed_engine")
STAGE = Stage("bed", "bed", BED_FIELDS, _make_bed, measure_bed)


def bed_only(p: BedParams) -> BedParams:
    """The bed fields of a tilt, slider or drag parameter set."""
    return BedParams(**{n: getattr(p, n) for n in BED_FIELDS})


def bed_key(p: BedParams, engine: str, version: str) -> str:
    return STAGE.key(p, engine, version)


def prepare_bed(engine: Engine, p: BedParams, outdir: Path, timeout_s: float,
                nprocs: int = 1) -> SceneResult:
    """The prepared bed of p's bed fields (made, or reused from the cache), poured by
    p.bed_engine (own: `engine`). `nprocs`: processes (LIGGGHTS MPI ranks) or threads
    (YADE) per engine run."""
    return prepare(STAGE, pouring_engine(engine, p.bed_engine), bed_only(p), outdir,
                   timeout_s, nprocs)


def bed_for(engine: Engine, p: BedParams, outdir: Path, timeout_s: float, nprocs: int,
            prepared: SceneResult | None) -> SceneResult:
    """`prepared` (a bed from prepare_bed) or p's own prepared bed."""
    return prepared if prepared is not None else prepare_bed(engine, p, outdir, timeout_s,
                                                             nprocs)


def run_bed(engine: Engine, p: BedParams, outdir: Path, timeout_s: float = 3600.0,
            prepared: SceneResult | None = None, nprocs: int = 1) -> SceneResult:
    return bed_for(engine, p, outdir, timeout_s, nprocs, prepared)


def _build(p: BedParams) -> tuple[dict[str, Any], dict[str, pd.DataFrame]]:
    grains = initial_grains(p)
    return bed_context(p, grains), {"grains": grains}


SCENE = Scene("bed", BedParams, "pour, settle and level a bed", run_bed, _build,
              series=BED_SERIES)
