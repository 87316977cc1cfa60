"""Launching an engine process: run directory, wall-clock timeout, captured output, status.

Pure pieces: `execute` runs one argv in a directory and reports what happened; `read_marker`
finds the status line every granbench deck prints; `classify` turns an outcome into a RunStatus
(with engine adapters adding what they know of their own error texts).

Every deck ends by printing exactly one status line:
    GRANBENCH_STATUS ok
    GRANBENCH_STATUS unstable <reason>
because neither LIGGGHTS nor YADE reliably fails on lost particles or a blow-up: the deck checks
particle count, kinetic energy and positions itself and says so. A run that exits 0 without the
line did not finish its deck and is not trusted.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path

from granbench import errors, procs

STATUS_MARKER = "GRANBENCH_STATUS"


class RunStatus(StrEnum):
    OK = "ok"
    DECK_ERROR = "deck_error"
    ENGINE_CRASH = "engine_crash"
    UNSTABLE = "unstable"
    TIMEOUT = "timeout"
    ENGINE_NOT_FOUND = "engine_not_found"


FAILURES: dict[RunStatus, type[errors.RunFailure]] = {
    RunStatus.DECK_ERROR: errors.DeckError,
    RunStatus.ENGINE_CRASH: errors.EngineCrash,
    RunStatus.UNSTABLE: errors.Unstable,
    RunStatus.TIMEOUT: errors.RunTimeout,
    RunStatus.ENGINE_NOT_FOUND: errors.EngineNotFound,
}


@dataclass
class ProcessOutcome:
    """What one engine process did."""

    argv: list[str]
    returncode: int | None  # None when killed on timeout
    timed_out: bool
    wall_s: float
    stdout_path: Path
    stderr_path: Path

    def stdout(self) -> str:
        return _read(self.stdout_path)

    def stderr(self) -> str:
        return _read(self.stderr_path)


@dataclass
class RunResult:
    """The classified result of one run; `raise_for_status` turns a failure into its error."""

    engine: str
    engine_version: str
    case: str
    status: RunStatus
    message: str
    rundir: str
    returncode: int | None = None
    wall_s: float = 0.0
    log_tail: str = ""
    params: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status is RunStatus.OK

    def raise_for_status(self) -> RunResult:
        if not self.ok:
            raise FAILURES[self.status](self.message, self.log_tail, self.rundir)
        return self

    def write(self, path: Path) -> None:
        d = asdict(self)
        d["status"] = self.status.value
        path.write_text(json.dumps(d, indent=2, default=str))


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except FileNotFoundError:
        return ""


def tail(text: str, lines: int = 25) -> str:
    return "\n".join(text.rstrip().splitlines()[-lines:])


def execute(argv: list[str], cwd: Path, timeout_s: float, env: dict[str, str] | None = None,
            stdout_name: str = "stdout.txt", stderr_name: str = "stderr.txt") -> ProcessOutcome:
    """Run argv in cwd with a wall-clock timeout. The whole process group is killed however
    this ends (mpirun spawns children that would otherwise outlive it), and the engine dies
    with granbench (granbench.procs); a requested stop raises procs.Stopped."""
    cwd.mkdir(parents=True, exist_ok=True)
    out_p, err_p = cwd / stdout_name, cwd / stderr_name
    t0 = time.perf_counter()
    with open(out_p, "wb") as out, open(err_p, "wb") as err:
        proc = procs.spawn(argv, cwd, out, err, env)
        rc, timed_out = procs.wait(proc, timeout_s)
    return ProcessOutcome(argv, rc, timed_out, time.perf_counter() - t0, out_p, err_p)


def read_marker(text: str) -> tuple[str, str] | None:
    """The last `GRANBENCH_STATUS word reason...` line in text, as (word, reason)."""
    found = None
    for line in text.splitlines():
        s = line.strip()
        if s.startswith(STATUS_MARKER):
            rest = s[len(STATUS_MARKER):].strip().split(None, 1)
            if rest:
                found = (rest[0], rest[1] if len(rest) > 1 else "")
    return found


def classify(outcome: ProcessOutcome, text: str, deck_error_patterns: tuple[str, ...] = ()
             ) -> tuple[RunStatus, str]:
    """Status and one-line message from an outcome and the engine's combined output `text`.

    Order matters: a timeout is a timeout; a deck's own 'unstable' verdict wins over the exit
    status it forces; known input-error texts are deck errors; a non-zero exit or a missing
    'ok' marker is a crash.
    """
    if outcome.timed_out:
        return RunStatus.TIMEOUT, f"killed after {outcome.wall_s:.1f} s wall-clock timeout"
    marker = read_marker(text)
    if marker and marker[0] == "unstable":
        return RunStatus.UNSTABLE, marker[1] or "deck reported instability"
    if outcome.returncode != 0:
        for pat in deck_error_patterns:
            for line in text.splitlines():
                if pat in line:
                    return RunStatus.DECK_ERROR, line.strip()
        return RunStatus.ENGINE_CRASH, f"exit status {outcome.returncode}"
    if marker is None or marker[0] != "ok":
        return RunStatus.ENGINE_CRASH, "exited 0 without finishing the deck (no status line)"
    return RunStatus.OK, "ok"
