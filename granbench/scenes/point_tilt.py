"""Scene `point-tilt` (2D): the avalanche angle of a point-load layer, measured on the layer
itself.

The layer is point-load's (same fields, same cache: scenes.point_load.prepare_layer), its
surface disks, its 6 would-be loaded disks at mid-width and its slope fit likewise. Gravity
is brought to theta_start_deg (default 0: the settled layer) as before a load, the layer rests
(at least relax_s, then until KE per disk < relax_ke_ratio m g d, at most max_relax_s), then
gravity turns at rate_deg_s with no load (the `point_load` case with force_rate 0 and
tilt_rate_deg_s) until the fitted surface slope has moved flow_deg (1 deg) from its value at
the end of the rest: theta_a, the angle at which the layer flows, interpolated between
samples. The angle at which it had moved the point-load criterion (0.05 deg) is reported as
theta_creep_deg: the layers creep long before they flow (default 4000-disk layer, LIGGGHTS:
0.05 deg at ~9 deg, 1 deg at ~20 deg, where the kinetic energy rises tenfold per degree), so
the criterion alone would put "theta_a" at the onset of creep, 10 deg below the avalanche.

Delta-theta = theta_a - theta is then the paper's distance to the avalanche angle, and the
load runs measure the 0.05 deg criterion from the slope at load start, after the rest. The
summary also reports the layer's packing (area) fraction under its surface and how far the
slope moved during the rest at theta_start (a layer that already moved then is
`bed_failed`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from granbench.engines.base import Engine
from granbench.errors import InputError
from granbench.params import param
from granbench.pipeline import run_case
from granbench.scenes.crossing import first_crossing
from granbench.scenes.point_load import (
    SERIES,
    LayerParams,
    build_layer,
    contract_series,
    layer_grains,
    moved_before_start,
    prepare_layer,
    slope_change,
    stage_context,
)
from granbench.scenes.stage import Scene, SceneResult, poured_by

N_MARKED = 6  # point-load's default n_loaded: the same disks are left out of the slope fit


@dataclass(frozen=True)
class PointTiltParams(LayerParams):
    # 0: 4000-disk layers brought to 10 deg (approach and rest) had already moved 0.05-0.09
    # deg, past the criterion, before a tilt from there began (LIGGGHTS, 4 packings)
    theta_start_deg: float = param(0.0, "angle gravity is brought to (at approach_rate_deg_s) "
                                   "and the layer rests at before the tilt", unit="deg",
                                   lo=0.0, hi=60.0)
    rate_deg_s: float = param(10.0, "tilt rate", unit="deg/s", lo=0.01, hi=1000.0)
    theta_max_deg: float = param(40.0, "give up at this angle", unit="deg", lo=1.0, hi=89.0)

    def check(self) -> None:
        super().check()
        if self.theta_max_deg <= self.theta_start_deg:
            raise InputError("theta_max_deg", f"must exceed theta_start_deg "
                             f"({self.theta_start_deg:g}); allowed: ({self.theta_start_deg:g}, "
                             "89] deg")


def crossing_time(series: pd.DataFrame, criterion_deg: float) -> float:
    """Time [s] when |slope_deg - slope_deg at t = 0| first exceeds criterion_deg, linearly
    interpolated between samples; NaN when it never does."""
    s, dev = slope_change(series)
    return first_crossing(dev, s.time.to_numpy(), criterion_deg) if len(s) else math.nan


def area_fraction(bed: pd.DataFrame, lx: float, surface: pd.DataFrame) -> float:
    """Disk area over the box area below the mean height of the surface disks' centres
    (the layer's packing fraction in 2D)."""
    h = float(surface.z.mean())
    return float((math.pi * bed.radius.to_numpy() ** 2).sum() / (lx * h))


def run_point_tilt(engine: Engine, p: PointTiltParams, outdir: Path,
                   timeout_s: float = 3600.0, prepared: SceneResult | None = None,
                   nprocs: int = 1) -> SceneResult:
    """Prepared layer -> rest at theta_start -> tilt without load -> theta_a of the layer."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if prepared is None:
        prepared = prepare_layer(engine, p, outdir, timeout_s, nprocs)
    if not prepared.run.ok:
        return prepared
    bed = prepared.tables["bed"]
    surface, marked, fit_ids = layer_grains(p, bed, N_MARKED)
    duration = (p.theta_max_deg - p.theta_start_deg) / p.rate_deg_s
    ctx = {**stage_context(p, bed, marked, fit_ids, p.theta_start_deg, duration, 0.0,
                           p.rate_deg_s), "criterion_deg": p.flow_deg}  # run until it flows
    run, tables = run_case(engine, "point_load", ctx, outdir / "tilt", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs={"grains": bed})
    if not run.ok:
        return SceneResult("point-tilt", run)
    series = contract_series(tables["series"])
    t_flow, t_creep = crossing_time(series, p.flow_deg), crossing_time(series, p.criterion_deg)
    moved = moved_before_start(series)
    theta_a = p.theta_start_deg + p.rate_deg_s * t_flow
    summary: dict[str, Any] = {
        "theta_a_deg": float(theta_a), "n_disks": len(bed), "n_surface": len(surface),
        "theta_creep_deg": float(p.theta_start_deg + p.rate_deg_s * t_creep),
        "packing_fraction": area_fraction(bed, p.lx, surface),
        "rest_slope_change_deg": moved,
        "outcome": ("bed_failed" if abs(moved) > p.criterion_deg else
                    "avalanche" if math.isfinite(theta_a) else "no_avalanche"),
        "bed_reused": prepared.summary["reused"], **poured_by(prepared)}
    series = series.assign(theta_deg=p.theta_start_deg
                           + p.rate_deg_s * series.time.clip(lower=0.0))
    return SceneResult("point-tilt", run, summary, {"series": series, "bed": bed})


SCENE = Scene("point-tilt", PointTiltParams,
              "2D: tilt a point-load layer until its surface slope moves (its theta_a)",
              run_point_tilt, build_layer, deck="point_bed", series=(*SERIES, "theta_deg"),
              outcomes=("avalanche", "no_avalanche", "bed_failed"))
