"""Plane walls: a point, an inward unit normal and their own contact law (wall material,
friction, restitution). Static.

Walls sharing a law are handled together as one `WallGroup` (one batch of contacts per step,
not one per wall). Like the pair list, a group keeps candidates (particle, wall) closer than
r + skin, rebuilt with the neighbour list; the history (shear, rolling torque) lives per
candidate and is carried across rebuilds by the key wall*N + particle.

As in LIGGGHTS fix wall/gran: R* = r_i, m* = m_i (the body mass for a rigid member), the
contact arm cri = r_i - dn/2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granbench.reference import tiny
from granbench.reference.contacts import ContactLaw, contact_forces


@dataclass
class PlaneWall:
    point: np.ndarray  # (dim,)
    normal: np.ndarray  # (dim,), pointing into the granular domain
    law: ContactLaw

    def __post_init__(self) -> None:
        self.point = np.asarray(self.point, dtype=float)
        n = np.asarray(self.normal, dtype=float)
        self.normal = n / np.linalg.norm(n)

    def distance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance of particle centres x (dim, N) from the plane."""
        return self.normal @ (x - self.point[:, None])


class WallGroup:
    """All walls with one contact law."""

    def __init__(self, walls: list[PlaneWall]):
        self.law = walls[0].law
        self.normals = np.array([w.normal for w in walls]).T  # (dim, nwalls)
        self.offsets = np.array([w.normal @ w.point for w in walls])
        self.keys = np.zeros(0, dtype=np.int64)
        self.cand = np.zeros(0, dtype=np.int64)
        self.shear = self.roll = np.zeros((0, 0))
        self.scalar = False
        self.unique = True

    def build(self, x: np.ndarray, radius: np.ndarray, skin: float, nw: int,
              movable: np.ndarray | None = None, scalar: bool = False) -> None:
        """New candidates; the history of those still listed is kept. Frozen grains
        (movable False) never get a wall contact: it could not move them, and their
        infinite contact mass would make the dashpot inf * 0."""
        n = radius.size
        dist = self.normals.T @ x - self.offsets[:, None]  # (nwalls, N)
        near = dist < radius + skin
        if movable is not None:
            near &= movable
        which, cand = np.nonzero(near)
        keys = which * n + cand  # sorted: np.nonzero is row-major
        shear = np.zeros((x.shape[0], cand.size))
        roll = np.zeros((nw, cand.size))
        if self.keys.size and cand.size:
            pos = np.minimum(np.searchsorted(self.keys, keys), self.keys.size - 1)
            found = self.keys[pos] == keys
            shear[:, found] = self.shear[:, pos[found]]
            roll[:, found] = self.roll[:, pos[found]]
        self.keys, self.cand, self.shear, self.roll = keys, cand, shear, roll
        self.en = self.normals[:, which]
        self.off = self.offsets[which]
        self.scalar = scalar and cand.size <= tiny.MAX_CONTACTS  # (3D only: the caller)
        self.unique = np.unique(cand).size == cand.size  # no particle near two walls

    def forces(self, x: np.ndarray, v: np.ndarray, w: np.ndarray, radius: np.ndarray,
               meff: np.ndarray, dt: float, f: np.ndarray, t: np.ndarray) -> float:
        """Add wall forces and torques into f (dim, N), t (nw, N); returns the max overlap."""
        c = self.cand
        if c.size == 0:
            return 0.0
        if self.scalar:
            return tiny.wall_forces(self.law, c, self.en, self.off, self.shear, self.roll, x,
                                    v, w, radius, meff, dt, f, t)
        dn_c = radius[c] - ((self.en * x[:, c]).sum(axis=0) - self.off)
        sel = np.flatnonzero(dn_c > 0.0)
        if sel.size == 0:
            self.shear[:] = 0.0
            self.roll[:] = 0.0
            return 0.0
        idx = c[sel]
        dn = dn_c[sel]
        cri = radius[idx] - 0.5 * dn
        wi = w[:, idx]
        shear = self.shear[:, sel]
        rolling = self.law.rolling_friction > 0.0
        roll = self.roll[:, sel] if rolling else None
        res = contact_forces(self.law, dt, dn, self.en[:, sel], v[:, idx], cri * wi,
                             radius[idx], meff[idx], shear, wi, roll)
        self.shear = np.zeros_like(self.shear)  # particles off the wall lose their history
        self.shear[:, sel] = shear
        torque = -cri * res.arm_torque
        if res.roll_torque is not None:
            self.roll = np.zeros_like(self.roll)
            self.roll[:, sel] = res.roll_torque
            torque -= res.roll_torque
        if self.unique or np.unique(idx).size == idx.size:  # one wall per particle
            f[:, idx] += res.force
            t[:, idx] += torque
        else:  # a particle in a corner touches two walls
            for k in range(f.shape[0]):
                f[k] += np.bincount(idx, res.force[k], f.shape[1])
            for k in range(t.shape[0]):
                t[k] += np.bincount(idx, torque[k], t.shape[1])
        return float(dn.max())


def group_walls(walls: list[PlaneWall]) -> list[WallGroup]:
    """Walls with equal laws batched together, in first-seen order."""
    groups: dict[ContactLaw, list[PlaneWall]] = {}
    for w in walls:
        groups.setdefault(w.law, []).append(w)
    return [WallGroup(ws) for ws in groups.values()]
