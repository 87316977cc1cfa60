"""One run end to end: context -> deck -> process -> status -> tables.

`run_case` never lets a failure pass as a result: the returned RunResult says ok only when the
engine exited cleanly, the deck printed its ok line and the parser read its output. Everything
is recorded in rundir/run.json next to the deck, stdout, stderr and the engine's own log.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from granbench import decks
from granbench.engines.base import Engine
from granbench.errors import GranbenchError, InputError
from granbench.runner import RunResult, RunStatus, tail


def render_deck(engine: Engine, case: str, context: Mapping[str, Any], rundir: Path,
                inputs: Mapping[str, pd.DataFrame]) -> Path:
    """The context checked against its deck family (granbench.decks: one line naming the
    key when it does not fit, before anything is written), then the input tables written and
    the deck rendered by the engine into rundir; returns the deck's path."""
    deck = decks.deck(case, context)
    history = context.get("tangential_history", "native")
    if history != "native" and history not in engine.descriptor.tangential_history:
        raise InputError("tangential_history", f"{history!r} is not allowed on {engine.name}; "
                         "allowed: one of " + ", ".join(engine.descriptor.tangential_history))
    engine.write_inputs(rundir, inputs)
    return engine.render(case, deck.as_context(), rundir, inputs)


def run_case(engine: Engine, case: str, context: dict[str, Any], rundir: Path,
             timeout_s: float = 600.0, nprocs: int = 1, params: dict[str, Any] | None = None,
             inputs: dict[str, pd.DataFrame] | None = None
             ) -> tuple[RunResult, dict[str, pd.DataFrame]]:
    """`inputs` are tables the deck reads (written by the engine adapter before rendering:
    render_deck)."""
    engine.check_nprocs(nprocs)
    rundir = Path(rundir)
    rundir.mkdir(parents=True, exist_ok=True)
    base = dict(engine=engine.name, case=case, rundir=str(rundir), params=params or {})
    found = engine.find()
    if found is None:
        result = RunResult(engine_version="", status=RunStatus.ENGINE_NOT_FOUND,
                           message=engine.missing_message(), **base)
        result.write(rundir / "run.json")
        return result, {}
    deck = render_deck(engine, case, context, rundir, inputs or {})
    outcome = engine.launch(found, deck, timeout_s, nprocs)
    status, message, log_tail = engine.classify(outcome)
    tables: dict[str, pd.DataFrame] = {}
    if status is RunStatus.OK:
        try:
            tables = engine.parse(rundir)
        except (GranbenchError, ValueError, OSError, KeyError) as exc:
            status, message = RunStatus.ENGINE_CRASH, f"output unreadable: {exc}"
            log_tail = tail(log_tail + "\n" + str(exc))
    result = RunResult(engine_version=found.version, status=status, message=message,
                       returncode=outcome.returncode, wall_s=outcome.wall_s, log_tail=log_tail,
                       **base)
    result.write(rundir / "run.json")
    return result, tables
