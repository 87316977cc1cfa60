"""`granbench bench overstep`: does anything cheap in a deck tell an over-stepped scene run
from a trusted one? Added to stability.json as `overstep` (docs/rest-check.md).

The small tilt and slider scenes of the engine tests (a 6 x 4 x 3 d tilt bed; a 12 x 8 x 3 d
slider bed with a Sigma* = 9, P* = 5 plate on a 10 deg slope, which stops at the trusted
step), each with its own bed prepared at the same step, at timestep_fraction 0.2 (default)
to 0.8, packings 0-2 at 0.2 and 0.6. Recorded: status, outcome, and the smallest kinetic
energy while the bed rests at theta_start (GRANBENCH_REST_KE, per grain in m g d). The
candidate check separates when every trusted run (<= 0.3) rests below every run at >= 3x.
run_scene refuses these steps; the benchmark passes overstep=True to measure them.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path
from typing import Any

from granbench.bench import report
from granbench.engines.base import Engine
from granbench.scenes.grains import GrainParams
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams
from granbench.scenes.tilt import TiltParams

RUNS = [(f, 0) for f in (0.2, 0.3, 0.4, 0.6, 0.8)] + [(0.2, 1), (0.2, 2), (0.6, 1), (0.6, 2)]
TRUSTED = GrainParams().timestep_fraction
LIMIT = 0.3  # the field's upper end
SMALL = dict(depth_d=3.0, diameter_m=6e-3, young_pa=5e6)
_PRINTED = re.compile(r"^GRANBENCH_REST_KE (\S+)", re.M)


def params(scene: str, fraction: float, seed: int) -> TiltParams | SliderParams:
    if scene == "tilt":
        return TiltParams(length_d=6.0, width_d=4.0, **SMALL, timestep_fraction=fraction,
                          seed=seed)
    return SliderParams(length_d=12.0, width_d=8.0, **SMALL, sigma_star=9.0, max_time_s=1.0,
                        l_star=6.0, shallow_ok=True, theta_a_deg=28.0, delta_theta_deg=18.0,
                        p_star=5.0, timestep_fraction=fraction, seed=seed)


def rest_ke(rundir: Path) -> float | None:
    """The value the deck printed after its rest, or None (no rest, or it failed first)."""
    for name in ("stdout.txt", "log.lammps"):
        try:
            found = _PRINTED.search((rundir / name).read_text(errors="replace"))
        except OSError:
            continue
        if found:
            return float(found.group(1))
    return None


def run_one(engine: Engine, scene: str, fraction: float, seed: int, work: Path
            ) -> dict[str, Any]:
    tag = f"{engine.name}-{scene}-{fraction:g}-{seed}"
    old = os.environ.get("GRANBENCH_CACHE")
    os.environ["GRANBENCH_CACHE"] = str(work / f"cache-{tag}")  # a bed at this step
    try:
        t0 = time.perf_counter()
        r = run_scene(scene, engine, params(scene, fraction, seed), work / tag,
                      timeout_s=1800.0, overstep=True)
    finally:
        if old is None:
            os.environ.pop("GRANBENCH_CACHE", None)
        else:
            os.environ["GRANBENCH_CACHE"] = old
    s = r.summary
    return {"engine": engine.name, "scene": scene, "timestep_fraction": fraction, "seed": seed,
            "multiple_of_default": fraction / TRUSTED, "status": r.run.status.value,
            "message": r.run.message, "rest_ke_per_mgd": rest_ke(work / tag / scene),
            "theta_a_deg": s.get("theta_a_deg"), "outcome": s.get("outcome"),
            "packing_fraction": s.get("packing_fraction"), "distance_d": s.get("distance_d"),
            "wall_s": time.perf_counter() - t0}


def separation(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Largest resting KE of the trusted runs against the smallest of the runs at >= 3x."""
    def kes(pred) -> list[float]:
        return [r["rest_ke_per_mgd"] for r in rows
                if pred(r["timestep_fraction"]) and r["rest_ke_per_mgd"] is not None]

    ok, over = kes(lambda f: f <= LIMIT + 1e-9), kes(lambda f: f >= 3 * TRUSTED - 1e-9)
    hi, lo = (max(ok) if ok else None), (min(over) if over else None)
    return {"trusted_max": hi, "over_3x_min": lo, "n_trusted": len(ok), "n_over": len(over),
            "separates": hi is not None and lo is not None and hi < lo}


def sweep(engines: list[Engine], work: Path, log) -> dict[str, Any]:
    rows = []
    for engine in engines:
        for scene in ("tilt", "slider"):
            for f, seed in RUNS:
                row = run_one(engine, scene, f, seed, work)
                rows.append(row)
                log(f"overstep {engine.name} {scene} {f:g} seed {seed}: {row['status']} "
                    f"rest KE {row['rest_ke_per_mgd']} m g d, theta_a {row['theta_a_deg']}, "
                    f"outcome {row['outcome']}")
    by_scene = {sc: separation([r for r in rows if r["scene"] == sc])
                for sc in ("tilt", "slider")}
    return {"default_fraction": TRUSTED, "limit_fraction": LIMIT, "rows": rows,
            "rest_ke_separation": by_scene,
            "decision": "refuse timestep_fraction above the limit (run_scene, InputError)"
            if not all(v["separates"] for v in by_scene.values()) else "a resting-KE bound"}


def merge(out: Path, doc: dict[str, Any]) -> Path:
    """Add `overstep` to stability.json, keeping the rest of it."""
    path = out / "stability.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    old["overstep"] = doc
    return report.write_json(path, old)
