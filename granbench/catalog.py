"""Everything that can be rendered: verification cases and scenes, by name.

Each entry gives the parameter dataclass and a builder turning validated parameters into the
deck context and the input tables the deck reads.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pandas as pd

from granbench.errors import InputError
from granbench.params import validate, with_overrides
from granbench.scenes import bed, drag, point_load, point_tilt, slider, tilt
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


def _bed(p: bed.BedParams) -> Built:
    grains = bed.initial_grains(p)
    return bed.bed_context(p, grains), {"grains": grains}


def _tilt(p: tilt.TiltParams) -> Built:
    # rendering alone starts from the poured (unsettled) cloud; run-scene uses a prepared bed
    grains = tilt.mark_surface(bed.initial_grains(p), p.depth_d * p.diameter_m, p.diameter_m)
    return tilt.tilt_context(p, grains), {"grains": grains}


def _slider(p: slider.SliderParams) -> Built:
    grains = bed.initial_grains(p)
    surface = p.depth_d * p.diameter_m
    return slider.slider_context(p, grains, surface), {"grains": grains,
                                                        "slider": slider.slider_spheres(p)}


def _drag(p: drag.DragParams) -> Built:
    grains = bed.initial_grains(p)
    surface = p.depth_d * p.diameter_m
    return drag.drag_context(p, grains, surface), {"grains": grains,
                                                    "slider": slider.slider_spheres(p)}


def _point_load(p: point_load.LayerParams) -> Built:
    # rendering alone shows the pouring deck; run-scene settles, then loads
    grains = point_load.initial_disks(p)
    return point_load.bed_context(p, grains), {"grains": grains}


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
    Entry("bed", "scene", bed.BedParams, _bed, "pour, settle and level a bed"),
    Entry("tilt", "scene", tilt.TiltParams, _tilt, "tilt a prepared bed to its avalanche"),
    Entry("slider", "scene", slider.SliderParams, _slider,
          "deposit a slider on a bed tilted at theta_a - Delta-theta"),
    Entry("drag", "scene", drag.DragParams, _drag,
          "drag a slider at imposed velocity on a horizontal bed: mu(P*)"),
    Entry("point-load", "scene", point_load.PointLoadParams, _point_load,
          "2D: an increasing vertical force on 6 surface disks of a tilted layer",
          deck="point_bed"),
    Entry("point-tilt", "scene", point_tilt.PointTiltParams, _point_load,
          "2D: tilt a point-load layer until its surface slope moves (its theta_a)",
          deck="point_bed"),
)}


def entry(name: str) -> Entry:
    if name not in CATALOG:
        raise InputError("CASE", f"unknown case or scene {name!r}; allowed: "
                         + ", ".join(CATALOG))
    return CATALOG[name]


def params_for(name: str, overrides: dict[str, str]) -> Any:
    return with_overrides(validate(entry(name).params_type()), overrides)
