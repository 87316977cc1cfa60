"""What every scene shares: its result, and the one cache of prepared starting states.

A prepared state (a poured 3D bed, a settled 2D layer) is keyed by the engine, its version and
every field that shapes it (the seed included) and stored as a CSV under the cache directory
(GRANBENCH_CACHE, else ~/.cache/granbench), so that every later run on the same packing (tilt,
slider, drag; point-tilt, point-load) starts from it without pouring again.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from granbench.engines import ENGINES, get_engine
from granbench.engines.base import Engine
from granbench.params import param
from granbench.runner import RunResult, RunStatus


@dataclass
class SceneResult:
    scene: str
    run: RunResult
    summary: dict[str, Any] = field(default_factory=dict)
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)


def cache_dir() -> Path:
    root = os.environ.get("GRANBENCH_CACHE") or Path.home() / ".cache" / "granbench"
    return Path(root)


def publish_csv(table: pd.DataFrame, path: Path) -> bool:
    """Write a prepared bed or layer atomically: a half-written one never looks prepared. The
    temporary file has a name of its own per process and thread, so that two workers preparing
    the same bed at once never share it. The first to publish wins: False when `path` was
    there already (then the caller takes that one, so that every run of a packing starts from
    one bed). On a file system without hard links the last to publish wins instead."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}-{threading.get_ident()}")
    try:
        table.to_csv(tmp, index=False)
        try:
            os.link(tmp, path)  # fails when path exists: no overwrite
        except FileExistsError:
            return False
        except OSError:  # no hard links here
            tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return True


@contextlib.contextmanager
def _made_once(path: Path) -> Iterator[None]:
    """Hold the lock of one cache key while its state is made: a second run of the same
    packing (another worker, or another engine on a paired bed) waits and reuses it instead of
    making it again. Between hosts without shared locks, publish_csv still keeps one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_suffix(".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def bed_engine_param(what: str) -> Any:
    """The `bed_engine` field of a scene with a prepared state (paired beds: one engine pours
    packing k and every engine starts from it). Left out of run ids at its default."""
    return param("own", f"engine that pours and settles the {what} (own = the run's engine)",
                 choices=("own", *ENGINES), omit_default=True)


def pouring_engine(engine: Engine, bed_engine: str) -> Engine:
    """Who makes a run's prepared state: the run's engine (bed_engine "own" or its name),
    else the named one."""
    return engine if bed_engine in ("own", engine.name) else get_engine(bed_engine)


def poured_by(prepared: SceneResult) -> dict[str, str]:
    """A run's summary words for who made its prepared state (paired: not the run's)."""
    return {"bed_engine": prepared.run.engine,
            "bed_engine_version": prepared.run.engine_version}


# render alone: validated parameters -> (deck context, input tables)
BuildFn = Callable[[Any], tuple[dict[str, Any], dict[str, pd.DataFrame]]]
# (engine, p, outdir, timeout_s, prepared, nprocs) -> the scene's result
RunFn = Callable[..., "SceneResult"]


@dataclass(frozen=True)
class Scene:
    """Everything granbench knows of one scene, defined by its module (SCENE) and collected
    by granbench.scenes.registry: the CLI, study files, records and reports use `name`."""

    name: str  # the one name: `run-scene NAME`, study.scene, the record kind
    params_type: type  # its validated parameters
    doc: str  # what it does, in one line (the catalog's entry)
    run: RunFn  # prepared state (or its own) -> the engine run(s) -> SceneResult
    build: BuildFn  # what `render` writes: the first deck of the scene on its own
    deck: str = ""  # that deck's template stem, when it is not the name
    series: tuple[str, ...] = ()  # the columns of its "series" table
    outcomes: tuple[str, ...] = ()  # the classes of summary["outcome"]
    sweep: bool = False  # a study sweeps it over a grid
    theta_a: str = ""  # the scene that measures each packing's theta_a for it ("": none)
    base: type | None = None  # the prepared-state fields it shares with that scene
    quantity: tuple[str, str] | None = None  # (column, words) a comparison of engines reports


# (engine, p, outdir, timeout_s, nprocs) -> the stage's result, its state in tables["bed"]
MakeFn = Callable[[Engine, Any, Path, float, int], SceneResult]


@dataclass(frozen=True)
class Stage:
    """A prepared starting state: how it is made and how it is keyed."""

    name: str  # SceneResult.scene of the stage ("bed", "point_bed")
    what: str  # its words in a reused run's message ("bed", "layer")
    fields: tuple[str, ...]  # the parameter fields that shape it (the cache key)
    make: MakeFn  # runs the engine(s)
    measure: Callable[[Any, pd.DataFrame], dict[str, Any]]  # the summary of a reused state
    prefix: str = ""  # file-name prefix under <cache>/beds/
    salt: tuple[tuple[str, str], ...] = ()  # further key words (kept: existing keys stay valid)

    def key(self, p: Any, engine: str, version: str) -> str:
        blob = json.dumps({**dict(self.salt), "engine": engine, "version": version,
                           **{n: getattr(p, n) for n in self.fields}}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _reused(stage: Stage, engine: Engine, version: str, p: Any, path: Path
            ) -> SceneResult | None:
    if not path.exists():
        return None
    state = pd.read_csv(path)
    run = RunResult(engine.name, version, stage.name, RunStatus.OK,
                    f"reused prepared {stage.what}", str(path))
    return SceneResult(stage.name, run, {**stage.measure(p, state), "reused": True},
                       {"bed": state})


def prepare(stage: Stage, engine: Engine, p: Any, outdir: Path, timeout_s: float,
            nprocs: int = 1) -> SceneResult:
    """The stage's state for p on `engine`: from the cache, else made and published (only
    when the engine is found and the run is ok)."""
    found = engine.find()
    if not found:  # the make run fails and says so
        return stage.make(engine, p, outdir, timeout_s, nprocs)
    version = found.version
    path = cache_dir() / "beds" / f"{stage.prefix}{stage.key(p, engine.name, version)}.csv"
    reused = _reused(stage, engine, version, p, path)
    if reused is not None:
        return reused
    with _made_once(path):
        reused = _reused(stage, engine, version, p, path)  # made while this run waited
        if reused is not None:
            return reused
        made = stage.make(engine, p, outdir, timeout_s, nprocs)
        if made.run.ok:
            made.summary["reused"] = False
            if not publish_csv(made.tables["bed"], path):  # made elsewhere first: take it
                state = pd.read_csv(path)
                made = SceneResult(stage.name, made.run, {**stage.measure(p, state),
                                                          "reused": False},
                                   {**made.tables, "bed": state})
    return made
