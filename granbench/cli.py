"""The `granbench` command line.

Every user error ends as one line `granbench: error: <field>: <what is allowed>` and exit
status 2, before anything is run; a failed check or run exits 1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

from granbench import __version__, catalog
from granbench.cli_study import (
    cmd_agreement,
    cmd_compare,
    cmd_export,
    cmd_findings,
    cmd_pack,
    cmd_plan_compare,
    cmd_report,
    cmd_run,
    cmd_status,
)
from granbench.engines import ENGINES, get_engine
from granbench.errors import GranbenchError, InputError, Interrupted
from granbench.params import parse_set_options
from granbench.study import slurm
from granbench.verify import checks, suite


def _timeout(text: str) -> float:
    """--timeout: a finite number of seconds > 0 (nan would disable it, 0 fail every run)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: a finite number of seconds > 0")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other input error
        self.exit(2, f"granbench: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="granbench", description=(
        "Objects sliding on granular slopes, studied with LIGGGHTS, YADE and a numpy "
        "reference DEM."))
    p.add_argument("--version", action="version", version=f"granbench {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    d = sub.add_parser("doctor", help="find each engine, print path and version")
    d.add_argument("--engine", action="append", choices=ENGINES,
                   help="check only this engine (repeatable)")

    r = sub.add_parser("render", help="write a case's or scene's deck without running it")
    r.add_argument("case", help=f"one of {', '.join(catalog.CATALOG)}")
    r.add_argument("--engine", required=True, help=f"one of {', '.join(ENGINES)}")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a parameter (repeatable); see `granbench params CASE`")
    r.add_argument("-o", "--out", required=True, type=Path, help="output directory")

    rs = sub.add_parser("run-scene", help="run one scene once and write its result table")
    rs.add_argument("scene", help="one of " + ", ".join(
        n for n, e in catalog.CATALOG.items() if e.kind == "scene"))
    rs.add_argument("--engine", required=True, help=f"one of {', '.join(ENGINES)}")
    rs.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a parameter (repeatable); see `granbench params SCENE`")
    rs.add_argument("--seed", type=int, help="packing number (same as --set seed=N)")
    rs.add_argument("--timeout", type=_timeout, default=3600.0, help="wall-clock limit per run [s]")
    rs.add_argument("--nprocs", type=int, default=1, help="processes per engine run: LIGGGHTS "
                    "MPI ranks (mpirun), YADE threads; the reference runs on one core")
    rs.add_argument("-o", "--out", required=True, type=Path, help="output directory")

    pa = sub.add_parser("params", help="list a case's parameters, units and allowed ranges")
    pa.add_argument("case")

    st = sub.add_parser("run", help="run a study file (grid x packings), resumable")
    st.add_argument("study", type=Path, help="a study TOML file, e.g. studies/quick.toml")
    st.add_argument("--engine", help="override the study's engine; with `engines = [...]`, "
                    "run only this one of them")
    st.add_argument("--workers", type=int, help="parallel runs (default: number of cores; "
                    "with --scheduler: as many as the cluster takes)")
    st.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed "
                    "cluster: tcp://HOST:PORT or a scheduler JSON file (docs/dask.md)")
    slurm.add_arguments(st)
    st.add_argument("--out", help="study directory (default: the study's `out`)")
    st.add_argument("--retry-failed", action="store_true", help="run failed runs again")
    st.add_argument("--dry-run", action="store_true", help="validate and list, run nothing")
    st.add_argument("--timeout", type=_timeout, default=3600.0, help="wall-clock limit per run [s]")
    st.add_argument("--nprocs", type=int, help="processes per run (default: the study's "
                    "`nprocs`, else 1); local workers default to the cores / nprocs")

    ss = sub.add_parser("status", help="done / failed / pending counts of a study directory")
    ss.add_argument("dir", type=Path)
    ss.add_argument("--forecast", action="store_true", help="adaptive studies: how many "
                    "more runs the design will take, replayed from the current estimates")
    rp = sub.add_parser("report", help="figures and an HTML page from a study directory")
    rp.add_argument("dir", type=Path)
    rp.add_argument("--longer", type=Path, metavar="DIR", help="drag: the same drag on a "
                    "longer bed, drawn on the same mu(P*) figure")

    cp = sub.add_parser("compare", help="per engine: the same grid points' outcomes with "
                        "intervals, agreement flags, wall time (DIR/compare/index.html)")
    cp.add_argument("dir", type=Path)

    ag = sub.add_parser("agreement", help="the engines' agreement in one table from "
                        "comparison study directories (slider, point-load, drag)")
    ag.add_argument("dirs", type=Path, nargs="+")
    ag.add_argument("--csv", type=Path, help="also write the table as CSV")
    ag.add_argument("--wide", action="store_true", help="one column per engine")

    pc = sub.add_parser("plan-compare", help="packings a slider comparison needs to detect a "
                        "Delta-theta shift, simulated from a pilot study's outcomes")
    pc.add_argument("pilot", type=Path, help="a slider study directory (any engines)")
    pc.add_argument("--study", type=Path, help="the planned study file (its grid and engines; "
                    "default: the pilot's)")
    pc.add_argument("--shift", type=float, default=1.0, help="shift to detect [deg]")
    pc.add_argument("--power", type=float, default=0.8, help="power wanted (0.5 to 0.99)")
    pc.add_argument("--alpha", type=float, default=0.05, help="test level (0.001 to 0.2)")
    pc.add_argument("--sims", type=int, default=200, help="simulated studies per evaluation")

    bn = sub.add_parser("bench", help="benchmarks: stability | overhead | accuracy | sampling "
                        "| faults | report (see granbench bench -h)", add_help=False)
    bn.add_argument("args", nargs=argparse.REMAINDER)

    fd = sub.add_parser("findings", help="the paper's claims as statistics with intervals "
                        "(slider: the stability diagram; drag: mu(P*); point-load: the "
                        "threshold against Delta-theta)")
    fd.add_argument("dir", type=Path)
    fd.add_argument("--slower", type=Path, metavar="DIR",
                    help="drag: the same study at a lower speed (the quasi-static check)")
    fd.add_argument("--longer", type=Path, metavar="DIR",
                    help="drag: the same drag on a longer bed (the heavy end after the dig-in)")
    fd.add_argument("--drag", type=Path, metavar="DIR",
                    help="slider: a drag study of the same material, whose mu(P*) draws the "
                    "Amontons-Coulomb line on the mobile bed")
    fd.add_argument("--json", type=Path, help="also write them as JSON")

    pk = sub.add_parser("pack", help="fold a study's records into DIR/records.jsonl.gz (the "
                        "compact form committed under data/)")
    pk.add_argument("dir", type=Path)

    ex = sub.add_parser("export", help="a study's runs as one tidy CSV table")
    ex.add_argument("dir", type=Path)
    ex.add_argument("--csv", required=True, type=Path, help="output file")

    v = sub.add_parser("verify", help="run the contact-level verification cases")
    v.add_argument("--engine", action="append", help="engine to verify (repeatable); "
                   "default: every engine that is installed")
    v.add_argument("--case", action="append", metavar="NAME",
                   help=f"only these items (repeatable): {', '.join(suite.item_names())}")
    v.add_argument("--json", type=Path, help="write the rows as JSON")
    v.add_argument("--workdir", type=Path, help="keep run directories here")
    return p


def cmd_doctor(args) -> int:
    missing = []
    for name in args.engine or ENGINES:
        eng = get_engine(name)
        found = eng.find()
        if found is None:
            missing.append(eng)
            print(f"{name:9s} MISSING   {eng.missing_message()}")
        else:
            print(f"{name:9s} {found.path}   {found.version}")
    mpirun = shutil.which("mpirun")
    print(f"{'mpirun':9s} {mpirun or 'not found (LIGGGHTS runs serially)'}")
    if missing:
        names = ", ".join(e.name for e in missing)
        print(f"granbench: missing: {names}; `make setup` installs them as root", file=sys.stderr)
        return 1
    return 0


def cmd_render(args) -> int:
    from granbench.pipeline import render_deck

    params = catalog.params_for(args.case, parse_set_options(args.set))
    eng = get_engine(args.engine)
    entry = catalog.entry(args.case)
    context, inputs = entry.build(params)
    print(render_deck(eng, entry.template, context, _mkdir(args.out), inputs))
    return 0


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def cmd_run_scene(args) -> int:
    from granbench.scenes.run import run_scene, write_result

    if catalog.entry(args.scene).kind != "scene":
        raise InputError("SCENE", f"{args.scene!r} is a verification case; scenes: " + ", ".join(
            n for n, e in catalog.CATALOG.items() if e.kind == "scene"))
    overrides = parse_set_options(args.set)
    if args.seed is not None:
        overrides["seed"] = str(args.seed)
    params = catalog.params_for(args.scene, overrides)
    eng = get_engine(args.engine)
    # run_scene refuses a bad nprocs before it creates the output directory
    result = run_scene(args.scene, eng, params, args.out, args.timeout, nprocs=args.nprocs)
    path = write_result(result, args.out)
    for key, value in result.summary.items():
        print(f"{key:20s} {value}")
    print(f"{'status':20s} {result.run.status.value} ({result.run.message})")
    print(f"{'result':20s} {path}")
    return 0 if result.run.ok else 1


def cmd_params(args) -> int:
    from granbench.params import allowed, fields_of

    params_type = catalog.entry(args.case).params_type
    for name, f in fields_of(params_type).items():
        print(f"{name:24s} default {f.default!r:12}  {allowed(f)}  -- {f.metadata['doc']}")
    return 0


def cmd_verify(args) -> int:
    for n in args.case or []:
        if n not in suite.item_names():
            raise InputError("--case", f"unknown item {n!r}; allowed: "
                             + ", ".join(suite.item_names()))
    names = args.engine or [n for n in ENGINES if get_engine(n).locate() is not None]
    engines = [get_engine(n) for n in names]
    if not engines:
        raise InputError("--engine", "no engine is installed; run `granbench doctor`")
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="granbench-verify-"))
    print(checks.header())

    def show(row: checks.Row) -> None:
        print(checks.line(row), flush=True)

    rows = suite.run_suite(engines, workdir, args.case, on_row=show)
    # Rows against an analytic answer set the exit status. Engine-against-engine rows (no
    # analytic answer) are measurements reported beside them: agree for engines on the same
    # Mindlin no-slip history, law_gap (never judged) across the total and incremental ones,
    # 3.0 % apart in spin on the sticking oblique impact (docs/verify-checks.md).
    analytic = [r for r in rows if r.check not in checks.ACROSS]
    agree = [r for r in rows if r.check == checks.AGREE]
    gaps = [r for r in rows if r.check == checks.LAW_GAP]
    failed = [r for r in analytic if not r.passed]
    if len(engines) < 2 and any(suite.item(n).agree for n in {r.case for r in rows}):
        print("agree rows (engines against each other, no analytic answer) need two engines")
    if agree:
        off = sorted({f"{r.engine} vs {r.against}" for r in agree if not r.passed})
        print(f"engine agreement (reported, not in the exit status): "
              f"{sum(r.passed for r in agree)}/{len(agree)} rows within 1 %"
              + (f"; apart: {', '.join(off)}" if off else ""))
    if gaps:
        print(f"across the two Mindlin histories (different laws, reported only): "
              f"{len(gaps)} rows, {100 * min(r.rel_error for r in gaps):.1f}-"
              f"{100 * max(r.rel_error for r in gaps):.1f} % apart")
    print(f"{len(analytic) - len(failed)}/{len(analytic)} analytic checks passed; runs in "
          f"{workdir}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([r.as_json() for r in rows], indent=1))
    return 1 if failed else 0


def cmd_bench(args) -> int:
    from granbench.bench.__main__ import main as bench_main

    return bench_main(args.args)


COMMANDS = {"doctor": cmd_doctor, "render": cmd_render, "params": cmd_params,
            "verify": cmd_verify, "run-scene": cmd_run_scene, "run": cmd_run,
            "status": cmd_status, "report": cmd_report, "compare": cmd_compare,
            "agreement": cmd_agreement,
            "export": cmd_export, "bench": cmd_bench, "findings": cmd_findings,
            "pack": cmd_pack, "plan-compare": cmd_plan_compare}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["bench"]:  # its own parser, options included (`granbench bench -h`)
        return cmd_bench(argparse.Namespace(args=argv[1:]))
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except InputError as exc:
        print(f"granbench: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:  # the one line a stopped study prints
        print(exc, file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:  # Ctrl-C outside a study's run loop: nothing was left running
        print("interrupted", file=sys.stderr)
        return 130
    except GranbenchError as exc:
        print(f"granbench: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:  # output piped into `head`: not an error of ours
        sys.stdout = open(os.devnull, "w")
        return 0
    except OSError as exc:  # the file system failed us (read-only, full, gone): one line
        print(f"granbench: {exc.filename or '?'}: {exc.strerror or exc}", file=sys.stderr)
        return 1
