"""Rigid bodies made of several particles (a slider; the incline case's rigid pair).

The body carries mass M, centre of mass X, velocity V, angular momentum L (world frame) and an
orientation (unit quaternion in 3D, an angle in 2D); members are placed at X + R d_i. The body
inertia is the sum of the members' own inertias plus parallel-axis terms (overlapping members
are not corrected for). Members never interact with each other; in contacts a member counts
with the whole body mass (as LIGGGHTS pair/gran does for rigid bodies).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granbench.reference.particles import Particles
from granbench.reference.vec import cross_vs


def quat_rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_step(q: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """q rotated by the world-frame angular velocity omega over dt (exact for constant omega)."""
    angle = float(np.linalg.norm(omega)) * dt
    if angle == 0.0:
        return q
    axis = omega / np.linalg.norm(omega)
    s = np.sin(0.5 * angle)
    dq = np.array([np.cos(0.5 * angle), *(s * axis)])
    w1, x1, y1, z1 = dq
    w2, x2, y2, z2 = q
    out = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                    w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                    w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                    w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    return out / np.linalg.norm(out)


@dataclass
class RigidBody:
    members: np.ndarray  # particle indices
    mass: float
    com: np.ndarray  # (dim,)
    vel: np.ndarray  # (dim,)
    offsets: np.ndarray  # (dim, k) member offsets in the body frame
    inertia: np.ndarray  # (3, 3) body-frame tensor in 3D, (1, 1) in 2D
    orient: np.ndarray  # quaternion (4,) in 3D, angle (1,) in 2D
    ang_mom: np.ndarray  # (3,) or (1,) world frame

    @classmethod
    def from_particles(cls, p: Particles, members: np.ndarray, index: int) -> RigidBody:
        members = np.asarray(members, dtype=np.int64)
        m = p.mass[members]
        mass = float(m.sum())
        com = (p.x[:, members] * m).sum(axis=1) / mass
        d = p.x[:, members] - com[:, None]
        if p.dim == 3:
            inertia = np.zeros((3, 3))
            for k in range(members.size):
                dk = d[:, k]
                inertia += (p.inertia[members[k]] + m[k] * dk @ dk) * np.eye(3)
                inertia -= m[k] * np.outer(dk, dk)
            orient = np.array([1.0, 0.0, 0.0, 0.0])
        else:
            inertia = np.array([[float((p.inertia[members] + m * (d * d).sum(axis=0)).sum())]])
            orient = np.zeros(1)
        vel = (p.v[:, members] * m).sum(axis=1) / mass
        p.body[members] = index
        body = cls(members, mass, com, vel, d.copy(), inertia, orient, np.zeros(p.w.shape[0]))
        body.place(p)
        return body

    def rotation(self) -> np.ndarray:
        if self.orient.size == 4:
            return quat_rotation(self.orient)
        c, s = np.cos(self.orient[0]), np.sin(self.orient[0])
        return np.array([[c, -s], [s, c]])

    def omega(self, rot: np.ndarray | None = None) -> np.ndarray:
        if self.orient.size == 4:
            r = self.rotation() if rot is None else rot
            return r @ (self.inv_inertia @ (r.T @ self.ang_mom))
        return self.ang_mom / self.inertia[0, 0]

    @property
    def inv_inertia(self) -> np.ndarray:
        inv = getattr(self, "_inv", None)
        if inv is None:
            inv = self._inv = np.linalg.inv(self.inertia)
        return inv

    def kick(self, f: np.ndarray, t: np.ndarray, x: np.ndarray, h: float) -> None:
        """Half-step kick from the members' forces f (dim, N) and torques t (nw, N)."""
        fm = f[:, self.members]
        arm = x[:, self.members] - self.com[:, None]
        if self.orient.size == 4:
            torque = cross_vs(arm, fm).sum(axis=1)
        else:
            torque = np.array([(arm[0] * fm[1] - arm[1] * fm[0]).sum()])
        torque = torque + t[:, self.members].sum(axis=1)
        self.vel = self.vel + h * fm.sum(axis=1) / self.mass
        self.ang_mom = self.ang_mom + h * torque

    def drift(self, dt: float) -> None:
        self.com = self.com + dt * self.vel
        if self.orient.size == 4:
            self.orient = quat_step(self.orient, self.omega(), dt)
        else:
            self.orient = self.orient + dt * self.omega()

    def place(self, p: Particles) -> None:
        """Member positions, velocities and spins from the body state."""
        rot = self.rotation()
        arm = rot @ self.offsets
        om = self.omega(rot)
        p.x[:, self.members] = self.com[:, None] + arm
        if self.orient.size == 4:
            rot_v = -cross_vs(arm, np.repeat(om[:, None], arm.shape[1], axis=1))
        else:
            rot_v = np.stack((-om[0] * arm[1], om[0] * arm[0]))
        p.v[:, self.members] = self.vel[:, None] + rot_v
        p.w[:, self.members] = om[:, None]
