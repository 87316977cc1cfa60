"""What the remaining skips gain, and whether they change the outcome, measured side by side.

    python -m granbench.bench.skips_bench [--seeds 3] [--parts lateral,rolling,thermo,mpi]
        [--out FILE]

lateral: periodic sides (the default) vs walls on the same small bed size: theta_a over packings
    and wall time per tilt (bed preparation included: walls change the packing too).
rolling: rolling friction 0.1 (the default) vs 0 (no rolling-resistance model): theta_a over
    packings and wall time per tilt.
thermo: one tilt deck as rendered (thermo output once per check) vs the same deck with thermo
    every 10 steps (a hand-written deck's habit): wall time and LIGGGHTS' own output time.
skin: one tilt deck with the neighbour skin at 0.1, 0.25 (as rendered), 0.5 and 1 d, 5
    alternating rounds: median wall time and theta_a from each run's own series.
mpi: the bed pour of 0.1 s of physical time with 1 and 2 MPI ranks at three bed sizes: engine
    steps per second (Loop time in the log), so that settling differences do not count.
LIGGGHTS only. Writes bench/results/skips.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any

from granbench.bench.deck_edits import edited_copy, launch, launch_ok, replace_line
from granbench.engines import get_engine
from granbench.pipeline import run_case
from granbench.scenes import bed as bed_scene
from granbench.scenes.bed import prepare_bed
from granbench.scenes.run import run_scene
from granbench.scenes.tilt import TiltParams

ROOT = Path(__file__).resolve().parents[2]

SMALL = dict(length_d=12.0, width_d=8.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6)
_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps")


def mean_sem(xs: list[float]) -> list[float]:
    xs = [x for x in xs if x == x]
    n = len(xs)
    if n == 0:
        return [math.nan, math.nan]
    m = sum(xs) / n
    s = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1)) if n > 1 else math.nan
    return [m, s / math.sqrt(n)]


def tilt_over_seeds(engine, base: TiltParams, seeds: int, work: Path) -> dict[str, Any]:
    theta, wall = [], []
    for seed in range(seeds):
        p = dataclasses.replace(base, seed=seed)
        t0 = time.perf_counter()
        r = run_scene("tilt", engine, p, work / f"s{seed}", 7200.0)
        wall.append(time.perf_counter() - t0)
        theta.append(r.summary["theta_a_deg"] if r.run.ok else math.nan)
    return {"theta_a_deg": theta, "mean_sem": mean_sem(theta), "wall_s": wall,
            "wall_mean_s": sum(wall) / len(wall)}


def compare(engine, a: TiltParams, b: TiltParams, names: tuple[str, str], seeds: int,
            work: Path) -> dict[str, Any]:
    out = {names[0]: tilt_over_seeds(engine, a, seeds, work / names[0]),
           names[1]: tilt_over_seeds(engine, b, seeds, work / names[1])}
    (ma, sa), (mb, sb) = out[names[0]]["mean_sem"], out[names[1]]["mean_sem"]
    diff, se = mb - ma, math.hypot(sa, sb)
    out["theta_a_change_deg"] = [diff, se]
    out["significant"] = bool(abs(diff) > 2 * se) if se == se else None
    # names[1] is the cheaper variant: the speedup is what choosing it gains
    out["speedup"] = out[names[0]]["wall_mean_s"] / out[names[1]]["wall_mean_s"]
    return out


def loop_time(log: Path) -> tuple[float, int]:
    total, steps = 0.0, 0
    for m in _LOOP.finditer(log.read_text()):
        total += float(m.group(1))
        steps += int(m.group(3))
    return total, steps


def rendered_tilt(engine, base: TiltParams, work: Path) -> Path:
    """The run directory of one tilt as granbench renders it (the deck the edits start from)."""
    r = run_scene("tilt", engine, base, work / "as-rendered", 7200.0)
    if not r.run.ok:
        raise RuntimeError(f"tilt: {r.run.status.value} {r.run.message}")
    return work / "as-rendered" / "tilt"


def median(xs: list[float]) -> float:
    return sorted(xs)[len(xs) // 2]


def thermo_part(engine, base: TiltParams, work: Path, repeats: int = 5) -> dict[str, Any]:
    src = rendered_tilt(engine, base, work)
    out: dict[str, Any] = {"as_rendered": [], "thermo_10": []}
    for k in range(repeats):  # alternating, so that a change of load hits both alike
        for label, every in (("as_rendered", None), ("thermo_10", 10)):
            d = work / f"{label}-{k}"
            edit = (replace_line(r"^thermo +\d+$", f"thermo          {every}", count=None)
                    if every else (lambda text: text))
            wall, status, _ = launch(engine, edited_copy(src, d, edit))
            loop, steps = loop_time(d / "log.lammps")
            out[label].append({"status": status, "wall_s": wall, "loop_s": loop,
                               "steps": steps, "log_bytes": (d / "log.lammps").stat().st_size})
    ratios = sorted(b["wall_s"] / a["wall_s"]
                    for a, b in zip(out["as_rendered"], out["thermo_10"], strict=True))
    out["slowdowns"] = ratios
    out["slowdown_median"] = median(ratios)
    return out


def skin_part(engine, base: TiltParams, work: Path, repeats: int = 5) -> dict[str, Any]:
    from granbench.scenes.tilt import avalanche_angle

    src = rendered_tilt(engine, base, work)
    d_m = base.diameter_m
    rows = {skin_d: {"skin_d": skin_d, "wall_s": [], "theta_a_deg": []}
            for skin_d in (0.1, 0.25, 0.5, 1.0)}
    for k in range(repeats):  # alternating, so that a change of load hits every skin alike
        for skin_d, row in rows.items():
            d = work / f"skin-{skin_d:g}-{k}"
            edit = replace_line(r"^neighbor +\S+ +(\w+)$",
                                rf"neighbor        {skin_d * d_m!r} \1")
            row["wall_s"].append(launch_ok(engine, edited_copy(src, d, edit)))
            series = engine.parse(d)["series"]
            row["theta_a_deg"].append(avalanche_angle(series, base.avalanche_disp_d * d_m))
    for row in rows.values():
        row["wall_median_s"] = median(row["wall_s"])
    ref = rows[0.25]
    for row in rows.values():
        row["speedup_vs_rendered"] = ref["wall_median_s"] / row["wall_median_s"]
    return {"rows": list(rows.values())}


def mpi_part(engine, work: Path) -> list[dict[str, Any]]:
    rows = []
    for length, width in ((30.0, 12.0), (60.0, 24.0), (120.0, 24.0)):
        p = bed_scene.BedParams(length_d=length, width_d=width, max_settle_s=0.1, relax_s=0.0)
        grains = bed_scene.initial_grains(p)
        ctx = bed_scene.bed_context(p, grains)
        row: dict[str, Any] = {"length_d": length, "width_d": width, "n_grains": len(grains)}
        for n in (1, 2):
            rundir = work / f"mpi-{length:g}-{n}"
            t0 = time.perf_counter()
            run, _ = run_case(engine, "bed", ctx, rundir, 7200.0, nprocs=n,
                              params=dataclasses.asdict(p), inputs={"grains": grains})
            wall = time.perf_counter() - t0
            loop, steps = loop_time(rundir / "log.lammps")
            row[f"np{n}"] = {"status": run.status.value, "wall_s": wall, "loop_s": loop,
                             "steps": steps, "steps_per_s": steps / loop if loop else math.nan}
        row["speedup_steps_per_s"] = row["np2"]["steps_per_s"] / row["np1"]["steps_per_s"]
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--parts", default="lateral,rolling,thermo,skin,mpi")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "skips.json")
    args = ap.parse_args(argv)
    engine = get_engine("liggghts")
    doc: dict[str, Any] = json.loads(args.out.read_text()) if args.out.exists() else {}
    doc.update({"engine": "liggghts", "version": engine.find().version, "small_bed": SMALL,
                "seeds": args.seeds})
    base = TiltParams(**SMALL)
    with tempfile.TemporaryDirectory(prefix="granbench-skips-") as tmp:
        work = Path(tmp)
        os.environ["GRANBENCH_CACHE"] = str(work / "cache")
        for part in args.parts.split(","):
            load = os.getloadavg()
            if part == "lateral":
                res = compare(engine, dataclasses.replace(base, lateral="walls"), base,
                              ("walls", "periodic"), args.seeds, work / part)
            elif part == "rolling":
                res = compare(engine, base, dataclasses.replace(base, rolling_friction=0.0),
                              ("rolling_0.1", "rolling_0"), args.seeds, work / part)
            elif part == "thermo":
                prepare_bed(engine, base, work / "bed", 7200.0)
                res = thermo_part(engine, base, work / part)
            elif part == "skin":
                prepare_bed(engine, base, work / "bed", 7200.0)
                res = skin_part(engine, base, work / part)
            elif part == "mpi":
                res = {"rows": mpi_part(engine, work / part)}
            else:
                raise SystemExit(f"--parts: unknown {part!r}")
            doc[part] = {**res, "load_before": load, "load_after": os.getloadavg()}
            print(part, json.dumps(doc[part])[:600], flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(doc, indent=1))
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
