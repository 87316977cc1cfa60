"""`granbench bench overstep`: the resting-energy check (granbench.scenes.rest) against runs
at 1-4x the trusted time step, added to stability.json as `overstep`.

The small tilt and slider scenes of the engine tests (a 6 x 4 x 3 d tilt bed, a 12 x 8 x 3 d
slider bed with a Sigma* = 9, P* = 5 plate on a 10 deg slope that stops at the trusted step),
each with its own bed prepared at the same step, at timestep_fraction 0.2 (trusted), 0.4,
0.6 and 0.8. A check that catches over-stepped runs classifies the trusted ones ok and the
3-4x ones unstable, its measured resting energy in the message.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path
from typing import Any

from granbench.engines.base import Engine
from granbench.scenes.grains import GrainParams
from granbench.scenes.rest import REST_KE_RATIO
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams
from granbench.scenes.tilt import TiltParams

FRACTIONS = (0.2, 0.4, 0.6, 0.8)
TRUSTED = GrainParams().timestep_fraction
SMALL = dict(depth_d=3.0, diameter_m=6e-3, young_pa=5e6)
_VALUE = re.compile(r"resting kinetic energy (\S+) m g d per grain")
_PRINTED = re.compile(r"^GRANBENCH_REST_KE (\S+)", re.M)


def _printed(rundir: Path) -> re.Match | None:
    """The value every deck prints after its rest (ok runs carry it in no message)."""
    for name in ("stdout.txt", "log.lammps"):
        try:
            found = _PRINTED.search((rundir / name).read_text(errors="replace"))
        except OSError:
            continue
        if found:
            return found
    return None


def params(scene: str, fraction: float) -> TiltParams | SliderParams:
    if scene == "tilt":
        return TiltParams(length_d=6.0, width_d=4.0, **SMALL, timestep_fraction=fraction)
    return SliderParams(length_d=12.0, width_d=8.0, **SMALL, sigma_star=9.0, max_time_s=1.0,
                        l_star=6.0, shallow_ok=True, theta_a_deg=28.0, delta_theta_deg=18.0,
                        p_star=5.0, timestep_fraction=fraction)


def run_one(engine: Engine, scene: str, fraction: float, work: Path) -> dict[str, Any]:
    tag = f"{engine.name}-{scene}-{fraction:g}"
    old = os.environ.get("GRANBENCH_CACHE")
    os.environ["GRANBENCH_CACHE"] = str(work / f"cache-{tag}")  # a bed at this step
    try:
        t0 = time.perf_counter()
        r = run_scene(scene, engine, params(scene, fraction), work / tag, timeout_s=1800.0)
    finally:
        if old is None:
            os.environ.pop("GRANBENCH_CACHE", None)
        else:
            os.environ["GRANBENCH_CACHE"] = old
    found = _VALUE.search(r.run.message) or _printed(Path(r.run.rundir))
    s = r.summary
    return {"engine": engine.name, "scene": scene, "timestep_fraction": fraction,
            "multiple_of_trusted": fraction / TRUSTED, "status": r.run.status.value,
            "message": r.run.message,
            "rest_ke_per_mgd": float(found.group(1)) if found else None,
            "theta_a_deg": s.get("theta_a_deg"), "outcome": s.get("outcome"),
            "distance_d": s.get("distance_d"), "wall_s": time.perf_counter() - t0}


def sweep(engines: list[Engine], work: Path, log) -> dict[str, Any]:
    rows = []
    for engine in engines:
        for scene in ("tilt", "slider"):
            for f in FRACTIONS:
                row = run_one(engine, scene, f, work)
                rows.append(row)
                log(f"overstep {engine.name} {scene} {f:g}: {row['status']} {row['message']}")
    trusted = [r for r in rows if r["multiple_of_trusted"] <= 1.0 + 1e-9]
    over = [r for r in rows if r["multiple_of_trusted"] >= 3.0 - 1e-9]
    return {"bound_rest_ke_per_mgd": REST_KE_RATIO, "trusted_fraction": TRUSTED,
            "rows": rows,
            "summary": {"trusted_ok": sum(r["status"] == "ok" for r in trusted),
                        "trusted_runs": len(trusted),
                        "over_3x_flagged": sum(r["status"] == "unstable" for r in over),
                        "over_3x_runs": len(over)}}


def merge(out: Path, doc: dict[str, Any]) -> Path:
    """Add `overstep` to stability.json, keeping the rest of it."""
    path = out / "stability.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    old["overstep"] = doc
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(old, indent=1, default=str))
    return path
