"""The study commands of the command line: run, status, report, export, findings, pack,
compare, agreement, plan-compare (granbench.cli parses the arguments and handles errors)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from granbench.errors import InputError
from granbench.study import slurm


def cmd_run(args) -> int:
    from granbench.study import execute, spec

    study = spec.load(args.study, engine=args.engine, out=args.out, nprocs=args.nprocs)
    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", f"expected an integer >= 1, got {args.workers}")
    slurm_opts = slurm.from_args(args)
    n = len(study.points())
    engines = study.run_engines
    if args.dry_run and study.design is not None:
        print(_adaptive_plan(study))
        for point in study.points():
            print("  " + ", ".join(f"{k}={v}" for k, v in point.items()))
        return 0
    if args.dry_run:
        k = len(engines)
        print(f"{study.name}: {study.scene} on {', '.join(engines)}, {n} grid points x "
              f"{study.repeats} packings" + (f" x {k} engines" if k > 1 else "")
              + f" = {n * study.repeats * k} runs"
              + (f" + {study.repeats * k} tilt runs" if study.theta_a == "tilt" else "")
              + (" at most: packing after packing, a point closed once it has "
                 f"{study.bed_fail_runs} or more runs, mostly bed_failed"
                 if study.bed_fail_runs else "")
              + f" -> {study.out}")
        for point in study.points():
            print("  " + ", ".join(f"{k}={v}" for k, v in point.items()))
        return 0
    counts = execute.run_study(study, args.workers, args.retry_failed, args.timeout,
                               scheduler=args.scheduler, slurm=slurm_opts)
    print(f"{counts.get('ok', 0)} ok, {counts.get('failed', 0)} failed -> {study.out}")
    return 0


def _adaptive_plan(study) -> str:
    """What `--dry-run` says of an adaptive study: the first pass and the budget."""
    d, n, k = study.design, len(study.points()), len(study.run_engines)
    per = " per engine" if k > 1 else ""
    tilt = (f" + up to {study.repeats} tilt runs{per} ({d.first_repeats} in the first pass)"
            if study.theta_a == "tilt" else "")
    return (f"{study.name}: {study.scene} on {', '.join(study.run_engines)}, adaptive: first "
            f"pass {n} grid points x {d.first_repeats} packings = {d.first_pass(n)} runs{per}"
            f"; then {'up to ' if d.step == 'fewest' else ''}{d.first_repeats} more packings "
            f"per round where the {100 * d.confidence:g} % interval contains a level "
            f"({', '.join(f'{v:g}' for v in d.levels)}), up to {study.repeats} per point"
            + (f" or an interval half-width of {d.resolution:g} (not a row's largest phi)"
               if d.resolution else "")
            + (", new P* points by bisection" if d.refine else "")
            + (f", at least {d.bracket_repeats} at both ends of a final bracket"
               if d.bracket_repeats else "")
            + (f", then more next to fitted crossings wider than +- {d.edge_resolution:g} "
               "decades" if d.edge_resolution else "")
            + (f", the ends and top of a row until the window test reaches p "
               f"{d.window_alpha:g}" if d.window_alpha else "")
            + (f", a point closed as bed_fails from {d.bed_fail_runs} runs mostly bed_failed"
               if d.bed_fail_runs else "")
            + f"; budget {d.max_runs} runs{per} (full grid: {n * study.repeats}){tilt}"
            f" -> {study.out}")


def _closed(progress: dict) -> str:
    """', 2 closed as bed_fails' (points whose runs are mostly bed_failed), or nothing."""
    n = progress.get("bed_fails", 0)
    return f", {n} closed as bed_fails" if n else ""


def _adaptive_status(root: Path, engines: list[str], entries: dict) -> tuple[int, list[str]]:
    """Runs left in the current rounds and one line per engine on where its design stands."""
    from granbench.study.adaptive import REASONS, read_progress

    progress, left, lines = read_progress(root), 0, []
    for e in engines:
        p = progress.get(e)
        if p is None:
            lines.append(f"  {e}: adaptive, not started")
            continue
        if p["finished"]:
            lines.append(f"  {e}: adaptive, finished after round {p['round']}: {p['runs']} "
                         f"runs of a budget of {p['max_runs']}, {p['points']} points "
                         f"({p['refined']} added{_closed(p)}); {REASONS[p['reason']]}")
            continue
        done = sum(rid in entries for rid in p["round_ids"])
        round_left = p["round_runs"] - done
        left += round_left
        lines.append(f"  {e}: adaptive, round {p['round']}: {round_left} of "
                     f"{p['round_runs']} runs left in it; {p['runs_before'] + done} of "
                     f"{p['max_runs']} budget runs done, "
                     f"{p['max_runs'] - p['runs_before'] - done} "
                     f"left; {p['undecided']} of {p['points']} points undecided{_closed(p)}")
    return left, lines


def _forecast_lines(store, spec: dict, engines: list[str]) -> list[str]:
    """Per engine: the runs the design will still take (granbench.study.forecast) and their
    cost at the median CPU (else wall) seconds of the runs so far."""
    from granbench.study import forecast
    from granbench.study.spec import design_of_doc, grid_points

    design, grid = design_of_doc(spec), grid_points(spec["grid"])
    assert design is not None
    records = store.records()
    out = []
    for e in engines:
        known = forecast.known_outcomes(records, spec["scene"], e)
        f = forecast.forecast(design, grid, known)
        mine = [r for r in records if r.get("engine") == e and r.get("kind") == spec["scene"]]
        cost = [r.get("cpu_s") or r.get("wall_s") for r in mine]
        cost = [c for c in cost if c]
        what = "CPU" if all(r.get("cpu_s") for r in mine) else "wall-time"
        per = sorted(cost)[len(cost) // 2] if cost else math.nan
        hours = f.more_median * per / 3600.0
        out.append(f"  {e}: forecast ({f.replays} replays of the design, the runs not made "
                   f"drawn from the current estimates): about {f.more_median:.0f} more runs "
                   f"(10-90 %: {f.final_p10 - f.runs_now:.0f}-{f.final_p90 - f.runs_now:.0f}; "
                   f"tilt runs not counted), {hours:.2g} {what} hours at the median "
                   f"{per:.0f} s a run")
    return out


def _study_dir(path: Path) -> Path:
    if not (path / "study.json").exists():
        raise InputError("DIR", f"{str(path)!r} is not a study directory (no study.json)")
    return path


def _study_json(path: Path) -> dict:
    """DIR/study.json, or one line saying it is damaged."""
    try:
        spec = json.loads((path / "study.json").read_text(errors="replace"))
    except ValueError as exc:
        raise InputError("DIR", f"{path / 'study.json'} is damaged ({exc}); `granbench run` "
                         "on the study file writes it again") from None
    if not isinstance(spec, dict) or not isinstance(spec.get("grid"), dict):
        raise InputError("DIR", f"{path / 'study.json'} is damaged (not a study definition); "
                         "`granbench run` on the study file writes it again")
    return spec


def _warn_damaged(store) -> None:
    if store.damaged:
        print(f"granbench: {len(store.damaged)} damaged record(s) passed over, e.g. "
              f"{store.damaged[0]}; `granbench run` quarantines and redoes them",
              file=sys.stderr)


def study_engines(spec: dict) -> list[str]:
    """The engines a study.json names (single-engine directories have only `engine`)."""
    return list(spec.get("engines") or [spec["engine"]])


def cmd_status(args) -> int:
    from granbench.study.spec import grid_points
    from granbench.study.store import Store

    store = Store(_study_dir(args.dir))
    spec = _study_json(args.dir)
    n_points = len(grid_points(spec["grid"]))
    per_engine = spec["repeats"] * (n_points + (spec["theta_a"] == "tilt"))
    engines = study_engines(spec)
    counts = {e: {"ok": 0, "failed": 0} for e in engines}
    entries, stale = store.entries()
    if stale:  # e.g. a directory from before the index, or after a kill -9: repair if idle
        try:
            with store.lock():
                store.reconcile_index()
        except (InputError, OSError):  # a run holds it, or it is read-only: counts stand
            pass
    for entry in entries.values():
        c = counts.setdefault(entry.engine, {"ok": 0, "failed": 0})
        c["ok" if entry.status == "ok" else "failed"] += 1

    def line(c: dict[str, int], expected: int) -> str:
        left = max(0, expected - c["ok"] - c["failed"])
        return f"done {c['ok']}  failed {c['failed']}  pending {left}"

    total = {k: sum(c[k] for c in counts.values()) for k in ("ok", "failed")}
    if spec.get("sampling"):  # adaptive: pending is what is left of the current rounds
        left, lines = _adaptive_status(args.dir, engines, entries)
        print(f"done {total['ok']}  failed {total['failed']}  pending {left}")
        print("\n".join(lines))
        if args.forecast:
            print("\n".join(_forecast_lines(store, spec, engines)))
        return 0
    if args.forecast:
        raise InputError("--forecast", "only for an adaptive study (sampling = \"adaptive\"); "
                         "a grid study's pending count is exact")
    closed_runs, notes = _closed_status(store, spec, engines)
    print(line(total, per_engine * len(engines) - closed_runs))
    if notes:
        print("\n".join(notes))
    _warn_damaged(store)
    if len(counts) > 1:
        width = max(len(e) for e in counts)
        for e, c in counts.items():
            print(f"  {e:{width}s}  {line(c, per_engine if e in engines else 0)}")
    return 0


def _closed_status(store, spec: dict, engines: list[str]) -> tuple[int, list[str]]:
    """(runs a grid study with bed_fail_runs will not run, one line per engine saying why)."""
    if not spec.get("bed_fail_runs"):
        return 0, []
    from granbench.study.execute import closed_tallies

    records = store.records()
    skipped, notes = 0, []
    for e in engines:
        closed = closed_tallies(records, spec["scene"], spec["bed_fail_runs"], e)
        if closed:
            left = sum(max(0, spec["repeats"] - t.runs) for t in closed.values())
            skipped += left
            notes.append(f"  {e}: {len(closed)} points closed as bed_fails (runs mostly "
                         f"bed_failed): {left} of their runs are not run")
    return skipped, notes


def cmd_report(args) -> int:
    from granbench.study.report import write_report

    spec = _study_json(_study_dir(args.dir))
    longer = None
    if args.longer is not None:
        if spec.get("scene") != "drag":
            raise InputError("--longer", "is for drag studies only")
        longer = _study_dir(args.longer)
    print(write_report(args.dir, longer=longer))
    return 0


def cmd_export(args) -> int:
    import pandas as pd

    from granbench.study.spec import tilt_kind
    from granbench.study.store import Store

    store = Store(_study_dir(args.dir))
    spec = _study_json(args.dir)
    # the scene's runs and the runs that measured each packing's theta_a (tilt, point-tilt)
    kinds = dict.fromkeys((spec["scene"], tilt_kind(spec["scene"])))
    tables = [store.table(kind).assign(kind=kind) for kind in kinds]
    tables = [t for t in tables if len(t)]
    table = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    try:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.csv, index=False)
    except OSError as exc:
        raise InputError("--csv", f"{args.csv}: cannot write ({exc.strerror or exc})") from None
    _warn_damaged(store)
    print(f"{len(table)} runs -> {args.csv}")
    return 0


def cmd_findings(args) -> int:
    from granbench.study import friction
    from granbench.study.findings import from_study, lines

    root = _study_dir(args.dir)
    scene = _study_json(root).get("scene")
    for name in ("slower", "longer"):
        if scene != "drag" and getattr(args, name) is not None:
            raise InputError(f"--{name}", "is for drag studies only")
    if scene in ("drag", "point-load") and args.drag is not None:
        raise InputError("--drag", "is for slider studies only")
    if scene == "point-load":
        from granbench.study import threshold

        f = threshold.from_study(root)
        print("\n".join(threshold.point_lines(f)))
    elif scene == "drag":
        slower = None if args.slower is None else _study_dir(args.slower)
        from granbench.study import longer_bed

        f = friction.from_study(root, slower)
        if args.longer is not None:  # checked before anything is printed
            f["longer"] = longer_bed.from_studies(root, _study_dir(args.longer))
        print("\n".join(friction.drag_lines(f)))
        if "longer" in f:
            print("\n".join(longer_bed.longer_lines(f["longer"])))
    else:
        from granbench.study import mobile_line

        f = from_study(root)
        if args.drag is not None:  # checked before anything is printed
            f["mobile_line"] = mobile_line.from_studies(root, _study_dir(args.drag),
                                                        f["theta_a_deg"])
        print("\n".join(lines(f)))
        if "mobile_line" in f:
            print("\n".join(mobile_line.mobile_lines(f["mobile_line"])))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(f, indent=1, default=float))
    return 0


def cmd_pack(args) -> int:
    from granbench.study.store import Store

    store = Store(_study_dir(args.dir))
    with store.lock():
        path, n = store.pack()
    print(f"{n} records -> {path}")
    return 0


def cmd_compare(args) -> int:
    from granbench.study.compare import compare_tables, grid_sentence, write_compare
    from granbench.study.store import Store

    _study_json(_study_dir(args.dir))
    c = compare_tables(Store(_study_dir(args.dir)))
    if len(c.grid_test):
        print(grid_sentence(c.grid_test))
    print(write_compare(args.dir, c))
    return 0


def cmd_agreement(args) -> int:
    from granbench.study.agreement_table import agreement_table, markdown, markdown_wide

    for d in args.dirs:
        _study_json(_study_dir(d))
    table = agreement_table([_study_dir(d) for d in args.dirs])
    if args.csv:
        table.to_csv(args.csv, index=False)
    print((markdown_wide if args.wide else markdown)(table), end="")
    return 0


def _in_range(name: str, value: float, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise InputError(name, f"expected a number in [{lo:g}, {hi:g}], got {value:g}")


def cmd_plan_compare(args) -> int:
    from granbench.study import agreement, power, spec
    from granbench.study.store import Store

    _in_range("--shift", args.shift, 0.05, 30.0)
    _in_range("--power", args.power, 0.5, 0.99)
    _in_range("--alpha", args.alpha, 0.001, 0.2)
    _in_range("--sims", args.sims, 20, 10000)
    meta = json.loads((_study_dir(args.pilot) / "study.json").read_text())
    if meta["scene"] != "slider":
        raise InputError("PILOT", f"{args.pilot} is a {meta['scene']} study; plans are for "
                         "slider studies")
    grid, engines = meta["grid"], study_engines(meta)
    if args.study:
        planned = spec.load(args.study)
        grid, engines = planned.grid, list(planned.engines)
    if len(engines) < 2:
        raise InputError("--study", "a comparison needs two engines or more; give a study "
                         "file with engines = [...]")
    if not {"delta_theta_deg", "p_star"} <= set(grid):
        raise InputError("--study", "the grid needs delta_theta_deg and p_star")
    pilot = Store(args.pilot)
    decided, _ = agreement.decided_runs(pilot.table("slider"))
    decided = agreement.with_theta_a(decided, pilot.table("tilt"))
    truth = power.fit_truth(decided) if len(decided) else None
    if truth is None:
        raise InputError("PILOT", f"{args.pilot}: its decided runs give no outcome model "
                         "(one outcome only, one Delta-theta, or perfect separation)")
    size = power.size_study(truth, [float(v) for v in grid["delta_theta_deg"]],
                            [float(v) for v in grid["p_star"]], engines, args.shift,
                            args.power, args.alpha, args.sims)
    print(f"model from {len(decided)} decided pilot runs: logit P(slid) = {truth.const:.3f} "
          f"{truth.b_dt:+.3f} dtheta {truth.b_p:+.3f} log10P* {truth.b_pp:+.3f} log10P*^2"
          + (f" {truth.b_a:+.3f} (theta_a - {truth.ta_centre:.2f}); theta_a sd "
             f"{truth.ta_sd:.2f} deg over packings" if truth.b_a else ""))
    print(f"grid {len(grid['delta_theta_deg'])} x {len(grid['p_star'])} on "
          f"{', '.join(engines)}: {size.packings} packings per engine detect "
          f"{args.shift:g} deg with power {size.power:.2f} at alpha {args.alpha:g} "
          f"({size.runs_per_engine} slider runs per engine)")
    return 0
