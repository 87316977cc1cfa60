"""Peak memory of one engine run vs the number of grains, and the bed that fits in 2 GiB.

A run is the `bed` case on a loose lattice cloud of N grains (granbench.scenes.packing, the
grains nearly touching, so neighbour lists are those of a packed bed) for a few steps. The
deck is rendered as granbench renders it and launched with the adapter's argv and environment;
its /proc/<pid>/status VmHWM (the peak RSS of the engine's own image) is polled every 10 ms
until it exits. Not rusage: a forked child's ru_maxrss counts the RSS of the Python that
forked it (here about 75 MB, the same number for every engine and size). A linear fit
RSS = a + b N over the sizes gives the memory per grain and, extrapolated, the N at 2 GiB.
"""

from __future__ import annotations

import math
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from granbench.engines.base import Engine
from granbench.pipeline import render_deck
from granbench.runner import ProcessOutcome
from granbench.scenes import bed as bed_scene
from granbench.scenes import packing

LIMIT_BYTES = 2 * 1024**3
SIZES = {"quick": (1000, 4000), "full": (2000, 8000, 32000)}


def box_for(n: int) -> bed_scene.BedParams:
    """A square box about 20 lattice layers deep for n grains (at least 10 d wide)."""
    side = max(10.0, 1.15 * math.sqrt(n / 20.0) + 1.0)
    return bed_scene.BedParams(length_d=side, width_d=side, rolling_friction=0.0)


def fixed_step_bed(engine: Engine, p: bed_scene.BedParams, n: int, steps: int,
                   check_every: int, rundir: Path) -> tuple[Path, dict[str, Any]]:
    """The deck of a `bed` pour of n grains that runs exactly `steps` steps (never stops
    early: no settling criterion), ready to launch in rundir; and its context."""
    grains = packing.loose_cloud(n, p.lx, p.ly, p.r_min, p.r_max, seed=1, z0=0.0)
    ctx = bed_scene.bed_context(p, grains)
    ctx.update(steps=steps, min_steps=steps, ke_settled=0.0, check_every=check_every)
    rundir.mkdir(parents=True, exist_ok=True)
    deck = render_deck(engine, "bed", ctx, rundir, {"grains": grains})
    prepare = getattr(engine, "prepare", None)  # e.g. YADE's yadeimport.py symlink
    if prepare is not None:
        prepare(rundir)
    return deck, ctx


def peak_rss(engine: Engine, n: int, rundir: Path, steps: int = 50,
             timeout_s: float = 900.0) -> dict[str, Any]:
    """Peak RSS [bytes] of one `bed` run of n grains (status from the adapter's classify)."""
    found = engine.find()
    if found is None:
        return {"engine": engine.name, "n_grains": n, "status": "engine_not_found"}
    deck, _ = fixed_step_bed(engine, box_for(n), n, steps, steps, rundir)
    argv = engine.command(found, deck, 1)
    out_p, err_p = rundir / "stdout.txt", rundir / "stderr.txt"
    t0 = time.perf_counter()
    hwm = 0
    with open(out_p, "wb") as out, open(err_p, "wb") as err:
        proc = subprocess.Popen(argv, cwd=rundir, stdout=out, stderr=err,
                                stdin=subprocess.DEVNULL, env=engine.environment(),
                                start_new_session=True)
        while proc.poll() is None:
            hwm = max(hwm, _vm_hwm(proc.pid))
            if time.perf_counter() - t0 > timeout_s:
                proc.kill()
                proc.wait()
                break
            time.sleep(0.01)
    wall = time.perf_counter() - t0
    outcome = ProcessOutcome(argv, proc.returncode, wall > timeout_s, wall, out_p, err_p)
    state, message, _tail = engine.classify(outcome)
    return {"engine": engine.name, "n_grains": n, "status": state.value, "message": message,
            "peak_rss_bytes": hwm, "wall_s": wall, "steps": steps}


def _vm_hwm(pid: int) -> int:
    """VmHWM [bytes] of a running process (0 once it has exited)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def memory_scaling(engine: Engine, size: str, workdir: Path) -> dict[str, Any]:
    """Peak RSS at each size, the fitted bytes per grain and the extrapolated 2 GiB bed."""
    rows = [peak_rss(engine, n, workdir / f"{engine.name}-mem-{n}") for n in SIZES[size]]
    ok = [r for r in rows if r["status"] == "ok"]
    summary: dict[str, Any] = {"engine": engine.name, "sizes": list(SIZES[size]),
                               "limit_bytes": LIMIT_BYTES}
    if len(ok) >= 2:
        n = np.array([r["n_grains"] for r in ok], float)
        rss = np.array([r["peak_rss_bytes"] for r in ok], float)
        slope, intercept = np.polyfit(n, rss, 1)
        summary.update(bytes_per_grain=float(slope), base_bytes=float(intercept),
                       grains_at_2gib_extrapolated=(int(math.floor((LIMIT_BYTES - intercept)
                                                                   / slope))
                                                    if slope > 0 else None))
    return {"summary": summary, "rows": rows}
