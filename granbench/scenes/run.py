"""Running a scene once: its registry entry's run (prepared state -> engine run -> result).

Prepared beds and layers are cached by granbench.scenes.stage; the scenes themselves live in
their modules (granbench.scenes.registry lists them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from granbench.engines.base import Engine
from granbench.scenes import rest
from granbench.scenes.registry import scene as scene_of
from granbench.scenes.stage import SceneResult


def run_scene(scene: str, engine: Engine, p: Any, outdir: Path, timeout_s: float = 3600.0,
              prepared: SceneResult | None = None, nprocs: int = 1,
              overstep: bool = False) -> SceneResult:
    """`prepared`: a bed (scenes.bed.prepare_bed) or, for the 2D scenes, a layer
    (scenes.point_load.prepare_layer) to start from instead of the one p's own fields give,
    so that a knob of the later stage (its time step, the tilt or loading rate) can be varied
    on the same packing. `nprocs`: processes or threads per engine run. A timestep_fraction
    above its range is refused (granbench.scenes.rest) unless `overstep` (bench overstep
    measures such runs)."""
    entry = scene_of(scene)
    engine.check_nprocs(nprocs)
    if not overstep:
        rest.check_timestep(p)
    outdir.mkdir(parents=True, exist_ok=True)
    return entry.run(engine, p, outdir, timeout_s, prepared=prepared, nprocs=nprocs)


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
