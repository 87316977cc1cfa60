"""The measuring code on synthetic trajectories with known answers."""

import math

import numpy as np
import pandas as pd
import pytest

from granbench.verify.measure import MeasureError, impact_quantities, incline_motion


def wall_bounce(k=1e5, m=0.01, v=1.0, r=0.01, n=4000):
    """An exact elastic linear bounce: overlap = v/w sin(w t) during pi/w."""
    w = math.sqrt(k / m)
    t = np.linspace(-0.5 / w, 4.0 / w, n)
    inside = (t > 0) & (t < math.pi / w)
    ov = np.where(inside, v / w * np.sin(w * t), np.where(t <= 0, v * t, -v * (t - math.pi / w)))
    vz = np.where(inside, -v * np.cos(w * t), np.where(t <= 0, -v, v))
    zeros = np.zeros(n)
    return pd.DataFrame({"step": np.arange(n), "time": t, "id": 1, "x": zeros, "y": zeros,
                         "z": r - ov, "vx": zeros, "vy": zeros, "vz": vz, "wx": zeros,
                         "wy": zeros, "wz": zeros, "fx": zeros, "fy": zeros,
                         "fz": np.where(inside, k * ov, 0.0), "radius": r, "mass": m}), w


def test_linear_bounce_quantities():
    df, w = wall_bounce()
    q = impact_quantities(df, "wall")
    assert q["contact_time"] == pytest.approx(math.pi / w, rel=1e-4)
    assert q["delta_max"] == pytest.approx(1.0 / w, rel=1e-4)
    assert q["force_max"] == pytest.approx(1e5 / w, rel=1e-4)
    assert q["restitution"] == pytest.approx(1.0)


def test_no_contact_is_reported():
    df, _ = wall_bounce()
    df["z"] = 1.0
    with pytest.raises(MeasureError, match="never touched"):
        impact_quantities(df, "wall")


def test_incline_fit_recovers_acceleration():
    t = np.linspace(0, 0.1, 200)
    a = 1.234
    df = pd.DataFrame({"time": t, "id": 1, "x": 0.5 * a * t**2, "vx": a * t})
    m = incline_motion(df)
    assert m["acceleration"] == pytest.approx(a, rel=1e-9)
    assert m["final_speed"] == pytest.approx(a * 0.1)
