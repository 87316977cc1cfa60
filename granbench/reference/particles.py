"""Particle state: 3D spheres or 2D disks, polydisperse radii, one density.

Masses and inertias (stated explicitly because 2D codes differ here):
  3D sphere:  m = 4/3 pi r^3 rho,          I = 2/5 m r^2
  2D disk:    m = pi r^2 t rho (t = thickness, the out-of-plane length), I = 1/2 m r^2
The 2D disk is a cylinder of length t lying in the plane; LIGGGHTS 2D (`dimension 2`) treats
its atoms as spheres, so a LIGGGHTS deck must pick its density to give this same mass.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from granbench.reference.vec import spin_dim


@dataclass
class Particles:
    """State arrays, component-major: x, v (dim, N); w (1 or 3, N)."""

    dim: int
    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    ids: np.ndarray
    frozen: np.ndarray  # bool (N,): never moves, infinite mass in contacts
    body: np.ndarray  # int (N,): rigid body index, -1 = free particle
    ext_force: np.ndarray = field(default=None)  # (dim, N) constant external force [N]

    def __post_init__(self) -> None:
        if self.ext_force is None:
            self.ext_force = np.zeros_like(self.x)

    @property
    def n(self) -> int:
        return int(self.radius.size)

    @property
    def free(self) -> np.ndarray:
        """Particles integrated on their own (not frozen, not in a rigid body)."""
        return ~self.frozen & (self.body < 0)

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy [J] (rigid members counted per sphere,
        which is exact for the translation and close for the spin of a sphere cluster)."""
        moving = ~self.frozen
        kt = 0.5 * np.sum(self.mass[moving] * np.sum(self.v[:, moving] ** 2, axis=0))
        kr = 0.5 * np.sum(self.inertia[moving] * np.sum(self.w[:, moving] ** 2, axis=0))
        return float(kt + kr)


def _make(dim: int, x: np.ndarray, radius: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
          v: np.ndarray | None, w: np.ndarray | None) -> Particles:
    n = radius.size
    x = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(dim, n))
    v = np.zeros((dim, n)) if v is None else np.array(v, dtype=float).reshape(dim, n)
    nw = spin_dim(dim)
    w = np.zeros((nw, n)) if w is None else np.array(w, dtype=float).reshape(nw, n)
    return Particles(dim=dim, x=x, v=v, w=w, radius=radius, mass=mass, inertia=inertia,
                     ids=np.arange(1, n + 1), frozen=np.zeros(n, dtype=bool),
                     body=np.full(n, -1, dtype=np.int64))


def spheres(x: np.ndarray, radius: np.ndarray | float, density: float,
            v: np.ndarray | None = None, w: np.ndarray | None = None) -> Particles:
    """3D spheres; x, v, w given as (3, N)."""
    x = np.asarray(x, dtype=float)
    r = np.broadcast_to(np.asarray(radius, dtype=float), (x.shape[1],)).copy()
    m = 4.0 / 3.0 * np.pi * r**3 * density
    return _make(3, x, r, m, 0.4 * m * r**2, v, w)


def disks(x: np.ndarray, radius: np.ndarray | float, density: float, thickness: float,
          v: np.ndarray | None = None, w: np.ndarray | None = None) -> Particles:
    """2D disks of out-of-plane length `thickness`; x, v given as (2, N), w as (1, N)."""
    x = np.asarray(x, dtype=float)
    r = np.broadcast_to(np.asarray(radius, dtype=float), (x.shape[1],)).copy()
    m = np.pi * r**2 * thickness * density
    return _make(2, x, r, m, 0.5 * m * r**2, v, w)
