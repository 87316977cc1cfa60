"""Running a scene once: inputs -> engine run -> scene result, with prepared beds reused.

A prepared bed is keyed by the engine, its version and every bed parameter (seed included):
`bed_key`. It is stored as beds/<key>.csv under the cache directory (GRANBENCH_CACHE, else
~/.cache/granbench) and reused by every tilt/slider/drag run that starts from it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from granbench.engines.base import Engine
from granbench.pipeline import run_case
from granbench.runner import RunResult, RunStatus
from granbench.scenes import bed as bed_scene
from granbench.scenes import drag as drag_scene
from granbench.scenes import rest
from granbench.scenes import slider as slider_scene
from granbench.scenes import tilt as tilt_scene


@dataclass
class SceneResult:
    scene: str
    run: RunResult
    summary: dict[str, Any] = field(default_factory=dict)
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)


def cache_dir() -> Path:
    root = os.environ.get("GRANBENCH_CACHE") or Path.home() / ".cache" / "granbench"
    return Path(root)


def bed_key(p: bed_scene.BedParams, engine: str, version: str) -> str:
    names = [f.name for f in dataclasses.fields(bed_scene.BedParams)]
    blob = json.dumps({"engine": engine, "version": version,
                       **{n: getattr(p, n) for n in names}}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _bed_only(p: bed_scene.BedParams) -> bed_scene.BedParams:
    names = [f.name for f in dataclasses.fields(bed_scene.BedParams)]
    return bed_scene.BedParams(**{n: getattr(p, n) for n in names})


def publish_csv(table: pd.DataFrame, path: Path) -> None:
    """Write a prepared bed or layer atomically: a half-written one never looks prepared. The
    temporary file has a name of its own per process and thread, so that two workers preparing
    the same bed at once never share it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}-{threading.get_ident()}")
    table.to_csv(tmp, index=False)
    tmp.replace(path)


def prepare_bed(engine: Engine, p: bed_scene.BedParams, outdir: Path, timeout_s: float,
                nprocs: int = 1) -> SceneResult:
    """Run the bed scene (or load it from the cache) and return the prepared bed. `nprocs`:
    processes (LIGGGHTS MPI ranks) or threads (YADE) per engine run."""
    p = _bed_only(p)
    found = engine.find()
    version = found.version if found else ""
    path = cache_dir() / "beds" / f"{bed_key(p, engine.name, version)}.csv"
    grains = bed_scene.initial_grains(p)
    if found and path.exists():
        bed = pd.read_csv(path)
        info = bed_scene.measure_bed(p, bed)
        run = RunResult(engine.name, version, "bed", RunStatus.OK, "reused prepared bed",
                        str(path))
        return SceneResult("bed", run, {**info, "reused": True}, {"bed": bed})
    ctx = bed_scene.bed_context(p, grains)
    run, tables = run_case(engine, "bed", ctx, outdir / "bed", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs={"grains": grains})
    if not run.ok:
        return SceneResult("bed", run)
    settled = tables["grains"].merge(grains[["id", "frozen"]], on="id")
    bed = bed_scene.level_bed(p, settled)
    if p.relax_s > 0:
        run, relaxed = run_case(engine, "bed", bed_scene.relax_context(p, bed),
                                outdir / "bed-relax", timeout_s, nprocs,
                                params=dataclasses.asdict(p),
                                inputs={"grains": bed})
        if not run.ok:
            return SceneResult("bed", run)
        bed = relaxed["grains"].merge(bed[["id", "frozen"]], on="id")
        tables = {**tables, "relax_series": relaxed["series"]}
    info = bed_scene.measure_bed(p, bed)
    publish_csv(bed, path)
    return SceneResult("bed", run, {**info, "reused": False}, {"bed": bed, **tables})


def run_scene(scene: str, engine: Engine, p: Any, outdir: Path, timeout_s: float = 3600.0,
              prepared: SceneResult | None = None, nprocs: int = 1,
              overstep: bool = False) -> SceneResult:
    """`prepared`: a bed (prepare_bed) or, for point-load, a layer (prepare_layer) to start
    from instead of the one p's own bed parameters give, so that a knob of the later stage
    (its time step, the tilt or loading rate) can be varied on the same packing. `nprocs`:
    processes or threads per engine run (prepare_bed). A timestep_fraction above its range is
    refused (granbench.scenes.rest) unless `overstep` (bench overstep measures such runs)."""
    engine.check_nprocs(nprocs)
    if not overstep:
        rest.check_timestep(p)
    outdir.mkdir(parents=True, exist_ok=True)
    if scene == "point-load":  # a 2D layer of its own, not a prepared 3D bed
        from granbench.scenes.point_load import run_point_load

        return run_point_load(engine, p, outdir, timeout_s, prepared=prepared, nprocs=nprocs)
    if scene == "point-tilt":  # the same 2D layer, tilted without load
        from granbench.scenes.point_tilt import run_point_tilt

        return run_point_tilt(engine, p, outdir, timeout_s, prepared=prepared, nprocs=nprocs)
    if prepared is None:
        prepared = prepare_bed(engine, p, outdir, timeout_s, nprocs)
    if scene == "bed" or not prepared.run.ok:
        return prepared
    bed = prepared.tables["bed"]
    surface = prepared.summary["surface_height_m"]
    if scene == "slider":
        return _run_slider(engine, p, bed, surface, prepared, outdir, timeout_s, nprocs)
    if scene == "drag":
        return _run_drag(engine, p, bed, surface, prepared, outdir, timeout_s, nprocs)
    grains = tilt_scene.mark_surface(bed, surface, p.diameter_m)
    ctx = tilt_scene.tilt_context(p, grains)
    run, tables = run_case(engine, "tilt", ctx, outdir / "tilt", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs={"grains": grains})
    if not run.ok:
        return SceneResult("tilt", run)
    series = tables["series"]
    theta_a = tilt_scene.avalanche_angle(series, ctx["avalanche_disp"])
    summary = {"theta_a_deg": theta_a, "bed_reused": prepared.summary["reused"],
               "packing_fraction": prepared.summary["packing_fraction"],
               "n_grains": prepared.summary.get("n_grains")}
    return SceneResult("tilt", run, summary, {"series": series})


def _run_slider(engine: Engine, p: slider_scene.SliderParams, bed: pd.DataFrame,
                surface: float, prepared: SceneResult, outdir: Path, timeout_s: float,
                nprocs: int) -> SceneResult:
    if p.glued:
        bed = bed.assign(frozen=True)
    bed = slider_scene.mark_far_surface(p, bed, surface)
    ctx = slider_scene.slider_context(p, bed, surface)
    inputs = {"grains": bed, "slider": slider_scene.slider_spheres(p)}
    run, tables = run_case(engine, "slider", ctx, outdir / "slider", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs=inputs)
    if not run.ok:
        return SceneResult("slider", run)
    summary = slider_scene.slider_outcome(tables["series"], p, surface)
    summary["bed_reused"] = prepared.summary["reused"]
    return SceneResult("slider", run, summary, {"series": tables["series"]})


def _run_drag(engine: Engine, p: drag_scene.DragParams, bed: pd.DataFrame, surface: float,
              prepared: SceneResult, outdir: Path, timeout_s: float, nprocs: int
              ) -> SceneResult:
    ctx = drag_scene.drag_context(p, bed, surface)
    inputs = {"grains": bed, "slider": slider_scene.slider_spheres(p)}
    run, tables = run_case(engine, "drag", ctx, outdir / "drag", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs=inputs)
    if not run.ok:
        return SceneResult("drag", run)
    series = drag_scene.drag_series(tables)
    summary = drag_scene.drag_outcome(series, p, surface)
    summary["bed_reused"] = prepared.summary["reused"]
    return SceneResult("drag", run, summary, {"series": series})


def write_result(result: SceneResult, outdir: Path) -> Path:
    """result.json (summary, status, engine and version) and one CSV per table in outdir."""
    outdir.mkdir(parents=True, exist_ok=True)
    for name, table in result.tables.items():
        table.to_csv(outdir / f"{name}.csv", index=False)
    r = result.run
    doc = {"scene": result.scene, "summary": result.summary, "status": r.status.value,
           "message": r.message, "engine": r.engine, "engine_version": r.engine_version,
           "wall_s": r.wall_s, "rundir": r.rundir, "log_tail": r.log_tail,
           "tables": sorted(result.tables)}
    path = outdir / "result.json"
    path.write_text(json.dumps(doc, indent=2, default=str))
    return path
