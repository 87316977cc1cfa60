"""One home per scene: the registry is the only list of scenes; everything that needs a scene's
facts reads them from it; no module imports itself back through another (lazy imports
included)."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from granbench import catalog
from granbench.scenes import registry
from granbench.scenes.stage import Scene
from granbench.study import compare, report, spec

PACKAGE = Path(__file__).resolve().parents[1] / "granbench"


def test_every_scene_is_in_the_catalog_under_its_one_name():
    scenes = {n for n, e in catalog.CATALOG.items() if e.kind == "scene"}
    assert scenes == set(registry.SCENES)
    for name, s in registry.SCENES.items():
        assert isinstance(s, Scene) and s.name == name
        e = catalog.entry(name)
        assert (e.params_type, e.build, e.deck) == (s.params_type, s.build, s.deck)
    with pytest.raises(Exception, match="unknown scene 'sled'"):
        registry.scene("sled")


def test_every_swept_scene_has_its_quantity_section_and_theta_a_source():
    """A scene a study may sweep must say what a comparison reports (its quantity), have a
    report section, and, when it has an avalanche angle, name a scene that measures it on
    the same prepared state (the base fields are fields of both)."""
    assert set(spec.SWEEPABLE_SCENES) == {"slider", "drag", "point-load"}
    for name in registry.swept():
        s = registry.scene(name)
        assert s.quantity and compare.QUANTITY[name] == s.quantity
        assert name in report.SECTIONS
        assert s.outcomes, name
        measured = registry.theta_a_scene(name)
        if measured is None:
            continue
        assert spec.tilt_kind(name) == measured.name
        base = {f.name for f in dataclasses.fields(s.base)}
        assert base <= {f.name for f in dataclasses.fields(measured.params_type)}
        assert base <= {f.name for f in dataclasses.fields(s.params_type)}
    assert registry.theta_a_scene("drag") is None  # horizontal: no avalanche angle
    assert [n for n in registry.swept() if registry.can_fail_bed(n)] == ["slider",
                                                                         "point-load"]


def _imports(path: Path, modules: set[str]) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out |= {n for n in names if n in modules}
    return out


def import_cycles() -> list[list[str]]:
    """Strongly connected groups of granbench modules, counting every import (a lazy one
    inside a function too: it only hides a circle)."""
    files = {}
    for f in PACKAGE.rglob("*.py"):
        parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    graph = {m: _imports(f, set(files)) - {m} for m, f in files.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while (w := stack.pop()) != v:
                group.append(w)
            if group:
                groups.append(sorted([v, *group]))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return groups


def test_no_import_circles_in_scenes_studies_or_the_reference():
    """The scene runner and the 2D scenes, the reference's scenes and its slider, the grid and
    the adaptive study runners once imported each other (hidden by lazy imports). Left: the
    benchmark of the CLI (it runs the CLI it is part of) and the Slurm pool (a Dask pool that
    the pool factory offers)."""
    allowed = [["granbench.bench.__main__", "granbench.bench.faults", "granbench.bench.fuzz",
                "granbench.cli"], ["granbench.study.pools", "granbench.study.slurm"]]
    cycles = import_cycles()
    assert sorted(cycles) == sorted(allowed), cycles
