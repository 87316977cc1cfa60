"""Measuring contact quantities from a particle table (the engine-contract columns).

Pure functions of a DataFrame: every engine's output is measured by the same code, so a
difference between engines is a difference in the engines.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from granbench.errors import GranbenchError


class MeasureError(GranbenchError):
    """The run finished but its table does not show what the case needs (e.g. no contact)."""


def _body(df: pd.DataFrame, pid: int) -> pd.DataFrame:
    b = df[df["id"] == pid].sort_values("time").reset_index(drop=True)
    if b.empty:
        raise MeasureError(f"particle {pid} is not in the table")
    return b


def impact_series(df: pd.DataFrame, geometry: str) -> pd.DataFrame:
    """time, overlap [m], normal force [N] (positive = repulsive), normal and tangential
    velocity of the impact [m/s] (approach positive before contact), spin wy [rad/s]."""
    a = _body(df, 1)
    if geometry == "pair":
        b = _body(df, 2)
        n = min(len(a), len(b))
        a, b = a.iloc[:n], b.iloc[:n]
        dist = np.sqrt((b.x - a.x) ** 2 + (b.y - a.y) ** 2 + (b.z - a.z) ** 2)
        overlap = a.radius + b.radius - dist
        force = -a.fx  # sphere 1 sits at -x; a repulsive force pushes it towards -x
        vn = a.vx - b.vx
        vt = np.zeros(n)
    else:
        overlap = a.radius - a.z
        force = a.fz
        vn = -a.vz
        vt = a.vx
    return pd.DataFrame({"time": a.time.to_numpy(), "overlap": np.asarray(overlap),
                         "force": np.asarray(force), "vn": np.asarray(vn),
                         "vt": np.asarray(vt), "wy": a.wy.to_numpy(),
                         "radius": a.radius.to_numpy()})


def _crossings(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """First upward and the following downward zero crossing of y, linearly interpolated."""
    pos = y > 0
    if not pos.any():
        raise MeasureError("the bodies never touched")
    i0 = int(np.argmax(pos))
    after = np.nonzero(~pos[i0:])[0]
    if after.size == 0:
        raise MeasureError("the contact had not ended when the run stopped")
    i1 = i0 + int(after[0])

    def cross(j: int) -> float:  # zero between samples j-1 and j
        if j == 0:
            return float(t[0])
        return float(t[j - 1] + (t[j] - t[j - 1]) * y[j - 1] / (y[j - 1] - y[j]))

    return cross(i0), cross(i1)


def impact_quantities(df: pd.DataFrame, geometry: str) -> dict[str, float]:
    """delta_max [m], force_max [N], contact_time [s], restitution, and per unit incident
    normal speed: vt_out (tangential rebound) and omega_r (spin times radius)."""
    s = impact_series(df, geometry)
    t0, t1 = _crossings(s.time.to_numpy(), s.overlap.to_numpy())
    vn_in, vn_out = s.vn.iloc[0], s.vn.iloc[-1]
    if vn_in <= 0:
        raise MeasureError("the bodies were not approaching at the start")
    return {
        "delta_max": float(s.overlap.max()),
        "force_max": float(s.force.max()),
        "contact_time": t1 - t0,
        "restitution": float(-vn_out / vn_in),
        "vt_out": float(s.vt.iloc[-1] / vn_in),
        "omega_r": float(s.wy.iloc[-1] * s.radius.iloc[-1] / vn_in),
    }


def incline_motion(df: pd.DataFrame, start_fraction: float = 0.3) -> dict[str, float]:
    """Down-slope acceleration [m/s2] of the body's centre (mean of its spheres), fitted on the
    velocity after `start_fraction` of the run (the contact settles first), the final
    down-slope speed [m/s] and the displacement [m]."""
    g = df.groupby("time", sort=True)
    t = np.asarray(g.size().index, dtype=float)
    x = g["x"].mean().to_numpy()
    vx = g["vx"].mean().to_numpy()
    if t.size < 5:
        raise MeasureError("too few frames to fit a motion")
    sel = t >= t[0] + start_fraction * (t[-1] - t[0])
    slope = float(np.polyfit(t[sel], vx[sel], 1)[0])
    return {"acceleration": slope, "final_speed": float(vx[-1]),
            "displacement": float(x[-1] - x[0]), "duration": float(t[-1] - t[0])}


def rocking_period(df: pd.DataFrame, start_fraction: float = 0.1) -> float:
    """Period [s] of a held body's rocking: twice the mean spacing of the zero crossings of
    its centre's x about its mean over the last third of the run, each crossing interpolated
    linearly between frames, after `start_fraction` of the run (the contact settles first)."""
    g = df.groupby("time", sort=True)
    t = np.asarray(g.size().index, dtype=float)
    x = g["x"].mean().to_numpy()
    tail = t >= t[0] + 2.0 / 3.0 * (t[-1] - t[0])
    y = x - x[tail].mean()
    sel = t >= t[0] + start_fraction * (t[-1] - t[0])
    t, y = t[sel], y[sel]
    k = np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    if k.size < 3:
        raise MeasureError(f"{k.size} zero crossings of the rocking: no period to measure")
    tz = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    return float(2.0 * np.diff(tz).mean())
