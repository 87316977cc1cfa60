"""python3 -m granbench.bench stability|overhead|accuracy [--quick] [--engine E ...] [--out DIR]
                             sampling [--quick] [--reps N] [--workers N] [--out DIR]
                             sampling --real STUDY_DIR [--reps N] [--out DIR]
                             accuracy --scene tilt|point-load|drag|slider|all [--knob K] [--seeds N]
                             report [--results DIR] [--out DIR]

stability: timestep sweeps of the packed box (hertz, hooke) and of the elastic gas, the
Young's-modulus sweep of the resting column, the memory scaling and (full configuration only)
the long gas run, on every installed engine; writes stability.csv / .json / .png.
overhead: granbench's fixed cost per run against the engine's time; writes overhead.json.
accuracy: the verification impacts swept over dt / t_c, error against wall time; writes
accuracy.csv / .json / .png.
accuracy --scene: theta_a (tilt), the point-load threshold P*, drag mu and the slider's
travel swept over their numerics (time step, tilt / loading / drag rate, Young's modulus,
restitution, bed or layer size; --knob: only those) against a converged reference over seeds;
writes scene_accuracy.csv / .json / .png. Default engine: LIGGGHTS (else the reference DEM);
the full configuration takes about an hour of one core.
sampling: adaptive against full-factorial sampling on synthetic sliding-probability surfaces
(no engine; the edge fit makes it minutes): iso-line error, runs, missed sliding; writes
sampling.json / .csv. sampling --real: the same on a surface shaped like a committed adaptive
study's (its records as the truth, its own design replayed; seconds per 100 repetitions);
writes sampling_real.json.
faults: kill -9, Ctrl-C and SIGTERM at random moments, full / read-only disks, damaged
records and fuzzed study files against small reference studies (and LIGGGHTS once installed);
writes faults.json with the counts (engines left running, records lost, tracebacks).
overstep: the small tilt and slider scenes at 1-4x the default time step: status, outcome and
resting kinetic energy (default engine LIGGGHTS, minutes); adds `overstep` to stability.json.
report: one HTML page (index.html) over every result file in --results (default
bench/results), with a CSV per table and its PNGs, in --out (default results/bench-report/
for bench/results, outside what the repository keeps: the page is rebuilt from the results,
never committed; <results>/report for any other --results).
--quick is the smallest configuration (seconds per engine; --scene: under a minute).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import granbench
from granbench.bench import accuracy, memory, overhead, report, scene_accuracy, stability
from granbench.engines import ENGINES, get_engine
from granbench.errors import GranbenchError, InputError

LONG_STEPS = 1_000_000
LONG_SLOW = 100_000
DEFAULT_OUT = Path(granbench.__file__).resolve().parent.parent / "bench" / "results"
REPORT_OUT = DEFAULT_OUT.parent.parent / "results" / "bench-report"


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python3 -m granbench.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("command", choices=("stability", "overhead", "accuracy", "report",
                                        "sampling", "faults", "overstep"))
    ap.add_argument("--quick", action="store_true", help="smallest configuration")
    ap.add_argument("--engine", action="append", choices=ENGINES,
                    help="engine to run (repeatable; default: every installed one)")
    ap.add_argument("--out", type=Path, default=None,
                    help="results directory (report: the report's directory; default "
                    "results/bench-report, or <results>/report)")
    ap.add_argument("--results", type=Path, default=DEFAULT_OUT,
                    help="report: the results directory to read")
    ap.add_argument("--work", type=Path, default=None,
                    help="run directories (default: a fresh temporary directory)")
    ap.add_argument("--long-steps", type=int, default=LONG_STEPS,
                    help="steps of the long gas run (full configuration)")
    ap.add_argument("--long-engine", action="append", choices=ENGINES,
                    help="engines for the long run (default: all; YADE and the reference "
                    "run at most 10^5 steps)")
    ap.add_argument("--scene", choices=(*scene_accuracy.SCENES, "all"),
                    help="accuracy: the scene quantities (theta_a, P*) instead of contacts")
    ap.add_argument("--knob", action="append", default=None,
                    help="accuracy --scene: sweep only this knob (repeatable)")
    ap.add_argument("--seeds", type=int, default=None,
                    help="accuracy --scene: packings per point (default 6, quick 2)")
    ap.add_argument("--reps", type=int, default=None,
                    help="sampling: random surfaces per family (default 400, quick 40)")
    ap.add_argument("--real", type=Path, default=None,
                    help="sampling: a committed adaptive study directory whose records are "
                    "the truth (sampling_real.json)")
    ap.add_argument("--workers", type=int, default=1,
                    help="sampling: processes running the settings side by side (default 1)")
    return ap


def _sampling_real(study_dir: Path, reps: int, out: Path, log) -> int:
    from granbench.bench import sampling_real

    if not (study_dir / "study.json").is_file():
        raise InputError("--real", f"{study_dir}: no study.json there (a study directory)")
    doc = sampling_real.run(study_dir, reps)
    log(sampling_real.summary_line(doc))
    out.mkdir(parents=True, exist_ok=True)
    path = out / "sampling_real.json"
    path.write_text(json.dumps(doc, indent=1))
    log(str(path))
    return 0


def _engines(names: list[str] | None, log) -> list:
    out = []
    for name in names or ENGINES:
        engine = get_engine(name)
        if engine.find() is None:
            if names:
                raise InputError("engine", f"{name} is not installed: "
                                 f"{engine.missing_message()}")
            log(f"skipping {name}: not installed")
            continue
        out.append(engine)
    return out


def run_stability(engines: list, size: str, work: Path, long_steps: int,
                  long_engines: list[str], log, checkpoint=None) -> dict[str, Any]:
    """Every part on every engine; `checkpoint(doc)` after each engine (partial results)."""
    from granbench.bench import probes

    doc: dict[str, Any] = {"configuration": size, "box": [], "gas": [], "stiffness": [],
                           "memory": [], "long_run": []}
    t0 = time.perf_counter()
    bed = probes.prepare_box(size, work)
    for engine in engines:
        for model in ("hertz", "hooke"):
            res = stability.stability_sweep(engine, model, size, work, bed=bed)
            doc["box"].append(res)
            s = res["summary"]
            log(f"box {engine.name} {model}: ok up to {s['largest_ok_fraction']} dt_R, failed "
                f"at {s['smallest_failed_fraction']}; / network dt_c "
                f"{s.get('ratio_to_network', float('nan')):.3f}; suspect {len(s['suspect'])}")
        res = stability.gas_sweep(engine, size, work, bisect=size == "full")
        doc["gas"].append(res)
        log(f"gas {engine.name}: drift exponent {res['summary']['drift_exponent']}, ok up to "
            f"{res['summary']['largest_ok_fraction']} t_c")
        res = stability.stiffness_sweep(engine, size, work)
        doc["stiffness"].append(res)
        log(f"column {engine.name}: 1 % d at E = {res['summary'].get('young_at_1pct_max')} "
            f"(analytic {res['summary']['young_at_1pct_max_expected']})")
        res = memory.memory_scaling(engine, size, work)
        doc["memory"].append(res)
        log(f"memory {engine.name}: {res['summary'].get('bytes_per_grain')} B/grain, 2 GiB at "
            f"{res['summary'].get('grains_at_2gib_extrapolated')} grains (extrapolated)")
        if size == "full" and engine.name in long_engines:
            # 10^6 steps take ~1 ms each in YADE and the reference (Python per step): 10^5
            steps = long_steps if engine.name == "liggghts" else min(long_steps, LONG_SLOW)
            res = stability.long_run(engine, steps, work)
            doc["long_run"].append(res)
            log(f"long run {engine.name}: {res['status']} drift {res.get('energy_drift_max')} "
                f"in {res['wall_s']:.0f} s")
        if checkpoint is not None:
            checkpoint(_finish(doc, t0))
    return _finish(doc, t0)


def _finish(doc: dict[str, Any], t0: float) -> dict[str, Any]:
    doc["suspect_runs"] = [q for key in ("box", "gas") for sweep in doc[key]
                           for q in sweep["summary"]["suspect"]]
    doc["wall_s"] = time.perf_counter() - t0
    return doc


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    size = "quick" if args.quick else "full"

    def log(msg: str) -> None:
        print(msg, flush=True)

    try:
        if args.command == "report":
            from granbench.bench import html_report

            # the repository's results report to results/bench-report (not kept); any other
            # results directory gets its own report beside it
            default = REPORT_OUT if args.results == DEFAULT_OUT else args.results / "report"
            for path in html_report.build(args.results, args.out or default):
                log(str(path))
            return 0
        args.out = args.out or DEFAULT_OUT
        if args.command == "sampling":
            from granbench.bench import sampling

            reps = args.reps or (40 if args.quick else 400)
            if reps < 1:
                raise InputError("--reps", f"{reps}; allowed: >= 1")
            if args.workers < 1:
                raise InputError("--workers", f"{args.workers}; allowed: >= 1")
            if args.real is not None:
                return _sampling_real(args.real, reps, args.out, log)
            return sampling.main(reps, args.out, log, workers=args.workers)
        if args.command == "faults":
            return _faults(args, log)
        if args.command == "overstep":
            from granbench.bench import overstep

            doc = overstep.sweep(_engines(args.engine or ["liggghts"], log),
                                 args.work or Path(tempfile.mkdtemp(prefix="granbench-os-")), log)
            log(str(overstep.merge(args.out, doc)))
            log(json.dumps(doc["rest_ke_separation"]))
            return 0
        if args.scene is not None:
            if args.command != "accuracy":
                raise InputError("--scene", "only with the accuracy command")
            return _scene_accuracy(args, size, log)
        engines = _engines(args.engine, log)
        work = args.work or Path(tempfile.mkdtemp(prefix="granbench-bench-"))
        if args.command == "accuracy":
            doc = accuracy.sweep(engines, size, work, log)
            for path in accuracy.write(args.out, doc):
                log(str(path))
            for s in doc["summary"]:
                log(f"{s['engine']} {s['item']}: cheapest 1 % at dt/t_c "
                    f"{s['cheapest_1pct_fraction']}, Pareto {s['pareto_fractions']}")
            return 0 if all(r["status"] == "ok" for r in doc["rows"]) else 1
        if args.command == "overhead":
            results = []
            for engine in engines:
                res = overhead.measure(engine, size, work, repeats=3 if args.quick else 5)
                results.append(res)
                log(f"overhead {engine.name}: fixed {res['fixed_cost_s'] * 1000:.0f} ms per "
                    f"run = {100 * res['fraction_of_30s_run']:.2f} % of a 30 s run")
            path = report.write_json(args.out / "overhead.json",
                                     {"configuration": size, "engines": results})
            log(str(path))
            return 0 if all(r["all_ok"] for r in results) else 1
        doc = run_stability(engines, size, work, args.long_steps,
                            args.long_engine or list(ENGINES), log,
                            checkpoint=lambda d: report.write_stability(args.out, d))
        for path in report.write_stability(args.out, doc):
            log(str(path))
        return 1 if doc["suspect_runs"] else 0
    except GranbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code


def _faults(args: argparse.Namespace, log) -> int:
    """Exit 0 when nothing was left running, lost or shown as a traceback."""
    from granbench.bench import faults

    work = args.work or Path(tempfile.mkdtemp(prefix="granbench-faults-"))
    doc = faults.run_all(work, args.quick, log)
    log(str(faults.write(args.out, doc)))
    s = doc["summary"]
    log(", ".join(f"{k} {v}" for k, v in s.items()))
    bad = (s["engines_left_running"] or s["records_lost"] or s["fuzz_tracebacks"]
           or s["fs_tracebacks"] or s["kills_survived"] < s["kills"]
           or s["interruptions_clean"] < s["interruptions"] or s["fs_cases_ok"] < s["fs_cases"])
    return 1 if bad else 0


def _scene_accuracy(args: argparse.Namespace, size: str, log) -> int:
    """Exit 0 when every knob has a reference value (failed runs elsewhere are findings)."""
    if args.seeds is not None and args.seeds < 1:
        raise InputError("--seeds", f"{args.seeds}; allowed: >= 1")
    names = args.engine
    if not names:  # the fastest engine; the others are 2-5x slower and chosen explicitly
        names = ["liggghts" if get_engine("liggghts").find() else "reference"]
    engines = _engines(names, log)
    scenes = list(scene_accuracy.SCENES) if args.scene == "all" else [args.scene]
    work = args.work or Path(tempfile.mkdtemp(prefix="granbench-scene-acc-"))
    doc = scene_accuracy.sweep(engines, size, scenes, work, log, seeds=args.seeds,
                               checkpoint=lambda d: scene_accuracy.write(args.out, d),
                               knobs=args.knob)
    for path in scene_accuracy.write(args.out, doc):
        log(str(path))
    for s in doc["summary"]:
        log(f"{s['scene']} {s['engine']} {s['knob']}: reference {s['reference']:g} -> "
            f"{s['reference_value']:.4g} +- {s['reference_sem']:.2g}; cheapest good "
            f"{s['cheapest_value']} ({s['rule']}), default {s['default']:g} costs "
            f"{s['default_cost_ratio']:.2f}x, meets target: {s['meets_target']}")
    log(f"{doc['n_runs']} runs, {doc['n_failed']} failed, {doc['wall_s']:.0f} s")
    return 0 if all(math.isfinite(s["reference_value"]) for s in doc["summary"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
