"""Engine speed side by side: particle-steps per CPU-second of each engine on the same bed.

    python3 -m granbench.bench.engine_speed --engine A --engine B [--size quick|full]
        [--repeats 2] --out bench/results/A-speed.json

Every engine runs the `bed` case from the same grains (a nearly touching lattice cloud of N
grains, granbench.scenes.packing, as granbench.bench.memory uses: it collapses into a packed
bed within the run) with the same context: material (granbench defaults, rolling friction on),
time step and step count, the settling stop off. CPU seconds are the engine process's own
(getrusage of the children around each launch: granbench's rendering and parsing are not
counted). The engines alternate, `repeats` times each, so load on the shared machine hits them
alike; the figure per engine is the median over its runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import resource
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from granbench.bench.memory import box_for, fixed_step_bed
from granbench.engines import ENGINES, get_engine
from granbench.engines.base import Engine

# (grains, steps): 20000 steps are 0.34 s, the cloud falls (0.1 s) and packs
SIZES = {"quick": (2000, 20000), "full": (6000, 20000)}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def bed_run(engine: Engine, n: int, steps: int, rundir: Path) -> dict[str, Any]:
    """One `bed` run of n grains for exactly `steps` steps: status, CPU and wall seconds."""
    found = engine.find()
    if found is None:
        return {"status": "engine_not_found", "message": engine.missing_message()}
    p = dataclasses.replace(box_for(n), rolling_friction=0.1)
    deck, ctx = fixed_step_bed(engine, p, n, steps, max(1, steps // 10), rundir)
    cpu0 = _children_cpu()
    outcome = engine.launch(found, deck, 1800.0, 1)
    cpu = _children_cpu() - cpu0
    status, message, _tail = engine.classify(outcome)
    return {"status": status.value, "message": message, "cpu_s": cpu, "wall_s": outcome.wall_s,
            "version": found.version, "dt_s": ctx["dt"]}


def measure(names: list[str], size: str, repeats: int, workdir: Path) -> dict[str, Any]:
    n, steps = SIZES[size]
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    for k in range(repeats):
        for name in names:
            r = bed_run(get_engine(name), n, steps, workdir / f"{name}-{k}")
            runs[name].append(r)
            print(f"{name:9s} run {k}: {r['status']}, cpu {r.get('cpu_s', math.nan):.2f} s",
                  flush=True)
    out: dict[str, Any] = {"n_grains": n, "steps": steps, "size": size, "repeats": repeats,
                           "engines": {}}
    for name, rs in runs.items():
        ok = [r for r in rs if r["status"] == "ok"]
        row: dict[str, Any] = {"runs": rs}
        if ok:
            cpu = statistics.median(r["cpu_s"] for r in ok)
            row.update(version=ok[0]["version"], cpu_s_median=cpu,
                       particle_steps_per_cpu_s=n * steps / cpu,
                       wall_s_median=statistics.median(r["wall_s"] for r in ok))
        out["engines"][name] = row
    rates = {k: v["particle_steps_per_cpu_s"] for k, v in out["engines"].items()
             if "particle_steps_per_cpu_s" in v}
    if len(rates) >= 2:
        first = names[0]
        out["ratio_to_" + first] = {k: v / rates[first] for k, v in rates.items()
                                    if first in rates}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m granbench.bench.engine_speed",
                                 description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--engine", action="append", choices=ENGINES, required=True,
                    help="engine to time (repeatable; the first is the ratios' reference)")
    ap.add_argument("--size", choices=tuple(SIZES), default="quick")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True, help="results JSON")
    ap.add_argument("--work", type=Path, default=None, help="run directories (default: temp)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        print(f"engine_speed: --repeats: {args.repeats}; allowed: an integer >= 1",
              file=sys.stderr)
        return 2
    work = args.work or Path(tempfile.mkdtemp(prefix="granbench-speed-"))
    res = measure(args.engine, args.size, args.repeats, work)
    res["command"] = "python3 -m granbench.bench.engine_speed " + " ".join(
        sys.argv[1:] if argv is None else argv)
    res["host"] = {"machine": platform.machine(), "cpus": os.cpu_count(),
                   "niceness": os.nice(0)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    for name, row in res["engines"].items():
        rate = row.get("particle_steps_per_cpu_s")
        print(f"{name:9s} " + (f"{rate / 1e6:.2f} M particle-steps per CPU-second"
                               if rate else "no successful run"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
