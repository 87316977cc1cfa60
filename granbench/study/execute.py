"""Running a study: avalanche angle per packing, then every grid point on every packing.

Runs are independent engine processes, so a thread pool is enough to keep the cores busy.
Finished runs (ok or failed) are never run again unless `retry_failed`; a failed run is recorded
with its class and log tail and the rest of the study goes on.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from granbench import catalog
from granbench.engines import get_engine
from granbench.errors import GranbenchError, InputError
from granbench.params import with_overrides
from granbench.scenes.bed import BedParams
from granbench.scenes.run import run_scene
from granbench.scenes.tilt import TiltParams
from granbench.study.spec import Study
from granbench.study.store import Store, run_id


@dataclass
class Task:
    kind: str  # "tilt" or the study's scene
    seed: int
    point: dict[str, Any]
    params: Any  # validated scene parameters
    id: str


def _bed_fields(p: Any) -> dict[str, Any]:
    return {f.name: getattr(p, f.name) for f in dataclasses.fields(BedParams)}


def tilt_task(study: Study, seed: int, version: str) -> Task:
    """The tilt run that measures the avalanche angle of packing `seed`, on exactly the bed the
    study's runs of that seed use."""
    probe = catalog.params_for(study.scene, {**study.fixed, **study.points()[0],
                                             "seed": seed})
    p = with_overrides(TiltParams(**_bed_fields(probe)), study.tilt)
    return Task("tilt", seed, {}, p, run_id("tilt", study.engine, version,
                                            dataclasses.asdict(p)))


def scene_tasks(study: Study, seed: int, theta_a: float, version: str
                ) -> tuple[list[Task], list[dict[str, Any]]]:
    """The runs of one packing, and records for grid points its theta_a makes invalid (e.g.
    Delta-theta above the measured avalanche angle): those fail without running."""
    out, refused = [], []
    for point in study.points():
        raw = {**study.fixed, **point, "seed": seed, "theta_a_deg": theta_a}
        try:
            p = catalog.params_for(study.scene, raw)
        except InputError as exc:
            rid = run_id(study.scene, study.engine, version, raw)
            refused.append({"id": rid, "kind": study.scene, "engine": study.engine,
                            "point": point, "params": raw, "status": "deck_error",
                            "message": str(exc), "engine_version": version, "summary": {},
                            "log_tail": "", "wall_s": 0.0})
            continue
        out.append(Task(study.scene, seed, point, p,
                        run_id(study.scene, study.engine, version, dataclasses.asdict(p))))
    return out, refused


def _execute(task: Task, study: Study, store: Store, timeout_s: float) -> dict[str, Any]:
    engine = get_engine(study.engine)
    t0 = time.perf_counter()
    base = {"id": task.id, "kind": task.kind, "engine": engine.name, "point": task.point,
            "params": dataclasses.asdict(task.params)}
    try:
        r = run_scene(task.kind, engine, task.params, store.root / "work" / task.id, timeout_s)
        record = {**base, "status": r.run.status.value, "message": r.run.message,
                  "engine_version": r.run.engine_version, "summary": r.summary,
                  "log_tail": r.run.log_tail, "wall_s": time.perf_counter() - t0}
    except GranbenchError as exc:  # e.g. a grid point the engine refuses: a failed run
        record = {**base, "status": "deck_error", "message": str(exc), "engine_version": "",
                  "summary": {}, "log_tail": "", "wall_s": time.perf_counter() - t0}
    store.put(record)
    return record


class Progress:
    """runs done / failed / left and an ETA on a terminal; one closing line otherwise."""

    def __init__(self, total: int, quiet: bool):
        self.total, self.done, self.failed = total, 0, 0
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty() and not quiet

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        self.failed += record["status"] != "ok"
        if self.tty:
            left = self.total - self.done
            eta = (time.perf_counter() - self.t0) / self.done * left
            print(f"\r{self.done}/{self.total} done, {self.failed} failed, {left} left, "
                  f"ETA {eta:5.0f} s ", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=sys.stderr)


def _pool(tasks: list[Task], study: Study, store: Store, workers: int, timeout_s: float,
          progress: Progress) -> list[dict[str, Any]]:
    if not tasks:
        return []
    results = []
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_execute, t, study, store, timeout_s) for t in tasks]
        for f in as_completed(futures):
            results.append(f.result())
            progress.update(results[-1])
    return results


def pending(tasks: list[Task], store: Store, retry_failed: bool) -> list[Task]:
    def todo(t: Task) -> bool:
        r = store.get(t.id)
        return r is None or (retry_failed and r["status"] != "ok")
    return [t for t in tasks if todo(t)]


def run_study(study: Study, workers: int | None = None, retry_failed: bool = False,
              timeout_s: float = 3600.0, quiet: bool = False,
              log: Callable[[str], None] = print) -> dict[str, int]:
    store = Store(Path(study.out))
    engine = get_engine(study.engine)
    found = engine.find()
    if found is None:
        raise GranbenchError(engine.missing_message())
    workers = workers or max(1, os.cpu_count() or 1)
    with store.lock():
        store.root.joinpath("study.json").write_text(json.dumps(dataclasses.asdict(study),
                                                                indent=1))
        log(f"study {study.name}: scene {study.scene} on {engine.name} ({found.version}), "
            f"{len(study.points())} points x {study.repeats} packings -> {store.root}")
        seeds = range(study.repeats)
        thetas: dict[int, float] = {}
        tilts = [tilt_task(study, s, found.version) for s in seeds] \
            if study.theta_a == "tilt" else []
        todo = pending(tilts, store, retry_failed)
        n_scene = len(study.points()) * study.repeats
        progress = Progress(len(todo) + n_scene, quiet)
        _pool(todo, study, store, workers, timeout_s, progress)
        for s in seeds:
            if study.theta_a != "tilt":
                thetas[s] = float(study.theta_a)
                continue
            rec = store.get(tilts[s].id) or {}
            theta = (rec.get("summary") or {}).get("theta_a_deg", math.nan)
            if rec.get("status") == "ok" and theta == theta:  # not NaN
                thetas[s] = float(theta)
            else:
                log(f"packing {s}: no avalanche angle ({rec.get('message', 'tilt failed')}); "
                    "its runs are skipped")
        tasks: list[Task] = []
        for s in thetas:
            ok, refused = scene_tasks(study, s, thetas[s], found.version)
            tasks += ok
            for record in refused:
                if not store.has(record["id"]):
                    store.put(record)
        todo = pending(tasks, store, retry_failed)
        progress.total = progress.done + len(todo)
        _pool(todo, study, store, workers, timeout_s, progress)
        progress.close()
        store.write_h5()
    return status_counts(store)


def status_counts(store: Store) -> dict[str, int]:
    counts: dict[str, int] = {}
    for r in store.records():
        key = "ok" if r["status"] == "ok" else "failed"
        counts[key] = counts.get(key, 0) + 1
    return counts
