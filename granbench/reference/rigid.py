"""Rigid bodies made of several particles (a slider; the incline case's rigid pair).

The body carries mass M, centre of mass X, velocity V, angular momentum L (world frame) and an
orientation (unit quaternion in 3D, an angle in 2D); members are placed at X + R d_i. The body
inertia is the sum of the members' own inertias plus parallel-axis terms (overlapping members
are not corrected for). Members never interact with each other; in contacts a member counts
with the whole body mass (as LIGGGHTS pair/gran does for rigid bodies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granbench.reference.particles import Particles


def quat_rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.tolist()
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_step(q: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """q rotated by the world-frame angular velocity omega over dt (exact for constant omega).
    Python floats: four numbers are cheaper than numpy calls."""
    ox, oy, oz = omega.tolist()
    norm = math.sqrt(ox * ox + oy * oy + oz * oz)
    if norm == 0.0:
        return q
    half = 0.5 * norm * dt
    s = math.sin(half) / norm
    w1, x1, y1, z1 = math.cos(half), s * ox, s * oy, s * oz
    w2, x2, y2, z2 = q.tolist()
    out = (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
           w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
           w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
           w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)
    n = math.sqrt(sum(c * c for c in out))
    return np.array([c / n for c in out])


def skew(o: list[float]) -> np.ndarray:
    """The matrix S with S a = o x a."""
    ox, oy, oz = o
    return np.array([[0.0, -oz, oy], [oz, 0.0, -ox], [-oy, ox, 0.0]])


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

    def __post_init__(self) -> None:
        self._inv = np.linalg.inv(self.inertia)
        m = self.members
        # contiguous members as a slice: views instead of fancy-index copies
        contiguous = m.size and np.array_equal(m, np.arange(m[0], m[0] + m.size))
        self.sel = slice(int(m[0]), int(m[0]) + m.size) if contiguous else m
        self._orient_changed()

    def _orient_changed(self) -> None:
        """Rotation and world inverse inertia after the orientation moved; then omega."""
        if self.orient.size == 4:
            self.rot = quat_rotation(self.orient)
            self.inv_world = self.rot @ self._inv @ self.rot.T
        else:
            c, s = math.cos(self.orient[0]), math.sin(self.orient[0])
            self.rot = np.array([[c, -s], [s, c]])
            self.inv_world = self._inv
        self._spin_changed()

    def _spin_changed(self) -> None:
        self.om = self.inv_world @ self.ang_mom

    def rotation(self) -> np.ndarray:
        return self.rot

    def omega(self) -> np.ndarray:
        return self.om

    def kick(self, f: np.ndarray, t: np.ndarray, x: np.ndarray, h: float) -> None:
        """Half-step kick from the members' forces f (dim, N) and torques t (nw, N)."""
        fm = f[:, self.sel]
        arm = x[:, self.sel] - self.com[:, None]
        if self.orient.size == 4:
            # sum_k arm_k x f_k from one matrix product: M = arm f^T, torque = axial(M)
            m = (arm @ fm.T).tolist()
            torque = np.array([m[1][2] - m[2][1], m[2][0] - m[0][2], m[0][1] - m[1][0]])
        else:
            torque = np.array([(arm[0] * fm[1] - arm[1] * fm[0]).sum()])
        torque += t[:, self.sel].sum(axis=1)
        self.vel = self.vel + (h / self.mass) * fm.sum(axis=1)
        self.ang_mom = self.ang_mom + h * torque
        self._spin_changed()

    def drift(self, dt: float) -> None:
        self.com = self.com + dt * self.vel
        if self.orient.size == 4:
            self.orient = quat_step(self.orient, self.om, dt)
        else:
            self.orient = self.orient + dt * self.om
        self._orient_changed()

    def place(self, p: Particles) -> None:
        """Member positions, velocities and spins from the body state."""
        arm = self.rot @ self.offsets
        om = self.om
        p.x[:, self.sel] = self.com[:, None] + arm
        if self.orient.size == 4:
            rot_v = skew(om.tolist()) @ arm  # om x arm
        else:
            rot_v = np.stack((-om[0] * arm[1], om[0] * arm[0]))
        p.v[:, self.sel] = self.vel[:, None] + rot_v
        p.w[:, self.sel] = om[:, None]
