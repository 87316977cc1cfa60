"""What every engine's slider output must look like (shared by the engine scene tests)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import pytest

from granbench.engines.base import Engine
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams


def check_series(series: pd.DataFrame, p: SliderParams) -> None:
    assert list(series.columns) == ["time", "x", "y", "z", "vx", "vy", "vz"]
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
    # slid 8.3 d, still moving at 0.08 m/s, when 0.5 s were up
    return SliderParams(**{**base, "theta_a_deg": theta, "delta_theta_deg": 0.0,
                           "slider_friction": mu, "sigma_star": sigma_star,
                           "max_time_s": 1.0})


def glued_run(engine: Engine, p: SliderParams, out: Path) -> tuple[dict, pd.DataFrame]:
    """The prepared bed with every grain frozen ('glued grains'): only the plate moves."""
    r = run_scene("slider", engine, dataclasses.replace(p, glued=True), out, 300)
    assert r.run.ok, r.run.message + "\n" + r.run.log_tail
    check_series(r.tables["series"], p)
    return r.summary, r.tables["series"]


def check_glued(s: dict, series: pd.DataFrame, p: SliderParams, outcome: str) -> None:
    """What a run on glued grains must show, on every engine."""
    assert s["outcome"] == outcome, s
    assert s["track_depth_m"] == 0.0  # nothing gives way under it
    if outcome == "slid":
        # stopped at the slide criterion, counted across the periodic x boundary (x unwrapped)
        assert p.l_star <= s["distance_d"] < p.l_star + 2.0
        assert series.x.iloc[-1] > p.lx and series.time.iloc[-1] < p.max_time_s
        assert (series.x.diff().dropna() > -0.1 * p.diameter_m).all()  # no jump back by lx
    else:
        # on glued grains nothing moves: the stop criterion ends the run early
        assert s["distance_d"] < 3.0 and series.time.iloc[-1] < p.max_time_s - p.stop_time_s
