"""Wall time per scene and engine at the default sizes, and what each skip gains at equal
outcome: bed reuse vs re-pouring, early stop vs fixed duration, deep grains frozen vs mobile.

    python -m granbench.bench.scene_bench [--engines liggghts,reference,yade] [--seeds 3] [--quick]
    python -m granbench.bench.scene_bench --scenes drag,point-load [--engines ...] --out FILE

The second form times one run of each named scene per engine at the default parameters (drag:
bed, then the drag at the default P*; point-load: the 2D layer, then the load stage on it).

Writes bench/results/scenes.json (bench/results/scenes_quick.json with --quick, small beds).
Each comparison runs side by side in this one process, so the ratios are measured under the
same machine load; absolute times depend on that load (stated in the file: os.getloadavg).

Equal outcome: a fixed-duration run is post-processed with the early-stop criterion it skipped
(tilt: the avalanche angle from its series; slider: slid when it passed l* within the time the
early-stop run took, stopped otherwise), so both give their result from the same physics. The
frozen-deep-grains comparison changes the physics below the moving layer: it is judged by the
avalanche angle over packings (mean and standard error, both ways).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from granbench.engines import get_engine
from granbench.scenes.bed import prepare_bed
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams
from granbench.scenes.tilt import TiltParams, avalanche_angle

ROOT = Path(__file__).resolve().parents[2]

QUICK = dict(length_d=12.0, width_d=8.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6,
             sigma_star=9.0)


def bed_fields(p: SliderParams) -> dict[str, Any]:
    from granbench.scenes.bed import BedParams

    return {f.name: getattr(p, f.name) for f in dataclasses.fields(BedParams)}


def timed(fn, *args) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def check(result: Any, what: str) -> Any:
    if not result.run.ok:
        raise RuntimeError(f"{what}: {result.run.status.value} {result.run.message}\n"
                           f"{result.run.log_tail}")
    return result


def mean_sem(xs: list[float]) -> tuple[float, float]:
    n = len(xs)
    m = sum(xs) / n
    s = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1)) if n > 1 else math.nan
    return m, s / math.sqrt(n)


def bench_engine(name: str, base: dict[str, Any], seeds: int, work: Path,
                 timing_only: bool = False) -> dict[str, Any]:
    engine = get_engine(name)
    out: dict[str, Any] = {"engine": name, "version": engine.find().version}
    slider = SliderParams(**base)
    tilt_base = TiltParams(**bed_fields(slider))
    os.environ["GRANBENCH_CACHE"] = str(work / name / "cache")

    # bed: pour + settle + level + relax, then the same bed from the cache
    bed, t_pour = timed(prepare_bed, engine, slider, work / name / "bed", 7200.0)
    check(bed, "bed")
    again, t_reuse = timed(prepare_bed, engine, slider, work / name / "bed2", 7200.0)
    out["bed"] = {"n_grains": int(bed.summary["n_grains"]),
                  "packing_fraction": bed.summary["packing_fraction"],
                  "pour_s": t_pour, "reuse_s": t_reuse, "speedup": t_pour / t_reuse}

    # tilt: early stop at the avalanche vs the full sweep to theta_max
    tilt, t_tilt = timed(run_scene, "tilt", engine, tilt_base, work / name / "tilt", 7200.0)
    theta_a = check(tilt, "tilt").summary["theta_a_deg"]
    if timing_only:  # one run per scene: its wall time at this size, no skip comparison
        sp = dataclasses.replace(slider, theta_a_deg=theta_a if theta_a == theta_a else 28.0)
        sl, t_sl = timed(run_scene, "slider", engine, sp, work / name / "slider", 7200.0)
        check(sl, "slider")
        out["tilt"] = {"theta_a_deg": theta_a, "early_stop_s": t_tilt}
        out["slider"] = {"outcome": sl.summary["outcome"], "distance_d": sl.summary["distance_d"],
                         "early_stop_s": t_sl,
                         "followed_s": float(sl.tables["series"].time.iloc[-1])}
        return out
    full = dataclasses.replace(tilt_base, avalanche_disp_d=100.0)
    tfull, t_tfull = timed(run_scene, "tilt", engine, full, work / name / "tilt-full", 7200.0)
    theta_full = avalanche_angle(check(tfull, "tilt full").tables["series"],
                                 tilt_base.avalanche_disp_d * tilt_base.diameter_m)
    out["tilt"] = {"theta_a_deg": theta_a, "early_stop_s": t_tilt,
                   "full_sweep_theta_a_deg": theta_full, "full_sweep_s": t_tfull,
                   "speedup": t_tfull / t_tilt, "theta_max_deg": tilt_base.theta_max_deg}

    # slider at Delta-theta = 3 deg, P* = 0.6 on that bed: early stop vs the whole max_time
    sp = dataclasses.replace(slider, theta_a_deg=theta_a if theta_a == theta_a else 28.0)
    sl, t_sl = timed(run_scene, "slider", engine, sp, work / name / "slider", 7200.0)
    check(sl, "slider")
    t_end = float(sl.tables["series"].time.iloc[-1])
    fixed = dataclasses.replace(sp, l_star=1e4, stop_time_s=10.0)
    sf, t_sf = timed(run_scene, "slider", engine, fixed, work / name / "slider-full", 7200.0)
    s = check(sf, "slider full").tables["series"]
    within = s[s.time <= t_end + 1e-12]
    moved = float(within.x.max() - s.x.iloc[0]) / sp.diameter_m
    out["slider"] = {"outcome": sl.summary["outcome"], "distance_d": sl.summary["distance_d"],
                     "early_stop_s": t_sl, "followed_s": t_end,
                     "fixed_outcome": "slid" if moved >= sp.l_star else "stopped",
                     "fixed_s": t_sf, "fixed_followed_s": float(s.time.iloc[-1]),
                     "speedup": t_sf / t_sl}

    # deep grains frozen (mobile_depth_d = 3) vs all mobile: theta_a over packings
    rows: dict[str, list[float]] = {"mobile": [], "frozen": []}
    times: dict[str, list[float]] = {"mobile": [], "frozen": []}
    for seed in range(seeds):
        for key, depth in (("mobile", 0.0), ("frozen", 3.0)):
            tp = dataclasses.replace(tilt_base, seed=seed, mobile_depth_d=depth)
            prepare_bed(engine, tp, work / name / f"bed-{key}-{seed}", 7200.0)
            r, t = timed(run_scene, "tilt", engine, tp, work / name / f"tilt-{key}-{seed}",
                         7200.0)
            rows[key].append(check(r, f"tilt {key} {seed}").summary["theta_a_deg"])
            times[key].append(t)
    out["frozen_deep"] = {k: {"theta_a_deg": rows[k], "mean_sem": mean_sem(rows[k]),
                              "tilt_s": times[k]} for k in rows}
    out["frozen_deep"]["speedup"] = sum(times["mobile"]) / sum(times["frozen"])
    out["frozen_deep"]["mobile_depth_d"] = 3.0
    return out


def bench_scenes(name: str, scenes: list[str], base: dict[str, Any], work: Path,
                 write) -> dict[str, Any]:
    """One timed run per scene at `base` (default sizes): wall time and the outcome."""
    from granbench.scenes.drag import DragParams
    from granbench.scenes.point_load import PointLoadParams, prepare_layer, run_point_load

    engine = get_engine(name)
    out: dict[str, Any] = {"engine": name, "version": engine.find().version}
    os.environ["GRANBENCH_CACHE"] = str(work / name / "cache")
    for scene in scenes:
        if scene == "drag":
            p = DragParams(**base)
            bed, t_bed = timed(prepare_bed, engine, p, work / name / "drag-bed", 36000.0)
            check(bed, "drag bed")
            r, t = timed(run_scene, "drag", engine, p, work / name / "drag", 36000.0)
            check(r, "drag")
            out["drag"] = {"n_grains": int(bed.summary["n_grains"]), "bed_s": t_bed,
                           "drag_s": t, "p_star": p.p_star,
                           **{k: v for k, v in r.summary.items()
                              if isinstance(v, (int, float, str, bool))}}
        elif scene == "point-load":
            p = PointLoadParams()
            layer, t_layer = timed(prepare_layer, engine, p, work / name / "layer", 36000.0)
            check(layer, "point-load layer")
            r, t = timed(run_point_load, engine, p, work / name / "point-load", 36000.0)
            check(r, "point-load")
            out["point_load"] = {"n_disks": p.n_disks, "layer_s": t_layer, "load_s": t,
                                 **{k: v for k, v in r.summary.items()
                                    if isinstance(v, (int, float, str, bool))}}
        else:
            raise SystemExit(f"--scenes: unknown scene {scene!r}; allowed: drag, point-load")
        write(out)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engines", default="liggghts,reference,yade")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="small beds (minutes, not hours)")
    ap.add_argument("--timing-only", action="store_true",
                    help="one run per scene (bed, tilt, slider): wall times, no comparisons")
    ap.add_argument("--scenes", default="",
                    help="time one run of each of these scenes (drag, point-load) instead")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    if args.scenes:
        return main_scenes(args)
    base = dict(QUICK) if args.quick else {}
    out = args.out or ROOT / "bench" / "results" / (
        "scenes_quick.json" if args.quick else "scenes.json")
    doc: dict[str, Any] = {"sizes": "quick" if args.quick else "default",
                           "base": base, "load_before": os.getloadavg(), "engines": {}}
    with tempfile.TemporaryDirectory(prefix="granbench-scenes-") as tmp:
        for name in args.engines.split(","):
            t0 = time.perf_counter()
            doc["engines"][name] = bench_engine(name, base, args.seeds, Path(tmp),
                                                args.timing_only)
            doc["engines"][name]["total_s"] = time.perf_counter() - t0
            print(json.dumps(doc["engines"][name], indent=1), flush=True)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(doc, indent=1))
    doc["load_after"] = os.getloadavg()
    out.write_text(json.dumps(doc, indent=1))
    print(f"-> {out}")
    return 0


def main_scenes(args: argparse.Namespace) -> int:
    out = args.out or ROOT / "bench" / "results" / "scenes_default_extra.json"
    doc: dict[str, Any] = {"sizes": "default", "scenes": args.scenes,
                           "load_before": os.getloadavg(), "engines": {}}
    if out.exists():  # keep what earlier invocations measured for other engines
        doc["engines"] = json.loads(out.read_text()).get("engines", {})

    def write(partial: dict[str, Any]) -> None:
        doc["engines"][partial["engine"]] = {**doc["engines"].get(partial["engine"], {}),
                                             **partial}
        doc["load_now"] = os.getloadavg()
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(".tmp")  # atomic: a reader never sees half a file
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(out)
        print(json.dumps(partial, indent=1), flush=True)

    with tempfile.TemporaryDirectory(prefix="granbench-scenes-") as tmp:
        for name in args.engines.split(","):
            bench_scenes(name, args.scenes.split(","), {}, Path(tmp), write)
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
