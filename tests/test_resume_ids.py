"""The committed studies resume without recomputing: every record under data/<study>/ has the
id the current code gives its run (the study file, the point, the packing and the engine
version it was made with), so a code change that moved a parameter default, a cache key or
the id hash would make `granbench run` redo finished runs. It fails here first.

It could detect: a renamed or added parameter field with a default (it enters the id), a
changed theta_a lookup, a scene or tilt kind renamed, or a study file edited so that its
points are no longer the recorded ones."""

from __future__ import annotations

from pathlib import Path

import pytest

from granbench.study import spec
from granbench.study.store import Store
from granbench.study.tasks import Task, point_task, tilt_task

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ["drag", "drag-slow", "point-load", "paper-fig3a", "slider-friction"]


@pytest.mark.parametrize("name", STUDIES)
def test_every_committed_record_has_the_id_its_run_gets_now(name):
    store = Store(ROOT / "data" / name)
    study = spec.load(ROOT / "studies" / f"{name}.toml", out=str(ROOT / "data" / name))
    records = store.records()
    assert records, f"data/{name} holds no records"
    theta: dict[tuple[str, int], float] = {}
    tilts = 0
    if study.theta_a == "tilt":
        for rec in records:
            if rec["kind"] != study.scene:
                seed, e, v = rec["params"]["seed"], rec["engine"], rec["engine_version"]
                task = tilt_task(study, e, seed, v)
                assert task.id == rec["id"], f"{name}: the tilt of packing {seed} moved"
                theta[(e, seed)] = rec["summary"].get("theta_a_deg")
                tilts += 1
        assert tilts, f"{name}: a tilt study with no tilt records"
    runs = [r for r in records if r["kind"] == study.scene]
    assert runs
    for rec in runs:
        seed, e, v = rec["params"]["seed"], rec["engine"], rec["engine_version"]
        th = theta.get((e, seed)) if study.theta_a == "tilt" else (
            None if study.theta_a is None else float(study.theta_a))
        task = point_task(study, e, seed, th, v, rec["point"])
        rid = task.id if isinstance(task, Task) else task["id"]
        assert rid == rec["id"], f"{name}: run {rec['id']} ({rec['point']}, packing {seed}) " \
                                 f"would be recomputed as {rid}"
