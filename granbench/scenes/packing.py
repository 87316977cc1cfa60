"""Deterministic grain tables: loose initial clouds, and measures of a settled bed.

A grain table is a DataFrame with columns id (from 1), x y z [m], radius [m], frozen (bool).
Every engine receives the same table as its initial state (docs/engine-contract.md).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd


def loose_cloud(n: int, lx: float, ly: float, r_min: float, r_max: float, seed: int,
                z0: float = 0.0, dim: int = 3) -> pd.DataFrame:
    """n grains on a jittered lattice filling the box [0,lx]x[0,ly] from z0 upwards,
    radii uniform in [r_min, r_max]; no two grains overlap. dim=2 puts disks in the x-z plane
    (y = 0)."""
    rng = np.random.default_rng(seed)
    s = 2.1 * r_max  # lattice spacing: room for the largest pair plus jitter
    nx = max(1, int(lx // s))
    ny = 1 if dim == 2 else max(1, int(ly // s))
    nz = math.ceil(n / (nx * ny))
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    order = np.argsort(iz.ravel(), kind="stable")[:n]  # fill from the bottom
    radius = rng.uniform(r_min, r_max, n)
    jitter = (s - 2 * r_max) / 2 * rng.uniform(-1, 1, (n, 3))
    x = (ix.ravel()[order] + 0.5) * (lx / nx) + jitter[:, 0]
    y = np.zeros(n) if dim == 2 else (iy.ravel()[order] + 0.5) * (ly / ny) + jitter[:, 1]
    z = z0 + (iz.ravel()[order] + 0.5) * s + jitter[:, 2]
    return pd.DataFrame({"id": np.arange(1, n + 1), "x": x, "y": y, "z": z, "radius": radius,
                         "frozen": np.zeros(n, dtype=bool)})


def slab_volume(z: np.ndarray, r: np.ndarray, a: float, b: float) -> np.ndarray:
    """Volume of each sphere (centre height z, radius r) between the planes z=a and z=b."""
    lo = np.clip(a - z, -r, r)
    hi = np.clip(b - z, -r, r)

    def prim(u):  # integral of pi (r^2 - u^2) du
        return math.pi * (r**2 * u - u**3 / 3.0)

    return prim(hi) - prim(lo)


def packing_fraction(table: pd.DataFrame, lx: float, ly: float, a: float, b: float) -> float:
    """Solid volume fraction between heights a and b over the box section lx*ly."""
    v = slab_volume(table.z.to_numpy(), table.radius.to_numpy(), a, b).sum()
    return float(v / (lx * ly * (b - a)))


def surface_height(table: pd.DataFrame, lx: float, ly: float, cell: float) -> float:
    """Mean over columns of side `cell` of the highest grain top (z + r)."""
    top = table.z + table.radius
    cx = np.clip((table.x // cell).astype(int), 0, max(0, int(lx // cell) - 1))
    cy = np.clip((table.y // cell).astype(int), 0, max(0, int(ly // cell) - 1))
    return float(top.groupby([cx, cy]).max().mean())


def level(table: pd.DataFrame, height: float) -> pd.DataFrame:
    """Remove grains whose centre is above `height` (the leveling blade), renumber ids."""
    kept = table[table.z <= height].copy()
    kept["id"] = np.arange(1, len(kept) + 1)
    return kept.reset_index(drop=True)


def freeze_base(table: pd.DataFrame, thickness: float) -> pd.DataFrame:
    """Mark grains with centre below `thickness` frozen (a rough base of glued grains)."""
    out = table.copy()
    out["frozen"] = out.z < thickness
    return out
