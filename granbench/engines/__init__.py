"""Engine registry: an engine is found by its module name granbench.engines.<name>."""

from __future__ import annotations

import importlib

from granbench.engines.base import Engine
from granbench.errors import InputError

ENGINES = ("liggghts", "yade", "reference")


def get_engine(name: str) -> Engine:
    if name not in ENGINES:
        raise InputError("--engine", f"unknown engine {name!r}; allowed: {', '.join(ENGINES)}")
    module = importlib.import_module(f"granbench.engines.{name}")
    return module.ENGINE
