"""Scalar contact path for systems of a few particles (3D): the verification cases.

A numpy call on a 1-element array costs about a microsecond, so the vectorised law
(contacts.contact_forces, ~60 calls) dominates a one-sphere step. Here the same formulas run
on Python floats, one contact at a time. The law is written twice on purpose; the tests
(tests/test_reference_system.py) hold the two to 1e-12 on random contacts, so the module doc
of granbench.reference.contacts is the one statement of the law.
"""

from __future__ import annotations

import math

import numpy as np

from granbench.reference.contacts import SQRT_5_6, ContactLaw

MAX_CONTACTS = 4  # candidate pairs / wall candidates up to which the scalar path is used

Vec = tuple[float, float, float]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def contact_one(law: ContactLaw, dt: float, dn: float, en: Vec, vr: Vec, arm_spin: Vec,
                reff: float, meff: float, shear: list[float], roll_spin: Vec | None,
                roll: list[float] | None) -> tuple[Vec, Vec, Vec | None]:
    """One touching contact (dn > 0): (force on i, en x Ft, rolling torque Mr or None).
    Updates `shear` and `roll` (lists of 3) in place. Arguments as contacts.contact_forces."""
    if law.model == "hertz":
        sqrtval = math.sqrt(reff * dn)
        kt = (8.0 * law.g_star) * sqrtval
        kn = (4.0 / 3.0 * law.e_star) * sqrtval
        c = 2.0 * SQRT_5_6 * law.damping
        if c == 0.0:
            gn = gt = 0.0
        else:
            sm = math.sqrt(sqrtval * meff)
            gn = (c * math.sqrt(2.0 * law.e_star)) * sm
            gt = (c * math.sqrt(8.0 * law.g_star)) * sm
    else:
        kn = law.kn
        kt = kn * law.kt_ratio if law.kt_ratio != 1.0 else kn
        gn = gt = (2.0 * law.damping * math.sqrt(law.kn)) * math.sqrt(meff)
    ex, ey, ez = en
    vn = vr[0] * ex + vr[1] * ey + vr[2] * ez
    fn = max(kn * dn - gn * vn, 0.0)  # no tension
    sx, sy, sz = _cross(en, arm_spin)
    vt = (vr[0] - vn * ex + sx, vr[1] - vn * ey + sy, vr[2] - vn * ez + sz)
    # the history: a displacement [m] (total), or the elastic force [N] (incremental)
    step = dt if law.tangential == "total" else -kt * dt
    h0, h1, h2 = shear[0] + vt[0] * step, shear[1] + vt[1] * step, shear[2] + vt[2] * step
    hn = h0 * ex + h1 * ey + h2 * ez
    h0, h1, h2 = h0 - hn * ex, h1 - hn * ey, h2 - hn * ez
    ft = (-kt * h0, -kt * h1, -kt * h2) if law.tangential == "total" else (h0, h1, h2)
    ft_mag = math.sqrt(ft[0] ** 2 + ft[1] ** 2 + ft[2] ** 2)
    ft_max = law.friction * fn
    if ft_mag > ft_max:
        ratio = ft_max / ft_mag
        ft = (ft[0] * ratio, ft[1] * ratio, ft[2] * ratio)
        h0, h1, h2 = h0 * ratio, h1 * ratio, h2 * ratio
    else:
        ft = (ft[0] - gt * vt[0], ft[1] - gt * vt[1], ft[2] - gt * vt[2])
    shear[0], shear[1], shear[2] = h0, h1, h2
    force = (fn * ex + ft[0], fn * ey + ft[1], fn * ez + ft[2])
    arm = _cross(en, ft)
    mr = None
    if law.rolling_friction > 0.0 and roll is not None and roll_spin is not None:
        wn = roll_spin[0] * ex + roll_spin[1] * ey + roll_spin[2] * ez
        k = kt * reff * reff * dt
        r0 = roll[0] + k * (roll_spin[0] - wn * ex)
        r1 = roll[1] + k * (roll_spin[1] - wn * ey)
        r2 = roll[2] + k * (roll_spin[2] - wn * ez)
        mag = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        cap = law.rolling_friction * reff * fn
        if mag > cap:
            s = cap / mag
            r0, r1, r2 = r0 * s, r1 * s, r2 * s
        roll[0], roll[1], roll[2] = r0, r1, r2
        mr = (r0, r1, r2)
    return force, arm, mr


def wall_forces(law: ContactLaw, cand: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                shear: np.ndarray, roll: np.ndarray, x: np.ndarray, v: np.ndarray,
                w: np.ndarray, radius: np.ndarray, meff: np.ndarray, dt: float,
                f: np.ndarray, t: np.ndarray) -> float:
    """walls.WallGroup.forces for a few candidates; returns the largest overlap."""
    rolling = law.rolling_friction > 0.0
    worst = 0.0
    for k, i in enumerate(cand.tolist()):
        en = tuple(normals[:, k].tolist())
        xi = x[:, i].tolist()
        r = float(radius[i])
        dn = r - (en[0] * xi[0] + en[1] * xi[1] + en[2] * xi[2] - float(offsets[k]))
        if dn <= 0.0:
            shear[:, k] = 0.0
            if rolling:
                roll[:, k] = 0.0
            continue
        worst = max(worst, dn)
        cri = r - 0.5 * dn
        wi = tuple(w[:, i].tolist())
        sh = shear[:, k].tolist()
        rl = roll[:, k].tolist() if rolling else None
        force, arm, mr = contact_one(law, dt, dn, en, tuple(v[:, i].tolist()),
                                     (cri * wi[0], cri * wi[1], cri * wi[2]), r,
                                     float(meff[i]), sh, wi, rl)
        shear[:, k] = sh
        f[:, i] += force
        tq = [-cri * a for a in arm]
        if mr is not None:
            roll[:, k] = rl
            tq = [tq[c] - mr[c] for c in range(3)]
        t[:, i] += tq
    return worst


def pair_forces(law: ContactLaw, dt: float, pi: np.ndarray, pj: np.ndarray,
                x: np.ndarray, v: np.ndarray, w: np.ndarray, radius: np.ndarray,
                reff: np.ndarray, meff: np.ndarray, shear: np.ndarray, roll: np.ndarray,
                periodic_length: list[float | None], f: np.ndarray, t: np.ndarray
                ) -> np.ndarray:
    """Simulation._pair_forces for a few candidate pairs; returns dn (0 where apart).
    periodic_length[k] is the cell length on periodic axes, None elsewhere."""
    rolling = law.rolling_friction > 0.0
    dn_out = np.zeros(pi.size)
    for k, (i, j) in enumerate(zip(pi.tolist(), pj.tolist(), strict=True)):
        sep = [a - b for a, b in zip(x[:, i].tolist(), x[:, j].tolist(), strict=True)]
        for c, length in enumerate(periodic_length):
            if length is not None:
                sep[c] -= length * round(sep[c] / length)
        dist = math.sqrt(sep[0] ** 2 + sep[1] ** 2 + sep[2] ** 2)
        ri, rj = float(radius[i]), float(radius[j])
        dn = ri + rj - dist
        if dn <= 0.0:
            shear[:, k] = 0.0
            if rolling:
                roll[:, k] = 0.0
            continue
        dn_out[k] = dn
        en = (sep[0] / dist, sep[1] / dist, sep[2] / dist)
        cri, crj = ri - 0.5 * dn, rj - 0.5 * dn
        wi, wj = w[:, i].tolist(), w[:, j].tolist()
        vr = tuple(a - b for a, b in zip(v[:, i].tolist(), v[:, j].tolist(), strict=True))
        arm_spin = tuple(cri * a + crj * b for a, b in zip(wi, wj, strict=True))
        sh = shear[:, k].tolist()
        rl = roll[:, k].tolist() if rolling else None
        spin = tuple(a - b for a, b in zip(wi, wj, strict=True)) if rolling else None
        force, arm, mr = contact_one(law, dt, dn, en, vr, arm_spin, float(reff[k]),
                                     float(meff[k]), sh, spin, rl)
        shear[:, k] = sh
        f[:, i] += force
        f[:, j] -= force
        ti = [-cri * a for a in arm]
        tj = [-crj * a for a in arm]
        if mr is not None:
            roll[:, k] = rl
            ti = [ti[c] - mr[c] for c in range(3)]
            tj = [tj[c] + mr[c] for c in range(3)]
        t[:, i] += ti
        t[:, j] += tj
    return dn_out
