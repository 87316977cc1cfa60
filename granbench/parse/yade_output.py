"""Reader of what the YADE templates write: rundir/particles.txt.

Format (written by templates/yade/*.py.j2 with numpy.savetxt, one frame appended per dump):

    # step time id x y z vx vy vz wx wy wz fx fy fz radius mass
    0 0 1 0 0 0.0011 ...

whitespace-separated, one row per particle per frame, every value with 17 significant digits,
SI units (m, s, m/s, rad/s, N, kg). Ids start at 1 in the contract's order (YADE's own body ids
are not written). `fx fy fz` is the contact force YADE accumulated in that step (gravity is not
part of it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from granbench.errors import GranbenchError

COLUMNS = ("step", "time", "id", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz",
           "fx", "fy", "fz", "radius", "mass")
FILENAME = "particles.txt"


class YadeOutputError(GranbenchError):
    """The YADE script's output is missing or malformed."""


def read_particles(path: Path) -> pd.DataFrame:
    """particles.txt -> DataFrame with COLUMNS (step, id as int64), sorted by step then id."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError as exc:
        raise YadeOutputError(f"no YADE output {path}") from exc
    if not lines or not lines[0].startswith("#"):
        raise YadeOutputError(f"{path}: missing header line")
    header = tuple(lines[0].lstrip("#").split())
    if header != COLUMNS:
        raise YadeOutputError(f"{path}: header {' '.join(header)!r}, expected "
                              f"{' '.join(COLUMNS)!r}")
    body = [ln for ln in lines[1:] if ln.strip()]
    if not body:
        raise YadeOutputError(f"{path}: no frames")
    try:
        data = np.loadtxt(body, ndmin=2)
    except ValueError as exc:
        raise YadeOutputError(f"{path}: unreadable row ({exc})") from exc
    if data.shape[1] != len(COLUMNS):
        raise YadeOutputError(f"{path}: {data.shape[1]} columns, expected {len(COLUMNS)}")
    if not np.isfinite(data).all():
        raise YadeOutputError(f"{path}: non-finite values")
    df = pd.DataFrame(data, columns=list(COLUMNS))
    for col in ("step", "id"):
        df[col] = df[col].round().astype("int64")
    return df.sort_values(["step", "id"], kind="stable").reset_index(drop=True)


def parse_rundir(rundir: Path) -> dict[str, pd.DataFrame]:
    return {"particles": read_particles(Path(rundir) / FILENAME)}
