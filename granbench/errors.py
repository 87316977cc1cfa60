"""Error types. Every failure the user can cause or meet has a one-line message."""

from __future__ import annotations


class GranbenchError(Exception):
    """Base class; `exit_code` is what the command line returns for it."""

    exit_code = 1


class InputError(GranbenchError):
    """Bad user input (parameter, case, engine, study file): nothing was run."""

    exit_code = 2

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class RunFailure(GranbenchError):
    """An engine run that did not produce a trustworthy result.

    `status` is one of the RunStatus values; `log_tail` holds the last lines the engine wrote.
    """

    status = "failed"

    def __init__(self, message: str, log_tail: str = "", rundir: str | None = None):
        self.message = message
        self.log_tail = log_tail
        self.rundir = rundir
        super().__init__(f"{self.status}: {message}")


class DeckError(RunFailure):
    status = "deck_error"


class EngineCrash(RunFailure):
    status = "engine_crash"


class Unstable(RunFailure):
    status = "unstable"


class RunTimeout(RunFailure):
    status = "timeout"


class EngineNotFound(RunFailure):
    status = "engine_not_found"


class Interrupted(GranbenchError):
    """A study stopped by Ctrl-C (SIGINT, exit 130) or SIGTERM (143): finished runs kept."""

    def __init__(self, signum: int, done: int, pending: int):
        self.exit_code = 128 + signum
        super().__init__(f"interrupted: {done} done, {pending} pending; run again to resume")


class Fault(GranbenchError):
    """The machine failed us (disk full, read-only file system...): `path: cause`, exit 1."""

    @classmethod
    def of(cls, exc: OSError, what: str = "") -> Fault:
        path = exc.filename or "?"
        cause = exc.strerror or type(exc).__name__
        return cls(f"{path}: {cause}" + (f"; {what}" if what else ""))
