"""A grid study with study.bed_fail_runs: packing after packing, a point whose runs are mostly
bed_failed gets no more packings; the rest of the grid gets every packing; a resumed study
closes the same points; the point-load findings name the closed points."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest
from fake_runs import finish_despite_crashes, run_with

from granbench.cli import main
from granbench.errors import InputError
from granbench.study import spec, threshold
from granbench.study.store import Store

STUDY = """
[study]
name = "closing"
scene = "point-load"
engine = "reference"
repeats = 10
theta_a = 20.0
bed_fail_runs = 4
[fixed]
n_disks = 200
[grid]
delta_theta_deg = [1.0, 2.0, 6.0]
"""


class Crash(Exception):
    pass


def fake_runner(crash_after: int | None = None):
    """An instant run: at Delta-theta 1 every layer fails before the load; at 2 one layer in
    two does (so the point is never closed); at 6 every layer takes a load."""
    calls: list[str] = []

    def run(task, workroot, timeout_s, nprocs=1):
        calls.append(task.id)
        if crash_after is not None and len(calls) > crash_after:
            raise Crash()
        dt = task.params.delta_theta_deg
        failed = dt == 1.0 or (dt == 2.0 and task.seed % 2 == 0)
        summary = ({"outcome": "bed_failed", "p_star": float("nan")} if failed else
                   {"outcome": "destabilized", "destabilized": True, "p_star": 2.0 * dt})
        return {"id": task.id, "kind": task.kind, "engine": task.engine, "point": task.point,
                "params": {"seed": task.seed, **task.point}, "host": "here", "nprocs": nprocs,
                "status": "ok", "message": "", "engine_version": task.version,
                "summary": summary, "log_tail": "", "wall_s": 1.0}
    return run, calls


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def runs_per_point(root: Path) -> dict[float, int]:
    table = Store(root).table("point-load")
    return table.groupby("delta_theta_deg").size().to_dict()


def test_a_point_that_always_fails_is_closed_after_four_packings(tmp_path, monkeypatch,
                                                                 capsys):
    out = tmp_path / "out"
    run_with(monkeypatch, fake_runner()[0], write(tmp_path, STUDY), out, workers=2)
    # 4 of 4 bed_failed: the 95 % Wilson bound (0.51) is above 1/2; 1 of 2 never gets there
    assert runs_per_point(out) == {1.0: 4, 2.0: 10, 6.0: 10}
    # status counts what is left without the closed point's 6 packings, and says why
    assert main(["status", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("done 24  failed 0  pending 0\n")
    assert "1 points closed as bed_fails (runs mostly bed_failed): 6 of their runs" in text
    assert json.loads((out / "study.json").read_text())["bed_fail_runs"] == 4
    f = threshold.from_study(out)
    assert f["closed"] == [{"delta_theta_deg": 1.0, "runs": 4, "bed_failed": 4}]
    assert any(line.startswith("closed: delta_theta_deg 1 after 4 runs")
               for line in threshold.point_lines(f))
    # without the rule every point gets every packing, and nothing is said to be closed
    plain = tmp_path / "plain"
    run_with(monkeypatch, fake_runner()[0],
             write(tmp_path, STUDY.replace("bed_fail_runs = 4\n", "")), plain)
    assert runs_per_point(plain) == {1.0: 10, 2.0: 10, 6.0: 10}
    assert threshold.from_study(plain)["closed"] == []
    assert "bed_fail_runs" not in json.loads((plain / "study.json").read_text())


def test_a_killed_study_resumes_to_the_same_records(tmp_path, monkeypatch):
    path = write(tmp_path, STUDY)
    ref = tmp_path / "ref"
    run_with(monkeypatch, fake_runner()[0], path, ref)
    out = tmp_path / "out"
    # killed after every 3 runs until it finishes
    finish_despite_crashes(monkeypatch, lambda: fake_runner(crash_after=3)[0], path, out,
                           Crash, 30)
    ids = {r["id"]: r["summary"]["outcome"] for r in Store(ref).records()}
    assert {r["id"]: r["summary"]["outcome"] for r in Store(out).records()} == ids


def test_dry_run_says_so_and_bad_values_are_refused(tmp_path, capsys):
    assert main(["run", str(write(tmp_path, STUDY)), "--dry-run"]) == 0
    assert "a point closed once it has 4 or more runs, mostly bed_failed" in \
        capsys.readouterr().out
    for change, words in [
        (("bed_fail_runs = 4", "bed_fail_runs = 11"),
         "s.toml: study.bed_fail_runs: expected an integer in [0, 10] (at most study.repeats)"),
        (("bed_fail_runs = 4", "bed_fail_runs = true"),
         "s.toml: study.bed_fail_runs: expected an integer in [0, 10]"),
        (('scene = "point-load"', 'scene = "drag"'),
         "s.toml: study.bed_fail_runs: scene drag has no bed_failed outcome; allowed with "
         "slider, point-load"),
    ]:
        text = STUDY.replace(*change)
        if "drag" in text:
            text = text.replace("theta_a = 20.0\n", "").replace(
                "n_disks = 200", "").replace("delta_theta_deg = [1.0, 2.0, 6.0]",
                                             "p_star = [1.0]")
        with pytest.raises(InputError) as info:
            spec.load(write(tmp_path, text))
        assert str(info.value).startswith(words) and "\n" not in str(info.value), change


def test_a_study_on_several_engines_goes_packing_after_packing(tmp_path, monkeypatch):
    """Each packing's tilt on every engine, then its runs on every engine, then the next
    packing: a study stopped part-way holds whole packings on every engine (what a paired
    comparison needs), and resumed it finishes with the records of an uninterrupted run."""
    from granbench.study import pools

    monkeypatch.setattr(pools, "engine_versions", lambda names: {n: "v1" for n in names})
    text = """
[study]
name = "two"
scene = "slider"
engines = ["liggghts", "reference"]
repeats = 3
theta_a = "tilt"
[fixed]
length_d = 20.0
width_d = 8.0
depth_d = 4.0
diameter_m = 6.0e-3
young_pa = 5.0e6
sigma_star = 9.0
l_star = 6.0
shallow_ok = true
[grid]
delta_theta_deg = [2.0, 4.0]
p_star = [0.3, 3.0]
"""
    path = tmp_path / "two.toml"
    path.write_text(text)
    order = []

    class Crash(Exception):
        pass

    def run(task, workroot, timeout_s, nprocs=1, crash_after=None):
        order.append((task.seed, task.kind, task.engine))
        if crash_after is not None and len(order) > crash_after:
            raise Crash()
        summary = ({"theta_a_deg": 28.0} if task.kind == "tilt" else {"outcome": "slid"})
        return {"id": task.id, "kind": task.kind, "engine": task.engine, "point": task.point,
                "params": {"seed": task.seed, **task.point}, "host": "here", "nprocs": nprocs,
                "status": "ok", "message": "", "engine_version": task.version,
                "summary": summary, "log_tail": "", "wall_s": 0.0}

    run_with(monkeypatch, run, path, tmp_path / "ref")
    per = 2 + 2 * 4  # per packing: a tilt and 4 points on each engine
    assert len(order) == 3 * per
    for seed in range(3):
        wave = order[seed * per:(seed + 1) * per]
        assert {s for s, _, _ in wave} == {seed}
        assert [k for _, k, _ in wave[:2]] == ["tilt", "tilt"]  # its tilts first
        assert {e for _, _, e in wave} == {"liggghts", "reference"}
    # stopped inside packing 1: packing 0 is whole on both engines
    order.clear()
    with pytest.raises(Crash):
        run_with(monkeypatch, functools.partial(run, crash_after=per + 3), path, tmp_path / "out")
    stored = Store(tmp_path / "out").records()
    for e in ("liggghts", "reference"):
        assert sum(r["engine"] == e and r["params"]["seed"] == 0 for r in stored) == 5
    order.clear()
    run_with(monkeypatch, run, path, tmp_path / "out")
    assert len(order) == 3 * per - len(stored)  # nothing stored ran again
    assert ({r["id"] for r in Store(tmp_path / "out").records()}
            == {r["id"] for r in Store(tmp_path / "ref").records()})
