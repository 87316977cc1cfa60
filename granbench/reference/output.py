"""Recorded frames -> the contract's particle table (one row per particle per frame), and
the scenes' named tables (grains.csv, series.csv).

Columns: step time id x y z vx vy vz wx wy wz fx fy fz radius mass. A 2D run is written in
the plane z = 0 with its spin as wz, so the table means the same in 2D and 3D.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from granbench.reference.particles import Particles

COLUMNS = ("step", "time", "id", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz",
           "fx", "fy", "fz", "radius", "mass")
FILE_NAME = "particles.csv"


def _as3(a: np.ndarray, spin: bool = False) -> np.ndarray:
    if a.shape[0] == 3:
        return a
    out = np.zeros((3, a.shape[1]))
    if spin:
        out[2] = a[0]
    else:
        out[:2] = a
    return out


def frames_table(p: Particles, frames: list[dict]) -> pd.DataFrame:
    if not frames:
        return pd.DataFrame(columns=list(COLUMNS))
    n = p.n
    cols: dict[str, list[np.ndarray]] = {c: [] for c in COLUMNS}
    for fr in frames:
        cols["step"].append(np.full(n, fr["step"], dtype=np.int64))
        cols["time"].append(np.full(n, fr["time"]))
        cols["id"].append(p.ids)
        for names, key, spin in (("x y z", "x", False), ("vx vy vz", "v", False),
                                 ("wx wy wz", "w", True), ("fx fy fz", "f", False)):
            a = _as3(fr[key], spin)
            for k, name in enumerate(names.split()):
                cols[name].append(a[k])
        cols["radius"].append(p.radius)
        cols["mass"].append(p.mass)
    return pd.DataFrame({c: np.concatenate(v) for c, v in cols.items()})


def write_table(df: pd.DataFrame, rundir: Path) -> Path:
    path = Path(rundir) / FILE_NAME
    df.to_csv(path, index=False, float_format="%.17g")
    return path


def read_table(rundir: Path) -> pd.DataFrame:
    df = pd.read_csv(Path(rundir) / FILE_NAME)
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{FILE_NAME} lacks columns {', '.join(missing)}")
    return df.astype({"step": "int64", "id": "int64"})


# a prepared bed's or layer's grains (its series' columns come with the deck: series_columns)
GRAIN_COLUMNS = ("id", "x", "y", "z", "vx", "vy", "vz", "radius")
PLATE_SERIES = ("time", "x", "y", "z", "vx", "vy", "vz")  # the plate's centre and velocity
SLIDER_SERIES = PLATE_SERIES + ("bed_disp",)
DRAG_SERIES = PLATE_SERIES + ("fx_drive", "fz_contact")


def write_named(df: pd.DataFrame, rundir: Path, name: str) -> Path:
    """A scene table as rundir/<name>.csv (full precision)."""
    path = Path(rundir) / f"{name}.csv"
    df.to_csv(path, index=False, float_format="%.17g")
    return path


def read_named(rundir: Path, name: str, columns: tuple[str, ...]) -> pd.DataFrame:
    path = Path(rundir) / f"{name}.csv"
    df = pd.read_csv(path)
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{path.name} lacks columns {', '.join(missing)}")
    return df.astype({"id": "int64"}) if "id" in df.columns else df
