"""Cell-list neighbour search with a skin (Verlet list), periodic axes, history transfer.

The candidate list holds every pair closer than r_i + r_j + skin; it is rebuilt only when some
particle has moved more than skin/2 since the last build (then no pair can have come into
contact unseen). Pairs are (i < j), sorted by key i*N + j, so the contact history of a pair is
found again after a rebuild by one searchsorted.
"""

from __future__ import annotations

import itertools

import numpy as np


class BlownUp(RuntimeError):
    """The particles spread so far (or became non-finite) that no cell grid can hold them:
    the integration has blown up between two stability checks."""


def half_stencil(dim: int) -> list[tuple[int, ...]]:
    """Cell offsets whose first non-zero component is positive, plus the zero offset:
    each unordered pair of neighbouring cells is visited once."""
    out = [(0,) * dim]
    for off in itertools.product((-1, 0, 1), repeat=dim):
        nz = [o for o in off if o != 0]
        if nz and nz[0] > 0:
            out.append(off)
    return out


class NeighbourList:
    """Candidate pairs (pi, pj) of particles that may touch before the next rebuild."""

    def __init__(self, dim: int, lo: np.ndarray, hi: np.ndarray, periodic: np.ndarray,
                 skin: float):
        self.dim = dim
        self.lo = np.asarray(lo, dtype=float)[:dim]
        self.hi = np.asarray(hi, dtype=float)[:dim]
        self.periodic = np.asarray(periodic, dtype=bool)[:dim]
        self.length = self.hi - self.lo
        self.skin = float(skin)
        self.pi = np.zeros(0, dtype=np.int64)
        self.pj = np.zeros(0, dtype=np.int64)
        self.keys = np.zeros(0, dtype=np.int64)
        self.x_built: np.ndarray | None = None
        self.builds = 0
        self._stencil = np.array(half_stencil(dim), dtype=np.int64)

    def needs_rebuild(self, x: np.ndarray) -> bool:
        if self.x_built is None or self.x_built.shape != x.shape:
            return True
        d = x - self.x_built
        return bool(np.max(np.einsum("ij,ij->j", d, d), initial=0.0) > (0.5 * self.skin) ** 2)

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Shortest periodic image of separation vectors d (dim, M), in place."""
        for k in np.flatnonzero(self.periodic):
            d[k] -= self.length[k] * np.round(d[k] / self.length[k])
        return d

    def wrap(self, x: np.ndarray) -> None:
        """Move particle centres back into the box on periodic axes, in place."""
        for k in np.flatnonzero(self.periodic):
            x[k] = self.lo[k] + np.mod(x[k] - self.lo[k], self.length[k])

    def build(self, x: np.ndarray, radius: np.ndarray, exclude: np.ndarray | None = None
              ) -> None:
        """Rebuild from positions x (dim, N). `exclude` (N,) int: pairs with equal
        non-negative values (same rigid body, or both frozen) are left out."""
        n = radius.size
        cut = 2.0 * float(radius.max(initial=0.0)) + self.skin
        lo = np.where(self.periodic, self.lo, x.min(axis=1, initial=np.inf) if n else 0.0)
        hi = np.where(self.periodic, self.hi, x.max(axis=1, initial=-np.inf) if n else 1.0)
        if not (np.isfinite(x).all() and np.isfinite(cut)):
            raise BlownUp("non-finite particle positions")
        span = np.maximum(hi - lo, cut)
        # a grid far beyond one cell per particle means a particle flew off between checks
        # (a blow-up), not a sparse system: refuse it rather than allocate gigabytes
        if float(np.prod(span / cut)) > max(1e7, 1e3 * n):
            raise BlownUp(f"particles spread over {np.array2string(span, precision=3)} m, "
                          f"{float(np.prod(span / cut)):.3g} neighbour cells")
        ncell = np.maximum((span / cut).astype(np.int64), 1)
        size = span / ncell
        c = np.floor((x - lo[:, None]) / size[:, None]).astype(np.int64)
        for k in range(self.dim):
            c[k] = np.mod(c[k], ncell[k]) if self.periodic[k] else np.clip(c[k], 0, ncell[k] - 1)
        strides = np.cumprod(np.concatenate(([1], ncell[:-1])))
        cell = (c * strides[:, None]).sum(axis=0)
        order = np.argsort(cell, kind="stable")
        counts = np.bincount(cell, minlength=int(np.prod(ncell)))
        start = np.cumsum(counts) - counts
        rank = np.empty(n, dtype=np.int64)
        rank[order] = np.arange(n)  # position of each particle in the cell-sorted order
        pis, pjs = [], []
        for off in self._stencil:
            nc = c + off[:, None]
            valid = np.ones(n, dtype=bool)
            for k in range(self.dim):
                if self.periodic[k]:
                    nc[k] = np.mod(nc[k], ncell[k])
                else:
                    valid &= (nc[k] >= 0) & (nc[k] < ncell[k])
            ncell_id = (nc * strides[:, None]).sum(axis=0)
            cnt = np.where(valid, counts[np.where(valid, ncell_id, 0)], 0)
            total = int(cnt.sum())
            if total == 0:
                continue
            ii = np.repeat(np.arange(n), cnt)
            first = np.cumsum(cnt) - cnt
            pos = np.arange(total) - np.repeat(first, cnt) + np.repeat(start[np.where(
                valid, ncell_id, 0)], cnt)
            jj = order[pos]
            if not off.any():
                keep = rank[jj] > rank[ii]
                ii, jj = ii[keep], jj[keep]
            pis.append(ii)
            pjs.append(jj)
        pi = np.concatenate(pis) if pis else np.zeros(0, dtype=np.int64)
        pj = np.concatenate(pjs) if pjs else np.zeros(0, dtype=np.int64)
        a, b = np.minimum(pi, pj), np.maximum(pi, pj)
        keep = a != b
        if exclude is not None:
            keep &= ~((exclude[a] == exclude[b]) & (exclude[a] >= 0))
        a, b = a[keep], b[keep]
        d = self.minimum_image(x[:, a] - x[:, b])
        reach = radius[a] + radius[b] + self.skin
        close = np.einsum("ij,ij->j", d, d) < reach * reach
        keys = np.unique(a[close] * n + b[close])  # sorted; drops periodic duplicates
        self.pi, self.pj, self.keys = keys // n, keys % n, keys
        self.x_built = x.copy()
        self.builds += 1

    def build_all(self, n: int, exclude: np.ndarray | None = None) -> None:
        """Every pair (i < j) as a candidate, for a handful of particles: no rebuilds."""
        a, b = np.triu_indices(n, 1)
        if exclude is not None:
            keep = ~((exclude[a] == exclude[b]) & (exclude[a] >= 0))
            a, b = a[keep], b[keep]
        self.keys = (a * n + b).astype(np.int64)
        self.pi, self.pj = self.keys // n, self.keys % n
        self.builds += 1

    def carry(self, old_keys: np.ndarray, *old: np.ndarray) -> list[np.ndarray]:
        """Per-pair arrays (k, M_old) re-indexed onto the current pairs; new pairs get 0."""
        m = self.keys.size
        out = [np.zeros((arr.shape[0], m)) for arr in old]
        if old_keys.size == 0 or m == 0:
            return out
        pos = np.minimum(np.searchsorted(old_keys, self.keys), old_keys.size - 1)
        found = old_keys[pos] == self.keys
        for src, dst in zip(old, out, strict=True):
            dst[:, found] = src[:, pos[found]]
        return out
