"""Reference DEM scenes `bed` and `tilt` end to end through granbench.scenes.run.run_scene
(grains table in, deck, subprocess, tables parsed by Reference.parse), on a small box.

depth_d = 4: granbench measures the packing fraction between 1.5 d and h - 1.5 d, which is
empty for a 3 d bed. The tilt runs at 20 deg/s (quasi-static for a 4 d bed: its KE stays
~1e-6 of m g d per grain between events) to keep the file near a minute.
"""

from __future__ import annotations

import math

import pandas as pd
import pytest

from granbench.engines.reference import ENGINE
from granbench.params import validate
from granbench.runner import RunStatus
from granbench.scenes import run as scene_run
from granbench.scenes.bed import BedParams
from granbench.scenes.tilt import TiltParams

SMALL = dict(length_d=6.0, width_d=4.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6)
TILT = dict(rate_deg_s=20.0)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_bed_settles_is_cached_and_reproducible(cache, monkeypatch):
    p = validate(BedParams(**SMALL))
    first = scene_run.run_scene("bed", ENGINE, p, cache / "a")
    assert first.run.status is RunStatus.OK, (first.run.message, first.run.log_tail)
    phi = first.summary["packing_fraction"]
    print(f"bed: packing fraction {phi:.3f}, {first.summary['n_grains']:.0f} grains, "
          f"{first.run.wall_s:.1f} s")
    assert 0.5 < phi < 0.66
    assert not first.summary["reused"]
    series = first.tables["series"]
    assert list(series.columns) == ["time", "ke"]
    assert series.ke.iloc[-1] < 1e-5 * p.n_grains() * 9.81 * 6e-3 * (
        math.pi / 6 * 6e-3**3 * p.density_kg_m3)  # stopped early: settled
    assert series.time.iloc[-1] < p.max_settle_s
    grains = first.tables["grains"]
    assert list(grains.columns) == ["id", "x", "y", "z", "vx", "vy", "vz", "radius"]
    assert (grains.z > 0).all() and grains.x.between(0, p.lx).all()
    # second call: the prepared bed comes from the cache, no run
    again = scene_run.run_scene("bed", ENGINE, p, cache / "b")
    assert again.summary["reused"] and again.run.message == "reused prepared bed"
    pd.testing.assert_frame_equal(again.tables["bed"], first.tables["bed"], check_dtype=False)
    # same seed, empty cache: the identical bed again
    monkeypatch.setenv("GRANBENCH_CACHE", str(cache / "cache2"))
    fresh = scene_run.run_scene("bed", ENGINE, p, cache / "c")
    assert not fresh.summary["reused"]
    pd.testing.assert_frame_equal(fresh.tables["grains"], first.tables["grains"])


def test_tilt_avalanche_angle_is_deterministic(cache, monkeypatch):
    p = validate(TiltParams(**SMALL, **TILT))
    first = scene_run.run_scene("tilt", ENGINE, p, cache / "a")
    assert first.run.status is RunStatus.OK, (first.run.message, first.run.log_tail)
    theta = first.summary["theta_a_deg"]
    series = first.tables["series"]
    print(f"tilt: theta_a {theta:.2f} deg, {len(series)} samples, {first.run.wall_s:.1f} s")
    assert list(series.columns) == ["time", "theta_deg", "ke", "surface_disp"]
    assert 15.0 < theta < 40.0
    # early stop at the criterion, well before theta_max
    assert series.surface_disp.iloc[-1] > 0.5 * p.diameter_m
    assert series.theta_deg.iloc[-1] < p.theta_max_deg - 1.0
    # rerun from scratch (no cached bed): the same angle to the last bit
    monkeypatch.setenv("GRANBENCH_CACHE", str(cache / "cache2"))
    again = scene_run.run_scene("tilt", ENGINE, p, cache / "b")
    assert not again.summary["bed_reused"]
    assert again.summary["theta_a_deg"] == theta
    pd.testing.assert_frame_equal(again.tables["series"], series)
