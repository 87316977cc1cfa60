"""Running a study: avalanche angle per engine and packing, then every grid point on every
packing of every engine (a study on several engines goes packing after packing, so that a
stopped one holds whole packings on every engine).

Runs are independent engine processes handed to a pool (granbench.study.pools: local threads
or a Dask cluster). Workers only run and return records; this process alone writes the store.
Finished runs (ok or failed) are never run again unless `retry_failed`; a failed run is recorded
with its class and log tail and the rest of the study goes on.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from granbench import procs
from granbench.errors import Fault, InputError, Interrupted
from granbench.study import sampling
from granbench.study.adaptive import run_adaptive
from granbench.study.pools import Pool, make_pool
from granbench.study.spec import Study
from granbench.study.store import Store
from granbench.study.tasks import (
    Progress,
    Task,
    pending,
    run_tasks,
    scene_tasks,
    theta_of,
    tilt_task,
)

if TYPE_CHECKING:
    from granbench.study.slurm import SlurmOptions


# the confidence of the Wilson bound that closes a grid point (study.bed_fail_runs)
GRID_CLOSE_CONFIDENCE = 0.95


def closed_tallies(records: list[dict[str, Any]], scene: str, bed_fail_runs: int,
                   engine: str) -> dict[sampling.PointKey, sampling.Tally]:
    """The grid points of `engine` whose recorded runs are mostly bed_failed (the rule of
    sampling.bed_fails at 95 %), with their tallies (runs, bed_failed): the bed, not the
    scene, decides them, so they get no more packings. A pure function of the records, so a
    resumed study closes the same points."""
    design = sampling.Design(confidence=GRID_CLOSE_CONFIDENCE, bed_fail_runs=bed_fail_runs)
    tallies: dict[sampling.PointKey, sampling.Tally] = {}
    for rec in records:
        if rec.get("kind") == scene and rec.get("engine") == engine:
            t = tallies.setdefault(sampling.key_of(rec.get("point") or {}), sampling.Tally())
            t.runs += 1
            t.bed += (rec.get("summary") or {}).get("outcome") == "bed_failed"
    return {p: t for p, t in tallies.items() if sampling.bed_fails(t, design)}


def _scene_runs(study: Study, store: Store, thetas: dict[tuple[str, int], float | None],
                versions: dict[str, str], tilt: bool) -> list[Task]:
    """The runs of each (engine, packing) at its theta_a, none where its tilt failed; the
    records of points its theta_a makes invalid are stored (they fail without running)."""
    tasks: list[Task] = []
    for (e, seed), theta in thetas.items():
        if theta is None and tilt:  # that packing's tilt run failed: logged by theta_of
            continue
        ok, refused = scene_tasks(study, e, seed, theta, versions[e])
        tasks += ok
        for record in refused:
            if not store.has(record["id"]):
                store.put(record)
    return tasks


def _run_by_packing(study: Study, versions: dict[str, str], pool: Pool, store: Store,
                    retry_failed: bool, timeout_s: float, quiet: bool,
                    log: Callable[[str], None]) -> None:
    """A study on several engines: packing after packing, its tilt on every engine and then
    its runs on every engine, so that a study stopped part-way holds whole packings on every
    engine (paired comparisons need them) rather than every packing of the first engine."""
    engines, tilt = study.run_engines, study.theta_a == "tilt"
    fixed = None if study.theta_a in ("tilt", None) else float(study.theta_a)
    per_packing = len(study.points()) * len(engines)
    progress = Progress(study.repeats * (per_packing + len(engines) * tilt), quiet)
    for seed in range(study.repeats):
        tilts = [tilt_task(study, e, seed, versions[e]) for e in engines] if tilt else []
        todo = pending(tilts, store, retry_failed)
        progress.total -= len(tilts) - len(todo)
        run_tasks(pool, todo, store, timeout_s, progress, log, study.nprocs)
        if procs.stopping():
            break
        thetas = {(e, seed): theta_of(store, tilts[i], log) if tilt else fixed
                  for i, e in enumerate(engines)}
        # a packing whose tilt failed (logged) has no runs: its points leave the total below
        todo = pending(_scene_runs(study, store, thetas, versions, tilt), store, retry_failed)
        progress.total -= per_packing - len(todo)
        run_tasks(pool, todo, store, timeout_s, progress, log, study.nprocs)
        if procs.stopping():
            break
    progress.close()


def _run_closing(study: Study, pool: Pool, todo: list[Task], store: Store, timeout_s: float,
                 progress: Progress, log: Callable[[str], None]) -> None:
    """A grid study with bed_fail_runs: packing after packing (seed order), each wave without
    the points its engine's records have closed by then."""
    for seed in sorted({t.seed for t in todo}):
        records = store.records()
        closed = {e: closed_tallies(records, study.scene, study.bed_fail_runs, e)
                  for e in {t.engine for t in todo}}
        wave = [t for t in todo if t.seed == seed]
        run = [t for t in wave if sampling.key_of(t.point) not in closed[t.engine]]
        if len(run) < len(wave):
            log(f"packing {seed}: {len(wave) - len(run)} points closed as bed_fails "
                f"(runs mostly bed_failed) get no more packings")
        progress.total -= len(wave) - len(run)
        run_tasks(pool, run, store, timeout_s, progress, log, study.nprocs)
        if procs.stopping():
            return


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
        from granbench.scenes.stage import cache_dir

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
        pours = study.fixed.get("bed_engine", "own")
        if pours not in ("own", *engines):  # paired beds: the pouring engine must be there too
            pool.versions([pours], log)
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
            for e in engines:
                run_adaptive(study, e, versions[e], pool, store, retry_failed, timeout_s,
                             quiet, log)
            store.reconcile_index()
            store.write_h5()
            return status_counts(store)
        seeds = range(study.repeats)
        if len(engines) > 1 and not study.bed_fail_runs:
            _run_by_packing(study, versions, pool, store, retry_failed, timeout_s, quiet, log)
            if not procs.stopping():
                store.reconcile_index()
                store.write_h5()
            return
        tilts = [tilt_task(study, e, s, versions[e]) for e in engines for s in seeds] \
            if study.theta_a == "tilt" else []
        todo = pending(tilts, store, retry_failed)
        n_scene = len(study.points()) * study.repeats * len(engines)
        progress = Progress(len(todo) + n_scene, quiet)
        run_tasks(pool, todo, store, timeout_s, progress, log, study.nprocs)
        if procs.stopping():
            progress.close()
            return
        fixed_theta = None if study.theta_a in ("tilt", None) else float(study.theta_a)
        thetas = {(t.engine, t.seed): theta_of(store, t, log) for t in tilts} if tilts else \
            {(e, s): fixed_theta for e in engines for s in seeds}
        todo = pending(_scene_runs(study, store, thetas, versions, bool(tilts)), store,
                       retry_failed)
        progress.total = progress.done + len(todo)
        if study.bed_fail_runs:
            _run_closing(study, pool, todo, store, timeout_s, progress, log)
        else:
            run_tasks(pool, todo, store, timeout_s, progress, log, study.nprocs)
        progress.close()
        if procs.stopping():  # the next run rebuilds study.h5 from the records
            return
        store.reconcile_index()
        store.write_h5()


def status_counts(store: Store, engine: str | None = None) -> dict[str, int]:
    return store.counts(engine)
