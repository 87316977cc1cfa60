"""What granbench's own steps around an engine run cost, as a fraction of the engine's time.

One short run (the elastic gas, 100 dumped frames: the heaviest parse of the verification
cases; scenes write a small series) goes through exactly the steps of
granbench.pipeline.run_case, each timed: find (locating the engine and reading its version),
write_inputs + render, launch (process wall time), classify, parse, and store (run.json plus a
study record through granbench.study.store.Store). The same argv is then launched bare
(subprocess.run, no granbench) to give the engine's own time; the repeats alternate so load
on the shared machine hits both alike. The fixed cost is everything but the launch (granbench's
own steps), plus the median paired difference launch - bare run when positive; the fraction
for a run of typical length is fixed / 30 s.
"""

from __future__ import annotations

import statistics
import subprocess
import time
from pathlib import Path
from typing import Any

from granbench.bench import probes
from granbench.engines.base import Engine
from granbench.pipeline import render_deck
from granbench.runner import RunResult
from granbench.study.store import Store

TYPICAL_RUN_S = 30.0
STEPS = {"quick": 2000, "full": 10000}


def _timed(fn, *args, **kw) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0


def one_run(engine: Engine, probe: probes.Probe, rundir: Path) -> dict[str, float]:
    """run_case's steps, timed one by one (seconds)."""
    rundir.mkdir(parents=True, exist_ok=True)
    t: dict[str, float] = {}
    found, t["find"] = _timed(engine.find)
    assert found is not None
    t0 = time.perf_counter()
    deck = render_deck(engine, probe.case, probe.context, rundir, probe.inputs)
    t["render"] = time.perf_counter() - t0
    outcome, t["launch"] = _timed(engine.launch, found, deck, 600.0, 1)
    (status, message, log_tail), t["classify"] = _timed(engine.classify, outcome)
    tables, t["parse"] = _timed(engine.parse, rundir)
    t0 = time.perf_counter()
    result = RunResult(engine.name, found.version, probe.case, status, message, str(rundir),
                       outcome.returncode, outcome.wall_s, log_tail, {})
    result.write(rundir / "run.json")
    Store(rundir / "store").put({"id": rundir.name, "kind": probe.case, "engine": engine.name,
                                 "status": status.value, "message": message,
                                 "engine_version": found.version, "log_tail": log_tail,
                                 "summary": {"rows": int(sum(len(v) for v in tables.values()))},
                                 "wall_s": outcome.wall_s})
    t["store"] = time.perf_counter() - t0
    t["ok"] = float(status.value == "ok")
    t["argv"] = engine.command(found, deck, 1)  # type: ignore[assignment]
    return t


def bare_run(engine: Engine, argv: list[str], rundir: Path) -> float:
    """The same deck launched without granbench (output to files, as the runner does)."""
    t0 = time.perf_counter()
    with open(rundir / "bare-stdout.txt", "wb") as out, open(rundir / "bare-stderr.txt",
                                                             "wb") as err:
        subprocess.run(argv, cwd=rundir, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                       env=engine.environment(), check=False, timeout=600)
    return time.perf_counter() - t0


def measure(engine: Engine, size: str = "quick", workdir: Path = Path("bench-work"),
            repeats: int = 3) -> dict[str, Any]:
    """Median step times over `repeats` alternating pipeline / bare runs."""
    p = probes.gas_params("full")
    probe = probes.gas_probe(p, steps=STEPS[size])
    runs, bares = [], []
    for k in range(repeats):
        rundir = workdir / f"{engine.name}-overhead-{k}"
        t = one_run(engine, probe, rundir)
        runs.append(t)
        bares.append(bare_run(engine, list(t["argv"]), rundir))  # type: ignore[arg-type]
    med = {key: statistics.median(float(r[key]) for r in runs)
           for key in ("find", "render", "launch", "classify", "parse", "store")}
    bare = statistics.median(bares)
    own = med["find"] + med["render"] + med["classify"] + med["parse"] + med["store"]
    # launch and bare run use the same Popen path: their difference is load noise unless it
    # is consistently positive; the median of the paired differences, floored at zero
    diffs = [float(r["launch"]) - b for r, b in zip(runs, bares, strict=True)]
    launch_extra = max(0.0, statistics.median(diffs))
    fixed = own + launch_extra
    return {"engine": engine.name, "case": "gas", "steps": STEPS[size],
            "all_ok": all(r["ok"] == 1.0 for r in runs), "repeats": repeats,
            "median_s": med, "bare_engine_s": bare, "launch_minus_bare_s": diffs,
            "own_steps_s": own, "fixed_cost_s": fixed, "fraction_of_this_run": fixed / bare,
            "typical_run_s": TYPICAL_RUN_S, "fraction_of_30s_run": fixed / TYPICAL_RUN_S,
            "own_steps_fraction_of_30s_run": own / TYPICAL_RUN_S,
            "target": 0.01, "meets_target": fixed / TYPICAL_RUN_S <= 0.01}
