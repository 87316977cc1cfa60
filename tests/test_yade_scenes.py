"""The YADE scene decks (bed, tilt, slider) through granbench.scenes.run, against the real
engine.

Small boxes (6 x 4 x 3 grains of 6 mm, E = 5 MPa): a bed run takes ~5 s, a tilt at 20 deg/s
~6 s; the slider's bigger box is described below. Marked `yade`; skipped when yade is not
installed.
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

from granbench import contact
from granbench.bench.overstep import rest_ke
from granbench.engines.yade import ENGINE
from granbench.pipeline import run_case
from granbench.runner import RunStatus
from granbench.scenes import bed as bed_scene
from granbench.scenes.bed import BedParams
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams
from granbench.scenes.tilt import TiltParams

pytestmark = [
    pytest.mark.yade,
    pytest.mark.skipif(ENGINE.locate() is None, reason="yade (python3 + yade-double) missing"),
]

SMALL = dict(length_d=6.0, width_d=4.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6)


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv("GRANBENCH_CACHE", str(root))
    return root


@pytest.mark.parametrize("lateral", ["periodic", "walls"])
def test_grain_rests_on_the_base_at_the_hertz_overlap(tmp_path: Path, lateral: str) -> None:
    """One grain settles on the base: its overlap is Hertz's under its weight, so the base
    contact has R* = R and E* of grain and wall (YADE's own Ip2 would give R/2 for a Wall and
    2R/3 for the periodic base Facet: overlaps 26 % / 10 % too large)."""
    p = BedParams(**{**SMALL, "lateral": lateral}, max_settle_s=0.5, settle_ke_ratio=1e-9)
    r = 3e-3
    grains = pd.DataFrame({"id": [1], "x": [0.3 * p.lx], "y": [0.6 * p.ly], "z": [r + 2e-4],
                           "radius": [r], "frozen": [False]})
    ctx = bed_scene.bed_context(p, grains)
    result, tables = run_case(ENGINE, "bed", ctx, tmp_path, inputs={"grains": grains})
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    g = tables["grains"].iloc[0]
    e_eff = contact.effective_modulus(p.young_pa, p.poisson)  # grain on a wall of its material
    weight = contact.sphere_mass(r, p.density_kg_m3) * 9.81
    delta = (3 * weight / (4 * e_eff * math.sqrt(r))) ** (2 / 3)
    assert r - g.z == pytest.approx(delta, rel=1e-4)  # measured: within 2e-9
    assert (g.x, g.y) == pytest.approx((0.3 * p.lx, 0.6 * p.ly), abs=1e-6)


def test_bed_packs_settles_and_is_reused(tmp_path: Path, cache: Path) -> None:
    # depth 4 d: the bulk slab [1.5 d, h - 1.5 d] that packing_fraction measures is empty at 3 d
    p = BedParams(**{**SMALL, "depth_d": 4.0})
    first = run_scene("bed", ENGINE, p, tmp_path / "a")
    assert first.run.ok, first.run.message + "\n" + first.run.log_tail
    info = first.summary
    assert info["reused"] is False
    assert 0.5 < info["packing_fraction"] < 0.66
    d = p.diameter_m
    assert abs(info["surface_height_m"] - p.depth_d * d) < 0.5 * d
    series = first.tables["series"]
    assert list(series.columns) == ["time", "ke"]
    assert series.ke.iloc[-1] < bed_scene.bed_context(p, bed_scene.initial_grains(p))[
        "ke_settled"]
    grains = first.tables["grains"]
    assert list(grains.columns) == ["id", "x", "y", "z", "vx", "vy", "vz", "radius"]
    assert grains.x.between(0, p.lx).all() and grains.y.between(0, p.ly).all()
    assert (grains.z - grains.radius > -0.05 * d).all()  # nobody sank through the base

    again = run_scene("bed", ENGINE, p, tmp_path / "b")
    assert again.summary["reused"] is True
    assert not (tmp_path / "b" / "bed").exists()
    pd.testing.assert_frame_equal(again.tables["bed"], first.tables["bed"], check_dtype=False)

    # the same seed prepares the same bed (fresh cache: the engine runs again)
    for f in (cache / "beds").iterdir():
        f.unlink()
    rerun = run_scene("bed", ENGINE, p, tmp_path / "c")
    assert rerun.summary["reused"] is False
    pd.testing.assert_frame_equal(rerun.tables["bed"], first.tables["bed"])


def test_tilt_avalanches_before_its_limit_and_reruns_identically(
        tmp_path: Path, cache: Path) -> None:
    """The tiny 6 x 4 x 3 d bed avalanches above the start and before theta_max (45 deg).
    Measured with the epsd2 rolling stiffness k_r = k_t R*^2 on both engines, seeds 0 / 1 / 2:
    YADE 43.2 / 35.1 / 33.0 deg, LIGGGHTS 40.4 / 34.7 / 36.5 (a 3-grain-deep bed of 6 mm
    grains at rolling friction 0.1 stands steep)."""
    p = TiltParams(**SMALL, rate_deg_s=20.0)
    first = run_scene("tilt", ENGINE, p, tmp_path / "a")
    assert first.run.ok, first.run.message + "\n" + first.run.log_tail
    theta = first.summary["theta_a_deg"]
    assert p.theta_start_deg < theta < p.theta_max_deg
    series = first.tables["series"]
    assert list(series.columns) == ["time", "theta_deg", "ke", "surface_disp"]
    assert series.surface_disp.iloc[-1] > p.avalanche_disp_d * p.diameter_m  # early stop
    assert series.theta_deg.iloc[0] == pytest.approx(p.theta_start_deg)
    # the rest at theta_start (0.3 s, constant gravity) decays: the printed smallest KE per
    # grain is far below the ~2e-4 m g d floor of a bed heated by 3x the step (docs/rest-check)
    assert 0.0 <= rest_ke(Path(first.run.rundir)) < 1e-6

    second = run_scene("tilt", ENGINE, p, tmp_path / "b")
    assert second.summary["bed_reused"] is True
    assert second.summary["theta_a_deg"] == theta
    pd.testing.assert_frame_equal(second.tables["series"], series)


# --- slider ------------------------------------------------------------------------------------
# One bed for every slider test (theta, P*, friction are not bed parameters: same bed key).
# 12 x 8 d, ~390 grains, a 81-sphere Sigma* = 9 plate: the bed takes ~13 s, a free slider run
# ~13 s, a run on glued grains ~2 s.
SLIDER = dict(length_d=12.0, width_d=8.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6,
              sigma_star=9.0, max_time_s=0.5, l_star=SLIDER_L_STAR, shallow_ok=True)


@pytest.fixture(scope="module")
def slider_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("slider-cache")


@pytest.fixture
def shared(slider_cache: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("GRANBENCH_CACHE", str(slider_cache))
    return slider_cache


def test_heavy_slider_stops_on_a_gentle_slope(shared: Path, tmp_path: Path) -> None:
    # max_time 1 s: measured, the plate crept 0.95 d in 0.12 s, then rattled in place at
    # ~0.1 d/s, above the stop speed, without moving away: the stop criterion (a displacement
    # over stop_time) held at 0.49 s, too close to 0.5 s to tell from time running out
    p = SliderParams(**{**SLIDER, "max_time_s": 1.0}, theta_a_deg=28.0, delta_theta_deg=18.0,
                     p_star=5.0)
    s, series = free_run(ENGINE, p, tmp_path)
    check_heavy(s, series, p)  # the bed's surface away from the plate crept 0.12 d
    assert 0.0 <= s["distance_d"] < 2.0
    # the 19x-dense plate (P* = 5) presses into the soft bed: a track (0.3 d), less than a grain
    assert 0.0 < s["track_depth_m"] < p.diameter_m


def test_bed_inclined_past_its_avalanche_angle_fails(shared: Path, tmp_path: Path) -> None:
    # measured: the surface away from the plate had moved 5.6 d when the plate was created
    p = SliderParams(**SLIDER, **BED_FAIL_CASE)
    s, series = free_run(ENGINE, p, tmp_path)
    check_bed_failed(s, series, p)


def test_too_short_a_run_is_undecided(shared: Path, tmp_path: Path) -> None:
    # measured: 0.18 d in the 0.02 s, at 0.12 m/s
    p = undecided_params(SLIDER)
    s, series = glued_run(ENGINE, p, tmp_path)
    check_undecided(s, series, p)


@pytest.mark.parametrize("theta, mu, sigma_star, outcome", GLUED_CASES)
def test_slider_on_glued_grains(shared: Path, tmp_path: Path, theta: float, mu: float,
                                sigma_star: float, outcome: str) -> None:
    p = glued_params(SLIDER, theta, mu, sigma_star)
    s, series = glued_run(ENGINE, p, tmp_path)
    check_glued(s, series, p, outcome)
