"""Reader of what the YADE templates write: particles.txt (verification cases), out_grains.txt
and out_series.txt (scenes).

Format (written by templates/yade/*.py.j2 with numpy.savetxt, one frame appended per dump):

    # step time id x y z vx vy vz wx wy wz fx fy fz radius mass
    0 0 1 0 0 0.0011 ...

whitespace-separated, one row per particle per frame, every value with 17 significant digits,
SI units (m, s, m/s, rad/s, N, kg). Ids start at 1 in the contract's order (YADE's own body ids
are not written). `fx fy fz` is the contact force YADE accumulated in that step (gravity is not
part of it).

Scenes write the same kind of text (one `# col ...` header, numbers): out_grains.txt
`# id x y z vx vy vz radius` (bed: final state, x y wrapped into the box when periodic) and
out_series.txt `# time ke` (bed), `# time theta_deg ke surface_disp` (tilt) or
`# time x y z vx vy vz bed_disp` (slider: the plate's centre of mass, x unwrapped, time from
the plate's creation; the mean unwrapped x displacement of the bed's `surface` grains).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from granbench.errors import GranbenchError

COLUMNS = ("step", "time", "id", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz",
           "fx", "fy", "fz", "radius", "mass")
FILENAME = "particles.txt"
GRAINS_FILE, GRAINS_COLUMNS = "out_grains.txt", ("id", "x", "y", "z", "vx", "vy", "vz", "radius")
SERIES_FILE = "out_series.txt"
SERIES_COLUMNS = (("time", "ke"), ("time", "theta_deg", "ke", "surface_disp"),
                  ("time", "x", "y", "z", "vx", "vy", "vz", "bed_disp"),
                  ("time", "load", "slope_deg", "ke"))


class YadeOutputError(GranbenchError):
    """The YADE script's output is missing or malformed."""


def read_particles(path: Path) -> pd.DataFrame:
    """particles.txt -> DataFrame with COLUMNS (step, id as int64), sorted by step then id."""
    df = read_table(path, (COLUMNS,), ints=("step", "id"), what="frames")
    return df.sort_values(["step", "id"], kind="stable").reset_index(drop=True)


def read_table(path: Path, allowed: tuple[tuple[str, ...], ...], ints: tuple[str, ...] = (),
               what: str = "rows") -> pd.DataFrame:
    """A `# col col ...` text table whose header is one of `allowed`; at least one row."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError as exc:
        raise YadeOutputError(f"no YADE output {path}") from exc
    if not lines or not lines[0].startswith("#"):
        raise YadeOutputError(f"{path}: missing header line")
    header = tuple(lines[0].lstrip("#").split())
    if header not in allowed:
        raise YadeOutputError(f"{path}: header {' '.join(header)!r}, expected one of "
                              f"{[' '.join(a) for a in allowed]}")
    body = [ln for ln in lines[1:] if ln.strip()]
    if not body:
        raise YadeOutputError(f"{path}: no {what}")
    try:
        data = np.loadtxt(body, ndmin=2)
    except ValueError as exc:
        raise YadeOutputError(f"{path}: unreadable row ({exc})") from exc
    if data.shape[1] != len(header):
        raise YadeOutputError(f"{path}: {data.shape[1]} columns, expected {len(header)}")
    if not np.isfinite(data).all():
        raise YadeOutputError(f"{path}: non-finite values")
    df = pd.DataFrame(data, columns=list(header))
    for col in ints:
        df[col] = df[col].round().astype("int64")
    return df


def parse_rundir(rundir: Path) -> dict[str, pd.DataFrame]:
    """Tables for whatever the deck wrote: particles (cases), grains and/or series (scenes)."""
    rundir = Path(rundir)
    tables: dict[str, pd.DataFrame] = {}
    if (rundir / GRAINS_FILE).exists():
        grains = read_table(rundir / GRAINS_FILE, (GRAINS_COLUMNS,), ints=("id",))
        tables["grains"] = grains.sort_values("id", kind="stable").reset_index(drop=True)
    if (rundir / SERIES_FILE).exists():
        tables["series"] = read_table(rundir / SERIES_FILE, SERIES_COLUMNS)
    if ("grains" in tables) != ("series" in tables and tables["series"].shape[1] == 2):
        raise YadeOutputError(f"{rundir}: a bed run writes both {GRAINS_FILE} and a "
                              f"`time ke` {SERIES_FILE}")
    if tables:
        return tables
    return {"particles": read_particles(rundir / FILENAME)}
