"""Running a study: avalanche angle per engine and packing, then every grid point on every
packing of every engine.

Runs are independent engine processes handed to a pool (granbench.study.pools: local threads
or a Dask cluster). Workers only run and return records; this process alone writes the store.
Finished runs (ok or failed) are never run again unless `retry_failed`; a failed run is recorded
with its class and log tail and the rest of the study goes on.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from granbench import catalog, procs
from granbench.engines import get_engine
from granbench.errors import Fault, GranbenchError, InputError, Interrupted
from granbench.params import with_overrides
from granbench.scenes.run import run_scene
from granbench.study import sampling
from granbench.study.pools import Pool, engine_versions, make_pool
from granbench.study.spec import TILTS, Study
from granbench.study.store import Store, run_id

if TYPE_CHECKING:
    from granbench.study.slurm import SlurmOptions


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
    kind, tilt_type, base = TILTS.get(study.scene, TILTS["slider"])
    probe = catalog.params_for(study.scene, {**study.fixed, **study.points()[0],
                                             "seed": seed})
    p = with_overrides(tilt_type(**_base_fields(probe, base)), study.tilt)
    return Task(kind, engine, version, seed, {}, p,
                run_id(kind, engine, version, dataclasses.asdict(p)))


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
                run_id(study.scene, engine, version, dataclasses.asdict(p)))


@functools.cache
def _local_version(engine: str) -> str | None:
    return engine_versions([engine])[engine]


def run_task(task: Task, workroot: str, timeout_s: float, nprocs: int = 1
             ) -> dict[str, Any]:
    """One run, wherever the pool puts it, with `nprocs` processes; returns its record (the
    caller stores it). The run directory is GRANBENCH_WORKDIR/<id> when that is set where the
    run executes, else workroot/<id> (the study directory's work/)."""
    engine = get_engine(task.engine)
    t0 = time.perf_counter()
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
            return {**base, "status": r.run.status.value, "message": r.run.message,
                    "engine_version": r.run.engine_version, "summary": r.summary,
                    "log_tail": r.run.log_tail, "wall_s": time.perf_counter() - t0}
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


def _run(pool: Pool, tasks: list[Task], store: Store, timeout_s: float, progress: Progress,
         log: Callable[[str], None], nprocs: int) -> None:
    def done(_task: Task, record: dict[str, Any]) -> None:
        store.put(record)
        progress.update(record)

    fn = functools.partial(run_task, workroot=str(store.root.resolve() / "work"),
                           timeout_s=timeout_s, nprocs=nprocs)
    pool.run(fn, tasks, done, log)


# the confidence of the Wilson bound that closes a grid point (study.bed_fail_runs)
GRID_CLOSE_CONFIDENCE = 0.95


def closed_points(study: Study, engine: str, store: Store) -> set[sampling.PointKey]:
    """The grid points of `engine` whose recorded runs are mostly bed_failed (the rule of
    sampling.bed_fails at 95 %): the bed, not the scene, decides them, so they get no more
    packings. A pure function of the records, so a resumed study closes the same points."""
    design = sampling.Design(confidence=GRID_CLOSE_CONFIDENCE,
                             bed_fail_runs=study.bed_fail_runs)
    tallies: dict[sampling.PointKey, sampling.Tally] = {}
    for rec in store.records():
        if rec.get("kind") == study.scene and rec.get("engine") == engine:
            t = tallies.setdefault(sampling.key_of(rec.get("point") or {}), sampling.Tally())
            t.runs += 1
            t.bed += (rec.get("summary") or {}).get("outcome") == "bed_failed"
    return {p for p, t in tallies.items() if sampling.bed_fails(t, design)}


def _run_closing(study: Study, pool: Pool, todo: list[Task], store: Store, timeout_s: float,
                 progress: Progress, log: Callable[[str], None]) -> None:
    """A grid study with bed_fail_runs: packing after packing (seed order), each wave without
    the points its engine's records have closed by then."""
    for seed in sorted({t.seed for t in todo}):
        closed = {e: closed_points(study, e, store) for e in {t.engine for t in todo}}
        wave = [t for t in todo if t.seed == seed]
        run = [t for t in wave if sampling.key_of(t.point) not in closed[t.engine]]
        if len(run) < len(wave):
            log(f"packing {seed}: {len(wave) - len(run)} points closed as bed_fails "
                f"(runs mostly bed_failed) get no more packings")
        progress.total -= len(wave) - len(run)
        _run(pool, run, store, timeout_s, progress, log, study.nprocs)
        if procs.stopping():
            return


def pending(tasks: list[Task], store: Store, retry_failed: bool) -> list[Task]:
    done = store.entries()[0]  # the index: a resumed big study reads no records for this
    return [t for t in tasks
            if t.id not in done or (retry_failed and done[t.id].status != "ok")]


def _theta(store: Store, task: Task, log: Callable[[str], None]) -> float | None:
    rec = store.get(task.id) or {}
    theta = (rec.get("summary") or {}).get("theta_a_deg", math.nan)
    if rec.get("status") == "ok" and theta == theta:  # not NaN
        return float(theta)
    log(f"{task.engine} packing {task.seed}: no avalanche angle "
        f"({rec.get('message', 'tilt failed')}); its runs are skipped")
    return None


def _writable_dir(path: Path, field: str, hint: str = "") -> None:
    """Refuse, before anything runs, a directory that cannot be created or written (a file,
    under a file, read-only): one line naming the path and the cause. Creates nothing: the
    probe goes into the directory or its nearest existing ancestor."""
    if path.exists() and not path.is_dir():
        raise InputError(field, f"{path} is a file, not a directory" + hint)
    base = path
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise InputError(field, f"{path}: cannot create it, {base} is a file" + hint)
    probe = base / f".granbench-probe{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(field, f"{path}: cannot write there ({exc.strerror or exc})"
                         + hint) from None


def preflight(study: Study, on_cluster: bool) -> None:
    _writable_dir(Path(study.out), "out")
    if not on_cluster:  # on a cluster these live on the workers
        from granbench.scenes.run import cache_dir

        _writable_dir(cache_dir() / "beds", "GRANBENCH_CACHE",
                      "; set GRANBENCH_CACHE to a writable directory")
        work = os.environ.get("GRANBENCH_WORKDIR")
        if work:
            _writable_dir(Path(work), "GRANBENCH_WORKDIR")


def expected_runs(study: Study) -> int:
    per_engine = study.repeats * (len(study.points()) + (study.theta_a == "tilt"))
    return per_engine * len(study.run_engines)


def done_runs(store: Store, engines: tuple[str, ...]) -> int:
    return sum(e.engine in engines for e in store.entries()[0].values())


def run_study(study: Study, workers: int | None = None, retry_failed: bool = False,
              timeout_s: float = 3600.0, quiet: bool = False,
              log: Callable[[str], None] = print, scheduler: str | None = None,
              slurm: SlurmOptions | None = None) -> dict[str, int]:
    """Every run of the study's selected engines; `scheduler` is a Dask scheduler address
    (or scheduler file) instead of the local pool, `slurm` the SlurmOptions of batch jobs this
    process submits (granbench.study.slurm). Returns ok / failed counts. Local workers
    default to the cores divided by the study's processes per run.

    SIGINT / SIGTERM stop the queue at once and kill the running engines; finished runs are
    kept and Interrupted says how many. A file-system fault (disk full, read-only) stops the
    study the same way and raises Fault naming the path."""
    if not math.isfinite(timeout_s) or timeout_s <= 0:
        raise InputError("--timeout", f"{timeout_s!r}; allowed: a finite number of seconds > 0")
    preflight(study, scheduler is not None or slurm is not None)
    store = Store(Path(study.out))
    try:
        with procs.stop_on_signals() as received:
            try:
                _study(study, store, workers, retry_failed, timeout_s, quiet, log, scheduler,
                       slurm)
            except OSError as exc:
                procs.request_stop()
                raise Fault.of(exc, "the study stopped; finished runs are kept") from None
            except procs.Stopped:  # stopped before the first run (waiting for workers)
                if not received:
                    raise
            if received:
                total = expected_runs(study)
                done = done_runs(store, study.run_engines)
                raise Interrupted(received[0], done, max(0, total - done))
    finally:
        procs.reset()
    return status_counts(store)


def _study(study: Study, store: Store, workers: int | None, retry_failed: bool,
           timeout_s: float, quiet: bool, log: Callable[[str], None], scheduler: str | None,
           slurm: SlurmOptions | None = None) -> None:
    engines = study.run_engines
    local = scheduler is None and slurm is None
    if workers is None and local:
        workers = max(1, (os.cpu_count() or 1) // study.nprocs)
    with make_pool(scheduler, workers, slurm) as pool, store.lock(), store.repairing():
        versions = pool.versions(engines, log)
        store.reconcile_index()  # after a kill -9 the index may lack the last line
        store.write_text("study.json", json.dumps(study.as_json(), indent=1))
        log(f"study {study.name}: scene {study.scene} on "
            + ", ".join(f"{e} ({versions[e]})" for e in engines)
            + f", {len(study.points())} points x "
            + (f"{study.repeats} packings" if study.design is None else
               f"{study.design.first_repeats} .. {study.repeats} packings (adaptive)")
            + f" -> {store.root}"
            + ("" if local else f" [{pool.describe()}]"))
        if study.design is not None:  # rounds decided from the records: study/adaptive.py
            from granbench.study.adaptive import run_adaptive

            for e in engines:
                run_adaptive(study, e, versions[e], pool, store, retry_failed, timeout_s,
                             quiet, log)
            store.reconcile_index()
            store.write_h5()
            return status_counts(store)
        seeds = range(study.repeats)
        tilts = [tilt_task(study, e, s, versions[e]) for e in engines for s in seeds] \
            if study.theta_a == "tilt" else []
        todo = pending(tilts, store, retry_failed)
        n_scene = len(study.points()) * study.repeats * len(engines)
        progress = Progress(len(todo) + n_scene, quiet)
        _run(pool, todo, store, timeout_s, progress, log, study.nprocs)
        if procs.stopping():
            progress.close()
            return
        fixed_theta = None if study.theta_a in ("tilt", None) else float(study.theta_a)
        thetas = {(t.engine, t.seed): _theta(store, t, log) for t in tilts} if tilts else \
            {(e, s): fixed_theta for e in engines for s in seeds}
        tasks: list[Task] = []
        for (e, s), theta in thetas.items():
            if theta is None and tilts:  # that packing's tilt run failed: logged above
                continue
            ok, refused = scene_tasks(study, e, s, theta, versions[e])
            tasks += ok
            for record in refused:
                if not store.has(record["id"]):
                    store.put(record)
        todo = pending(tasks, store, retry_failed)
        progress.total = progress.done + len(todo)
        if study.bed_fail_runs:
            _run_closing(study, pool, todo, store, timeout_s, progress, log)
        else:
            _run(pool, todo, store, timeout_s, progress, log, study.nprocs)
        progress.close()
        if procs.stopping():  # the next run rebuilds study.h5 from the records
            return
        store.reconcile_index()
        store.write_h5()


def status_counts(store: Store, engine: str | None = None) -> dict[str, int]:
    return store.counts(engine)
