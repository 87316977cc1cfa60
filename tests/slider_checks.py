"""What every engine's slider output must look like (shared by the engine scene tests)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import pytest

from granbench.engines.base import Engine
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams

# The engines' small slider case (tests/test_*_scenes.py: 12 x 8 d, a Sigma* = 9 plate). l* is
# at most L - sqrt(Sigma*) - 2 = 6 d for the Sigma* = 16 plate of GLUED_CASES on a 12 d bed, so
# a slid plate ends at x0 + 6 d = 9 d, short of the periodic boundary at 12 d.
SLIDER_L_STAR = 6.0
# A bed inclined past its avalanche angle: theta_a = 60, Delta-theta = 5 (55 deg, far above any
# bed's ~25-30 deg), reached from theta_start at 200 deg/s (0.2 s) to keep the run short.
BED_FAIL_CASE = dict(theta_a_deg=60.0, delta_theta_deg=5.0, incline_rate_deg_s=200.0)


def check_series(series: pd.DataFrame, p: SliderParams) -> None:
    assert list(series.columns) == ["time", "x", "y", "z", "vx", "vy", "vz", "bed_disp"]
    assert series.bed_disp.notna().all()
    first = series.iloc[0]
    # created at rest at the context's place (x0 = lx / 4, y0 = ly / 2), time from creation
    assert first.time == 0.0 and (first.vx, first.vy, first.vz) == (0.0, 0.0, 0.0)
    assert first.x == pytest.approx(0.25 * p.lx) and first.y == pytest.approx(0.5 * p.ly)
    assert series.time.iloc[-1] <= p.max_time_s + 1.01 * p.dt  # steps = ceil(max_time / dt)


# On glued grains only the plate moves: (theta [deg], plate-grain contact friction, Sigma*,
# outcome). The default contact friction 0.30 is the paper's glued-bead friction 0.40 at the
# default sizes (granbench/scenes/slider.py). Below atan(0.30) nothing can move the plate
# (8 deg: tan = 0.14); at 35 deg (tan = 0.70, steeper than atan(0.40) with a margin for the
# small bed's rougher hollows) it slides. Measured at 30 deg: LIGGGHTS and YADE slid, the
# reference plate crept 7.5 d in the 0.5 s followed. A Sigma* = 16 plate (4 d): a 3 d one
# found a hollow deep enough to hold it on one engine's bed. Without friction the roughness
# does not hold even the 3 d plate at 30 deg.
GLUED_CASES = [(8.0, 0.30, 16.0, "stopped"), (35.0, 0.30, 16.0, "slid"),
               (30.0, 0.0, 9.0, "slid")]


def glued_params(base: dict, theta: float, mu: float, sigma_star: float) -> SliderParams:
    # followed for 1 s: on LIGGGHTS' 3 d bed the plate at 35 deg rattled over the bumps and had
    # slid 8.3 d, still moving at 0.08 m/s, when 0.5 s were up. Glued grains cannot creep: the
    # gravity turns to theta at once (theta_start = theta, no rest, no incline).
    return SliderParams(**{**base, "theta_a_deg": theta, "delta_theta_deg": 0.0,
                           "slider_friction": mu, "sigma_star": sigma_star,
                           "max_time_s": 1.0, "theta_start_deg": theta,
                           "incline_rest_s": 0.0})


def undecided_params(base: dict) -> SliderParams:
    """Too short to decide: the frictionless plate that slides on glued grains at 30 deg
    (GLUED_CASES), followed 0.02 s only: it has moved ~0.2 d and is still accelerating."""
    return dataclasses.replace(glued_params(base, 30.0, 0.0, 9.0), max_time_s=0.02)


def free_run(engine: Engine, p: SliderParams, out: Path) -> tuple[dict, pd.DataFrame]:
    """The slider on the prepared bed, its grains free."""
    r = run_scene("slider", engine, p, out, 300)
    assert r.run.ok, r.run.message + "\n" + r.run.log_tail
    check_series(r.tables["series"], p)
    return r.summary, r.tables["series"]


def glued_run(engine: Engine, p: SliderParams, out: Path) -> tuple[dict, pd.DataFrame]:
    """The prepared bed with every grain frozen ('glued grains'): only the plate moves."""
    return free_run(engine, dataclasses.replace(p, glued=True), out)


def check_glued(s: dict, series: pd.DataFrame, p: SliderParams, outcome: str) -> None:
    """What a run on glued grains must show, on every engine."""
    assert s["outcome"] == outcome, s
    assert s["track_depth_m"] == 0.0  # nothing gives way under it
    # no grain is flagged `surface` on a glued bed (all frozen): bed_disp is 0 throughout
    assert (series.bed_disp == 0.0).all()
    if outcome == "slid":
        # stopped at the slide criterion
        assert p.l_star <= s["distance_d"] < p.l_star + 2.0
        assert series.time.iloc[-1] < p.max_time_s
        assert (series.x.diff().dropna() > -0.1 * p.diameter_m).all()  # no jump back
    else:
        # on glued grains nothing moves: the stop criterion ends the run early
        assert s["distance_d"] < 3.0 and series.time.iloc[-1] < p.max_time_s - p.stop_time_s


def check_bed_failed(s: dict, series: pd.DataFrame, p: SliderParams) -> None:
    """A bed inclined past its avalanche angle flows by itself: bed_failed, at the first sample
    after the plate's creation (the criteria are checked at samples after it), whatever the
    plate did."""
    limit = p.bed_fail_d * p.diameter_m
    assert s["outcome"] == "bed_failed", s
    assert series.bed_disp.iloc[-1] > limit and s["bed_disp_d"] > p.bed_fail_d
    assert (series.bed_disp.iloc[1:-1] <= limit).all()  # it stopped at the first failure seen
    assert series.time.iloc[-1] < p.max_time_s - p.stop_time_s  # early, not at max_time
    assert s["distance_d"] < p.l_star


def check_undecided(s: dict, series: pd.DataFrame, p: SliderParams) -> None:
    """Time ran out while the plate still moved: undecided, neither slid nor stopped."""
    assert s["outcome"] == "undecided", s
    dt_sample = float(series.time.diff().median())
    assert series.time.iloc[-1] >= p.max_time_s - 1.5 * dt_sample  # ran to max_time
    assert 0.0 < s["distance_d"] < p.l_star
    assert series.vx.iloc[-1] > series.vx.iloc[1] > 0.0  # still accelerating down-slope


def check_heavy(s: dict, series: pd.DataFrame, p: SliderParams) -> None:
    """The heavy plate on a gentle slope: the bed holds (its surface away from the plate
    crept less than bed_fail_d) and the plate stops early, by the stop criterion."""
    assert s["theta_deg"] == pytest.approx(10.0) and s["outcome"] == "stopped", s
    assert s["bed_disp_d"] < p.bed_fail_d
    assert series.time.iloc[-1] < p.max_time_s - p.stop_time_s
