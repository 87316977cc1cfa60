"""Run time against error for the scene quantities: the avalanche angle theta_a (scene tilt),
the point-load threshold P* (point-load), drag mu (drag) and the slider's travel (slider),
each swept over the numerics that matter
(granbench.bench.scene_knobs), against a converged reference value with its statistical error.

Per seed the base packing is prepared once and the base run (every knob at its default) is made
once: it is the default point of every knob. A paired knob runs its other values on that same
packing, and its error is the mean over seeds of q(value) - q(reference) with the standard error
of those paired differences (the packing's scatter cancels). A knob that changes the packing
prepares it anew per value: error = mean q(value) - mean q(reference), standard error from both
samples. A run that fails is counted and never used as a value; an ok run without the event
(no avalanche before theta_max, no destabilization before p_star_max) is counted as `n_nan`.

Per knob: the Pareto front of (wall time, |relative error|); each value's BOUND, |relative
error| + 2 standard errors (the error the data show it stays under); the cheapest GOOD value,
one with no failed run, no more event-less runs than the reference, no measured bias (|error|
> 2 SE) and a bound within 1 % ("1pct") or, where no value of the knob resolves 1 %, within
the best bound any value resolves ("best_reachable", stated as best_bound): a value is good
because the data show it accurate, never because its noise hides its error. Then the shipped
default's cost against that value (meets_target: the default is good and costs at most 1.5x).
Wall time is that of the scene stage (tilt or load run, granbench's render and parse
included); preparing a packing is reported apart (prepare_wall_s), as a study prepares it once
per packing and reuses it for every run on it.
"""

from __future__ import annotations

import dataclasses
import math
import os
import resource
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from granbench.bench.scene_knobs import (
    COST_TARGET,
    FULL_SEEDS,
    QUICK_SEEDS,
    TARGET,
    Knob,
    SceneSpec,
    specs,
)
from granbench.engines.base import Engine
from granbench.errors import InputError
from granbench.params import as_dict
from granbench.runner import RunResult
from granbench.scenes.bed import prepare_bed
from granbench.scenes.point_load import prepare_layer
from granbench.scenes.run import run_scene
from granbench.scenes.stage import SceneResult

SCENES = ("tilt", "point-load", "drag", "slider")
TIMEOUT_S = 1800.0
NAN = math.nan


@contextmanager
def bench_cache(root: Path) -> Iterator[None]:
    """Prepared beds go under the work directory: a fresh one measures the preparation cost,
    and a rerun with the same --work reuses them."""
    old = os.environ.get("GRANBENCH_CACHE")
    os.environ["GRANBENCH_CACHE"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("GRANBENCH_CACHE", None)
        else:
            os.environ["GRANBENCH_CACHE"] = old


def cpu_seconds() -> float:
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                  resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def timed(fn: Callable[..., Any], *args: Any, **kw: Any) -> tuple[Any, float, float]:
    """The result, its wall time and its CPU time (this process and the engine process: on a
    shared machine the CPU time is the cost that the load does not stretch)."""
    t0, c0 = time.perf_counter(), cpu_seconds()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0, cpu_seconds() - c0


def prepare(engine: Engine, spec: SceneSpec, p: Any, outdir: Path) -> tuple[SceneResult, float]:
    fn = prepare_layer if spec.scene == "point-load" else prepare_bed
    res, wall, _ = timed(fn, engine, p, outdir, TIMEOUT_S)
    return res, wall


def _row(spec: SceneSpec, engine: Engine, knob: Knob, value: Any, seed: int,
         run: RunResult, summary: dict[str, Any], wall_s: float, prepare_wall_s: float,
         stage: str, n_grains: int = 0, cpu_s: float = NAN) -> dict[str, Any]:
    q = summary.get(spec.quantity, NAN) if run.ok else NAN
    return {"scene": spec.scene, "engine": engine.name, "quantity": spec.quantity,
            "knob": knob.name, "value": value, "seed": seed, "status": run.status.value,
            "quantity_value": float(q) if q is not None else NAN, "wall_s": wall_s,
            "engine_wall_s": run.wall_s, "cpu_s": cpu_s, "prepare_wall_s": prepare_wall_s,
            "shared": False, "failed_stage": "" if run.ok else stage, "n_grains": n_grains,
            "packing_fraction": summary.get("packing_fraction", NAN),
            "relax_slope_change_deg": summary.get("relax_slope_change_deg", NAN),
            "message": "" if run.ok else run.message[:200]}


def _stage(engine: Engine, spec: SceneSpec, knob: Knob, value: Any, seed: int, p: Any,
           prepared: SceneResult, prep_wall: float, outdir: Path) -> dict[str, Any]:
    if not prepared.run.ok:
        return _row(spec, engine, knob, value, seed, prepared.run, {}, NAN, prep_wall,
                    "prepare")
    res, wall, cpu = timed(run_scene, spec.scene, engine, p, outdir, TIMEOUT_S,
                            prepared=prepared)
    return _row(spec, engine, knob, value, seed, res.run, res.summary, wall, prep_wall, "run",
                len(prepared.tables["bed"]), cpu)


def sweep_scene(engine: Engine, spec: SceneSpec, seeds: int, work: Path,
                log: Callable[[str], None],
                progress: Callable[[list[dict[str, Any]]], None] | None = None
                ) -> list[dict[str, Any]]:
    """One row per (knob, value, seed); the base run appears once under every knob (shared).
    `progress(rows)` after each seed."""
    rows: list[dict[str, Any]] = []
    for seed in range(seeds):
        top = work / engine.name / spec.scene / f"seed{seed}"
        base_p = spec.params(seed)
        base_prep, base_prep_wall = prepare(engine, spec, base_p, top / "base")
        base = _stage(engine, spec, spec.knobs[0], spec.default(spec.knobs[0]), seed, base_p,
                      base_prep, base_prep_wall, top / "base")
        _log_row(log, base, "base")
        for knob in spec.knobs:
            for value in knob.values:
                if value == spec.default(knob):
                    rows.append({**base, "knob": knob.name, "value": value, "shared": True})
                    continue
                p = spec.params(seed, knob, value)
                rundir = top / f"{knob.name}-{value:g}"
                if knob.paired:
                    prep, prep_wall = base_prep, 0.0
                else:
                    prep, prep_wall = prepare(engine, spec, p, rundir)
                rows.append(_stage(engine, spec, knob, value, seed, p, prep, prep_wall, rundir))
                _log_row(log, rows[-1], f"{knob.name}={value:g}")
        if progress is not None:
            progress(rows)
    return rows


def _log_row(log: Callable[[str], None], r: dict[str, Any], what: str) -> None:
    log(f"{r['scene']} {r['engine']} seed {r['seed']} {what}: {r['status']} {r['quantity']} "
        f"{r['quantity_value']:.4g} in {r['wall_s']:.1f} s (prepare {r['prepare_wall_s']:.1f} s)")


# --- aggregation: plain rows -> summaries (no engine needed) ---

def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def _good(r: dict[str, Any]) -> bool:
    return r["status"] == "ok" and _finite(r["quantity_value"])


def mean_sem(xs: list[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (NaN below two values)."""
    n = len(xs)
    if n == 0:
        return NAN, NAN
    m = sum(xs) / n
    if n < 2:
        return m, NAN
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1) / n)


def _point(rows: list[dict[str, Any]], ref_rows: list[dict[str, Any]], value: Any,
           knob: Knob) -> dict[str, Any]:
    ok = [r for r in rows if r["status"] == "ok"]
    good = [r for r in rows if _good(r)]
    ref_good = [r for r in ref_rows if _good(r)]
    same = value == knob.reference  # the reference against itself: exactly 0, no error
    if knob.paired:
        ref_q = {r["seed"]: r["quantity_value"] for r in ref_good}
        diffs = [r["quantity_value"] - ref_q[r["seed"]] for r in good if r["seed"] in ref_q]
        error, sem = mean_sem(diffs)
        n_pairs = len(diffs)
    else:
        (m_v, s_v), (m_r, s_r) = (mean_sem([r["quantity_value"] for r in g])
                                  for g in (good, ref_good))
        error, sem = m_v - m_r, math.hypot(s_v, s_r)
        n_pairs = None
    if same and good:
        error, sem = 0.0, 0.0
    q_ref = mean_sem([r["quantity_value"] for r in ref_good])[0]
    scale = abs(q_ref) if _finite(q_ref) and q_ref != 0 else NAN
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    walls = [r["wall_s"] for r in (ok or rows) if _finite(r["wall_s"])]
    cpus = [r["cpu_s"] for r in (ok or rows) if _finite(r.get("cpu_s", NAN))]
    preps = [r["prepare_wall_s"] for r in rows if _finite(r["prepare_wall_s"])]
    rel_sem = sem / scale
    return {"value": value, "n_ok": len(good), "n_failed": len(rows) - len(ok),
            "n_nan": len(ok) - len(good), "n_pairs": n_pairs, "statuses": statuses,
            "mean": mean_sem([r["quantity_value"] for r in good])[0], "error": error,
            "sem": sem, "rel_error": abs(error) / scale, "rel_sem": rel_sem,
            "resolution": 2 * rel_sem, "wall_s": sum(walls) / len(walls) if walls else NAN,
            "cpu_s": sum(cpus) / len(cpus) if cpus else NAN,
            "prepare_wall_s": sum(preps) / len(preps) if preps else NAN}


def pareto(points: list[dict[str, Any]]) -> list[Any]:
    """Values on the Pareto front of (wall_s, rel_error): none both cheaper and better."""
    ok = [p for p in points if _finite(p["rel_error"]) and _finite(p["wall_s"])]
    return [p["value"] for p in ok
            if not any(o["wall_s"] < p["wall_s"] and o["rel_error"] < p["rel_error"]
                       for o in ok)]


def admissible(point: dict[str, Any], ref_point: dict[str, Any]) -> bool:
    """Every run ok and no more event-less runs than the reference: a value that fails on
    some packings is neither on the front nor good, however accurate its other runs."""
    return bool(point["n_ok"]) and not point["n_failed"] and point["n_nan"] <= ref_point["n_nan"]


def bound(point: dict[str, Any]) -> float:
    """The error this point is shown to stay under: |relative error| + 2 standard errors."""
    r, res = point["rel_error"], point["resolution"]
    return r + res if _finite(r) and _finite(res) else NAN


def biased(point: dict[str, Any], target: float = TARGET) -> bool:
    """An error larger than its own resolution and than the target: a measured change."""
    r = point["rel_error"]
    return _finite(r) and r > point["resolution"] and bound(point) > target


def best_bound(points: list[dict[str, Any]], ref_point: dict[str, Any], reference: Any
               ) -> float:
    """The smallest bound any value other than the reference demonstrates (the reference's
    is 0 by construction): the best error this sweep can resolve for the knob."""
    bounds = [bound(p) for p in points if p["value"] != reference
              and admissible(p, ref_point) and not biased(p) and _finite(bound(p))]
    return min(bounds) if bounds else NAN


def qualifies(point: dict[str, Any], ref_point: dict[str, Any], target: float = TARGET,
              best: float = NAN) -> bool:
    """Good: admissible, no measured bias, and shown to stay within 1 % or, where the sweep
    cannot resolve 1 %, within the best bound it resolves for this knob (`best`). A value is
    good only when the data show it accurate, never merely because its noise hides its error.
    The reference itself is good."""
    if not admissible(point, ref_point):
        return False
    if point is ref_point:
        return True
    b = bound(point)
    limit = max(target, best) if _finite(best) else target
    return _finite(b) and not biased(point) and b <= limit * (1 + 1e-9)


def summarise_knob(rows: list[dict[str, Any]], knob: Knob, default: Any, scene: str,
                   quantity: str, engine: str, target: float = TARGET) -> dict[str, Any]:
    """The summary of one knob of one scene quantity on one engine from its rows."""
    mine = [r for r in rows if (r["scene"], r["engine"], r["knob"]) == (scene, engine, knob.name)]
    by_value = {v: [r for r in mine if r["value"] == v] for v in knob.values}
    ref_rows = by_value[knob.reference]
    points = [_point(by_value[v], ref_rows, v, knob) for v in knob.values if by_value[v]]
    ref_vals = [r["quantity_value"] for r in ref_rows if _good(r)]
    ref_mean, ref_sem = mean_sem(ref_vals)
    ref_point = next((p for p in points if p["value"] == knob.reference), None)
    fair = [p for p in points if ref_point is not None and admissible(p, ref_point)]
    best = best_bound(points, ref_point, knob.reference) if ref_point is not None else NAN
    good = [p for p in fair if qualifies(p, ref_point, target, best)]
    cheapest = min(good, key=lambda p: p["wall_s"]) if good else None
    dflt = next((p for p in points if p["value"] == default), None)
    def cost_ratio(key: str) -> float:
        if not (cheapest and dflt and _finite(cheapest[key]) and cheapest[key] > 0):
            return NAN
        return dflt[key] / cheapest[key]

    ratio = cost_ratio("wall_s")
    default_good = dflt is not None and any(p is dflt for p in good)
    rule = None
    if cheapest is not None:  # 1 % shown, or only the best bound this sweep resolves
        rule = "1pct" if _finite(best) and best <= target else "best_reachable"
    return {"scene": scene, "quantity": quantity, "engine": engine, "knob": knob.name,
            "paired": knob.paired, "default": default, "reference": knob.reference,
            # sensitivity: the reference is the default itself, no converged value
            "kind": "sensitivity" if knob.reference == default else "convergence",
            "reference_value": ref_mean, "reference_sem": ref_sem, "points": points,
            "pareto_values": pareto(fair), "good_values": [p["value"] for p in good],
            "best_bound": best, "bounds": {str(p["value"]): bound(p) for p in points},
            "rule": rule, "cheapest_value": cheapest["value"] if cheapest else None,
            "cheapest_wall_s": cheapest["wall_s"] if cheapest else None,
            "default_wall_s": dflt["wall_s"] if dflt else None,
            "default_cost_ratio": ratio, "default_cpu_ratio": cost_ratio("cpu_s"),
            "default_good": default_good,
            "meets_target": bool(default_good and _finite(ratio) and ratio <= COST_TARGET)}


def summarise(rows: list[dict[str, Any]], scene_specs: list[SceneSpec]) -> list[dict[str, Any]]:
    out = []
    for spec in scene_specs:
        engines = sorted({r["engine"] for r in rows if r["scene"] == spec.scene})
        for engine in engines:
            for knob in spec.knobs:
                out.append(summarise_knob(rows, knob, spec.default(knob), spec.scene,
                                          spec.quantity, engine))
    return out


# --- the benchmark ---

def sweep(engines: list[Engine], size: str, scenes: list[str], work: Path,
          log: Callable[[str], None], seeds: int | None = None,
          checkpoint: Callable[[dict[str, Any]], None] | None = None,
          knobs: list[str] | None = None) -> dict[str, Any]:
    """Every scene on every engine, one engine process at a time; `checkpoint(doc)` after each
    seed so that a long run leaves its partial results. `knobs`: only these knobs."""
    scene_specs = specs(size, scenes)
    if knobs:
        known = {k.name for s in scene_specs for k in s.knobs}
        if unknown := sorted(set(knobs) - known):
            raise InputError("--knob", f"{', '.join(unknown)}; allowed: {', '.join(sorted(known))}")
        scene_specs = [dataclasses.replace(s, knobs=tuple(k for k in s.knobs if k.name in knobs))
                       for s in scene_specs]
        scene_specs = [s for s in scene_specs if s.knobs]
    n_seeds = seeds or (QUICK_SEEDS if size == "quick" else FULL_SEEDS)
    t0 = time.perf_counter()
    doc: dict[str, Any] = {
        "configuration": size, "target": TARGET, "cost_target": COST_TARGET,
        "seeds": n_seeds, "base": {s.scene: as_dict(s.base) for s in scene_specs},
        "bed": {s.scene: s.bed_size() for s in scene_specs},
        "knobs": [{"scene": s.scene, "knob": k.name, "values": list(k.values),
                   "default": s.default(k), "reference": k.reference, "paired": k.paired}
                  for s in scene_specs for k in s.knobs],
        "engines": {e.name: (e.find().version if e.find() else "") for e in engines},
        "load_before": list(os.getloadavg()), "rows": []}
    with bench_cache(work / "cache"):
        for spec in scene_specs:
            for engine in engines:
                done = list(doc["rows"])

                def progress(rows: list[dict[str, Any]], done: list = done) -> None:
                    if checkpoint is not None:
                        checkpoint(_finish({**doc, "rows": done + rows}, scene_specs, t0))

                doc["rows"] = done + sweep_scene(engine, spec, n_seeds, work / "runs", log,
                                                 progress)
    return _finish(doc, scene_specs, t0)


def _finish(doc: dict[str, Any], scene_specs: list[SceneSpec], t0: float) -> dict[str, Any]:
    rows = doc["rows"]
    doc["summary"] = summarise(rows, scene_specs)
    # the base run is one run however many knobs list it
    runs = [r for r in rows if not r["shared"]] + list(
        {(r["scene"], r["engine"], r["seed"]): r for r in rows if r["shared"]}.values())
    doc["n_runs"], doc["n_failed"] = len(runs), sum(r["status"] != "ok" for r in runs)
    doc["run_wall_s"] = sum(r["wall_s"] + r["prepare_wall_s"] for r in runs
                            if _finite(r["wall_s"]))
    for scene in doc["bed"]:  # grains (disks) actually kept in the base packings
        kept = [r["n_grains"] for r in runs if r["scene"] == scene and r["shared"]]
        doc["bed"][scene]["n_grains_mean"] = sum(kept) / len(kept) if kept else None
    doc["load_after"] = list(os.getloadavg())
    doc["wall_s"] = time.perf_counter() - t0
    return doc


def write(out: Path, doc: dict[str, Any]) -> list[Path]:
    """scene_accuracy.csv (every run), .json (summaries, no rows) and .png."""
    import pandas as pd

    from granbench.bench.report import write_json

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "scene_accuracy.csv", out / "scene_accuracy.json", out / "scene_accuracy.png"]
    pd.DataFrame(doc["rows"]).to_csv(paths[0], index=False)
    write_json(paths[1], {k: v for k, v in doc.items() if k != "rows"})
    # one figure for the bench and its report (granbench bench report redraws it from JSON)
    from granbench.bench.report_figures import scene_accuracy_figure

    scene_accuracy_figure(doc, paths[2])
    return paths
