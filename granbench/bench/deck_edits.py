"""Benchmarks that compare a rendered deck with a hand-edited copy of it (what a user's own deck
would do differently): copy the run directory without its outputs, edit the deck text, launch
the engine on it and time it. Shared by naive_slider.py and skips_bench.py."""

from __future__ import annotations

import re
import shutil
import time
from collections.abc import Callable
from pathlib import Path

OUTPUTS = ("log.lammps", "series.txt", "stdout.txt", "stderr.txt", "run.json")


def edited_copy(src: Path, dst: Path, edit: Callable[[str], str]) -> Path:
    """dst: a copy of the run directory src without its outputs, with deck.in = edit(deck.in)."""
    shutil.copytree(src, dst)
    for name in OUTPUTS:
        (dst / name).unlink(missing_ok=True)
    deck = dst / "deck.in"
    deck.write_text(edit(deck.read_text()))
    return deck


def replace_line(pattern: str, repl: str, count: int | None = 1) -> Callable[[str], str]:
    """An edit replacing the deck lines matching `pattern` (a full-line regex); it raises when
    the deck does not have `count` of them (any number >= 1 when count is None)."""
    def edit(text: str) -> str:
        out, n = re.subn(pattern, repl, text, flags=re.M)
        if (n == 0) if count is None else (n != count):
            raise RuntimeError(f"deck.in: {n} lines match {pattern!r}, expected "
                               f"{'some' if count is None else count}")
        return out
    return edit


def launch(engine, deck: Path, timeout_s: float = 7200.0) -> tuple[float, str, str]:
    """Run the engine on the deck: (wall time, status, message)."""
    t0 = time.perf_counter()
    outcome = engine.launch(engine.find(), deck, timeout_s)
    wall = time.perf_counter() - t0
    status, message, _ = engine.classify(outcome)
    return wall, status.value, message


def launch_ok(engine, deck: Path, timeout_s: float = 7200.0) -> float:
    """launch(), and RuntimeError when the run is not ok; its wall time."""
    wall, status, message = launch(engine, deck, timeout_s)
    if status != "ok":
        raise RuntimeError(f"{deck}: {status} {message}")
    return wall
