"""Typed, validated parameter sets.

Every value that reaches a LIGGGHTS deck or a YADE script passes through here first. A parameter
is a dataclass field with metadata: its unit, an allowed range, or a fixed set of choices. Free
strings do not exist: a text field must be one of its `choices`, so nothing from a command line or
a study file can become code or a deck command.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any

from granbench.errors import InputError


def param(
    default: Any,
    doc: str,
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[str, ...] | None = None,
    omit_default: bool = False,
) -> Any:
    """A dataclass field with a range (lo..hi, open or closed ends) or choices.
    omit_default: at its default the field is left out of run ids (id_fields), so that a
    field added later keeps the ids of the runs made before it existed."""
    meta = {
        "doc": doc,
        "unit": unit,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "omit_default": omit_default,
    }
    return dataclasses.field(default=default, metadata=meta)


def id_fields(p: Any) -> dict[str, Any]:
    """The parameter values a run id hashes: every field, except omit_default ones at
    their default."""
    out = dataclasses.asdict(p)
    for f in dataclasses.fields(p):
        if f.metadata.get("omit_default") and out[f.name] == f.default:
            del out[f.name]
    return out


def allowed(f: dataclasses.Field) -> str:
    """Human text for what a field accepts, e.g. 'a number in (0, 1]'."""
    m = f.metadata
    if m.get("choices"):
        return "one of " + ", ".join(m["choices"])
    if _base_type(f) is bool:
        return "true or false"
    lo, hi = m.get("lo"), m.get("hi")
    kind = "an integer" if _base_type(f) is int else "a number"
    if lo is None and hi is None:
        return kind
    left = "(" if m.get("lo_open") or lo is None else "["
    right = ")" if m.get("hi_open") or hi is None else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    unit = f" {m['unit']}" if m.get("unit") else ""
    return f"{kind} in {left}{lo_s}, {hi_s}{right}{unit}"


def _base_type(f: dataclasses.Field) -> type:
    t = f.type
    if isinstance(t, str):  # from __future__ annotations
        t = {"float": float, "int": int, "bool": bool, "str": str}.get(t, t)
    return t if isinstance(t, type) else float


def _coerce(f: dataclasses.Field, value: Any, prefix: str) -> Any:
    """Turn a raw value (possibly a command-line string) into the field's type, or refuse."""
    name = prefix + f.name
    t = _base_type(f)
    if t is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise InputError(name, f"expected true or false, got {value!r}")
    if t is str:
        choices = f.metadata.get("choices") or ()
        if not isinstance(value, str) or value not in choices:
            raise InputError(name, f"{value!r} is not allowed; {allowed(f)}")
        return value
    if t is int:
        if isinstance(value, bool):
            raise InputError(name, f"expected {allowed(f)}, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                pass
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise InputError(name, f"expected {allowed(f)}, got {value!r}")
    # float
    if isinstance(value, bool):
        raise InputError(name, f"expected {allowed(f)}, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            pass
    raise InputError(name, f"expected {allowed(f)}, got {value!r}")


def check_field(f: dataclasses.Field, value: Any, prefix: str = "") -> None:
    """Raise InputError when `value` is outside the field's range or choices."""
    name = prefix + f.name
    t = _base_type(f)
    if t is str:
        if value not in (f.metadata.get("choices") or ()):
            raise InputError(name, f"{value!r} is not allowed; {allowed(f)}")
        return
    if t is bool:
        if not isinstance(value, bool):
            raise InputError(name, f"expected true or false, got {value!r}")
        return
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise InputError(name, f"expected {allowed(f)}, got {value!r}")
    if t is int and not isinstance(value, int):
        raise InputError(name, f"expected {allowed(f)}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(name, f"{value!r} is not finite; {allowed(f)}")
    m = f.metadata
    lo, hi = m.get("lo"), m.get("hi")
    bad_lo = lo is not None and (value <= lo if m.get("lo_open") else value < lo)
    bad_hi = hi is not None and (value >= hi if m.get("hi_open") else value > hi)
    if bad_lo or bad_hi:
        raise InputError(name, f"{value!r} is out of range; allowed: {allowed(f)}")


def fields_of(cls_or_obj: Any) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls_or_obj)}


def validate(obj: Any, prefix: str = "") -> Any:
    """Check every field of a parameter dataclass (and call its `check()` if it has one)."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        f.type = hints.get(f.name, f.type)
        check_field(f, getattr(obj, f.name), prefix)
    check = getattr(obj, "check", None)
    if callable(check):
        check()
    return obj


def with_overrides(obj: Any, overrides: Mapping[str, Any], prefix: str = "") -> Any:
    """A validated copy of `obj` with `overrides` (raw values, e.g. strings from --set) applied."""
    hints = typing.get_type_hints(type(obj))
    fields = fields_of(obj)
    changes: dict[str, Any] = {}
    for key, raw in overrides.items():
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise InputError(prefix + key, f"unknown parameter; known: {known}")
        f = fields[key]
        f.type = hints.get(f.name, f.type)
        changes[key] = _coerce(f, raw, prefix)
    return validate(dataclasses.replace(obj, **changes), prefix)


def parse_set_options(items: list[str] | None) -> dict[str, str]:
    """Parse repeated `--set key=value` options."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError("--set", f"expected key=value, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def describe(obj: Any) -> list[tuple[str, Any, str, str]]:
    """(name, value, unit, doc) rows, for --help texts and provenance."""
    return [
        (f.name, getattr(obj, f.name), f.metadata.get("unit", ""), f.metadata.get("doc", ""))
        for f in dataclasses.fields(obj)
    ]


def as_dict(obj: Any) -> dict[str, Any]:
    return dataclasses.asdict(obj)
