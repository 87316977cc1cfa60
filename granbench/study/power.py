"""How small an engine shift a slider comparison can detect, and how many packings it needs.

Power by simulation: outcomes are drawn from a model of P(slid) over the grid (`Truth`,
fitted on a study's decided runs by `fit_truth`), one engine's outcomes shifted by
`shift` degrees of Delta-theta (it slides as the others would at Delta-theta + shift), and each
simulated study is tested exactly as a real one (granbench.study.agreement: likelihood-ratio
test of the engine terms at `alpha`). The power is the share of simulated studies that reject.
The model is fitted without engine terms: under the null the engines are one law.
The same uniform draws serve every shift (common random numbers), so the power grows with the
shift without simulation noise in between and the bisection for the smallest detectable shift
is stable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.special import expit

from granbench.study.agreement import (
    Terms,
    covariates,
    engine_columns,
    fit_logit,
    lr_test,
    param_names,
)

ALPHA = 0.05
POWER = 0.8


@dataclass(frozen=True)
class Truth:
    """logit P(slid) = const + b_dt Delta-theta + b_p log10 P* + b_pp (log10 P*)^2
    + b_a (theta_a - ta_centre); a packing's theta_a scatters with standard deviation ta_sd."""

    const: float
    b_dt: float  # per degree; negative: far below the avalanche angle sliders stay
    b_p: float = 0.0
    b_pp: float = 0.0
    b_a: float = 0.0  # per degree of the packing's theta_a
    ta_centre: float = 0.0
    ta_sd: float = 0.0

    def logit(self, design: pd.DataFrame, shift: np.ndarray | float = 0.0) -> np.ndarray:
        dt = design.delta_theta_deg.to_numpy(float) + shift
        x = np.log10(design.p_star.to_numpy(float)) if "p_star" in design else 0.0
        out = self.const + self.b_dt * dt + self.b_p * x + self.b_pp * x * x
        if self.b_a and "theta_a_deg" in design:
            out = out + self.b_a * (design.theta_a_deg.to_numpy(float) - self.ta_centre)
        return out


def fit_truth(decided: pd.DataFrame) -> Truth | None:
    """The outcome model without engine terms, fitted on decided runs (columns
    delta_theta_deg, p_star, y); None when it cannot serve: a single outcome, a single
    Delta-theta, perfect separation, or sliding that does not fall with Delta-theta."""
    terms = Terms.of(decided)
    if decided.y.nunique() < 2 or not terms.dtheta:
        return None
    res, separated = fit_logit(decided.y.to_numpy(float), covariates(decided, terms))
    p = list(np.asarray(res.params, float))
    if separated or p[1] >= 0:
        return None
    names = param_names(terms, [])
    get = dict(zip(names, p, strict=True)).get
    ta = Truth(0, 0)
    if terms.theta_a:
        per_bed = decided.groupby(["engine", "seed"]).theta_a_deg.first()
        ta = Truth(0, 0, b_a=get("theta_a"), ta_centre=terms.theta_a_centre,
                   ta_sd=float(per_bed.std(ddof=1)))
    return Truth(p[0], p[1], get("log10_p", 0.0), get("log10_p_sq", 0.0), ta.b_a,
                 ta.ta_centre, ta.ta_sd)


def grid_design(delta_theta: list[float], p_star: list[float], engines: list[str],
                packings: int, truth: Truth | None = None, seed: int = 0) -> pd.DataFrame:
    """Every grid point on every packing and engine, as a study runs it (packing by packing:
    the first k packings of a larger design are its first rows). With a truth whose theta_a
    scatters, each engine's packing gets a theta_a drawn from its own stream (the same for
    every size)."""
    idx = pd.MultiIndex.from_product([range(packings), engines, delta_theta, p_star],
                                     names=["seed", "engine", "delta_theta_deg", "p_star"])
    out = idx.to_frame(index=False)
    if truth is not None and truth.b_a and truth.ta_sd > 0:
        ta = np.concatenate([np.random.default_rng([seed, j, 1]).normal(
            truth.ta_centre, truth.ta_sd, len(engines)) for j in range(packings)])
        out["theta_a_deg"] = np.repeat(ta, len(delta_theta) * len(p_star))
    return out


def _packing_draws(n_sim: int, per_packing: int, packings: int, seed: int) -> np.ndarray:
    """Uniforms for a packing-major design, packing j's from its own stream: a study with one
    packing more keeps the draws of the others (common random numbers across sizes)."""
    return np.hstack([np.random.default_rng([seed, j]).random((n_sim, per_packing))
                      for j in range(packings)])


def _draws(n_sim: int, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n_sim, n))


def rejection_rate(truth: Truth, design: pd.DataFrame, shift: float, shifted: str | None = None,
                   alpha: float = ALPHA, n_sim: int = 200, seed: int = 0,
                   uniforms: np.ndarray | None = None) -> float:
    """Share of simulated studies whose likelihood-ratio test of the engine terms rejects at
    alpha, with engine `shifted` (default: the last) moved by `shift` degrees."""
    engines = sorted(design.engine.unique())
    shifted = shifted or engines[-1]
    terms = Terms.of(design)
    base = covariates(design, terms)
    extra = engine_columns(design.engine.to_numpy(), engines)
    move = np.where(design.engine.to_numpy() == shifted, shift, 0.0)
    prob = expit(truth.logit(design, move))
    u = uniforms if uniforms is not None else _draws(n_sim, len(design), seed)
    hits = 0
    for row in u:
        y = (row < prob).astype(float)
        hits += lr_test(y, base, extra)[2] < alpha
    return hits / len(u)


def detectable_shift(truth: Truth, design: pd.DataFrame, power: float = POWER,
                     alpha: float = ALPHA, n_sim: int = 200, seed: int = 0,
                     max_shift: float = 30.0, resolution: float = 0.05) -> float:
    """The smallest shift [deg] detected with `power` (inf if not even max_shift is)."""
    u = _draws(n_sim, len(design), seed)

    def ok(s: float) -> bool:
        return rejection_rate(truth, design, s, alpha=alpha, uniforms=u) >= power

    lo, hi = 0.0, 0.5
    while not ok(hi):
        lo, hi = hi, 2 * hi
        if hi > max_shift:
            return math.inf
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


@dataclass(frozen=True)
class Sizing:
    packings: int  # per engine; every packing runs every grid point
    power: float  # simulated power at that size
    runs_per_engine: int
    shift_deg: float


def size_study(truth: Truth, delta_theta: list[float], p_star: list[float],
               engines: list[str], shift: float = 1.0, power: float = POWER,
               alpha: float = ALPHA, n_sim: int = 200, seed: int = 0,
               max_packings: int = 2000) -> Sizing:
    """The fewest packings per engine with which the grid detects `shift` degrees with
    `power` (bisection over packings; `packings = max_packings + 1` if even that is short).
    Each size reuses the smaller sizes' draws, so the simulated power rises with the packings
    without noise between sizes."""
    points = len(delta_theta) * len(p_star)

    def rate(k: int) -> float:
        u = _packing_draws(n_sim, points * len(engines), k, seed)
        return rejection_rate(truth, grid_design(delta_theta, p_star, engines, k, truth, seed),
                              shift, alpha=alpha, uniforms=u)

    lo, hi = 1, 2
    while (r_hi := rate(hi)) < power:
        lo, hi = hi, 2 * hi
        if hi > max_packings:
            return Sizing(max_packings + 1, rate(max_packings), points * max_packings, shift)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        r = rate(mid)
        lo, hi, r_hi = (lo, mid, r) if r >= power else (mid, hi, r_hi)
    return Sizing(hi, r_hi, points * hi, shift)
