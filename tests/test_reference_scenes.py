"""Reference DEM scenes `bed`, `tilt` and `slider` end to end through granbench.scenes.run.run_scene
(grains table in, deck, subprocess, tables parsed by Reference.parse), on a small box.

depth_d = 4: granbench measures the packing fraction between 1.5 d and h - 1.5 d, which is
empty for a 3 d bed. The tilt runs at 20 deg/s (quasi-static for a 4 d bed: its KE stays
~1e-6 of m g d per grain between events) to keep the file near a minute.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest
from slider_checks import (
    BED_FAIL_CASE,
    GLUED_CASES,
    SLIDER_L_STAR,
    check_bed_failed,
    check_glued,
    check_heavy,
    check_undecided,
    free_run,
    glued_params,
    glued_run,
    undecided_params,
)

from granbench.bench.overstep import rest_ke
from granbench.engines.reference import ENGINE
from granbench.params import validate
from granbench.runner import RunStatus
from granbench.scenes import run as scene_run
from granbench.scenes.bed import BedParams
from granbench.scenes.slider import SliderParams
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
    # the rest at theta_start (0.3 s, constant gravity) decays: the printed smallest KE per
    # grain is far below the ~1e-5 m g d floor of a bed heated by 3x the step (docs/rest-check)
    assert 0.0 <= rest_ke(Path(first.run.rundir)) < 1e-6
    # rerun from scratch (no cached bed): the same angle to the last bit
    monkeypatch.setenv("GRANBENCH_CACHE", str(cache / "cache2"))
    again = scene_run.run_scene("tilt", ENGINE, p, cache / "b")
    assert not again.summary["bed_reused"]
    assert again.summary["theta_a_deg"] == theta
    pd.testing.assert_frame_equal(again.tables["series"], series)


# --- slider -------------------------------------------------------------------------------------
# The LIGGGHTS/YADE slider tests' small case: 12 x 8 d, ~380 grains (depth 4 d), a 81-sphere
# Sigma* = 9 plate, 0.5 s at most. One bed for every slider test (theta, P* and friction are
# not bed parameters: the same bed key); preparing it takes ~25 s, a run on glued grains 3-6 s,
# the free heavy plate a few s (it stops early: see below).
SLIDER = dict(length_d=12.0, width_d=8.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6,
              sigma_star=9.0, max_time_s=0.5, l_star=SLIDER_L_STAR, shallow_ok=True)


@pytest.fixture(scope="module")
def slider_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("slider-cache")


@pytest.fixture
def shared(slider_cache, monkeypatch):
    monkeypatch.setenv("GRANBENCH_CACHE", str(slider_cache))
    return slider_cache


def test_heavy_slider_stops_on_a_gentle_slope(shared, tmp_path):
    # max_time 1 s: the plate stops by itself well before (the same run to that point with
    # any max_time), so an outcome decided near max_time cannot come out undecided
    p = validate(SliderParams(**{**SLIDER, "max_time_s": 1.0}, theta_a_deg=28.0,
                              delta_theta_deg=18.0, p_star=5.0))
    s, series = free_run(ENGINE, p, tmp_path)
    print(f"heavy slider: {s['outcome']} after {s['distance_d']:.2f} d at "
          f"{series.time.iloc[-1]:.3f} s, track {s['track_depth_m'] / p.diameter_m:.2f} d, "
          f"bed {s['bed_disp_d']:.3f} d")
    check_heavy(s, series, p)
    # measured: 1.23 d at 0.25 s (the bed surface away from it crept 0.10 d), then it rattles
    # in place with the bed's grains: its speed stays above the stop speed, its position does
    # not move, so the stop criterion (a displacement over stop_time) ends the run
    assert 0.0 <= s["distance_d"] < 2.0
    # the 19x-dense plate (P* = 5) presses into the soft bed: a track (0.48 d), less than a grain
    assert 0.0 < s["track_depth_m"] < p.diameter_m


def test_bed_inclined_past_its_avalanche_angle_fails(shared, tmp_path):
    p = validate(SliderParams(**SLIDER, **BED_FAIL_CASE))
    s, series = free_run(ENGINE, p, tmp_path)
    print(f"bed past theta_a: {s['outcome']}, surface moved {s['bed_disp_d']:.2f} d")
    check_bed_failed(s, series, p)


def test_too_short_a_run_is_undecided(shared, tmp_path):
    p = validate(undecided_params(SLIDER))
    s, series = glued_run(ENGINE, p, tmp_path)
    print(f"short run: {s['outcome']} after {s['distance_d']:.2f} d")
    check_undecided(s, series, p)


@pytest.mark.parametrize("theta, mu, sigma_star, outcome", GLUED_CASES)
def test_slider_on_glued_grains(shared, tmp_path, theta, mu, sigma_star, outcome):
    p = validate(glued_params(SLIDER, theta, mu, sigma_star))
    s, series = glued_run(ENGINE, p, tmp_path)
    print(f"glued ({theta:g} deg, mu {mu:g}): {s['outcome']} after {s['distance_d']:.2f} d "
          f"in {series.time.iloc[-1]:.3f} s")
    check_glued(s, series, p, outcome)
