"""YADE adapter: the script is plain Python run by Debian's python3 with yade as a module.

Why not /usr/bin/yade: that launcher always opens a TCP python prompt (port 9000+) and an
XMLRPC server (21000+) on all interfaces, with no switch to turn them off. Importing the same
file as a module (`yadeimport.py` -> /usr/bin/yade-double on sys.path, then
`from yadeimport import *`) starts neither and gives ordinary exit codes. The adapter puts that
symlink into each run directory, so a run can be repeated by hand with
`cd rundir && /usr/bin/python3 script.py`.

Threads: the module parses the script's argv at import and sets OMP_NUM_THREADS from `-j N`
(it overwrites the variable with 1 otherwise), hence the parallel line `script.py -j N`.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
from functools import lru_cache
from pathlib import Path

import pandas as pd

from granbench.engines.base import Engine, Found
from granbench.parse.yade_output import parse_rundir
from granbench.runner import ProcessOutcome, RunStatus, classify, read_marker, tail

# Python exception names that mean "the script is wrong" (a traceback's last line).
_EXC_LINE = re.compile(r"^(?:[A-Za-z_][\w.]*\.)?([A-Z]\w*(?:Error|Exception))(?::|$)")
_VERSION = re.compile(r"features,version,debugbuild=.*?,'([^']+)',")


@lru_cache(maxsize=8)
def _module_version(module: str) -> str:
    """The version string baked into the yade launcher/module file (no import: cheap)."""
    try:
        text = Path(module).read_text(errors="replace")
    except OSError:
        text = ""
    m = _VERSION.search(text)
    if m:
        return m.group(1)
    try:
        p = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", "yade"],
                           capture_output=True, text=True, timeout=20)
        if p.returncode == 0 and p.stdout.strip():
            return p.stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        pass
    return "unknown"


class Yade(Engine):
    name = "yade"
    # Used by the generic classifier; `classify` below prefers the traceback's last line.
    deck_error_patterns = ("SyntaxError", "IndentationError", "NameError", "AttributeError",
                           "TypeError", "ValueError", "KeyError", "IndexError",
                           "ZeroDivisionError", "RuntimeError", "AssertionError",
                           "ImportError", "Exception")

    # --- finding -----------------------------------------------------------------------------
    @property
    def python(self) -> str:
        return str(self.descriptor.extra.get("python", "/usr/bin/python3"))

    @property
    def module(self) -> str:
        return str(self.descriptor.extra.get("module", "/usr/bin/yade-double"))

    def locate(self) -> str | None:
        """Debian's python3 (the interpreter yade is built for), when the module exists."""
        for p in (self.python, self.module):
            if not (os.path.isfile(p) and os.access(p, os.X_OK)):
                return None
        return self.python

    def version_of(self, path: str) -> str:
        return f"yade {_module_version(self.module)} ({Path(self.module).name})"

    def missing_message(self) -> str:
        d = self.descriptor
        return (f"yade not found (needs {self.python} and {self.module}); "
                f"install: {d.install}")

    # --- run ---------------------------------------------------------------------------------
    def environment(self) -> dict[str, str]:
        """The caller's environment minus what would point Debian's python3 at another Python
        (pyenv's PYTHONPATH/PYTHONHOME) or at a display."""
        env = {k: v for k, v in os.environ.items()
               if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "DISPLAY",
                            "OMP_NUM_THREADS")}
        env.update(PYTHONUNBUFFERED="1", PYTHONDONTWRITEBYTECODE="1", PYTHONNOUSERSITE="1")
        return env

    def prepare(self, rundir: Path) -> None:
        """Put yadeimport.py -> the yade module next to the script."""
        link = rundir / f"{self.descriptor.extra.get('import_name', 'yadeimport')}.py"
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(self.module)

    def launch(self, found: Found, deck: Path, timeout_s: float, nprocs: int = 1
               ) -> ProcessOutcome:
        self.prepare(deck.parent)
        return super().launch(found, deck, timeout_s, nprocs)

    def classify(self, outcome: ProcessOutcome) -> tuple[RunStatus, str, str]:
        text = self.output_text(outcome)
        status, message = classify(outcome, text, ())
        rc = outcome.returncode
        if status is RunStatus.ENGINE_CRASH and rc is not None and rc != 0:
            status, message = _failure(text, rc)
        return status, message, tail(text)

    # --- parse -------------------------------------------------------------------------------
    def parse(self, rundir: Path) -> dict[str, pd.DataFrame]:
        return parse_rundir(rundir)


def _failure(text: str, rc: int) -> tuple[RunStatus, str]:
    """Why a run exited non-zero without an unstable verdict."""
    if rc < 0:
        try:
            sig = signal.Signals(-rc).name
        except ValueError:
            sig = f"signal {-rc}"
        what = [ln.strip() for ln in text.splitlines() if "what():" in ln]
        extra = f": {what[-1]}" if what else ""
        return RunStatus.ENGINE_CRASH, f"killed by {sig}{extra}"
    lines = text.splitlines()
    if any(ln.startswith("Traceback (most recent call last)") for ln in lines) or any(
            _EXC_LINE.match(ln.strip()) for ln in lines):
        for ln in reversed(lines):
            s = ln.strip()
            if _EXC_LINE.match(s) and not s.startswith("SystemExit"):
                return RunStatus.DECK_ERROR, s
    if read_marker(text) is None and rc == 2 and "usage:" in text:
        return RunStatus.DECK_ERROR, "yade module rejected the script arguments"
    return RunStatus.ENGINE_CRASH, f"exit status {rc}"


ENGINE = Yade()
