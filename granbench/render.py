"""Rendering decks from Jinja templates, with nothing but validated values allowed through.

The environment is strict: an undefined name is an error, and `finalize` refuses any value that
is not a number, a bool or a plain identifier-like word. Floats are written with full precision
(repr) so the deck says exactly what the parameter set says.
"""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path
from typing import Any

import jinja2

from granbench.errors import InputError
from granbench.resources import templates_dir

_WORD = re.compile(r"^[A-Za-z0-9_.\-/+]*$")


def _finalize(value: Any) -> Any:
    if isinstance(value, bool):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InputError("template", f"non-finite value {value!r} reached a deck")
        return repr(value)
    if isinstance(value, int):
        return value
    if isinstance(value, str) and _WORD.match(value):
        return value
    raise InputError("template", f"refusing to write {value!r} into a deck (not a number or word)")


@functools.cache
def _environment(root: str) -> jinja2.Environment:
    # one environment per template root: Jinja caches compiled templates in it (and recompiles
    # a template whose file changed), so a study does not recompile every deck for every run
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(root),
        undefined=jinja2.StrictUndefined,
        finalize=_finalize,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def environment() -> jinja2.Environment:
    return _environment(str(templates_dir()))


def render_template(name: str, context: dict[str, Any]) -> str:
    try:
        template = environment().get_template(name)
    except jinja2.TemplateNotFound as exc:
        raise InputError("template", f"no template {name!r} under {templates_dir()}") from exc
    return template.render(**context)


def write_deck(name: str, context: dict[str, Any], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_template(name, context))
    return path
