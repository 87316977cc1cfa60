"""Theoretical critical time steps of explicit DEM integration.

Every engine here integrates with the Stoermer-Verlet / leapfrog scheme (LIGGGHTS velocity
Verlet, YADE leapfrog, the reference velocity Verlet), whose damping force uses the velocity
half a step behind. For one mode x'' = -w^2 x - 2 z w x' the recurrence is stable while
w dt < 2 (sqrt(1 + z^2) - z) (O'Sullivan & Bray 2004; z = 0: the textbook 2/w).

Three levels of theory, from crude to exact:
- `pair_step`: one isolated linear contact, dt_c = 2 sqrt(m*/k) with the damping correction
  (m* of the lightest pair, k its stiffness; Hertz: the tangent stiffness 2 E* sqrt(R* delta)
  at the largest overlap, i.e. that of an impact at the largest expected speed);
- `rayleigh_step`: the usual DEM recipe (granbench.contact.rayleigh_time_step), a wave-speed
  argument that does not know the overlaps;
- `network_step`: the linearised contact network of an actual packing (frictionless: normal
  springs only, tangent stiffness at the measured overlaps, frozen grains immobile); w_max is
  the largest eigenvalue of M^-1/2 K M^-1/2 and the damping ratio of each top mode its
  Rayleigh quotient. This is what a packed box under the sweep must reproduce.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from granbench import contact

SQRT_5_6 = math.sqrt(5.0 / 6.0)


def damped_factor(zeta: float) -> float:
    """w dt_c for a mode of damping ratio zeta: 2 (sqrt(1 + zeta^2) - zeta)."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


def zeta_of(model: str, beta: float) -> float:
    """Damping ratio relative to the tangent stiffness: LIGGGHTS' Hertz dashpot is
    2 sqrt(5/6) beta sqrt(Sn m*) with Sn the tangent stiffness; hooke 2 beta sqrt(kn m*)."""
    return SQRT_5_6 * beta if model == "hertz" else beta


@dataclass(frozen=True)
class Material:
    """What the linearisation needs from an engine-contract context."""

    model: str
    young: float
    poisson: float
    wall_young: float
    wall_poisson: float
    density: float
    beta: float
    hooke_kn: float
    hooke_kn_wall: float

    @classmethod
    def of(cls, ctx: dict) -> Material:
        return cls(ctx["model"], float(ctx["young"]), float(ctx["poisson"]),
                   float(ctx["wall_young"]), float(ctx["wall_poisson"]), float(ctx["density"]),
                   float(ctx["damping_ratio"]), float(ctx["hooke_kn"]),
                   float(ctx["hooke_kn_wall"]))

    def stiffness(self, r_eff: np.ndarray, overlap: np.ndarray, wall: bool) -> np.ndarray:
        """Tangent normal stiffness dF/d(delta) [N/m] of each contact."""
        if self.model == "hooke":
            return np.full_like(overlap, self.hooke_kn_wall if wall else self.hooke_kn)
        e_eff = (contact.effective_modulus(self.young, self.poisson, self.wall_young,
                                           self.wall_poisson) if wall
                 else contact.effective_modulus(self.young, self.poisson))
        return 2.0 * e_eff * np.sqrt(r_eff * np.clip(overlap, 0.0, None))


def pair_step(m_eff: float, k: float, zeta: float = 0.0) -> float:
    """dt_c [s] of one linear contact: (2 / w)(sqrt(1+z^2) - z), w = sqrt(k / m*)."""
    return damped_factor(zeta) / math.sqrt(k / m_eff)


def hertz_tangent_at_impact(r_eff: float, m_eff: float, e_eff: float, v: float) -> float:
    """Tangent stiffness 2 E* sqrt(R* delta_max) at the deepest point of an impact at v."""
    delta = contact.hertz_impact(r_eff, m_eff, e_eff, v)["delta_max"]
    return 2.0 * e_eff * math.sqrt(r_eff * delta)


def hertz_pair_step(radius: float, density: float, young: float, poisson: float, v: float,
                    beta: float = 0.0) -> float:
    """dt_c of the lightest grain pair of radius `radius` meeting at relative speed v."""
    m_eff = contact.sphere_mass(radius, density) / 2
    k = hertz_tangent_at_impact(radius / 2, m_eff, contact.effective_modulus(young, poisson), v)
    return pair_step(m_eff, k, zeta_of("hertz", beta))


def linear_pair_step(radius: float, density: float, kn: float, beta: float) -> float:
    return pair_step(contact.sphere_mass(radius, density) / 2, kn, beta)


@dataclass(frozen=True)
class Contacts:
    """Normal-spring network: pairs (i, j, unit normal, R*, overlap) and wall contacts."""

    i: np.ndarray
    j: np.ndarray
    normal: np.ndarray  # (M, 3), from i to j
    r_eff: np.ndarray
    overlap: np.ndarray
    wall_i: np.ndarray  # grains touching the z = 0 base
    wall_overlap: np.ndarray


def find_contacts(grains: pd.DataFrame, period: tuple[float | None, float | None] = (None, None),
                  wall: bool = True, touch: float = 0.0) -> Contacts:
    """Contacts of a grains table (x y z radius): overlap > -touch * (r_i + r_j); minimum image
    along x and y when the period is given; the base plane z = 0 when `wall`."""
    xyz = grains[["x", "y", "z"]].to_numpy(float)
    r = grains["radius"].to_numpy(float)
    d = xyz[None, :, :] - xyz[:, None, :]
    for axis, length in enumerate(period):
        if length:
            d[:, :, axis] -= length * np.round(d[:, :, axis] / length)
    dist = np.sqrt((d**2).sum(axis=-1))
    rsum = r[:, None] + r[None, :]
    ov = rsum - dist
    iu, ju = np.triu_indices(len(r), 1)
    keep = ov[iu, ju] > -touch * rsum[iu, ju]
    i, j = iu[keep], ju[keep]
    normal = d[i, j] / dist[i, j, None]
    r_eff = r[i] * r[j] / (r[i] + r[j])
    if wall:
        wov = r - xyz[:, 2]
        wi = np.nonzero(wov > -touch * r)[0]
    else:
        wi = np.zeros(0, dtype=int)
        wov = np.zeros(len(r))
    return Contacts(i, j, normal, r_eff, np.clip(ov[i, j], 0.0, None), wi,
                    np.clip(wov[wi], 0.0, None))


@dataclass(frozen=True)
class NetworkStep:
    dt_c: float  # damped critical step [s]
    dt_c_undamped: float  # 2 / w_max
    omega_max: float
    zeta_top: float  # damping ratio of the mode that sets dt_c
    n_contacts: int


def network_step(grains: pd.DataFrame, mat: Material, frozen: np.ndarray | None = None,
                 period: tuple[float | None, float | None] = (None, None),
                 top_modes: int = 12) -> NetworkStep:
    """Critical step of the linearised frictionless network of `grains` (see module doc)."""
    n = len(grains)
    c = find_contacts(grains, period)
    radius = grains["radius"].to_numpy(float)
    mass = contact.sphere_mass(radius, mat.density)
    zeta = zeta_of(mat.model, mat.beta)
    stiff = np.zeros((3 * n, 3 * n))
    damp = np.zeros((3 * n, 3 * n))
    k_pair = mat.stiffness(c.r_eff, c.overlap, wall=False)
    m_pair = mass[c.i] * mass[c.j] / (mass[c.i] + mass[c.j])
    c_pair = 2 * zeta * np.sqrt(k_pair * m_pair)
    for a, b, nrm, k, cc in zip(c.i, c.j, c.normal, k_pair, c_pair, strict=True):
        block = np.outer(nrm, nrm)
        for mat_, v in ((stiff, k), (damp, cc)):
            sa, sb = slice(3 * a, 3 * a + 3), slice(3 * b, 3 * b + 3)
            mat_[sa, sa] += v * block
            mat_[sb, sb] += v * block
            mat_[sa, sb] -= v * block
            mat_[sb, sa] -= v * block
    k_wall = mat.stiffness(radius[c.wall_i], c.wall_overlap, wall=True)
    for a, k in zip(c.wall_i, k_wall, strict=True):
        stiff[3 * a + 2, 3 * a + 2] += k
        damp[3 * a + 2, 3 * a + 2] += 2 * zeta * math.sqrt(k * mass[a])
    free = np.ones(n, bool) if frozen is None else ~np.asarray(frozen, bool)
    dof = np.repeat(free, 3)
    inv_sqrt_m = 1.0 / np.sqrt(np.repeat(mass, 3))[dof]
    dyn = stiff[np.ix_(dof, dof)] * inv_sqrt_m[:, None] * inv_sqrt_m[None, :]
    cdyn = damp[np.ix_(dof, dof)] * inv_sqrt_m[:, None] * inv_sqrt_m[None, :]
    w2, vec = np.linalg.eigh(dyn)
    best = (math.inf, 0.0, 0.0)
    for k in range(1, min(top_modes, len(w2)) + 1):
        if w2[-k] <= 0:
            break
        w = math.sqrt(w2[-k])
        phi = vec[:, -k]
        z = float(phi @ cdyn @ phi) / (2.0 * w)
        dt = damped_factor(z) / w
        if dt < best[0]:
            best = (dt, w, z)
    w_max = math.sqrt(max(w2[-1], 0.0)) if len(w2) else 0.0
    return NetworkStep(best[0], 2.0 / w_max if w_max > 0 else math.inf, w_max, best[2],
                       len(c.i) + len(c.wall_i))


def overlap_stats(grains: pd.DataFrame, period: tuple[float | None, float | None] = (None, None)
                  ) -> dict[str, float]:
    """Mean and max overlap over loaded contacts (pairs and base wall), / mean diameter."""
    c = find_contacts(grains, period)
    ov = np.concatenate([c.overlap, c.wall_overlap])
    ov = ov[ov > 0]
    d = 2.0 * float(grains["radius"].mean())
    if ov.size == 0:
        return {"mean_overlap_d": 0.0, "max_overlap_d": 0.0}
    return {"mean_overlap_d": float(ov.mean()) / d, "max_overlap_d": float(ov.max()) / d}
