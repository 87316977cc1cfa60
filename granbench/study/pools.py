"""Where a study's runs execute: a local thread pool (default) or a Dask distributed cluster
(one started elsewhere, or Slurm batch jobs this process submits: granbench.study.slurm).

A pool runs a picklable function on tasks and hands each result back to the submitting
thread, which alone writes the store: workers need no shared filesystem for the study
directory. Run directories and the bed cache are wherever the worker runs (GRANBENCH_CACHE on a
shared filesystem lets workers share prepared beds).
"""

from __future__ import annotations

import json
import os
import socket
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import TYPE_CHECKING, Any

from granbench import procs
from granbench.engines import get_engine
from granbench.errors import GranbenchError, InputError

if TYPE_CHECKING:
    from granbench.study.slurm import SlurmOptions

DASK_INSTALL = 'pip install "granbench[dask]"'


def engine_versions(names: Iterable[str]) -> dict[str, str | None]:
    """Each engine's version on this machine (None when not installed). Runs on workers too."""
    out: dict[str, str | None] = {}
    for name in names:
        found = get_engine(name).find()
        out[name] = found.version if found else None
    return out


class Pool(ABC):
    """Runs `fn(task)` for every task; `on_done(task, result)` is called in the calling
    thread as each finishes. At most `limit` runs are in flight (None: the pool decides)."""

    def __init__(self, limit: int | None):
        self.limit = limit

    @abstractmethod
    def describe(self) -> str:
        """Where the runs go, for the study's first line."""

    @abstractmethod
    def versions(self, names: Iterable[str], log: Callable[[str], None] = print
                 ) -> dict[str, str]:
        """Engine versions where the runs will execute; raises when an engine is missing."""

    @abstractmethod
    def run(self, fn: Callable[[Any], dict[str, Any]], tasks: list[Any],
            on_done: Callable[[Any, dict[str, Any]], None],
            log: Callable[[str], None]) -> None: ...

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LocalPool(Pool):
    """Threads: each run is an engine process, so threads keep the cores busy."""

    def describe(self) -> str:
        return f"{self.limit} local workers"

    def close(self) -> None:  # threads end with each run()
        return None

    def versions(self, names, log=print) -> dict[str, str]:
        out = {}
        for name, version in engine_versions(names).items():
            if version is None:
                raise GranbenchError(get_engine(name).missing_message())
            out[name] = version
        return out

    def run(self, fn, tasks, on_done, log) -> None:
        """Stops submitting once a stop is requested (procs.request_stop: a signal, a
        fault); runs ended by the stop raise procs.Stopped and are not handed back, runs
        that finished meanwhile are."""
        if not tasks:
            return

        def guarded(task):  # a thread freed by a stop must not start the next run
            if procs.stopping():
                raise procs.Stopped()
            return fn(task)

        with ThreadPoolExecutor(max_workers=self.limit) as pool:
            futures = {pool.submit(guarded, t): t for t in tasks}
            try:
                while futures:
                    if procs.stopping():
                        for f in [f for f in futures if f.cancel()]:
                            futures.pop(f)
                    done, _ = wait(futures, timeout=0.2, return_when=FIRST_COMPLETED)
                    for f in done:
                        task = futures.pop(f)
                        try:
                            result = f.result()
                        except procs.Stopped:
                            continue
                        on_done(task, result)
            except BaseException:  # a fault here: end the other runs at once
                procs.request_stop()
                for f in futures:
                    f.cancel()
                raise


class DaskPool(Pool):
    """A Dask distributed cluster started elsewhere (`dask scheduler` + `dask worker`, or
    dask-jobqueue). Every worker needs granbench and the engines; their versions must agree."""

    def __init__(self, address: str, limit: int | None, connect_s: float = 20.0,
                 field: str = "--scheduler"):
        super().__init__(limit)
        try:
            import distributed
        except ImportError:
            raise InputError(field, "needs dask.distributed, which is not installed; "
                             f"install it with: {DASK_INSTALL}") from None
        self._distributed = distributed
        self.address = scheduler_address(address)
        try:
            self.client = distributed.Client(self.address, timeout=f"{connect_s}s",
                                             set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:
            raise InputError(field, f"cannot reach the Dask scheduler {address!r} "
                             f"({type(exc).__name__}: {str(exc).splitlines()[0][:120]})"
                             ) from None

    def describe(self) -> str:
        threads = self.client.nthreads()  # {worker address: threads}
        return f"Dask {self.address}: {len(threads)} workers, {sum(threads.values())} threads"

    def versions(self, names, log=print) -> dict[str, str]:
        names = list(names)
        if not self.client.nthreads():  # e.g. batch jobs still queued: as long as it takes
            log(f"waiting for a Dask worker to join {self.address} ...")
            while not self.client.nthreads():
                if procs.stopping():  # a signal: the study ends, and a cluster of ours too
                    raise procs.Stopped()
                time.sleep(0.5)
        try:
            per_worker = self.client.run(engine_versions, names)
        except ImportError as exc:  # workers cannot unpickle granbench's function
            raise GranbenchError(f"Dask workers cannot import granbench ({exc}); install "
                                 "granbench on every worker") from None
        out = {}
        for name in names:
            seen = {w: v.get(name) for w, v in per_worker.items()}
            missing = sorted(w for w, v in seen.items() if v is None)
            if missing:
                raise GranbenchError(f"{name} is not installed on Dask worker(s) "
                                     f"{', '.join(missing)}: "
                                     f"{get_engine(name).missing_message()}")
            if len(set(seen.values())) > 1:
                raise GranbenchError(f"Dask workers disagree on the {name} version: " + "; ".join(
                    f"{w} {v}" for w, v in sorted(seen.items())) + " (run ids include it)")
            out[name] = next(iter(seen.values()))
        return out

    def run(self, fn, tasks, on_done, log) -> None:
        if not tasks:
            return
        d = self._distributed
        limit = self.limit or len(tasks)
        queue = list(reversed(tasks))
        running: dict[Any, Any] = {}

        def submit() -> None:
            while queue and len(running) < limit:
                t = queue.pop()
                key = f"granbench-{t.kind}-{t.id}-{os.urandom(4).hex()}"  # dashboard-readable
                f = self.client.submit(fn, t, key=key, pure=False, retries=0)
                running[f] = t
                ac.add(f)

        ac = d.as_completed(loop=self.client.loop)
        submit()
        while running:
            if procs.stopping():  # cancel the queue, then kill the engines still running
                self.client.cancel(list(running))
                self.client.run(procs.kill_live)
                return
            if not ac.has_ready():
                time.sleep(0.1)
                continue
            f = next(ac)
            t = running.pop(f)
            try:
                result = f.result()
            except d.KilledWorker as exc:  # the cluster lost the worker: not a run outcome
                log(f"run {t.id} lost with its Dask worker ({exc}); it stays pending: run "
                    "the study again to retry it")
            except RuntimeError as exc:
                if "deserializ" not in str(exc):
                    raise
                raise GranbenchError("the Dask scheduler or a worker cannot load granbench's "
                                     "run function: start them where `import granbench` gives "
                                     "this same granbench (docs/dask.md)") from None
            else:
                on_done(t, result)
            submit()

    def close(self) -> None:
        self.client.close()


def scheduler_address(text: str, probe_s: float = 5.0) -> str:
    """tcp://HOST:PORT (or tls://), or a scheduler file written by `dask scheduler
    --scheduler-file`; a closed port is reported at once rather than after the Dask client's
    connection retries."""
    if text.endswith(".json"):
        try:
            text = json.loads(Path(text).read_text())["address"]
        except (OSError, ValueError, KeyError) as exc:
            raise InputError("--scheduler", f"cannot read the scheduler file {text!r} "
                             f"({type(exc).__name__})") from None
    scheme, _, rest = text.partition("://")
    host, _, port = rest.rpartition(":")
    if scheme not in ("tcp", "tls") or not host or not port.isdigit():
        raise InputError("--scheduler", f"expected tcp://HOST:PORT or a scheduler file "
                         f"(.json), got {text!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=probe_s).close()
    except OSError as exc:
        raise InputError("--scheduler", f"no Dask scheduler answers at {text} "
                         f"({exc.strerror or type(exc).__name__})") from None
    return text


def make_pool(scheduler: str | None, workers: int | None,
              slurm: SlurmOptions | None = None) -> Pool:
    """`slurm`: start a cluster of Slurm batch jobs (granbench.study.slurm)."""
    if workers is not None and workers < 1:
        raise InputError("--workers", f"expected an integer >= 1, got {workers}")
    if slurm is not None:
        from granbench.study.slurm import SlurmPool

        return SlurmPool(slurm, workers)
    if scheduler:
        return DaskPool(scheduler, workers)
    return LocalPool(workers or max(1, os.cpu_count() or 1))
