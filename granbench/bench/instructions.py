"""Instructions per particle-step of the reference's 3D step and of LIGGGHTS, under callgrind.

The speed ratio of reference_bench.py is a ratio of seconds, and it moved with the host from
0.44x to 1.14x with the same code (docs/performance.md). Instructions executed are the same
for the same binaries and inputs whatever else the machine does, so this bench counts them
(valgrind --tool=callgrind, the Ir total) on the 3D bench bed (bed3d.py: 2500 spheres,
periodic, base wall), for the reference on its fused and its generic contact path and for
LIGGGHTS on the identical bed. Each count is the difference of two processes that differ
only in the number of timed steps (`short` and `long` after the same `settle`), so start-up,
imports and reading the bed cancel. valgrind's virtual CPU has AVX2 and no AVX-512, so
numpy takes its AVX2 loops here whatever the host has (recorded per run).

What it does not measure: time per instruction. The fused path executes 1.4x fewer
instructions than the generic one but runs 1.5-2.3x faster (fewer temporaries, less memory
traffic), so an instruction ratio is not a speed ratio; it is the host-independent part.

    python -m granbench.bench.instructions [--n 2500] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from granbench.bench import bed3d, liggghts_run, report

ROOT = Path(__file__).resolve().parents[2]
TOTALS_RE = re.compile(r"^totals:\s+(\d+)", re.M)


def callgrind_total(text: str) -> int:
    """The Ir total of a callgrind output file (its `totals:` line)."""
    m = TOTALS_RE.search(text)
    if m is None:
        raise ValueError("no 'totals:' line in the callgrind output")
    return int(m.group(1))


def per_particle_step(ir_short: int, ir_long: int, short: int, long: int, n: int) -> float:
    """Instructions of the (long - short) extra steps, per particle and step."""
    if long <= short or ir_long <= ir_short:
        raise ValueError(f"the long run ({long} steps, {ir_long} Ir) must exceed the short "
                         f"one ({short} steps, {ir_short} Ir)")
    return (ir_long - ir_short) / ((long - short) * n)


def _counted(cmd: list[str], cwd: Path, tag: str) -> tuple[int, str]:
    """Run cmd under callgrind; (Ir total, the program's stdout)."""
    out = cwd / f"callgrind.{tag}"
    proc = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                           *cmd], cwd=cwd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{tag} under callgrind exited {proc.returncode}: "
                           f"{proc.stderr.strip().splitlines()[-1:]}")
    return callgrind_total(out.read_text()), proc.stdout


def child(bed_file: str, settle: int, steps: int, path: str) -> None:
    """The counted reference process: the saved bed, `settle` steps, then `steps`."""
    d = np.load(bed_file)
    bed = bed3d.Bed3D(d["x"], d["r"], float(d["lx"]), float(d["ly"]), float(d["lz"]), 0,
                      True, 0.0, 0.0)
    sim = bed3d.timed_simulation(bed, generic=path == "generic")
    sim.run(settle, 0, 1000)
    builds = sim.nl.builds
    out = sim.run(steps, 0, 1000)
    try:  # where numpy keeps its runtime CPU features (numpy 2, else 1.x)
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:
        from numpy.core._multiarray_umath import __cpu_features__ as feats
    print(json.dumps({"status": out.status, "contacts": sim.n_contacts(),
                      "builds": sim.nl.builds - builds,
                      "numpy_avx512f": bool(feats.get("AVX512F")),
                      "numpy_avx2": bool(feats.get("AVX2"))}))


def count_reference(work: Path, settle: int, short: int, long: int, n: int,
                    path: str) -> dict:
    runs = {}
    for steps in (short, long):
        cmd = [sys.executable, "-m", "granbench.bench.instructions", "--child",
               str(work / "bed.npz"), str(settle), str(steps), path]
        ir, stdout = _counted(cmd, work, f"{path}{steps}")
        info = json.loads(stdout.strip().splitlines()[-1])
        if info["status"] != "ok":
            raise RuntimeError(f"reference {path} run of {steps} steps: {info['status']}")
        runs[steps] = {"ir": ir, **info}
    return {"path": path, "ir_short": runs[short]["ir"], "ir_long": runs[long]["ir"],
            "ir_per_particle_step": per_particle_step(runs[short]["ir"], runs[long]["ir"],
                                                      short, long, n),
            "contacts_end": runs[long]["contacts"],
            "neighbour_builds_long": runs[long]["builds"],
            "numpy_avx512f": runs[long]["numpy_avx512f"],
            "numpy_avx2": runs[long]["numpy_avx2"]}


def count_liggghts(work: Path, bed: bed3d.Bed3D, settle: int, short: int, long: int) -> dict:
    runs = {}
    for steps in (short, long):
        deck, _, data = bed3d.liggghts_decks(bed, settle, steps)
        (work / "bed.data").write_text(data)
        (work / f"in.{steps}").write_text(deck)
        ir, _ = _counted(["liggghts", "-in", f"in.{steps}", "-log", f"log.{steps}",
                          "-echo", "none", "-screen", "none"], work, f"liggghts{steps}")
        log = (work / f"log.{steps}").read_text()
        liggghts_run._check(log, bed.n, bed.mass, 2)  # the intended bed, atom for atom
        builds = re.findall(r"Neighbor list builds = (\d+)", log)
        runs[steps] = {"ir": ir, "builds": int(builds[-1]) if builds else None}
    return {"ir_short": runs[short]["ir"], "ir_long": runs[long]["ir"],
            "ir_per_particle_step": per_particle_step(runs[short]["ir"], runs[long]["ir"],
                                                      short, long, bed.n),
            "neighbour_builds_long": runs[long]["builds"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", nargs=4, metavar=("BED", "SETTLE", "STEPS", "PATH"),
                    help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, default=2500)
    ap.add_argument("--settle", type=int, default=50, help="steps before either count")
    ap.add_argument("--short", type=int, default=100)
    ap.add_argument("--long", type=int, default=400)
    ap.add_argument("--quick", action="store_true",
                    help="200 spheres poured for 0.01 s, 10 / 30 steps: a smoke run")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.child:
        bed_file, settle, steps, path = args.child
        child(bed_file, int(settle), int(steps), path)
        return 0
    missing = [exe for exe in ("valgrind", "liggghts") if shutil.which(exe) is None]
    if missing:
        print(f"instructions: needs {' and '.join(missing)} on PATH", file=sys.stderr)
        return 2
    presettle = 0.4
    if args.quick:
        args.n, args.settle, args.short, args.long, presettle = 200, 5, 10, 30, 0.01
    if args.out is None:
        name = "instructions_quick.json" if args.quick else "instructions.json"
        args.out = ROOT / "bench" / "results" / name
    w0 = time.perf_counter()
    bed = bed3d.settle(args.n, presettle)
    res: dict = {"bed": bed3d.bed_description([args.n]) | {
        "n": bed.n, "presettled": bed.settled, "settle_steps": args.settle,
        "short_steps": args.short, "long_steps": args.long},
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "valgrind": subprocess.run(["valgrind", "--version"], capture_output=True,
                                               text=True).stdout.strip()}}
    with tempfile.TemporaryDirectory(prefix="granbench-ir-") as tmp:
        work = Path(tmp)
        np.savez(work / "bed.npz", x=bed.x, r=bed.radius, lx=bed.lx, ly=bed.ly, lz=bed.lz)
        for path in ("fused", "generic"):
            r = res[f"reference_{path}"] = count_reference(work, args.settle, args.short,
                                                           args.long, bed.n, path)
            print(f"reference {path}: {r['ir_per_particle_step']:.0f} instructions per "
                  f"particle-step (numpy AVX-512 {r['numpy_avx512f']})", flush=True)
        lg = res["liggghts"] = count_liggghts(work, bed, args.settle, args.short, args.long)
        print(f"LIGGGHTS: {lg['ir_per_particle_step']:.0f} instructions per particle-step",
              flush=True)
    for path in ("fused", "generic"):  # as reference_bench's ratios: above 1, the reference
        res[f"ratio_{path}"] = (lg["ir_per_particle_step"]
                                / res[f"reference_{path}"]["ir_per_particle_step"])
    res["fused_over_generic"] = (res["reference_generic"]["ir_per_particle_step"]
                                 / res["reference_fused"]["ir_per_particle_step"])
    res["wall_s"] = time.perf_counter() - w0
    print(f"LIGGGHTS / reference instructions: fused {res['ratio_fused']:.2f}, generic "
          f"{res['ratio_generic']:.2f}; generic / fused {res['fused_over_generic']:.2f}")
    print(f"wrote {report.write_json(args.out, res)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
