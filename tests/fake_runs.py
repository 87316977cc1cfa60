"""Running a study file with a fake runner in place of the engines (shared by the study
tests): once, or again and again with a runner that crashes part-way, until it finishes."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from granbench.study import execute, spec, tasks


def run_with(monkeypatch, runner, path: Path, out: Path, workers: int = 1) -> None:
    """The study at `path` into `out`, every run done by `runner` (tasks.run_task's shape)."""
    monkeypatch.setattr(tasks, "run_task", runner)
    execute.run_study(spec.load(path, out=str(out)), workers=workers, quiet=True,
                      log=lambda m: None)


def finish_despite_crashes(monkeypatch, crashing: Callable[[], object], path: Path,
                           out: Path, crash: type[Exception], tries: int) -> None:
    """Run the study again and again, each time with a fresh runner from `crashing()` that
    raises `crash` part-way (a killed study), until one invocation finishes."""
    for _ in range(tries):
        try:
            run_with(monkeypatch, crashing(), path, out)
            return
        except crash:
            pass
    pytest.fail(f"the study never finished in {tries} crashing invocations")
