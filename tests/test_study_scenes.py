"""Studies of the point-load and drag scenes, end to end on LIGGGHTS: a study file -> runs ->
store -> report with the scene's own figure (threshold vs Delta-theta, mu vs P*).

Tiny sizes (the scene tests' small cases): about a minute in all.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

from granbench.cli import main
from granbench.engines import liggghts
from granbench.study.store import Store

pytestmark = [
    pytest.mark.liggghts,
    pytest.mark.skipif(liggghts.ENGINE.locate() is None, reason="liggghts not installed"),
]


def _run(tmp_path: Path, text: str, capsys) -> tuple[Path, str]:
    study = tmp_path / "s.toml"
    study.write_text(textwrap.dedent(text))
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--workers", "2"]) == 0
    assert main(["report", str(out)]) == 0
    return out, capsys.readouterr().out


def test_point_load_study_reports_the_threshold_curve(tmp_path: Path, monkeypatch,
                                                      capsys) -> None:
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    out, printed = _run(tmp_path, """
        [study]
        scene = "point-load"
        engine = "liggghts"
        repeats = 1
        theta_a = 26.0
        [fixed]
        n_disks = 300
        width_d = 20.0
        timestep_fraction = 0.3
        relax_s = 0.1
        p_star_rate = 50.0
        [grid]
        delta_theta_deg = [5.0, 15.0]
        """, capsys)
    assert "2 ok, 0 failed" in printed
    rows = Store(out).table("point-load")
    assert len(rows) == 2 and (rows.status == "ok").all()
    # one packing, both angles: every threshold positive and finite
    assert (rows.p_star > 0).all() and rows.p_star.notna().all()
    assert (out / "report" / "threshold.png").stat().st_size > 1000
    assert json.loads((out / "study.json").read_text())["theta_a"] == 26.0


def test_drag_study_reports_mu_of_p_star(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    out, printed = _run(tmp_path, """
        [study]
        scene = "drag"
        engine = "liggghts"
        repeats = 1
        [fixed]
        length_d = 8.0
        width_d = 6.0
        depth_d = 3.0
        diameter_m = 6e-3
        young_pa = 5e6
        sigma_star = 9.0
        speed_sqrt_gd = 0.2
        transient_d = 0.5
        measure_d = 3.0
        max_time_s = 1.5
        n_windows = 3
        lap_ok = true
        [grid]
        p_star = [0.6, 3.0]
        """, capsys)
    assert "2 ok, 0 failed" in printed
    rows = Store(out).table("drag")
    assert len(rows) == 2 and (rows.status == "ok").all()
    assert ((rows.mu > 0.0) & (rows.mu < 1.5)).all()
    assert (out / "report" / "mu.png").stat().st_size > 1000
    # no tilt runs: a horizontal bed needs no avalanche angle
    assert len(Store(out).table("tilt")) == 0
