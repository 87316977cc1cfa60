"""Everything that can be rendered: verification cases and scenes, by name.

Each entry gives the parameter dataclass and a builder turning validated parameters into the
deck context and the input tables the deck reads. The scenes come from their registry
(granbench.scenes.registry); the verification cases are listed here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pandas as pd

from granbench.errors import InputError
from granbench.params import validate, with_overrides
from granbench.scenes.registry import SCENES
from granbench.verify import cases, physics

Built = tuple[dict[str, Any], dict[str, pd.DataFrame]]


@dataclass(frozen=True)
class Entry:
    name: str
    kind: str  # "case" (verification) or "scene"
    params_type: type
    build: Callable[[Any], Built]
    doc: str
    deck: str = ""  # the template stem `render` writes, when it is not the name

    @property
    def template(self) -> str:
        return self.deck or self.name


def _gas(p: physics.GasParams) -> Built:
    grains = physics.gas_grains(p)
    return physics.gas_context(p, grains), {"grains": grains}


CATALOG: dict[str, Entry] = {e.name: e for e in (
    Entry("impact", "case", cases.ImpactParams, lambda p: (cases.impact_context(p), {}),
          "two spheres head-on, or a sphere onto a wall (Chung & Ooi tests 1-4)"),
    Entry("incline", "case", cases.InclineParams, lambda p: (cases.incline_context(p), {}),
          "a sphere or rigid pair on a plane under tilted gravity"),
    Entry("gas", "case", physics.GasParams, _gas, "elastic gas in a periodic cube"),
    Entry("column", "case", physics.ColumnParams,
          lambda p: (physics.column_context(p), {"grains": physics.column_grains(p)}),
          "spheres resting in a column on a wall"),
)} | {s.name: Entry(s.name, "scene", s.params_type, s.build, s.doc, s.deck)
        for s in SCENES.values()}


def entry(name: str) -> Entry:
    if name not in CATALOG:
        raise InputError("CASE", f"unknown case or scene {name!r}; allowed: "
                         + ", ".join(CATALOG))
    return CATALOG[name]


def params_for(name: str, overrides: dict[str, str]) -> Any:
    return with_overrides(validate(entry(name).params_type()), overrides)
