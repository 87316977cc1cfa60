"""2D contacts (disks) in one batch: every candidate pair and every candidate wall contact
go through a single pass of the contact law of granbench.reference.contacts (same formulas,
same LIGGGHTS forms), with one scatter-add for all forces and torques.

Why a separate path: in a packed 2D bed the step is dominated by numpy's per-call cost, by
the number of whole-array passes and by temporaries, not by arithmetic. Compared with
contacts.contact_forces + walls.forces this
  * treats a wall contact as a pair whose j side is a zero state (v_j = w_j = 0) and whose
    distance and normal come from the plane, so walls cost a few calls, not ~60 per step;
  * precomputes per-contact constants at each rebuild: Hertz kn = 4/3 E* sqrt(R* dn) is
    An sqrt(dn) with An = 4/3 E* sqrt(R*), and gamma_n = c sqrt(2E*) sqrt(sqrt(R* dn) m*) is
    Bn dn^(1/4) (same for kt, gamma_t), so the law's constants may differ per contact (walls
    of another material) at no extra cost;
  * does the tangential part on scalars along tau = (-en1, en0) (in 2D every tangential
    vector is a multiple of tau; see forces), with the negated arms dn/2 - r;
  * writes every intermediate into a workspace allocated at rebuild (see _workspace);
  * scatters forces and torques of both sides with two np.add.at calls into zeroed bins.
Only the rounding of the last bits differs from the generic path (tests compare them).
All candidates are evaluated, touching or not: a pair apart has dn = 0, hence zero stiffness
and damping, and its history is reset (compressing to touching pairs costs more gathers than
it saves when most candidates touch, as in a bed).

Used for d = 2 when the pair law and all wall laws share the model and have no rolling
friction; everything else takes the generic path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from granbench.reference.contacts import SQRT_5_6, ContactLaw
from granbench.reference.walls import WallGroup

TINY = 1e-300
SPARSE_SLIP = 16  # dense Coulomb scaling once more than 1/16 of the contacts slide


def applies(dim: int, pair_law: ContactLaw, wall_laws: Sequence[ContactLaw]) -> bool:
    laws = [pair_law, *wall_laws]
    return dim == 2 and all(w.model == pair_law.model and w.rolling_friction == 0.0
                            and w.tangential == "total" for w in laws)


def _constants(law: ContactLaw, reff: np.ndarray, meff: np.ndarray
               ) -> tuple[np.ndarray, ...]:
    """(An, -At, Bn, Bt, mu) per contact: kn = An s, kt = At s, gamma = B q, where
    s = sqrt(dn), q = sqrt(s) for Hertz; s = q = 1 (touching) or 0 for Hooke."""
    m = reff.size
    if law.model == "hertz":
        sr = np.sqrt(reff)
        c = 2.0 * SQRT_5_6 * law.damping
        sm = np.sqrt(sr * meff)
        return ((4.0 / 3.0 * law.e_star) * sr, (-8.0 * law.g_star) * sr,
                (c * math.sqrt(2.0 * law.e_star)) * sm, (c * math.sqrt(8.0 * law.g_star)) * sm,
                np.full(m, law.friction))
    g = (2.0 * law.damping * math.sqrt(law.kn)) * np.sqrt(meff)
    kt = law.kn * law.kt_ratio if law.kt_ratio != 1.0 else law.kn
    return (np.full(m, law.kn), np.full(m, -kt), g, g, np.full(m, law.friction))


class Fused2D:
    """Per-contact constants and the history of all contacts: rows [0, M) are the
    candidate pairs (the neighbour list's order), rows [M, M + Mw) the wall candidates
    (group by group). The simulation's and the groups' shear arrays are views of one
    buffer here, so the history transfer at rebuilds stays theirs."""

    live = True  # always used once built (the 3D kernel may step aside: fused3d)

    def __init__(self, model: str):
        self.hertz = model == "hertz"
        self.m = self.mt = 0

    def build(self, pi: np.ndarray, pj: np.ndarray, pair_law: ContactLaw,
              pair_reff: np.ndarray, pair_meff: np.ndarray, pair_shear: np.ndarray,
              groups: Sequence[WallGroup], radius: np.ndarray, wall_meff: np.ndarray
              ) -> np.ndarray:
        """Set up after a rebuild; returns the pairs' shear as a view into the buffer
        (the groups' shear are re-pointed likewise)."""
        n = radius.size
        m = pi.size
        cand = [g.cand for g in groups]
        ic = np.concatenate([pi, *cand]).astype(np.int64)
        mt = ic.size
        mw = mt - m
        self.m, self.mt, self.n = m, mt, n
        self.i = ic
        self.j = np.concatenate([pj, np.zeros(mw, np.int64)])  # wall rows: zeroed after
        js = np.concatenate([pj, np.full(mw, n, np.int64)])  # wall j side -> a dump bin
        n1 = n + 1
        self.idx_plus = np.concatenate([ic, ic + n1, ic + 2 * n1, js + 2 * n1])
        self.idx_minus = np.concatenate([js, js + n1])
        self.ri = radius[ic]
        self.rj = np.concatenate([radius[pj], np.zeros(mw)])
        self.rsum = self.ri + self.rj  # a wall contact: dn = r_i - distance
        parts = [_constants(pair_law, pair_reff, pair_meff)]
        for g, c in zip(groups, cand, strict=True):
            parts.append(_constants(g.law, radius[c], wall_meff[c]))
        self.an, self.atn, self.bn, self.bt, self.mu = (
            np.concatenate([p[k] for p in parts]) for k in range(5))
        self.wn = np.concatenate([g.en for g in groups], axis=1) if groups else np.zeros((2, 0))
        self.woff = np.concatenate([g.off for g in groups]) if groups else np.zeros(0)
        self.shear = np.concatenate([pair_shear, *(g.shear for g in groups)], axis=1)
        at = m
        for g in groups:
            k = g.cand.size
            g.shear = self.shear[:, at:at + k]
            at += k
        self._workspace(mt, mw)
        return self.shear[:, :m]

    def _workspace(self, mt: int, mw: int) -> None:
        """Scratch rows reused every step: fresh temporaries of this size come from mmap or
        the heap top, and glibc hands them back each step, so every step page-faults them
        in again (measured: ~500 faults and a third of the CPU time in the kernel)."""
        self.ws = np.empty((41, mt))
        ws = self.ws
        self.si, self.sj, self.d, self.en, self.w = ws[0:5], ws[5:10], ws[10:14], ws[14:16], \
            ws[16:20]
        (self.r, self.dn, self.h, self.ncri, self.ncrj, self.nas, self.s, self.q, self.kn,
         self.nkt, self.gn, self.gt, self.vn, self.fn, self.t1, self.fm, self.fmax,
         self.ratio, self.vts, self.xi, self.fts) = ws[20:41]
        self.touch = np.empty(mt, bool)
        self.slipmask = np.empty(mt, bool)
        self.dist = np.empty((2, mw))
        self.acc = np.empty(5 * (self.n + 1))  # bins of the scatter: 3 rows plus, 2 minus

    def forces(self, state: np.ndarray, dt: float, f: np.ndarray, t: np.ndarray,
               minimum_image=None) -> tuple[np.ndarray, float]:
        """Add all contact forces and torques into f (2, N), t (1, N). Returns the pairs'
        overlaps dn (M,) (0 apart; valid until the next call) and the largest wall overlap.
        Every operation writes into the workspace (out=): see _workspace."""
        m, n, mul, t1 = self.m, self.n, np.multiply, self.t1
        if self.mt == 0:
            return np.zeros(0), 0.0
        si, sj, d = self.si, self.sj, self.d
        # one gather per side for x0 x1 v0 v1 w; a mode other than "raise" lets take write
        # straight into `out` ("raise" buffers it), and "wrap" costs no per-element clipping
        # (the indices are valid anyway)
        state.take(self.i, axis=1, out=si, mode="wrap")
        state.take(self.j, axis=1, out=sj, mode="wrap")
        sj[:, m:] = 0.0  # a wall is a resting body
        np.subtract(si[:4], sj[:4], out=d)  # w_i - w_j unused: no rolling
        sep, vr = d[:2], d[2:4]
        if minimum_image is not None:
            minimum_image(sep)
        r, en = self.r, self.en
        mul(sep[0], sep[0], out=r)
        mul(sep[1], sep[1], out=t1)
        r += t1
        np.sqrt(r, out=r)
        np.divide(sep, r, out=en)
        if self.mt > m:  # walls: distance and normal from the plane
            wn, xw, dist = self.wn, si[:2, m:], self.dist
            mul(wn[0], xw[0], out=dist[0])
            mul(wn[1], xw[1], out=dist[1])
            dist[0] += dist[1]
            np.subtract(dist[0], self.woff, out=r[m:])
            en[:, m:] = wn
        dn, touch = self.dn, self.touch
        np.subtract(self.rsum, r, out=dn)
        np.greater(dn, 0.0, out=touch)
        np.maximum(dn, 0.0, out=dn)
        h, ncri, ncrj, nas = self.h, self.ncri, self.ncrj, self.nas
        mul(dn, 0.5, out=h)
        np.subtract(h, self.ri, out=ncri)  # -cri, cri = r_i - dn/2 (LIGGGHTS' contact arm)
        np.subtract(h, self.rj, out=ncrj)
        mul(ncri, si[4], out=nas)
        mul(ncrj, sj[4], out=t1)
        nas += t1  # -(cri w_i + crj w_j)
        s, q = self.s, self.q
        if self.hertz:
            np.sqrt(dn, out=s)
            np.sqrt(s, out=q)
        else:
            s[:] = touch
            q = s
        kn, nkt, gn, gt = self.kn, self.nkt, self.gn, self.gt
        mul(self.an, s, out=kn)
        mul(self.atn, s, out=nkt)
        mul(self.bn, q, out=gn)
        mul(self.bt, q, out=gt)
        vn, fn = self.vn, self.fn
        mul(vr[0], en[0], out=vn)
        mul(vr[1], en[1], out=t1)
        vn += t1
        mul(kn, dn, out=fn)
        mul(gn, vn, out=t1)
        fn -= t1
        np.maximum(fn, 0.0, out=fn)  # no tension
        # Tangential, along tau = (-en1, en0): in 2D vr - vn en = (vr.tau) tau and
        # en x (cri w_i + crj w_j) = -(cri w_i + crj w_j) tau, so vtr = vts tau; the shear
        # after its projection is xi tau, Ft = fts tau and en x Ft = fts: scalars, not
        # vectors (the history is kept as the vector xi tau: the normal turns)
        vts, xi, fts, shear = self.vts, self.xi, self.fts, self.shear
        mul(vr[1], en[0], out=vts)
        mul(vr[0], en[1], out=t1)
        vts -= t1
        vts += nas
        mul(shear[1], en[0], out=xi)  # shear.tau + vts dt: the projected spring
        mul(shear[0], en[1], out=t1)
        xi -= t1
        mul(vts, dt, out=t1)
        xi += t1
        fm, fmax = self.fm, self.fmax
        mul(nkt, xi, out=fts)  # Ft = -kt shear
        np.abs(fts, out=fm)
        mul(self.mu, fn, out=fmax)
        slipmask = self.slipmask
        np.greater(fm, fmax, out=slipmask)
        nslip = np.count_nonzero(slipmask)
        # Coulomb: Ft scaled to mu Fn, no dashpot, shear = -Ft/kt. A few sliding contacts:
        # fancy indexing; many (a bed still moving: 10-30 %): dense, cheaper than gathers
        if nslip * SPARSE_SLIP > self.mt:
            # ratio = mu Fn / max(|Ft|, mu Fn): mu Fn/|Ft| where sliding, exactly 1 where
            # not; 0 where both are 0 (apart, or no spring), which changes no product there.
            # Cheaper than np.divide(..., where=) and np.copyto(..., where=)
            ratio = self.ratio
            np.maximum(fm, fmax, out=ratio)
            np.maximum(ratio, TINY, out=ratio)
            np.divide(fmax, ratio, out=ratio)
            fts *= ratio
            xi *= ratio
            np.logical_not(slipmask, out=slipmask)
            gt *= slipmask
        elif nslip:
            slip = np.flatnonzero(slipmask)
            ratio = fmax[slip] / fm[slip]
            fts[slip] *= ratio
            xi[slip] *= ratio
            gt[slip] = 0.0
        mul(gt, vts, out=t1)
        fts -= t1
        xi *= touch  # contacts apart lose their history
        mul(xi, en[1], out=shear[0])
        np.negative(shear[0], out=shear[0])
        mul(xi, en[0], out=shear[1])
        w = self.w  # rows F0, F1 (+ on i, - on j), torque i, torque j
        mul(fn, en[0], out=w[0])  # F = fn en + fts tau
        mul(fts, en[1], out=t1)
        w[0] -= t1
        mul(fn, en[1], out=w[1])
        mul(fts, en[0], out=t1)
        w[1] += t1
        mul(ncri, fts, out=w[2])
        mul(ncrj, fts, out=w[3])
        # two scatters, + and - sides: cheaper than negating F into more weight rows. Weights
        # summed in row order into zeroed bins, as np.bincount does (the same sums to the
        # bit), with fewer passes over the indices
        acc, n3 = self.acc, 3 * (n + 1)
        acc.fill(0.0)
        np.add.at(acc[:n3], self.idx_plus, w.reshape(-1))
        np.add.at(acc[n3:], self.idx_minus, w[:2].reshape(-1))
        plus, minus = acc[:n3].reshape(3, n + 1), acc[n3:].reshape(2, n + 1)
        f += plus[:2, :n]
        f -= minus[:, :n]
        t += plus[2:, :n]
        return dn[:m], float(dn[m:].max(initial=0.0))
