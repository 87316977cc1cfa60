"""Scene `tilt`: rotate gravity at a set rate until the prepared bed avalanches.

Gravity is g (sin theta, 0, -cos theta) with theta = theta_start + rate t. The avalanche
criterion (documented, the same in every engine): the mean down-slope displacement of the
surface grains (centre within one diameter of the surface) since the start of the tilt exceeds
`avalanche_disp_d` grain diameters. The kinetic energy is recorded alongside. The deck stops at
the criterion (early stop) or at theta_max. The bed first rests `relax_start_s` at theta_start:
turning gravity at once makes it creep by ~0.2 d, which would otherwise eat into the criterion.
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
from granbench.scenes.bed import BedParams, bed_for, initial_grains
from granbench.scenes.crossing import first_crossing
from granbench.scenes.grains import GRAVITY
from granbench.scenes.rest import rest_keys
from granbench.scenes.stage import Scene, SceneResult, poured_by

# the series the tilt deck writes: time [s], gravity angle [deg], KE [J], surface disp [m]
TILT_SERIES = ("time", "theta_deg", "ke", "surface_disp")

@dataclass(frozen=True)
class TiltParams(BedParams):
    theta_start_deg: float = param(15.0, "angle the tilt starts from", unit="deg", lo=0.0,
                                   hi=60.0)
    # 10 deg/s: the cheapest rate that tracks 5 deg/s (granbench bench accuracy --scene tilt
    # --knob rate_deg_s): LIGGGHTS, 12 packings, 0.3 +- 2.4 % against 0.1 +- 5.3 % at 20; YADE
    # finds theta_a 4.0 +- 3.6 % (1.2 deg) high at 20 deg/s, the detection lag of a fast tilt
    rate_deg_s: float = param(10.0, "tilt rate", unit="deg/s", lo=0.01, hi=1000.0)
    theta_max_deg: float = param(45.0, "give up at this angle", unit="deg", lo=1.0, hi=89.0)
    avalanche_disp_d: float = param(0.5, "avalanche when surface grains moved this far (in d)",
                                    lo=1e-3, hi=100.0)
    sample_every_deg: float = param(0.1, "time-series sampling", unit="deg", lo=1e-4, hi=5.0)
    relax_start_s: float = param(0.3, "rest at theta_start before tilting (the bed creeps "
                                 "when gravity turns at once)", unit="s", lo=0.0, hi=10.0)

    def check(self) -> None:
        super().check()
        if self.theta_max_deg <= self.theta_start_deg:
            raise InputError("theta_max_deg", f"must exceed theta_start_deg "
                             f"({self.theta_start_deg:g}); allowed: ({self.theta_start_deg:g}, "
                             "89] deg")


def mark_surface(bed: pd.DataFrame, surface_z: float, d: float) -> pd.DataFrame:
    out = bed.copy()
    out["surface"] = (out.z > surface_z - d) & ~out.frozen
    return out


def tilt_context(p: TiltParams, bed: pd.DataFrame) -> dict[str, Any]:
    d = p.diameter_m
    lz = float((bed.z + bed.radius).max()) + 4 * d
    duration = (p.theta_max_deg - p.theta_start_deg) / p.rate_deg_s
    m = contact.sphere_mass(d / 2, p.density_kg_m3)
    sample = max(1, round(p.sample_every_deg / p.rate_deg_s / p.dt))
    walls = p.lateral == "walls"
    return {
        "case": "tilt", **contract.words("packed_bed", ("series",), TILT_SERIES),
        **p.material_context(), "natoms": len(bed), "lateral": p.lateral,
        "lx": p.lx, "ly": p.ly, "lz": lz,
        "box_lo": [-d if walls else -1e9, -d if walls else -1e9, -d],
        "box_hi": [p.lx + d if walls else 1e9, p.ly + d if walls else 1e9, lz + 50 * d],
        "theta_start_deg": p.theta_start_deg, "rate_deg_s": p.rate_deg_s,
        "theta_deg": p.theta_start_deg,
        "steps": math.ceil(duration / p.dt), "check_every": sample, "sample_every": sample,
        "relax_steps": math.ceil(p.relax_start_s / p.dt),
        "avalanche_disp": p.avalanche_disp_d * d,
        # an avalanche of the whole bed sliding freely for the run bounds the kinetic energy
        "ke_max": len(bed) * m * (GRAVITY * duration) ** 2 + 1e-300,
        "grains_file": "grains.txt", **rest_keys(p, len(bed)),
    }


def avalanche_angle(series: pd.DataFrame, threshold: float) -> float:
    """theta [deg] where the mean surface displacement first crosses `threshold`, linearly
    interpolated between samples; NaN when it never does."""
    s = series.sort_values("time")
    return first_crossing(s.surface_disp.to_numpy(), s.theta_deg.to_numpy(), threshold)


def run_tilt(engine: Engine, p: TiltParams, outdir: Path, timeout_s: float = 3600.0,
             prepared: SceneResult | None = None, nprocs: int = 1) -> SceneResult:
    """Prepared bed -> tilted at rate_deg_s until its surface moves -> theta_a."""
    prepared = bed_for(engine, p, outdir, timeout_s, nprocs, prepared)
    if not prepared.run.ok:
        return prepared
    surface = prepared.summary["surface_height_m"]
    grains = mark_surface(prepared.tables["bed"], surface, p.diameter_m)
    ctx = tilt_context(p, grains)
    run, tables = run_case(engine, "tilt", ctx, outdir / "tilt", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs={"grains": grains})
    if not run.ok:
        return SceneResult("tilt", run)
    series = tables["series"]
    summary = {"theta_a_deg": avalanche_angle(series, ctx["avalanche_disp"]),
               "bed_reused": prepared.summary["reused"], **poured_by(prepared),
               "packing_fraction": prepared.summary["packing_fraction"],
               "n_grains": prepared.summary.get("n_grains")}
    return SceneResult("tilt", run, summary, {"series": series})


def _build(p: TiltParams) -> tuple[dict[str, Any], dict[str, pd.DataFrame]]:
    # rendering alone starts from the poured (unsettled) cloud; a run uses a prepared bed
    grains = mark_surface(initial_grains(p), p.depth_d * p.diameter_m, p.diameter_m)
    return tilt_context(p, grains), {"grains": grains}


SCENE = Scene("tilt", TiltParams, "tilt a prepared bed to its avalanche", run_tilt, _build,
              series=TILT_SERIES)
