"""The time loop: forces, velocity-Verlet steps, neighbour rebuilds, stability checks, frames.

One step costs a fixed number of whole-array numpy operations on the touching pairs; there is
no Python loop over particles or contacts (only over the few walls and rigid bodies).
The pairs and the walls go through one batch: granbench.reference.fused2d in 2D,
granbench.reference.fused3d in 3D (unless so few pairs that the scalar path is cheaper).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from granbench.reference import fused2d, fused3d, integrate, tiny
from granbench.reference.contacts import ContactLaw, contact_forces
from granbench.reference.neighbours import NeighbourList
from granbench.reference.particles import Particles
from granbench.reference.rigid import RigidBody
from granbench.reference.vec import dot
from granbench.reference.walls import PlaneWall, group_walls

Gravity = np.ndarray | Callable[[float], np.ndarray]
ALL_PAIRS_N = 3  # up to this many particles every pair and wall is a permanent candidate


@dataclass
class Outcome:
    status: str  # "ok" | "unstable"
    reason: str
    steps: int


class Simulation:
    """A DEM system; `run` advances it and reports ok or unstable (never raises for that)."""

    def __init__(self, p: Particles, pair_law: ContactLaw, dt: float,
                 walls: Sequence[PlaneWall] = (), gravity: Gravity | None = None,
                 box_lo: Sequence[float] | None = None, box_hi: Sequence[float] | None = None,
                 periodic: Sequence[bool] | None = None, skin: float | None = None,
                 rigid: Sequence[Sequence[int]] = (), ke_max: float = math.inf,
                 max_overlap: float = 0.5, kind: np.ndarray | None = None,
                 friction_by_kind: np.ndarray | None = None):
        d = p.dim
        self.p, self.law, self.dt, self.walls = p, pair_law, float(dt), list(walls)
        self.wall_groups = group_walls(self.walls)
        self.gravity = np.zeros(d) if gravity is None else gravity
        big = 1e300
        self.box_lo = np.full(d, -big) if box_lo is None else np.asarray(box_lo, float)[:d]
        self.box_hi = np.full(d, big) if box_hi is None else np.asarray(box_hi, float)[:d]
        self.periodic = np.zeros(d, bool) if periodic is None else np.asarray(periodic)[:d]
        self.ke_max, self.max_overlap = float(ke_max), float(max_overlap)
        # pair friction by particle kind (K, K) (kind (N,) in 0..K-1), e.g. a slider plate
        # whose friction with the grains is not theirs; None: the pair law's mu everywhere
        self.kind, self.mu_table = kind, friction_by_kind
        self.mu = None
        skin = 0.2 * float(p.radius.min()) if skin is None else float(skin)
        self.nl = NeighbourList(d, self.box_lo, self.box_hi, self.periodic, skin)
        self.bodies = [RigidBody.from_particles(p, m, k) for k, m in enumerate(rigid)]
        # one state array, x v w as row views: a single gather per contact side per step
        self.state = np.vstack((p.x, p.v, p.w))
        p.x, p.v, p.w = self.state[:d], self.state[d:2 * d], self.state[2 * d:]
        p.v[:, p.frozen] = 0.0
        p.w[:, p.frozen] = 0.0
        self.inv_m, self.inv_i = integrate.inverse_masses(p)
        cmass = p.mass.copy()  # contact mass: body mass for members, infinite when frozen
        for b in self.bodies:
            cmass[b.members] = b.mass
        self.inv_cm = np.where(p.frozen, 0.0, 1.0 / cmass)
        self.wall_meff = np.where(p.frozen, np.inf, cmass)
        self.mass_g = np.where(p.frozen, 0.0, p.mass)
        exclude = np.where(p.body >= 0, p.body, np.where(p.frozen, len(self.bodies), -1))
        self.exclude = exclude if (exclude >= 0).any() else None
        self.shear = np.zeros((d, 0))
        self.roll = np.zeros((p.w.shape[0], 0))
        # a few particles: no cell lists and no rebuilds (every pair is a candidate), and the
        # scalar contact path (granbench.reference.tiny) where numpy's per-call cost dominates
        self.all_pairs = p.n <= ALL_PAIRS_N
        self.scalar = d == 3
        # 2D: pairs and walls in one batch (granbench.reference.fused2d)
        wall_laws = [g.law for g in self.wall_groups]
        self.fused: fused2d.Fused2D | fused3d.Fused3D | None = None
        if fused2d.applies(d, pair_law, wall_laws):
            self.fused = fused2d.Fused2D(pair_law.model)
        elif fused3d.applies(d, pair_law, wall_laws) and not self.all_pairs:
            # 3D: pairs and walls in one batch (granbench.reference.fused3d)
            self.fused = fused3d.Fused3D(pair_law.model, tiny.MAX_CONTACTS,
                                         fused3d.MARGIN * skin)
        self._plen = [float(self.nl.length[k]) if self.periodic[k] else None for k in range(d)]
        self._image_safe = fused3d.image_safe(self._plen, p.radius, skin)
        self.time, self.nstep = 0.0, 0
        self.frames: list[dict[str, np.ndarray]] = []
        self._touch = (np.zeros(0, np.int64),) * 2 + (np.zeros(0),)
        self._wall_overlap = 0.0
        self.unwrap = np.zeros_like(p.x)
        self.rebuild()
        self.compute_forces()

    # --- neighbours -------------------------------------------------------------------------
    def rebuild(self) -> None:
        nl, p = self.nl, self.p
        if self.periodic.any():
            before = p.x.copy()
            nl.wrap(p.x)
            # a rigid body is wrapped as a whole, by its centre of mass: members wrapped one by
            # one would be put back by the next place() and force a rebuild every step
            for b in self.bodies:
                shift = b.com.copy()
                nl.wrap(shift[:, None])
                b.com = shift
                b.place(p)
            self.unwrap += before - p.x  # whole box lengths, for periodic-unwrapped positions
        self.sync_history()
        old = nl.keys
        if self.all_pairs:
            nl.build_all(p.n, self.exclude)
        else:
            nl.build(p.x, p.radius, self.exclude)
        self.shear, self.roll = nl.carry(old, self.shear, self.roll)
        reach = math.inf if self.all_pairs else nl.skin
        for w in self.wall_groups:
            w.build(p.x, p.radius, reach, p.w.shape[0], ~p.frozen, self.scalar)
        r = p.radius
        self.rsum = r[nl.pi] + r[nl.pj]
        self.rsum2 = self.rsum * self.rsum
        self.ri, self.rj = r[nl.pi], r[nl.pj]
        self.reff = self.ri * self.rj / self.rsum
        self.meff = 1.0 / (self.inv_cm[nl.pi] + self.inv_cm[nl.pj])
        if self.mu_table is not None:
            self.mu = self.mu_table[self.kind[nl.pi], self.kind[nl.pj]]
        if isinstance(self.fused, fused2d.Fused2D):
            self.shear = self.fused.build(nl.pi, nl.pj, self.law, self.reff, self.meff,
                                          self.shear, self.wall_groups, r, self.wall_meff)
        elif self.fused is not None:
            self.shear, self.roll = self.fused.build(
                nl.pi, nl.pj, self.law, self.reff, self.meff, self.mu, self.shear, self.roll,
                self.wall_groups, r, self.wall_meff, p.x, self.dt,
                nl.minimum_image if self.periodic.any() else None, self._image_safe)

    def adopt_history(self, old: Simulation) -> None:
        """Take over the contact history (shear, rolling) of `old`, a simulation of this one's
        first old.p.n particles (particles added at the end, e.g. a slider plate created on a
        relaxed bed): its springs keep holding the bed as they did. Then forces anew."""
        n_old, n = old.p.n, self.p.n

        def rekey(keys: np.ndarray) -> np.ndarray:  # a*n_old + b -> a*n + b, order kept
            return keys // n_old * n + keys % n_old

        self.nl.keys, self.shear, self.roll = rekey(old.nl.keys), old.shear, old.roll
        for g, og in zip(self.wall_groups, old.wall_groups, strict=True):
            g.keys, g.shear, g.roll = rekey(og.keys), og.shear, og.roll
        self.unwrap[:, :n_old] = old.unwrap
        self.rebuild()  # carries the re-keyed history onto the new candidates
        # forces at this instant anew (the new particles' gravity and contacts); the history
        # is then put back as old left it: old already added this instant's shear increment
        saved = [(self.shear.copy(), self.roll.copy())] + [
            (g.shear.copy(), g.roll.copy()) for g in self.wall_groups]
        self.compute_forces()
        # in place: the history arrays are views into the fused kernel's buffers
        for (sh, ro), (sh0, ro0) in zip([(self.shear, self.roll)] + [
                (g.shear, g.roll) for g in self.wall_groups], saved, strict=True):
            sh[...] = sh0
            ro[...] = ro0
        if isinstance(self.fused, fused3d.Fused3D):
            self.fused.reload()  # its working copy of the history is stale now

    def unwrapped_x(self, k: int) -> np.ndarray:
        """Component k of the positions with periodic wraps undone."""
        return self.p.x[k] + self.unwrap[k]

    # --- forces -----------------------------------------------------------------------------
    def gravity_at(self, t: float) -> np.ndarray:
        g = self.gravity(t) if callable(self.gravity) else self.gravity
        return np.asarray(g, dtype=float)[: self.p.dim]

    def sync_history(self) -> None:
        """Bring self.shear, self.roll and the wall groups' history up to date (in 3D the
        fused kernel works on its own copy of the near contacts' history between rebuilds;
        run, compute_forces and rebuild call this)."""
        if isinstance(self.fused, fused3d.Fused3D) and self.fused.live:
            self.fused.sync()

    def compute_forces(self) -> None:
        """Forces and torques at the current state (the history updated and synced)."""
        self._forces()
        self.sync_history()

    def _forces(self) -> None:
        p = self.p
        f = p.ext_force + self.gravity_at(self.time)[:, None] * self.mass_g
        t = np.zeros_like(p.w)
        if self.fused is not None and self.fused.live:
            if isinstance(self.fused, fused2d.Fused2D):
                dn, self._wall_overlap = self.fused.forces(
                    self.state, self.dt, f, t,
                    self.nl.minimum_image if self.periodic.any() else None)
            else:
                pi, pj, dn, self._wall_overlap = self.fused.forces(self.state, f, t)
                self._touch = (pi, pj, dn)
                self.f, self.t = f, t
                return
            self._touch = (self.nl.pi, self.nl.pj, dn)
            self.f, self.t = f, t
            return
        self._pair_forces(f, t)
        wo = 0.0
        for w in self.wall_groups:
            wo = max(wo, w.forces(p.x, p.v, p.w, p.radius, self.wall_meff, self.dt, f, t))
        self._wall_overlap = wo
        self.f, self.t = f, t

    def _pair_forces(self, f: np.ndarray, t: np.ndarray) -> None:
        """All candidate pairs at once, touching or not: a pair apart gets dn = 0, hence zero
        stiffness and damping, and its history is reset. In a packed bed most candidates
        touch, and skipping the compression saves a dozen gathers per step."""
        nl, n, d = self.nl, self.p.n, self.p.dim
        if nl.pi.size == 0:
            self._touch = (nl.pi, nl.pj, np.zeros(0))
            return
        if self.scalar and self.mu is None and nl.pi.size <= tiny.MAX_CONTACTS:
            p = self.p
            dn = tiny.pair_forces(self.law, self.dt, nl.pi, nl.pj, p.x, p.v, p.w, p.radius,
                                  self.reff, self.meff, self.shear, self.roll, self._plen, f, t)
            self._touch = (nl.pi, nl.pj, dn)
            return
        si = self.state.take(nl.pi, axis=1)  # one gather for x, v, w of every i
        sj = self.state.take(nl.pj, axis=1)
        sep = si[:d] - sj[:d]
        if self.periodic.any():
            nl.minimum_image(sep)
        r = np.sqrt(dot(sep, sep))
        dn = self.rsum - r
        touch = dn > 0.0
        np.maximum(dn, 0.0, out=dn)
        en = sep / r
        cri = self.ri - 0.5 * dn
        crj = self.rj - 0.5 * dn
        arm_spin = cri * si[2 * d:] + crj * sj[2 * d:]
        rolling = self.law.rolling_friction > 0.0
        res = contact_forces(self.law, self.dt, dn, en, si[d:2 * d] - sj[d:2 * d], arm_spin,
                             self.reff, self.meff, self.shear,
                             si[2 * d:] - sj[2 * d:] if rolling else None,
                             self.roll if rolling else None, touch, self.mu)
        self.shear *= touch  # pairs apart lose their history
        if rolling:
            self.roll *= touch
        pi, pj = nl.pi, nl.pj
        for c in range(d):
            fc = res.force[c]
            f[c] += np.bincount(pi, fc, n) - np.bincount(pj, fc, n)
        ti = -cri * res.arm_torque
        tj = -crj * res.arm_torque
        if res.roll_torque is not None:
            ti -= res.roll_torque
            tj += res.roll_torque
        for c in range(t.shape[0]):
            t[c] += np.bincount(pi, ti[c], n) + np.bincount(pj, tj[c], n)
        self._touch = (pi, pj, dn)

    def n_contacts(self) -> int:
        """Touching particle pairs at the last force evaluation."""
        return int(np.count_nonzero(self._touch[2]))

    # --- time loop --------------------------------------------------------------------------
    def step(self) -> None:
        """One step (the history synced: see sync_history)."""
        self._step()
        self.sync_history()

    def _step(self) -> None:
        p = self.p
        integrate.first_half(p, self.f, self.t, self.inv_m, self.inv_i, self.bodies, self.dt)
        if not self.all_pairs and self.nl.needs_rebuild(p.x):
            if not np.isfinite(p.x).all():
                raise FloatingPointError("non-finite particle positions")
            self.rebuild()
        self.time += self.dt
        self.nstep += 1
        self._forces()
        integrate.second_half(p, self.f, self.t, self.inv_m, self.inv_i, self.bodies, self.dt)

    def check(self) -> str:
        """'' when the state is sane, else the reason words for GRANBENCH_STATUS unstable."""
        p = self.p
        if not (np.isfinite(p.x).all() and np.isfinite(p.v).all() and np.isfinite(p.w).all()):
            return f"non-finite state at step {self.nstep}"
        ke = p.kinetic_energy()
        if ke > self.ke_max:
            return (f"kinetic energy {ke:.4g} J above ke_max {self.ke_max:.4g} J at step "
                    f"{self.nstep}")
        bounded = ~self.periodic
        out = ((p.x < self.box_lo[:, None]) | (p.x > self.box_hi[:, None]))[bounded].any(axis=0)
        if out.any():
            return f"{int(out.sum())} particles left the box at step {self.nstep}"
        i, j, dn = self._touch
        ratio = float((dn / np.minimum(p.radius[i], p.radius[j])).max(initial=0.0))
        ratio = max(ratio, self._wall_overlap / float(p.radius.min()))
        if ratio > self.max_overlap:
            return (f"overlap {ratio:.3g} radii above the bound {self.max_overlap:g} at step "
                    f"{self.nstep}")
        return ""

    def record(self) -> None:
        p = self.p
        self.frames.append({"step": self.nstep, "time": self.time, "x": p.x.copy(),
                            "v": p.v.copy(), "w": p.w.copy(), "f": self.f.copy()})

    def run(self, steps: int, dump_every: int = 0, check_every: int = 100) -> Outcome:
        """Advance `steps` steps; frames every dump_every (0 = none) incl. the first and last."""
        if dump_every and self.nstep == 0 and not self.frames:
            self.record()
        check_every = max(1, int(check_every))
        try:
            return self._run(steps, dump_every, check_every)
        finally:
            self.sync_history()

    def _run(self, steps: int, dump_every: int, check_every: int) -> Outcome:
        with np.errstate(all="ignore"):
            for s in range(1, steps + 1):
                try:
                    self._step()
                except FloatingPointError as exc:
                    return Outcome("unstable", f"{exc} at step {self.nstep}", s)
                last = s == steps
                if dump_every and (self.nstep % dump_every == 0 or last):
                    self.record()
                if self.nstep % check_every == 0 or last:
                    reason = self.check()
                    if reason:
                        if dump_every:
                            self.record()
                        return Outcome("unstable", reason, s)
        return Outcome("ok", "", steps)

    def total_energy(self) -> float:
        """Kinetic + elastic normal energy (Hertz 2/5 kn dn^2 = 8/15 E* sqrt(R*) dn^2.5,
        Hooke kn dn^2 / 2) of the particle-particle contacts; for conservation checks."""
        i, j, dn = self._touch
        if self.law.model == "hertz":
            reff = self.p.radius[i] * self.p.radius[j] / (self.p.radius[i] + self.p.radius[j])
            u = 8.0 / 15.0 * self.law.e_star * np.sqrt(reff) * dn**2.5
        else:
            u = 0.5 * self.law.kn * dn**2
        return self.p.kinetic_energy() + float(u.sum())
