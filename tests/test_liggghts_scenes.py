"""Scenes bed, tilt and slider on the real LIGGGHTS, through granbench.scenes.run.run_scene, on
small boxes (6 x 4 d, bed 3 d deep, ~120 soft 6 mm grains; the slider 12 x 8 d, 280 grains and a
81-sphere Sigma* = 9 plate; each run takes a few seconds).

Marked `liggghts`; skipped when the binary is not installed.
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
from granbench.engines.liggghts import ENGINE
from granbench.errors import InputError
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams
from granbench.scenes.tilt import TiltParams

pytestmark = [
    pytest.mark.liggghts,
    pytest.mark.skipif(ENGINE.locate() is None, reason="liggghts not installed"),
]

SMALL = dict(length_d=6.0, width_d=4.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6)


def small(**overrides) -> TiltParams:
    return TiltParams(**{**SMALL, **overrides})


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv("GRANBENCH_CACHE", str(root))
    return root


def bed(p: TiltParams, out: Path):
    r = run_scene("bed", ENGINE, p, out, timeout_s=120)
    assert r.run.ok, r.run.message + "\n" + r.run.log_tail
    return r


def test_bed_settles_packs_and_is_cached(cache: Path, tmp_path: Path) -> None:
    p = small()
    first = bed(p, tmp_path / "a")
    s = first.summary
    assert not s["reused"]
    assert 0.5 <= s["packing_fraction"] <= 0.66
    # leveled at depth_d d (grain centres), so the tops stand about half a grain above it
    assert abs(s["surface_height_m"] - p.depth_d * p.diameter_m) < 0.75 * p.diameter_m
    grains = first.tables["grains"]
    assert list(grains.columns[:8]) == ["id", "x", "y", "z", "vx", "vy", "vz", "radius"]
    assert grains.x.between(0, p.lx).all() and grains.y.between(0, p.ly).all()  # wrapped
    series = first.tables["series"]
    assert series.time.iloc[0] == 0.0 and series.ke.iloc[-1] < series.ke.max()
    # stopped early on the settled kinetic energy, not at max_settle_s
    assert series.time.iloc[-1] < 0.9 * p.max_settle_s
    assert (first.tables["bed"].frozen.sum() > 0) and len(list(cache.rglob("*.csv"))) == 1

    again = bed(p, tmp_path / "b")
    assert again.summary["reused"]
    pd.testing.assert_frame_equal(again.tables["bed"], first.tables["bed"], check_dtype=False)


def test_same_seed_same_bed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    beds = []
    for k in range(2):  # separate caches: both are real runs
        monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / f"cache{k}"))
        r = bed(small(), tmp_path / f"run{k}")
        assert not r.summary["reused"]
        beds.append(r.tables["bed"])
    pd.testing.assert_frame_equal(beds[0], beds[1], check_exact=True)


def test_walled_bed(cache: Path, tmp_path: Path) -> None:
    p = small(lateral="walls", base="flat")
    r = bed(p, tmp_path)
    g = r.tables["grains"]
    # plane walls at 0 and lx, ly: no grain centre closer to them than its radius allows
    tol = 0.05 * p.diameter_m
    assert (g.x - g.radius > -tol).all() and (g.x + g.radius < p.lx + tol).all()
    assert (g.y - g.radius > -tol).all() and (g.y + g.radius < p.ly + tol).all()
    assert 0.45 <= r.summary["packing_fraction"] <= 0.66


def test_tilt_avalanches_and_reruns_identically(cache: Path, tmp_path: Path) -> None:
    p = small()
    first = run_scene("tilt", ENGINE, p, tmp_path / "a", timeout_s=300)
    assert first.run.ok, first.run.message + "\n" + first.run.log_tail
    theta_a = first.summary["theta_a_deg"]
    # 65 soft grains avalanche near 40 deg; where exactly depends on round-off (a skin 0.4 %
    # different moved it from 39.5 to 40.4 deg): the check is that it avalanches before the end
    assert 15.0 <= theta_a < p.theta_max_deg
    series = first.tables["series"]
    assert list(series.columns) == ["time", "theta_deg", "ke", "surface_disp"]
    # theta follows the tilt rate, and the run stopped at the criterion, before theta_max
    assert series.theta_deg.to_numpy() == pytest.approx(
        p.theta_start_deg + p.rate_deg_s * series.time.to_numpy(), rel=1e-9)
    assert series.surface_disp.iloc[-1] > p.avalanche_disp_d * p.diameter_m
    assert series.theta_deg.iloc[-1] < p.theta_max_deg

    second = run_scene("tilt", ENGINE, p, tmp_path / "b", timeout_s=300)
    assert second.run.ok and second.summary["bed_reused"]
    assert second.summary["theta_a_deg"] == theta_a  # serial reruns are bitwise identical
    assert not math.isnan(theta_a)


# --- slider -------------------------------------------------------------------------------------
# One bed for every slider test (theta, P*, friction are not bed parameters: same bed key)
SLIDER = dict(length_d=12.0, width_d=8.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6,
              sigma_star=9.0, max_time_s=0.5, l_star=SLIDER_L_STAR, shallow_ok=True)


@pytest.fixture(scope="module")
def slider_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("slider-cache")


@pytest.fixture
def shared(slider_cache: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("GRANBENCH_CACHE", str(slider_cache))
    return slider_cache


def test_tilt_on_two_mpi_ranks(cache: Path, tmp_path: Path) -> None:
    # mpirun comes with the Debian package (liggghts depends on mpi-default-bin)
    p = small()
    serial = run_scene("tilt", ENGINE, p, tmp_path / "one", timeout_s=300)
    two = run_scene("tilt", ENGINE, p, tmp_path / "two", timeout_s=300, nprocs=2)
    assert two.run.ok, two.run.message + "\n" + two.run.log_tail
    assert "on 2 procs" in two.run.log_tail and two.summary["bed_reused"]
    # the same bed and physics: splitting the box in x changes the round-off only
    assert two.summary["theta_a_deg"] == pytest.approx(serial.summary["theta_a_deg"], abs=1.0)


def test_heavy_slider_stops_on_a_gentle_slope(shared: Path, tmp_path: Path) -> None:
    # max_time 1 s as the other engines' test (YADE's plate stopped at 0.49 s); here it stops
    # long before either
    p = SliderParams(**{**SLIDER, "max_time_s": 1.0}, theta_a_deg=28.0, delta_theta_deg=18.0,
                     p_star=5.0)
    s, series = free_run(ENGINE, p, tmp_path)
    # measured: 1.13 d, stopped at 0.23 s; the bed's surface away from it crept 0.10 d
    check_heavy(s, series, p)
    assert 0.0 <= s["distance_d"] < 2.0
    # the 19x-dense plate (P* = 5) presses into the soft bed: a track, but less than a grain
    assert 0.0 < s["track_depth_m"] < p.diameter_m


def test_bed_inclined_past_its_avalanche_angle_fails(shared: Path, tmp_path: Path) -> None:
    # measured: the surface away from the plate had moved 4.2 d when the plate was created
    p = SliderParams(**SLIDER, **BED_FAIL_CASE)
    s, series = free_run(ENGINE, p, tmp_path)
    check_bed_failed(s, series, p)


def test_too_short_a_run_is_undecided(shared: Path, tmp_path: Path) -> None:
    # measured: 0.17 d in the 0.02 s, at 0.12 m/s
    p = undecided_params(SLIDER)
    s, series = glued_run(ENGINE, p, tmp_path)
    check_undecided(s, series, p)


@pytest.mark.parametrize("theta, mu, sigma_star, outcome", GLUED_CASES)
def test_slider_on_glued_grains(shared: Path, tmp_path: Path, theta: float, mu: float,
                                sigma_star: float, outcome: str) -> None:
    p = glued_params(SLIDER, theta, mu, sigma_star)
    s, series = glued_run(ENGINE, p, tmp_path)
    check_glued(s, series, p, outcome)


def test_slid_plate_is_followed_across_the_periodic_boundary(cache: Path, tmp_path: Path
                                                             ) -> None:
    """On the 12 d bed l* (at most L - a - 2 d) ends the slide before the plate's centre reaches
    x = L; on a 24 d bed l* = 19 d takes it from x0 = 6 d past 24 d. fix rigid remaps the body
    into the box: the series' x must stay unwrapped (no jump back by lx)."""
    p = glued_params({**SLIDER, "length_d": 24.0, "l_star": 19.0}, 30.0, 0.0, 9.0)
    s, series = glued_run(ENGINE, p, tmp_path)
    check_glued(s, series, p, "slid")
    assert series.x.iloc[-1] > p.lx  # crossed x = lx, counted on


# --- time steps above the trusted range (granbench.scenes.rest) --------------------------------
@pytest.mark.parametrize("fraction", [0.31, 0.6, 0.8])
def test_run_scene_refuses_a_step_above_the_trusted_range(tmp_path: Path, fraction: float
                                                          ) -> None:
    """The Python API builds parameter sets unchecked; at 0.6-0.8 runs came back `ok` with a
    heated bed (docs/rest-check.md). Refused in one line naming the field and its range, and
    before anything is written or run."""
    with pytest.raises(InputError) as exc:
        run_scene("tilt", ENGINE, small(timestep_fraction=fraction), tmp_path / "out")
    assert str(exc.value) == (f"timestep_fraction: {fraction!r} is out of range; allowed: "
                              "a number in [0.0001, 0.3]")
    assert exc.value.exit_code == 2 and not (tmp_path / "out").exists()


def test_tilt_at_the_step_limit_runs_and_its_rest_decays(cache: Path, tmp_path: Path) -> None:
    """0.3, the top of the range, is accepted: a real run, ok, whose rest at theta_start
    decays (measured 1.1e-8 m g d per grain on packing 1, against 1.6e-5 to 4.5e-5 at 0.6)."""
    r = run_scene("tilt", ENGINE, small(timestep_fraction=0.3), tmp_path, timeout_s=300)
    assert r.run.ok, r.run.message + "\n" + r.run.log_tail
    assert 15.0 <= r.summary["theta_a_deg"] < 45.0
    assert 0.0 <= rest_ke(Path(r.run.rundir)) < 1e-6
