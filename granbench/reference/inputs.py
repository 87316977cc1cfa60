"""Input tables the adapter wrote next to the deck (granbench.engines.base.write_table):
one `# col col ...` header line, then whitespace-separated numbers, one row per grain.

The reference reads the header rather than fixed positions, so optional columns (vx vy vz,
surface) are found by name and a table without them is still valid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granbench.errors import InputError

REQUIRED = ("id", "x", "y", "z", "radius")


def read_columns(path: Path, field: str, required: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Columns by name, in file order."""
    try:
        with open(path) as fh:
            header = fh.readline()
            data = np.loadtxt(fh, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(field, f"{path}: {exc}") from exc
    if not header.startswith("#"):
        raise InputError(field, f"{path}: first line must be a '# col col ...' header")
    names = header[1:].split()
    if data.size == 0:
        data = np.zeros((0, len(names)))
    if data.shape[1] != len(names):
        raise InputError(field, f"{path}: {data.shape[1]} numbers per row but the header "
                         f"names {len(names)} columns")
    missing = [c for c in required if c not in names]
    if missing:
        raise InputError(field, f"{path}: lacks columns {', '.join(missing)}")
    return {name: data[:, k].copy() for k, name in enumerate(names)}


def read_grains(path: Path, field: str = "grains_file") -> dict[str, np.ndarray]:
    """Columns by name, rows sorted by id (the contract's ids are 1..N)."""
    cols = read_columns(path, field, REQUIRED)
    order = np.argsort(cols["id"], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    ids = cols["id"].astype(np.int64)
    if ids.size and not np.array_equal(ids, np.arange(1, ids.size + 1)):
        raise InputError(field, f"{path}: ids must be 1..{ids.size}")
    if (cols["radius"] <= 0).any():
        raise InputError(field, f"{path}: radii must be > 0")
    for flag in ("frozen", "surface"):
        cols[flag] = (cols[flag] != 0) if flag in cols else np.zeros(ids.size, dtype=bool)
    return cols


def read_slider(path: Path, field: str = "slider_file") -> dict[str, np.ndarray]:
    """The slider plate: x y z radius of its spheres relative to the plate centre."""
    cols = read_columns(path, field, ("x", "y", "z", "radius"))
    if cols["radius"].size == 0:
        raise InputError(field, f"{path}: the plate has no spheres")
    if (cols["radius"] <= 0).any():
        raise InputError(field, f"{path}: radii must be > 0")
    return cols


def grains_path(ctx: dict, deck_dir: Path, key: str = "grains_file") -> Path:
    name = ctx.get(key)
    if not name:
        raise InputError(key, "missing from the deck (this case reads that table)")
    path = Path(name)
    return path if path.is_absolute() else deck_dir / path
