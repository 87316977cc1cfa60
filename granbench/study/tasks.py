"""The runs of a study as tasks: what one run is (Task, its id from its parameters), how it
runs wherever a pool puts it (run_task: the record it returns), and handing a list of them to
a pool whose results this process alone stores. The grid (study.execute) and the adaptive
rounds (study.adaptive) both build on it."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from granbench import catalog, procs
from granbench.engines import get_engine
from granbench.errors import GranbenchError, InputError
from granbench.params import id_fields, with_overrides
from granbench.scenes.run import run_scene
from granbench.study.pools import Pool, engine_versions
from granbench.study.spec import Study, tilt_kind, tilt_types
from granbench.study.store import Store, run_id


@dataclass
class Task:
    kind: str  # "tilt" or the study's scene
    engine: str
    version: str  # the engine version the run id was made with
    seed: int
    point: dict[str, Any]
    params: Any  # validated scene parameters
    id: str


def _base_fields(p: Any, base: type) -> dict[str, Any]:
    return {f.name: getattr(p, f.name) for f in dataclasses.fields(base)}


def tilt_task(study: Study, engine: str, seed: int, version: str) -> Task:
    """The tilt run that measures the avalanche angle of packing `seed` on `engine`, on
    exactly the bed (or 2D layer) the study's runs of that engine and seed use."""
    kind, (tilt_type, base) = tilt_kind(study.scene), tilt_types(study.scene)
    probe = catalog.params_for(study.scene, {**study.fixed, **study.points()[0],
                                             "seed": seed})
    p = with_overrides(tilt_type(**_base_fields(probe, base)), study.tilt)
    return Task(kind, engine, version, seed, {}, p,
                run_id(kind, engine, version, id_fields(p)))


def scene_tasks(study: Study, engine: str, seed: int, theta_a: float | None, version: str
                ) -> tuple[list[Task], list[dict[str, Any]]]:
    """The runs of one packing, and records for grid points its theta_a makes invalid (e.g.
    Delta-theta above the measured avalanche angle): those fail without running."""
    out, refused = [], []
    for point in study.points():
        task = point_task(study, engine, seed, theta_a, version, point)
        (out if isinstance(task, Task) else refused).append(task)
    return out, refused


def point_task(study: Study, engine: str, seed: int, theta_a: float | None, version: str,
               point: dict[str, Any]) -> Task | dict[str, Any]:
    """The run of one point on packing `seed`, or the failed record of a point its theta_a
    makes invalid."""
    raw = {**study.fixed, **point, "seed": seed}
    if theta_a is not None:  # drag has none
        raw["theta_a_deg"] = theta_a
    try:
        p = catalog.params_for(study.scene, raw)
    except InputError as exc:
        rid = run_id(study.scene, engine, version, raw)
        return {"id": rid, "kind": study.scene, "engine": engine, "point": point,
                "params": raw, "status": "deck_error", "message": str(exc),
                "engine_version": version, "summary": {}, "log_tail": "", "wall_s": 0.0,
                "host": socket.gethostname()}
    return Task(study.scene, engine, version, seed, point, p,
                run_id(study.scene, engine, version, id_fields(p)))


@functools.cache
def _local_version(engine: str) -> str | None:
    return engine_versions([engine])[engine]


def run_task(task: Task, workroot: str, timeout_s: float, nprocs: int = 1
             ) -> dict[str, Any]:
    """One run, wherever the pool puts it, with `nprocs` processes; returns its record (the
    caller stores it). The run directory is GRANBENCH_WORKDIR/<id> when that is set where the
    run executes, else workroot/<id> (the study directory's work/)."""
    engine = get_engine(task.engine)
    t0, cpu0 = time.perf_counter(), procs.cpu_seconds()
    base = {"id": task.id, "kind": task.kind, "engine": engine.name, "point": task.point,
            "params": dataclasses.asdict(task.params), "host": socket.gethostname(),
            "nprocs": nprocs}
    here = _local_version(task.engine)
    if here != task.version:  # a worker unlike the others: its result would not match the id
        return {**base, "status": "engine_not_found", "engine_version": here or "",
                "message": f"{engine.name} here is {here or 'not installed'}, the study "
                f"expects {task.version}", "summary": {}, "log_tail": "", "wall_s": 0.0}
    # a directory no process of an earlier attempt (say, of a killed study) still writes
    with procs.claim_dir(Path(os.environ.get("GRANBENCH_WORKDIR") or workroot) / task.id
                         ) as rundir:
        try:
            r = run_scene(task.kind, engine, task.params, rundir, timeout_s, nprocs=nprocs)
            # cpu_s: the engine processes' CPU (a poured bed counts in the run that poured
            # it); wall_s is inflated when more engines than cores share the machine
            return {**base, "status": r.run.status.value, "message": r.run.message,
                    "engine_version": r.run.engine_version, "summary": r.summary,
                    "log_tail": r.run.log_tail, "wall_s": time.perf_counter() - t0,
                    "cpu_s": procs.cpu_seconds() - cpu0}
        except GranbenchError as exc:  # e.g. a grid point the engine refuses: a failed run
            return {**base, "status": "deck_error", "message": str(exc),
                    "engine_version": "", "summary": {}, "log_tail": "",
                    "wall_s": time.perf_counter() - t0}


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


def run_tasks(pool: Pool, tasks: list[Task], store: Store, timeout_s: float, progress: Progress,
         log: Callable[[str], None], nprocs: int) -> None:
    def done(_task: Task, record: dict[str, Any]) -> None:
        store.put(record)
        progress.update(record)

    fn = functools.partial(run_task, workroot=str(store.root.resolve() / "work"),
                           timeout_s=timeout_s, nprocs=nprocs)
    pool.run(fn, tasks, done, log)


def pending(tasks: list[Task], store: Store, retry_failed: bool) -> list[Task]:
    done = store.entries()[0]  # the index: a resumed big study reads no records for this
    return [t for t in tasks
            if t.id not in done or (retry_failed and done[t.id].status != "ok")]


def theta_of(store: Store, task: Task, log: Callable[[str], None]) -> float | None:
    rec = store.get(task.id) or {}
    theta = (rec.get("summary") or {}).get("theta_a_deg", math.nan)
    if rec.get("status") == "ok" and theta == theta:  # not NaN
        return float(theta)
    log(f"{task.engine} packing {task.seed}: no avalanche angle "
        f"({rec.get('message', 'tilt failed')}); its runs are skipped")
    return None


