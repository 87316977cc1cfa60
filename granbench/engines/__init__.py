"""Engine registry: the engines are the descriptors engines/<name>.toml; an engine's adapter
is the module granbench.engines.<name>. Adding an engine adds those two files (and its
templates) and touches nothing here."""

from __future__ import annotations

import importlib
import tomllib

from granbench.engines.base import Engine
from granbench.errors import InputError
from granbench.resources import descriptors_dir


def engine_names() -> tuple[str, ...]:
    """Every described engine, in the order the descriptors declare (`order`, then name):
    the order of `doctor`, of the default `verify` and of error messages."""
    keyed = []
    for path in descriptors_dir().glob("*.toml"):
        data = tomllib.loads(path.read_text())
        keyed.append((int(data.get("order", 1000)), str(data.get("name", path.stem))))
    return tuple(name for _, name in sorted(keyed))


ENGINES = engine_names()


def get_engine(name: str) -> Engine:
    if name not in ENGINES:
        raise InputError("--engine", f"unknown engine {name!r}; allowed: {', '.join(ENGINES)}")
    module = importlib.import_module(f"granbench.engines.{name}")
    return module.ENGINE
