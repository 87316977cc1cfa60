"""3D contacts (spheres) in one batch: every candidate pair and every candidate wall contact
go through a single pass of the contact law of granbench.reference.contacts (same formulas,
same LIGGGHTS forms, rolling epsd2 included), with one scatter-add per side.

The 3D counterpart of granbench.reference.fused2d and for the same reason: in a packed bed
the step costs numpy calls, whole-array passes and temporaries, not arithmetic. As there,
walls are pairs whose j side is a zero state, the per-contact constants (kn = An sqrt(dn),
gamma = B dn^(1/4), mu, the rolling stiffness and cap) are set at each rebuild, every
intermediate lives in a workspace allocated at rebuild, and forces and torques of both sides
go out in two scatter-adds (np.add.at into zeroed bins). Specific to 3D:
  * cross products as two multiplications of (3, M) blocks: a vector is stored with its
    first two rows repeated, (a0 a1 a2 a0 a1), so (a1 a2 a0) and (a2 a0 a1) are views and
    a x b = A[1:4] B[2:5] - A[2:5] B[1:4], three calls instead of nine;
  * periodic images: positions are wrapped only at rebuilds and no candidate moves more
    than the skin before the next one, so a pair's image shift is constant in between; it
    is found at the rebuild (the neighbour list's minimum image) and added each step, not
    rounded again (when the box is too small for that to be safe: the minimum image each
    step, as the generic path);
  * a near list inside the candidate list: only candidates closer than `margin` (gap, not
    centre distance) at its last selection are evaluated, and the selection is redone once
    some particle has moved margin/2 since (so no other candidate can have come into
    contact). In a bed a third of the candidates are apart; their forces are exactly 0 and
    their history stays 0, so the results are those of evaluating every candidate;
  * dot products as a multiplication of (3, M) blocks and two additions.
Only the rounding of the last bits differs from the generic path (tests/test_reference_
fused3d.py compares them). Near candidates are evaluated touching or not (see fused2d).

Used for d = 3 when the pair law and all wall laws share the model and there are more
candidate pairs than the scalar path of granbench.reference.tiny takes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from granbench.reference.contacts import ContactLaw
from granbench.reference.fused2d import TINY, _constants
from granbench.reference.walls import WallGroup

MinimumImage = Callable[[np.ndarray], np.ndarray]
MARGIN = 0.1  # near-list margin as a fraction of the skin


def applies(dim: int, pair_law: ContactLaw, wall_laws: Sequence[ContactLaw]) -> bool:
    return dim == 3 and all(w.model == pair_law.model and w.tangential == "total"
                            for w in (pair_law, *wall_laws))


def _rolling(law: ContactLaw, reff: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(kr dt / s, cap / Fn) per contact: kr = kt R*^2 = (8 G* sqrt(R*) R*^2) s for Hertz
    (kn kt_ratio R*^2 for Hooke, s = 1), the cap mu_r R* Fn."""
    if law.model == "hertz":
        kr = (8.0 * law.g_star * dt) * np.sqrt(reff) * reff * reff
    else:
        kt = law.kn * law.kt_ratio if law.kt_ratio != 1.0 else law.kn
        kr = (kt * dt) * reff * reff
    return kr, law.rolling_friction * reff


class Fused3D:
    """Per-contact constants and the history (shear, rolling torque) of all candidates:
    rows [0, M) are the candidate pairs (the neighbour list's order), rows [M, M + Mw) the
    wall candidates (group by group). The simulation's and the groups' history arrays are
    views of this object's buffers, kept exact after every evaluation, so the history
    transfer at rebuilds stays theirs. `live` is False after a rebuild that left so few
    candidates that the scalar path is cheaper."""

    def __init__(self, model: str, min_pairs: int, margin: float):
        self.hertz = model == "hertz"
        self.min_pairs, self.margin = min_pairs, float(margin)
        self.live = False
        self.mt = 0
        self.x_near: np.ndarray | None = None
        self.selections = 0
        self.synced = True  # the candidates' history is current

    def build(self, pi: np.ndarray, pj: np.ndarray, pair_law: ContactLaw,
              pair_reff: np.ndarray, pair_meff: np.ndarray, pair_mu: np.ndarray | None,
              pair_shear: np.ndarray, pair_roll: np.ndarray, groups: Sequence[WallGroup],
              radius: np.ndarray, wall_meff: np.ndarray, x: np.ndarray, dt: float,
              minimum_image: MinimumImage | None, image_safe: bool
              ) -> tuple[np.ndarray, np.ndarray]:
        """Set up after a rebuild; returns the pairs' (shear, roll) as views into the
        buffers (the groups' are re-pointed likewise). minimum_image: None without periodic
        axes; image_safe: a pair's image cannot change before the next rebuild."""
        self.live = pi.size > self.min_pairs
        if not self.live:
            return pair_shear, pair_roll
        n, m = radius.size, pi.size
        cand = [g.cand for g in groups]
        ic = np.concatenate([pi, *cand]).astype(np.int64)
        mt = ic.size
        mw = mt - m
        self.m, self.mt, self.n, self.dt = m, mt, n, dt
        rj = np.concatenate([radius[pj], np.zeros(mw)])
        # per-row arrays of all candidates, selected into the near list by _select
        rows = {"i": ic, "j": np.concatenate([pj, np.zeros(mw, np.int64)]),
                "ri": radius[ic], "rj": rj, "rsum": radius[ic] + rj}
        laws = [pair_law, *(g.law for g in groups)]
        reffs = [pair_reff, *(radius[c] for c in cand)]
        parts = [_constants(law, reff, meff) for law, reff, meff in
                 zip(laws, reffs, [pair_meff, *(wall_meff[c] for c in cand)], strict=True)]
        for k, name in enumerate(("an", "atn", "bn", "bt", "mu")):
            rows[name] = np.concatenate([p[k] for p in parts])
        if pair_mu is not None:
            rows["mu"][:m] = pair_mu
        rows["nmu"] = -rows.pop("mu")
        self.rolling = any(law.rolling_friction > 0.0 for law in laws)
        if self.rolling:
            rr = [_rolling(law, reff, dt) for law, reff in zip(laws, reffs, strict=True)]
            rows["krc"], rows["murr"] = (np.concatenate([p[k] for p in rr]) for k in range(2))
        self.rows = rows
        self.wn_all = (np.concatenate([g.en for g in groups], axis=1) if groups
                       else np.zeros((3, 0)))
        self.woff_all = np.concatenate([g.off for g in groups]) if groups else np.zeros(0)
        self.shear_all = np.concatenate([pair_shear, *(g.shear for g in groups)], axis=1)
        self.roll_all = np.concatenate([pair_roll, *(g.roll for g in groups)], axis=1)
        at = m
        for g in groups:
            k = g.cand.size
            g.shear, g.roll = self.shear_all[:, at:at + k], self.roll_all[:, at:at + k]
            at += k
        self.minimum_image = minimum_image if not image_safe else None
        self.shift_all = None
        if minimum_image is not None and image_safe:
            raw = x[:, pi] - x[:, pj]
            shift = minimum_image(raw.copy()) - raw
            self.shift_axes = np.flatnonzero(np.abs(shift).max(axis=1, initial=0.0) > 0.0)
            self.shift_all = shift[self.shift_axes]  # (axes some pair crosses, M)
        self.x_near = None  # select the near list at the next evaluation
        self.synced = True
        self.flat = np.empty(48 * mt)
        self.acc = np.empty(12 * (n + 1))  # bins of the scatter: 9 rows plus, 3 minus
        return self.shear_all[:, :m], self.roll_all[:, :m]

    # --- the near list ----------------------------------------------------------------------
    def _gap(self, x: np.ndarray) -> np.ndarray:
        """Surface gap of every candidate (negative: overlap)."""
        r, m = self.rows, self.m
        sep = x.take(r["i"], axis=1) - x.take(r["j"], axis=1)
        if self.shift_all is not None:
            sep[self.shift_axes, :m] += self.shift_all
        elif self.minimum_image is not None:
            self.minimum_image(sep)
        dist = np.sqrt(np.einsum("ij,ij->j", sep, sep))
        dist[m:] = np.einsum("ij,ij->j", self.wn_all, x.take(r["i"][m:], axis=1)) \
            - self.woff_all
        return dist - r["rsum"]

    def _select(self, x: np.ndarray) -> None:
        """The near list: candidates with a gap below the margin; the others are apart
        until some particle has moved margin/2, and their history is 0 (zeroed here: one
        that touched at the last evaluation is apart now, and would be zeroed by it)."""
        if self.x_near is not None:
            self.sync()
        near = self._gap(x) < self.margin
        self.sel = sel = np.flatnonzero(near)
        self.shear_all[:, ~near] = 0.0
        self.roll_all[:, ~near] = 0.0
        self.x_near = x.copy()
        self.selections += 1
        k, n1 = sel.size, self.n + 1
        self.k, self.kp = k, int(np.searchsorted(sel, self.m))  # near rows, of them pairs
        for name, arr in self.rows.items():
            setattr(self, name, arr[sel])
        self.shift = None if self.shift_all is None else self.shift_all[:, sel[:self.kp]]
        ws = sel[self.kp:] - self.m
        self.wn, self.woff = self.wn_all[:, ws], self.woff_all[ws]
        js = self.j.copy()
        js[self.kp:] = self.n  # a wall's j side -> a dump bin
        self.idx_plus = np.concatenate([self.i + c * n1 for c in range(6)]
                                       + [js + c * n1 for c in range(6, 9)])
        self.idx_minus = np.concatenate([js + c * n1 for c in range(3)])
        self._workspace(k)
        self.reload()

    def sync(self) -> None:
        """Write the near rows' history (the working copy) back into the candidates'."""
        if not self.synced:
            self.shear_all[:, self.sel] = self.shear
            self.roll_all[:, self.sel] = self.roll
            self.synced = True

    def reload(self) -> None:
        """Take the candidates' history as it is now (changed from outside)."""
        if self.live and self.x_near is not None:
            np.take(self.shear_all, self.sel, axis=1, out=self.shear, mode="clip")
            np.take(self.roll_all, self.sel, axis=1, out=self.roll, mode="clip")
            self.synced = True

    def _moved(self, x: np.ndarray) -> bool:
        """Some particle moved margin/2 since the near list was selected."""
        if self.x_near is None:
            return True
        d = x - self.x_near
        return float(np.einsum("ij,ij->j", d, d).max(initial=0.0)) > (0.5 * self.margin) ** 2

    def _workspace(self, k: int) -> None:
        """Scratch rows reused every step (fresh temporaries of this size would be
        page-faulted in again every step, see fused2d._workspace), contiguous (k-long
        rows of one flat buffer) and few: each is reused once its value is dead (the
        comments in forces say which)."""
        ws = self.flat[:48 * k].reshape(48, k)
        # s_i: x v w of side i, then (x_i - x_j, v_i - v_j, w_i), then the weights of the
        # scatter (F, torque i, torque j); s_j: side j, then vtr and a temporary
        self.si, self.sj = ws[0:9], ws[9:18]
        self.e5, self.a5 = ws[18:23], ws[23:28]  # rows v0 v1 v2 v0 v1
        self.tmp, self.shear, self.roll = ws[28:31], ws[31:34], ws[34:37]
        (self.dn, self.ncri, self.ncrj, self.s, self.nkt, self.gt, self.fn, self.vn, self.fm,
         self.fmax, self.t1) = ws[37:48]
        self.slipmask = np.empty(k, bool)  # where it sticks
        self.dist = np.empty(k - self.kp)

    # --- one evaluation --------------------------------------------------------------------
    def forces(self, state: np.ndarray, f: np.ndarray, t: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Add all contact forces and torques into f (3, N), t (3, N). Returns the near
        pairs (i, j) and their overlaps dn (0 apart; valid until the next call: the other
        candidates are apart) and the largest wall overlap."""
        if self.mt == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), 0.0
        if self._moved(state[:3]):
            self._select(state[:3])
        if self.k == 0:
            return self.i, self.j, np.zeros(0), 0.0
        self._kernel(state)
        # the scatter: weights summed in row order into zeroed bins, as np.bincount does
        # (the same sums to the bit), with fewer passes over the indices
        acc, n, n9 = self.acc, self.n, 9 * (self.n + 1)
        acc.fill(0.0)
        np.add.at(acc[:n9], self.idx_plus, self.si.reshape(-1))
        np.add.at(acc[n9:], self.idx_minus, self.si[:3].reshape(-1))
        plus, minus = acc[:n9].reshape(9, -1), acc[n9:].reshape(3, -1)
        f += plus[0:3, :n]
        f -= minus[:, :n]
        t += plus[3:6, :n]
        t += plus[6:9, :n]
        self.synced = False
        kp, dn = self.kp, self.dn
        return self.i[:kp], self.j[:kp], dn[:kp], float(dn[kp:].max(initial=0.0))

    def _kernel(self, state: np.ndarray) -> None:
        """The law on the near rows; leaves the scatter weights (F, torque i, torque j) in
        s_i. Every operation writes into the workspace (out=)."""
        m, mul, dt = self.kp, np.multiply, self.dt
        si, sj, e5, a5, tmp, t1 = self.si, self.sj, self.e5, self.a5, self.tmp, self.t1
        # one gather per side for x v w; with a mode other than "raise" take writes straight
        # into `out`, and "wrap" costs no per-element clipping (every index is valid)
        state.take(self.i, axis=1, out=si, mode="wrap")
        state.take(self.j, axis=1, out=sj, mode="wrap")
        sj[:, m:] = 0.0  # a wall is a resting body
        np.subtract(si[:6], sj[:6], out=si[:6])
        sep, vr, wi, wj = si[0:3], si[3:6], si[6:9], sj[6:9]
        if self.shift is not None:  # the periodic images found at the rebuild
            for k, axis in enumerate(self.shift_axes):
                sep[axis, :m] += self.shift[k]
        elif self.minimum_image is not None:
            self.minimum_image(sep)
        dn, en = self.dn, e5[:3]
        _dot(sep, sep, dn, tmp)
        np.sqrt(dn, out=dn)  # the distance r, for now
        np.divide(1.0, dn, out=t1)  # one division, three multiplications
        mul(sep, t1, out=en)
        if self.k > m:  # walls: distance and normal from the plane
            _dot(self.wn, si[:3, m:], self.dist, tmp[:, m:])
            np.subtract(self.dist, self.woff, out=dn[m:])
            en[:, m:] = self.wn
        e5[3:5] = e5[0:2]
        np.subtract(self.rsum, dn, out=dn)
        np.maximum(dn, 0.0, out=dn)
        ncri, ncrj = self.ncri, self.ncrj
        mul(dn, 0.5, out=t1)
        np.subtract(t1, self.ri, out=ncri)  # -cri, cri = r_i - dn/2 (LIGGGHTS' contact arm)
        np.subtract(t1, self.rj, out=ncrj)
        nas = a5[:3]
        mul(ncri, wi, out=nas)
        mul(ncrj, wj, out=tmp)
        nas += tmp  # -(cri w_i + crj w_j)
        a5[3:5] = a5[0:2]
        if self.rolling:  # w_i - w_j for the rolling torque; w_j dead from here
            np.subtract(wi, wj, out=wj)
        s, q = self.s, self.fm  # q = dn^(1/4) lives in fm until the Coulomb cap
        if self.hertz:
            np.sqrt(dn, out=s)
            np.sqrt(s, out=q)
        else:  # Hooke: constants times 1 where touching, 0 apart
            np.greater(dn, 0.0, out=s)
            q = s
        nkt, gt, vn, fn = self.nkt, self.gt, self.vn, self.fn
        mul(self.atn, s, out=nkt)
        mul(self.bt, q, out=gt)
        _dot(vr, en, vn, tmp)
        mul(self.an, s, out=t1)  # kn
        mul(t1, dn, out=fn)
        mul(self.bn, q, out=t1)  # gamma_n
        t1 *= vn
        fn -= t1
        np.maximum(fn, 0.0, out=fn)  # no tension
        # vtr = vr - vn en + en x (cri w_i + crj w_j), the last = (-(...)) x en
        vtr = sj[0:3]
        mul(vn, en, out=tmp)
        np.subtract(vr, tmp, out=vtr)
        mul(a5[1:4], e5[2:5], out=tmp)
        vtr += tmp
        mul(a5[2:5], e5[1:4], out=tmp)
        vtr -= tmp
        shear, hn = self.shear, vn  # vn dead
        mul(vtr, dt, out=tmp)
        shear += tmp
        _dot(shear, en, hn, tmp)
        mul(hn, en, out=tmp)
        shear -= tmp  # its normal part removed
        # Coulomb: |Ft| = kt |shear| above mu Fn: shear scaled to mu Fn / kt (Ft with it),
        # no dashpot. On negated magnitudes (-kt |shear| and -mu Fn: one call fewer),
        # ratio = mu Fn / max(|Ft|, mu Fn) is exactly 1 where it sticks. Contacts apart have
        # kt = Fn = 0, hence ratio 0: they lose their history
        nfm, nfmax, ratio = self.fm, self.fmax, t1
        _dot(shear, shear, nfm, tmp)
        np.sqrt(nfm, out=nfm)
        nfm *= nkt
        mul(self.nmu, fn, out=nfmax)
        stick = self.slipmask
        np.greater_equal(nfm, nfmax, out=stick)
        np.minimum(nfm, nfmax, out=ratio)
        np.minimum(ratio, -TINY, out=ratio)
        np.divide(nfmax, ratio, out=ratio)
        shear *= ratio
        ft = a5[:3]  # -(cri w_i + crj w_j) dead
        mul(nkt, shear, out=ft)  # Ft = -kt shear
        gt *= stick
        mul(gt, vtr, out=tmp)
        ft -= tmp
        force, ti, tj = si[0:3], si[3:6], si[6:9]  # sep, vr dead; w_i dead after the arm
        mul(fn, en, out=force)
        force += ft
        a5[3:5] = a5[0:2]
        mul(e5[1:4], a5[2:5], out=tmp)  # en x Ft
        mul(e5[2:5], a5[1:4], out=vtr)  # vtr dead
        tmp -= vtr
        mul(ncri, tmp, out=ti)  # torque_i = -cri en x Ft
        mul(ncrj, tmp, out=tj)
        if self.rolling:
            self._roll(en, fn, ti, tj, wj)

    def _roll(self, en: np.ndarray, fn: np.ndarray, ti: np.ndarray, tj: np.ndarray,
              wr: np.ndarray) -> None:
        """Rolling epsd2: Mr += kr dt (w_i - w_j minus its normal part), |Mr| capped at
        mu_r R* Fn; torque_i -= Mr, torque_j += Mr. wr: w_i - w_j, overwritten."""
        mul, tmp, roll, hn, t1 = np.multiply, self.tmp, self.roll, self.vn, self.t1
        _dot(wr, en, hn, tmp)
        mul(hn, en, out=tmp)
        wr -= tmp
        mul(self.krc, self.s, out=t1)
        mul(wr, t1, out=tmp)
        roll += tmp
        mag, cap = self.fm, self.fmax
        _dot(roll, roll, mag, tmp)
        np.sqrt(mag, out=mag)
        mul(self.murr, fn, out=cap)
        # contacts apart have Fn = 0, hence cap 0: their history goes to 0 here
        over = np.flatnonzero(mag > cap)
        if over.size:
            roll[:, over] *= cap[over] / mag[over]
        ti -= roll
        tj += roll


def _dot(a: np.ndarray, b: np.ndarray, out: np.ndarray, tmp: np.ndarray) -> None:
    """Row-wise dot product of (3, K) blocks into out (K,); tmp (3, K) scratch. Three
    calls, cheaper here than one einsum (its reduction loop is not vectorised)."""
    np.multiply(a, b, out=tmp)
    np.add(tmp[0], tmp[1], out=out)
    out += tmp[2]


def image_safe(lengths: Sequence[float | None], radius: np.ndarray, skin: float) -> bool:
    """True when no candidate's periodic image can change between two rebuilds: every
    separation stays below 2 r_max + 2 skin (each particle moves at most skin/2 after the
    build), well under half of each periodic length."""
    reach = 2.0 * float(radius.max(initial=0.0)) + 2.0 * skin
    return all(length is None or 0.5 * length > reach * (1.0 + 1e-9) for length in lengths)


