"""The committed studies resume without recomputing: the runs the current code expands a
study file into have the ids of the records under data/<study>/, so `granbench run` finds
them done. A code change that moved a parameter default, a cache key, the theta_a lookup or
the id hash, or an edit of a study file that moved its points, fails here first.

- grid studies run to the end (drag, drag-slow, fig3a-travel): the expanded ids are exactly
  the stored ones (so also a grid point or a packing added to the file fails);
- grid studies stopped early or closing points (point-load, slider-friction): every stored
  record is among the expanded runs, and the expanded tilts are stored;
- adaptive studies (paper-fig3a): the design adds points between the grid's, so each stored
  run is rebuilt from its own point and packing and must get its id back."""

from __future__ import annotations

from pathlib import Path

import pytest

from granbench.study import spec
from granbench.study.store import Store
from granbench.study.tasks import point_task, scene_tasks, theta_of, tilt_task

ROOT = Path(__file__).resolve().parent.parent
COMPLETE = ["drag", "drag-slow", "drag-engines", "drag-long", "fig3a-travel",
            "sinkage-stiffness", "compare", "compare-paired", "point-load-engines",
            "point-load-engines-paired"]
PARTIAL = ["point-load", "slider-friction"]
ADAPTIVE = ["paper-fig3a", "fig3a-long"]


def _load(name: str):
    store = Store(ROOT / "data" / name)
    study = spec.load(ROOT / "studies" / f"{name}.toml", out=str(ROOT / "data" / name))
    records = store.records()
    assert records, f"data/{name} holds no records"
    versions = {(r["engine"], r["engine_version"]) for r in records}
    assert len({e for e, _ in versions}) == len(versions), versions  # one build per engine
    return study, store, records, sorted(versions)


def _expanded(study, store, engine: str, version: str) -> tuple[set[str], set[str]]:
    """(tilt ids, scene ids) of every packing whose theta_a is known, as run_study does."""
    tilts, runs = set(), set()
    for seed in range(study.repeats):
        theta = None if study.theta_a is None else float(study.theta_a) \
            if study.theta_a != "tilt" else None
        if study.theta_a == "tilt":
            t = tilt_task(study, engine, seed, version)
            if not store.has(t.id):
                continue
            tilts.add(t.id)
            theta = theta_of(store, t, lambda _msg: None)
            if theta is None:
                continue
        ok, refused = scene_tasks(study, engine, seed, theta, version)
        runs |= {t.id for t in ok} | {r["id"] for r in refused}
    return tilts, runs


@pytest.mark.parametrize("name", COMPLETE + PARTIAL)
def test_a_grid_study_expands_to_the_committed_ids(name):
    study, store, records, versions = _load(name)
    tilts, runs = set(), set()
    for engine, version in versions:  # a study on several engines: each its own runs
        t, r = _expanded(study, store, engine, version)
        tilts, runs = tilts | t, runs | r
    stored_runs = {r["id"] for r in records if r["kind"] == study.scene}
    stored_tilts = {r["id"] for r in records if r["kind"] != study.scene}
    assert stored_tilts == tilts
    if name in COMPLETE:
        assert stored_runs == runs
    else:
        assert stored_runs <= runs, f"{len(stored_runs - runs)} stored runs would be redone"


@pytest.mark.parametrize("name", ADAPTIVE)
def test_every_adaptive_record_gets_its_id_back(name):
    study, store, records, [(engine, version)] = _load(name)
    thetas = {}
    for seed in range(study.repeats):
        t = tilt_task(study, engine, seed, version)
        if store.has(t.id):
            thetas[seed] = theta_of(store, t, lambda _msg: None)
    assert {r["id"] for r in records if r["kind"] != study.scene} == {
        tilt_task(study, engine, s, version).id for s in thetas}
    for rec in (r for r in records if r["kind"] == study.scene):
        seed = rec["params"]["seed"]
        task = point_task(study, engine, seed, thetas[seed], version, rec["point"])
        rid = task["id"] if isinstance(task, dict) else task.id
        assert rid == rec["id"], f"run {rec['id']} ({rec['point']}, packing {seed}) would be " \
                                 f"recomputed as {rid}"
