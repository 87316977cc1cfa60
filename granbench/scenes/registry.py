"""Every scene, by its one name: each scene module defines its `SCENE`
(granbench.scenes.stage.Scene) and this list is the only place that names them all. The
catalog, `run-scene`, study files (which scenes a study sweeps, where their theta_a comes
from, which can end bed_failed) and the comparison of engines read it.

Adding a scene: its module with parameters, run, build and SCENE; its templates per engine;
one line here; its report section and findings in granbench.study (keyed by the name)."""

from __future__ import annotations

from granbench.errors import InputError
from granbench.scenes import bed, drag, point_load, point_tilt, slider, tilt
from granbench.scenes.stage import Scene

SCENES: dict[str, Scene] = {s.name: s for s in (
    bed.SCENE, tilt.SCENE, slider.SCENE, drag.SCENE, point_load.SCENE, point_tilt.SCENE)}


def scene(name: str) -> Scene:
    if name not in SCENES:
        raise InputError("SCENE", f"unknown scene {name!r}; allowed: " + ", ".join(SCENES))
    return SCENES[name]


def swept() -> tuple[str, ...]:
    """The scenes a study file may sweep."""
    return tuple(s.name for s in SCENES.values() if s.sweep)


def theta_a_scene(name: str) -> Scene | None:
    """The scene that measures each packing's avalanche angle for scene `name` (None: it has
    none, e.g. drag on a horizontal bed)."""
    s = scene(name)
    return SCENES[s.theta_a] if s.theta_a else None


def can_fail_bed(name: str) -> bool:
    """Whether runs of the scene can end bed_failed (the bed moved by itself)."""
    return "bed_failed" in scene(name).outcomes
