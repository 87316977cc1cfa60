"""One slider study point, naive deck against granbench's, side by side at the default size.

    python -m granbench.bench.naive_slider [--engine liggghts] [--seeds 0,1] [--out FILE]

naive: pour a fresh bed for the run, follow the plate for the whole max_time, dump every grain
at every sample (what a hand-written deck does, so that the outcome can be decided afterwards).
granbench: the prepared bed from the cache, stop as soon as the outcome is known, write only
the plate's series. Both share every physical parameter (bed, timestep, the whole bed mobile), so
the outcome must be the same: the fixed-duration run is judged by the early-stop criterion
afterwards (slid if it passed l* within the early run's time) and at its end.

The factor per optimisation is measured on the same runs: bed reuse (pour / reuse), early stop
(fixed / early), limited dumps (fixed with dumps + parsing them / fixed). Wall time and CPU time
of the engine processes (resource.getrusage of the children: less sensitive to the load of a
shared machine) are both reported. Writes bench/results/naive_slider.json and adds its headline
to bench/results/scenes.json under "naive_vs_optimised".
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any

from granbench.bench.deck_edits import edited_copy, launch_ok, replace_line
from granbench.bench.scene_accuracy import timed
from granbench.engines import get_engine
from granbench.parse.liggghts_dump import read_dump
from granbench.scenes.bed import prepare_bed
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams, slider_context

ROOT = Path(__file__).resolve().parents[2]

DUMP_COLUMNS = "id type x y z vx vy vz fx fy fz omegax omegay omegaz radius"


def ok(result: Any, what: str) -> Any:
    if not result.run.ok:
        raise RuntimeError(f"{what}: {result.run.status.value} {result.run.message}")
    return result


def with_dumps(rundir: Path, every: int) -> Path:
    """A copy of a rendered slider run directory whose deck also dumps every grain and the plate
    every `every` steps from the start (the naive deck's full dumps)."""
    anchor = "variable        nstep equal step"
    dump = f"dump            naive all custom {every} dump.grains {DUMP_COLUMNS}"
    naive = rundir.parent / (rundir.name + "-dumps")
    edited_copy(rundir, naive, replace_line(f"^{re.escape(anchor)}$", f"{anchor}\n{dump}"))
    return naive


def run_naive(engine, rundir: Path, timeout_s: float) -> tuple[Any, int]:
    """Launch the dumped deck and read everything it wrote (series and every dump frame)."""
    launch_ok(engine, rundir / "deck.in", timeout_s)
    tables = engine.parse(rundir)
    dump = read_dump(rundir / "dump.grains")
    return tables, int(dump.step.nunique())


def one_point(engine, p: SliderParams, work: Path) -> dict[str, Any]:
    os.environ["GRANBENCH_CACHE"] = str(work / "cache")
    bed, t_pour, c_pour = timed(prepare_bed, engine, p, work / "bed", 7200.0)
    ok(bed, "bed")
    again, t_reuse, c_reuse = timed(prepare_bed, engine, p, work / "bed2", 7200.0)
    early, t_early, c_early = timed(run_scene, "slider", engine, p, work / "early", 7200.0)
    ok(early, "early stop")
    t_end = float(early.tables["series"].time.iloc[-1])
    fixed_p = dataclasses.replace(p, l_star=1e4, stop_time_s=10.0)
    fixed, t_fixed, c_fixed = timed(run_scene, "slider", engine, fixed_p, work / "fixed",
                                    7200.0)
    s = ok(fixed, "fixed duration").tables["series"]
    moved = float(s[s.time <= t_end + 1e-12].x.max() - s.x.iloc[0]) / p.diameter_m
    every = int(slider_context(p, bed.tables["bed"], bed.summary["surface_height_m"])
                ["sample_every"])
    naive_dir = with_dumps(work / "fixed" / "slider", every)
    (tables, frames), t_naive, c_naive = timed(run_naive, engine, naive_dir, 7200.0)
    naive_s = tables["series"]
    naive_moved = float(naive_s[naive_s.time <= t_end + 1e-12].x.max()
                        - naive_s.x.iloc[0]) / p.diameter_m
    row = {
        "seed": p.seed, "n_grains": int(bed.summary["n_grains"]),
        "outcome": early.summary["outcome"], "distance_d": early.summary["distance_d"],
        "followed_s": t_end, "fixed_followed_s": float(s.time.iloc[-1]),
        "fixed_outcome": "slid" if moved >= p.l_star else "stopped",
        "fixed_final_distance_d": float(s.x.iloc[-1] - s.x.iloc[0]) / p.diameter_m,
        "naive_outcome": "slid" if naive_moved >= p.l_star else "stopped",
        "naive_frames": frames,
        "wall_s": {"pour": t_pour, "reuse": t_reuse, "early": t_early, "fixed": t_fixed,
                   "fixed_dumps": t_naive},
        "cpu_s": {"pour": c_pour, "reuse": c_reuse, "early": c_early, "fixed": c_fixed,
                  "fixed_dumps": c_naive},
    }
    for kind in ("wall_s", "cpu_s"):
        t = row[kind]
        naive, opt = t["pour"] + t["fixed_dumps"], t["reuse"] + t["early"]
        row[kind.replace("_s", "_factor")] = {
            "naive_s": naive, "optimised_s": opt, "factor": naive / opt,
            "parts": {"bed_reuse": (t["pour"] + t["early"]) / opt,
                      "early_stop": t["fixed"] / t["early"],
                      "limited_dumps": t["fixed_dumps"] / t["fixed"]}}
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="liggghts")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "naive_slider.json")
    args = ap.parse_args(argv)
    engine = get_engine(args.engine)
    doc: dict[str, Any] = {"engine": args.engine, "version": engine.find().version,
                           "point": {"delta_theta_deg": 3.0, "p_star": 0.6},
                           "load_before": os.getloadavg(), "rows": []}
    # theta_a = 22.77 deg: the default bed's measured avalanche angle (bench/results/scenes.json)
    base = SliderParams(theta_a_deg=22.77)
    with tempfile.TemporaryDirectory(prefix="granbench-naive-") as tmp:
        for seed in [int(s) for s in args.seeds.split(",")]:
            row = one_point(engine, dataclasses.replace(base, seed=seed),
                            Path(tmp) / str(seed))
            doc["rows"].append(row)
            print(json.dumps(row, indent=1), flush=True)
            args.out.write_text(json.dumps(doc, indent=1))
    doc["load_after"] = os.getloadavg()
    rows = doc["rows"]
    for kind in ("wall_factor", "cpu_factor"):
        naive = sum(r[kind]["naive_s"] for r in rows)
        opt = sum(r[kind]["optimised_s"] for r in rows)
        doc[kind] = {"naive_s": naive, "optimised_s": opt, "factor": naive / opt,
                     "parts": {k: sum(r[kind]["parts"][k] for r in rows) / len(rows)
                               for k in rows[0][kind]["parts"]}}
    doc["same_outcome"] = all(r["outcome"] == r["fixed_outcome"] == r["naive_outcome"]
                              for r in rows)
    args.out.write_text(json.dumps(doc, indent=1))
    scenes = ROOT / "bench" / "results" / "scenes.json"
    if scenes.exists() and args.engine == "liggghts":
        s = json.loads(scenes.read_text())
        s["naive_vs_optimised"] = {**doc["wall_factor"], "cpu": doc["cpu_factor"],
                                   "same_outcome": doc["same_outcome"],
                                   "source": "bench/results/naive_slider.json"}
        scenes.write_text(json.dumps(s, indent=1))
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
