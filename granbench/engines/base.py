"""The engine interface: render -> run -> parse.

An engine is one module here (granbench/engines/<name>.py) with a subclass of `Engine`, one
descriptor file engines/<name>.toml (package, binary, version, launch lines) and its templates
under templates/<name>/. Adding an engine touches nothing else: the registry in
granbench/engines/__init__.py lists the descriptors and imports the module of the same name.

A case (verification case or scene) gives the engine three things: its name (the template stem:
templates/<engine>/<case>.<ext>.j2), a validated parameter dataclass, and a context dict of
derived SI quantities the template needs. The engine writes the deck, launches it, classifies the
run and parses what the deck wrote into pandas tables with SI columns.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tomllib
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import pandas as pd

from granbench.contract import TANGENTIAL_HISTORIES
from granbench.errors import InputError
from granbench.render import write_deck
from granbench.resources import descriptors_dir
from granbench.runner import ProcessOutcome, RunStatus, classify, execute, tail

MAX_PROCS = 1024  # processes (MPI ranks) or threads per run

@dataclass(frozen=True)
class Descriptor:
    """What an external engine is: read from engines/<name>.toml."""

    name: str
    summary: str
    apt_package: str
    binary: str
    install: str
    serial: tuple[str, ...]
    parallel: tuple[str, ...]
    deck_name: str
    template_ext: str
    extra: dict[str, Any]
    # the tangential (Mindlin no-slip) histories its contact law can keep, its own first:
    # "total" (a displacement times the current kt) or "incremental" (the elastic force)
    tangential_history: tuple[str, ...] = ("total",)

    @classmethod
    def load(cls, name: str) -> Descriptor:
        data = tomllib.loads((descriptors_dir() / f"{name}.toml").read_text())
        kept = tuple(data.get("tangential_history", ("total",)))
        if not kept or not set(kept) <= set(TANGENTIAL_HISTORIES):
            raise ValueError(f"engines/{name}.toml: tangential_history {list(kept)!r}; allowed: "
                             "a non-empty list of " + ", ".join(TANGENTIAL_HISTORIES))
        known = {"name", "order", "summary", "apt_package", "binary", "install", "serial",
                 "parallel", "deck_name", "template_ext", "tangential_history"}
        return cls(
            name=data["name"], summary=data.get("summary", ""),
            apt_package=data.get("apt_package", ""), binary=data.get("binary", ""),
            install=data.get("install", ""), serial=tuple(data.get("serial", ())),
            parallel=tuple(data.get("parallel", ())), deck_name=data["deck_name"],
            template_ext=data["template_ext"],
            extra={k: v for k, v in data.items() if k not in known},
            tangential_history=kept,
        )


@dataclass
class Found:
    """Where an engine was found and what version it reports."""

    path: str
    version: str


class Engine(ABC):
    """Base adapter. Subclasses set `name` and implement `version_of`, `parse` and, when the
    engine's error texts allow, `deck_error_patterns`."""

    name: str = ""
    deck_error_patterns: tuple[str, ...] = ()

    @cached_property
    def descriptor(self) -> Descriptor:
        return Descriptor.load(self.name)

    # --- finding -------------------------------------------------------------------------
    def locate(self) -> str | None:
        """Absolute path of the engine's executable, or None."""
        return shutil.which(self.descriptor.binary)

    @abstractmethod
    def version_of(self, path: str) -> str | None:
        """The engine version string, read from the installed engine; None when it cannot be
        read (the run id includes it: a wrong string would change every id)."""

    def find(self) -> Found | None:
        """None when the engine is missing or its version cannot be read (engine_not_found)."""
        path = self.locate()
        if path is None:
            return None
        version = _cached_version(self, path)
        if version is None:
            self._unreadable = path
            return None
        return Found(path, version)

    def missing_message(self) -> str:
        d = self.descriptor
        bad = getattr(self, "_unreadable", None)
        if bad is not None and self.locate() == bad:
            return f"{d.name} at {bad} does not report a version granbench can read; " \
                   f"reinstall: {d.install}"
        return f"{d.name} not found (looked for {d.binary!r}); install: {d.install}"

    # --- render ----------------------------------------------------------------------------
    def template_name(self, case: str) -> str:
        return f"{self.name}/{case}{self.descriptor.template_ext}"

    def render(self, case: str, context: dict[str, Any], rundir: Path,
               inputs: Mapping[str, pd.DataFrame] | None = None) -> Path:
        """Write the deck for `case` into rundir; returns its path. `inputs`: the tables
        write_inputs just wrote, handed over so that an adapter that needs them (a data file
        of its own, the plate's atoms) never reads them back."""
        ctx = dict(context)
        ctx.setdefault("engine", self.name)
        return write_deck(self.template_name(case), ctx, rundir / self.descriptor.deck_name)

    def write_inputs(self, rundir: Path, inputs: dict[str, pd.DataFrame]) -> None:
        """Write input tables (e.g. the initial grains) for the deck to read: by default
        whitespace text `<name>.txt` with a `# col col ...` header; adapters whose engine
        needs another format override this."""
        for name, table in inputs.items():
            write_table(rundir / f"{name}.txt", table)

    # --- run -------------------------------------------------------------------------------
    def check_nprocs(self, nprocs: int) -> None:
        """Refuse a process count this engine cannot run, before anything is rendered."""
        if isinstance(nprocs, bool) or not isinstance(nprocs, int) or not 1 <= nprocs <= MAX_PROCS:
            raise InputError("nprocs", f"{nprocs!r}; allowed: an integer in [1, {MAX_PROCS}]")
        if nprocs == 1:
            return
        line = self.descriptor.parallel
        if not line:
            raise InputError("nprocs", f"{nprocs} for {self.name}, which runs on one core; "
                             "allowed: 1")
        launcher = line[0]
        if "{" not in launcher and shutil.which(launcher) is None:
            raise InputError("nprocs", f"{nprocs} needs {launcher}, which is not installed; "
                             "allowed: 1 here")

    def command(self, found: Found, deck: Path, nprocs: int = 1) -> list[str]:
        """argv from the descriptor's serial/parallel launch lines."""
        d = self.descriptor
        line = d.serial if nprocs <= 1 or not d.parallel else d.parallel
        subs = {"binary": found.path, "deck": deck.name, "nprocs": str(nprocs)}
        return [part.format(**subs) for part in line]

    def environment(self) -> dict[str, str] | None:
        return None

    def launch(self, found: Found, deck: Path, timeout_s: float, nprocs: int = 1
               ) -> ProcessOutcome:
        return execute(self.command(found, deck, nprocs), deck.parent, timeout_s,
                       env=self.environment())

    def output_text(self, outcome: ProcessOutcome) -> str:
        """Everything the engine said, for classification and the log tail."""
        return outcome.stdout() + "\n" + outcome.stderr()

    def classify(self, outcome: ProcessOutcome) -> tuple[RunStatus, str, str]:
        text = self.output_text(outcome)
        status, message = classify(outcome, text, self.deck_error_patterns)
        return status, message, tail(text)

    # --- parse -----------------------------------------------------------------------------
    @abstractmethod
    def parse(self, rundir: Path) -> dict[str, pd.DataFrame]:
        """Tables (SI columns) from what the deck wrote in rundir."""


def output_of_command(argv: list[str], timeout_s: float = 20.0) -> str | None:
    """Everything a version command prints (both streams, any exit status); None when it
    cannot be run or hangs."""
    try:
        p = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s,
                           stdin=subprocess.DEVNULL, errors="replace")
    except (OSError, subprocess.TimeoutExpired):
        return None
    return p.stdout + "\n" + p.stderr


def write_table(path: Path, table: pd.DataFrame) -> None:
    """Numbers only, full precision, one header line naming the columns."""
    cols = list(table.columns)
    data = table.astype(float).to_numpy()
    with open(path, "w") as fh:
        fh.write("# " + " ".join(cols) + "\n")
        for row in data:
            fh.write(" ".join(repr(float(v)) for v in row) + "\n")


_VERSIONS: dict[tuple[str, str, float, int], str | None] = {}


def _cached_version(engine: Engine, path: str) -> str | None:
    """version_of(path), asked once per binary: keyed by its path, modification time and size
    (an upgrade changes them). `liggghts -h` alone costs ~0.5 s, paid on every run otherwise."""
    try:
        st = os.stat(path)
        key = (engine.name, path, st.st_mtime, st.st_size)
    except OSError:
        return engine.version_of(path)
    if key not in _VERSIONS:
        _VERSIONS[key] = engine.version_of(path)
    return _VERSIONS[key]
