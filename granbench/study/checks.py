"""Checks of a study file beyond what each parameter's range says: the file itself (UTF-8,
TOML, tables that are tables), strict TOML types (a study file is typed: "5e6" is a string,
not a number), `name` / `out`, grid values that repeat or that `[fixed]` also sets, and the
size of the grid. Each failure is one InputError naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from granbench.errors import InputError
from granbench.params import _base_type

MAX_POINTS = 10_000  # grid points: every one is validated before anything runs
MAX_RUNS = 1_000_000  # points x packings x engines: the store and `status` stay fast
NAME = re.compile(r"[\w][\w .,+()=-]{0,79}")  # no $ (matplotlib maths), / or quotes


def err(path: Path, key: str, message: str) -> InputError:
    return InputError(f"{path.name}: {key}", message)


def read_doc(path: Path) -> dict[str, Any]:
    """The parsed TOML document; unreadable, non-UTF-8 or invalid files are one line."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("STUDY", f"no such file {str(path)!r}") from None
    except OSError as exc:
        raise InputError("STUDY", f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(path.name, f"not UTF-8 text (byte {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path.name, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(path.name, "not valid TOML: nested too deeply") from None


def check_tables(path: Path, doc: dict[str, Any]) -> None:
    """Every top-level entry is a table: `study = 5` and `[[study]]` are refused."""
    for name, value in doc.items():
        if not isinstance(value, dict):
            kind = "an array of tables" if isinstance(value, list) else type(value).__name__
            raise err(path, name, f"expected a table [{name}], got {kind}")


def check_head(path: Path, head: dict[str, Any]) -> None:
    """Types of the [study] keys whose values are not checked elsewhere."""
    name = head.get("name")
    if name is not None and (not isinstance(name, str) or not NAME.fullmatch(name)):
        raise err(path, "study.name", f"{name!r}; allowed: 1-80 letters, digits, spaces and "
                  "_ . , + ( ) = -, starting with a letter or digit")
    out = head.get("out")
    if out is not None and (not isinstance(out, str) or not out.strip() or "\0" in out):
        raise err(path, "study.out", f"{out!r}; allowed: a directory path (a string)")
    for key in ("scene", "engine"):
        if key in head and not isinstance(head[key], str):
            raise err(path, f"study.{key}", f"expected a string, got {head[key]!r}")
    engines = head.get("engines")
    if isinstance(engines, list) and not all(isinstance(e, str) for e in engines):
        raise err(path, "study.engines", f"expected a list of engine names, got {engines!r}")


def _type_ok(t: type, value: Any) -> bool:
    if t is bool:
        return isinstance(value, bool)
    if t is str:
        return isinstance(value, str)
    if isinstance(value, bool):
        return False
    if t is int:
        return isinstance(value, int)
    return isinstance(value, int | float)


def _type_name(t: type) -> str:
    return {bool: "true or false", str: "a string", int: "an integer"}.get(t, "a number")


def check_value(path: Path, key: str, f: dataclasses.Field, value: Any) -> None:
    t = _base_type(f)
    if not _type_ok(t, value):
        raise err(path, key, f"expected {_type_name(t)} (unquoted), got {value!r}")


def check_types(path: Path, table: str, values: dict[str, Any],
                fields: dict[str, dataclasses.Field], listed: bool = False) -> None:
    """Strict TOML types for a table's known keys (unknown keys are refused elsewhere);
    `listed`: each value is a list (the grid) and every element is checked."""
    for key, value in values.items():
        f = fields.get(key)
        if f is None:
            continue
        if not listed:
            check_value(path, f"{table}.{key}", f, value)
            continue
        if not isinstance(value, list):
            continue  # "expected a non-empty list" is said by the caller
        for v in value:
            check_value(path, f"{table}.{key}", f, v)


def check_grid(path: Path, fixed: dict[str, Any], grid: dict[str, Any], repeats: int,
               n_engines: int) -> None:
    """No key both fixed and swept, no value twice in a list (its runs would share an id and
    the study never finish), and a bounded number of points and runs."""
    n_points = math.prod(len(v) for v in grid.values())
    if n_points > MAX_POINTS:
        raise err(path, "grid", f"{n_points} grid points; allowed: at most {MAX_POINTS} "
                  "(split the study)")
    n_runs = n_points * repeats * n_engines
    if n_runs > MAX_RUNS:
        raise err(path, "grid", f"{n_runs} runs (points x repeats x engines); allowed: at "
                  f"most {MAX_RUNS} (split the study)")
    for key, values in grid.items():
        if key in fixed:
            raise err(path, f"grid.{key}", "also set in [fixed]; give it in one table only")
        seen: set[tuple[str, Any]] = set()
        for v in values:  # scalars by now (check_types): 5 and 5.0 are the same value
            tag = (type(v).__name__, v) if isinstance(v, bool | str) else ("number", float(v))
            if tag in seen:
                raise err(path, f"grid.{key}", f"value {v!r} is listed twice")
            seen.add(tag)
