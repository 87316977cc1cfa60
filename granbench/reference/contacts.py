"""Contact laws, vectorised over M contacts. The forms follow LIGGGHTS-PUBLIC 3.8 so that the
reference and LIGGGHTS integrate the same force law:

Damping: one ratio beta >= 0 (the contract's `damping_ratio`, solved by granbench.contact so
that a contact whose normal force never pulls rebounds with exactly the requested e). The
reference never derives it from e itself: e is defined by the measurement, not by a formula.
Hertz (src/normal_model_hertz.h, NormalModel<HERTZ>::surfacesIntersect):
  sqrtval = sqrt(R* dn); Sn = 2 E* sqrtval; St = 8 G* sqrtval
  kn = 4/3 E* sqrtval;   kt = St
  gamma_n = 2 sqrt(5/6) beta sqrt(Sn m*);  gamma_t = 2 sqrt(5/6) beta sqrt(St m*)
  E* = 1/((1-nu1^2)/E1 + (1-nu2^2)/E2), G* = 1/(2(2-nu1)(1+nu1)/E1 + 2(2-nu2)(1+nu2)/E2)
Hooke (src/normal_model_hooke.h): kn given (the contract's hooke_kn), kt = kn,
  gamma_n = gamma_t = 2 beta sqrt(m* kn).
No tension (LIGGGHTS `limitForce on`): Fn = max(kn dn - gamma_n vn, 0), vn < 0 approaching;
the Coulomb and rolling caps use this clamped Fn.
Tangential history (src/tangential_model_history.h):
  shear += vtr dt, then the normal part is removed (shear -= (shear.en) en);
  Ft = -kt shear; if |Ft| > mu Fn: Ft scaled to mu Fn (no dashpot) and shear = -Ft/kt;
  else Ft -= gamma_t vtr. vtr = vt + en x (cri w_i + crj w_j), cri = r_i - dn/2
  (src/surface_model_default.h); torque_i = -cri en x Ft.
  ContactLaw.tangential = "incremental" keeps the elastic force instead (the history of
  YADE's Law2_ScGeom_MindlinPhys_Mindlin and LAMMPS' mindlin/force; the cap, dashpot and
  projection stay LIGGGHTS'): Fs += -kt vtr dt, normal part removed, capped at mu Fn
  (Fs = the capped force). Both are Mindlin's no-slip spring; they differ when kt(dn) changes
  under a held displacement: the total form rescales the whole history with kt, the
  incremental form only the increment (docs/verify-checks.md: 3 % on the oblique impact).
Rolling epsd2 (src/rolling_model_epsd2.h): wr = w_i - w_j minus its normal part; kr = kt R*^2;
  Mr = Mr_old + kr wr dt, |Mr| capped at mu_r R* Fn; torque_i -= Mr, torque_j += Mr.
  No rolling dashpot (epsd2 has none). The history is not rotated, as in LIGGGHTS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granbench.contract import TANGENTIAL_HISTORIES
from granbench.reference.vec import cross_vs, cross_vv, dot

SQRT_5_6 = math.sqrt(5.0 / 6.0)


@dataclass(frozen=True)
class Material:
    young: float
    poisson: float


@dataclass(frozen=True)
class ContactLaw:
    """One pairing (particle-particle or particle-wall): model and effective constants."""

    model: str  # "hertz" | "hooke"
    e_star: float  # E* [Pa]
    g_star: float  # G* [Pa]
    damping: float  # beta >= 0, LIGGGHTS convention (see module doc)
    friction: float
    rolling_friction: float = 0.0
    kn: float = 0.0  # hooke normal stiffness [N/m]
    kt_ratio: float = 1.0  # hooke kt/kn (LIGGGHTS default 1)
    # the tangential history: "total" (a displacement times the current kt: LIGGGHTS, LAMMPS)
    # or "incremental" (the elastic force, grown by kt times each increment: YADE)
    tangential: str = "total"

    @classmethod
    def between(cls, model: str, a: Material, b: Material, damping: float, friction: float,
                rolling_friction: float = 0.0, kn: float = 0.0, tangential: str = "total"
                ) -> ContactLaw:
        inv_e = (1 - a.poisson**2) / a.young + (1 - b.poisson**2) / b.young
        inv_g = (2 * (2 - a.poisson) * (1 + a.poisson) / a.young
                 + 2 * (2 - b.poisson) * (1 + b.poisson) / b.young)
        if model not in ("hertz", "hooke"):
            raise ValueError(f"unknown contact model {model!r}")
        if tangential not in TANGENTIAL_HISTORIES:
            raise ValueError(f"unknown tangential history {tangential!r}")
        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping ratio {damping!r} outside [0, 1)")
        return cls(model, 1.0 / inv_e, 1.0 / inv_g, float(damping), friction, rolling_friction,
                   kn, tangential=tangential)


@dataclass
class ContactResult:
    force: np.ndarray  # (d, M) force on particle i
    arm_torque: np.ndarray  # (nw, M) en x Ft: torque_i = -cri * this, torque_j = -crj * this
    roll_torque: np.ndarray | None  # (nw, M) Mr: torque_i -= Mr, torque_j += Mr
    fn: np.ndarray  # (M,) normal force magnitude (>= 0)


def stiffness(law: ContactLaw, dn: np.ndarray, reff: np.ndarray, meff: np.ndarray,
              touch: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """kn, kt, gamma_n, gamma_t per contact; all zero where `touch` is False (Hertz gets
    that from dn = 0 by itself)."""
    if law.model == "hertz":
        sqrtval = np.sqrt(reff * dn)
        st = (8.0 * law.g_star) * sqrtval
        kn = (4.0 / 3.0 * law.e_star) * sqrtval
        c = 2.0 * SQRT_5_6 * law.damping
        if c == 0.0:
            zero = np.zeros_like(dn)
            return kn, st, zero, zero
        sm = np.sqrt(sqrtval * meff)  # sqrt(Sn m*) = sqrt(2E*) sqrt(sqrtval m*)
        gn = (c * math.sqrt(2.0 * law.e_star)) * sm
        return kn, st, gn, (c * math.sqrt(8.0 * law.g_star)) * sm
    kn = np.full_like(dn, law.kn) if touch is None else law.kn * touch
    gn = (2.0 * law.damping * math.sqrt(law.kn)) * np.sqrt(meff)
    if touch is not None:
        gn *= touch
    return kn, kn * law.kt_ratio if law.kt_ratio != 1.0 else kn, gn, gn


def contact_forces(law: ContactLaw, dt: float, dn: np.ndarray, en: np.ndarray, vr: np.ndarray,
                   arm_spin: np.ndarray, reff: np.ndarray, meff: np.ndarray, shear: np.ndarray,
                   roll_spin: np.ndarray | None = None, roll: np.ndarray | None = None,
                   touch: np.ndarray | None = None, friction: np.ndarray | None = None
                   ) -> ContactResult:
    """Forces for M touching contacts. Updates `shear` (d, M) and `roll` (nw, M) in place.

    dn overlap (>0), en unit normal from j (or the wall) to i, vr = v_i - v_j,
    arm_spin = cri w_i + crj w_j, roll_spin = w_i - w_j (only with rolling friction).
    touch: optional mask when some entries are not in contact (dn = 0 there): they get zero
    forces; the caller resets their history.
    friction: optional per-contact mu (M,) replacing law.friction, for pairs of particle kinds
    with their own friction (the slider plate on grains); everything else stays the law's.
    """
    kn, kt, gn, gt = stiffness(law, dn, reff, meff, touch)
    vn = dot(vr, en)
    fn = kn * dn - gn * vn
    np.maximum(fn, 0.0, out=fn)  # no tension: a separating dashpot never pulls
    # tangential relative velocity at the contact point
    vtr = vr - vn * en + cross_vs(en, arm_spin)
    if law.tangential == "incremental":  # shear holds the elastic force [N]
        shear -= kt * vtr * dt
        shear -= dot(shear, en) * en
        ft = shear.copy()
    else:  # shear holds the displacement [m]
        shear += vtr * dt
        shear -= dot(shear, en) * en
        ft = -kt * shear
    ft_mag = np.sqrt(dot(ft, ft))
    ft_max = (law.friction if friction is None else friction) * fn
    slip = ft_mag > ft_max
    if slip.any():
        ratio = np.divide(ft_max, ft_mag, out=np.ones_like(ft_mag), where=slip)
        ft *= ratio
        shear *= ratio  # shear = -Ft/kt (total) or Ft (incremental)
    ft -= np.where(slip, 0.0, gt) * vtr
    force = fn * en + ft
    arm = cross_vv(en, ft)
    mr = None
    if law.rolling_friction > 0.0 and roll is not None and roll_spin is not None:
        wr = roll_spin if roll_spin.shape[0] == 1 else roll_spin - dot(roll_spin, en) * en
        roll += (kt * reff * reff * dt) * wr
        mr_mag = np.sqrt(dot(roll, roll))
        mr_max = law.rolling_friction * reff * fn
        over = mr_mag > mr_max
        if over.any():
            roll *= np.divide(mr_max, mr_mag, out=np.ones_like(mr_mag), where=over)
        mr = roll
    return ContactResult(force, arm, mr, fn)
