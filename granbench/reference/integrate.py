"""Velocity Verlet, the scheme of LIGGGHTS fix nve/sphere:

  v(t+dt/2) = v(t) + dt/2 F(t)/m          w(t+dt/2) = w(t) + dt/2 T(t)/I
  x(t+dt)   = x(t) + dt v(t+dt/2)
  F(t+dt), T(t+dt) from x(t+dt) and the half-step velocities (damping, shear increments)
  v(t+dt)   = v(t+dt/2) + dt/2 F(t+dt)/m  w(t+dt) = w(t+dt/2) + dt/2 T(t+dt)/I

Spheres and disks have isotropic inertia, so dw/dt = T/I has no gyroscopic term. Frozen
particles and rigid-body members have zero inverse mass here; bodies are advanced by
granbench.reference.rigid (same kick-drift-kick) and then place their members.
"""

from __future__ import annotations

import numpy as np

from granbench.reference.particles import Particles
from granbench.reference.rigid import RigidBody


def inverse_masses(p: Particles) -> tuple[np.ndarray, np.ndarray]:
    """1/m and 1/I of the particles integrated on their own, 0 for the rest."""
    free = p.free
    # divide only where free: rigid members may be point masses (inertia 0, a slider plate)
    inv_m = np.divide(1.0, p.mass, out=np.zeros(p.n), where=free)
    inv_i = np.divide(1.0, p.inertia, out=np.zeros(p.n), where=free)
    return inv_m, inv_i


def first_half(p: Particles, f: np.ndarray, t: np.ndarray, inv_m: np.ndarray,
               inv_i: np.ndarray, bodies: list[RigidBody], dt: float) -> None:
    h = 0.5 * dt
    for b in bodies:  # before the drift: torque arms from the current member positions
        b.kick(f, t, p.x, h)
    p.v += (h * inv_m) * f
    p.x += dt * p.v  # frozen: v = 0; members are re-placed below
    p.w += (h * inv_i) * t
    for b in bodies:
        b.drift(dt)
        b.place(p)


def second_half(p: Particles, f: np.ndarray, t: np.ndarray, inv_m: np.ndarray,
                inv_i: np.ndarray, bodies: list[RigidBody], dt: float) -> None:
    h = 0.5 * dt
    p.v += (h * inv_m) * f
    p.w += (h * inv_i) * t
    for b in bodies:
        b.kick(f, t, p.x, h)
        b.place(p)
