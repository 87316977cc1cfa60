"""The reference engine: granbench's own numpy DEM (granbench.reference), run like the others.

Its deck is the validated context itself, written as JSON (no template: the reference reads
numbers, not commands). Input tables (grains, the slider plate) use the base class's
`<name>.txt` format, read by column name (granbench.reference.inputs). It is launched as a
subprocess, `python -m granbench.reference deck.json`, so timeouts and the GRANBENCH_STATUS
protocol work exactly as for LIGGGHTS/YADE.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

import granbench
from granbench.engines.base import Engine, Found
from granbench.errors import InputError
from granbench.reference import output

_PACKAGE_PARENT = str(Path(granbench.__file__).resolve().parent.parent)


def _json_safe(value: Any, key: str) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(key, f"non-finite value {value!r} reached the deck")
    if isinstance(value, (list, tuple)):
        return [_json_safe(v, key) for v in value]
    if isinstance(value, dict):
        return {k: _json_safe(v, f"{key}.{k}") for k, v in value.items()}
    return value


class Reference(Engine):
    name = "reference"
    deck_error_patterns = ("reference input error:",)

    def locate(self) -> str | None:
        return sys.executable  # ships with granbench: the running interpreter

    def version_of(self, path: str) -> str:
        return granbench.__version__

    def render(self, case: str, context: dict[str, Any], rundir: Path,
               inputs: Mapping[str, pd.DataFrame] | None = None) -> Path:
        # the deck reads its tables from the files base.write_inputs wrote, by the names the
        # context gives (grains_file); `case` is in every context (granbench.decks)
        ctx = {k: _json_safe(v, k) for k, v in context.items()}
        ctx.setdefault("engine", self.name)
        rundir.mkdir(parents=True, exist_ok=True)
        path = rundir / self.descriptor.deck_name
        path.write_text(json.dumps(ctx, indent=1, allow_nan=False))
        return path

    def environment(self) -> dict[str, str]:
        env = dict(os.environ)
        old = env.get("PYTHONPATH", "")
        env["PYTHONPATH"] = _PACKAGE_PARENT + (os.pathsep + old if old else "")
        env.setdefault("OMP_NUM_THREADS", "1")  # one core, like the serial engines
        return env

    def command(self, found: Found, deck: Path, nprocs: int = 1) -> list[str]:
        # the descriptor's {binary} is "python3"; always use this interpreter (numpy 2.x)
        argv = super().command(found, deck, nprocs)
        return [found.path if a in ("python3", self.descriptor.binary) else a for a in argv]

    def parse(self, rundir: Path) -> dict[str, pd.DataFrame]:
        """The tables the deck's contract words say the run wrote (granbench.contract):
        particles (verification cases), or grains and a series (a bed or a layer being
        prepared), or a series alone, with the columns the deck names."""
        rundir = Path(rundir)
        ctx = json.loads((rundir / self.descriptor.deck_name).read_text())
        writes = ctx["writes"]
        if "particles" in writes:
            return {"particles": output.read_table(rundir)}
        tables = {"series": output.read_named(rundir, "series", tuple(ctx["series_columns"]))}
        if "grains" in writes:
            tables["grains"] = output.read_named(rundir, "grains", output.GRAIN_COLUMNS)
        return tables


ENGINE = Reference()
