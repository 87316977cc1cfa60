"""The iso-line phi = level of a row of (P*, phi): where phi rises through the level and
falls back through it. Interpolated between points (`crossings`), or through the row's
unimodal fit with every point weighted by its own packings (`monotone_crossings`, what the
report, the findings and the sampling bench use)."""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize


def crossings(xs: list[float], phis: list[float], level: float) -> tuple[float, float]:
    """Where a piecewise-linear phi(x) first rises through `level` and last falls through it
    (x = log10 P*); NaN for a side without a crossing. Points without an estimate (NaN) are
    left out, so every point enters with whatever packings it got."""
    pts = [(x, f) for x, f in sorted(zip(xs, phis, strict=True)) if f == f]
    up = down = math.nan
    for (x0, f0), (x1, f1) in zip(pts, pts[1:], strict=False):
        if f0 < level <= f1 and math.isnan(up):
            up = x0 + (level - f0) / (f1 - f0) * (x1 - x0)
        if f0 >= level > f1:
            down = x0 + (f0 - level) / (f0 - f1) * (x1 - x0)
    return up, down


def monotone_crossings(xs: list[float], ks: list[int], ns: list[int], level: float
                       ) -> tuple[float, float]:
    """The iso-line of a window-shaped phi(x) (rising, then falling) with every point weighted
    by its own packings: phi rises up to the point of largest phi and falls after it, so each
    side is fitted by weighted isotonic regression (pooling neighbours that disagree with the
    shape, as close refined points with few packings do), then `crossings` of the fit."""
    order = np.argsort(xs)
    x = np.asarray(xs, float)[order]
    n = np.asarray(ns, float)[order]
    k = np.asarray(ks, float)[order]
    good = n > 0
    x, n, k = x[good], n[good], k[good]
    if not len(x):
        return math.nan, math.nan
    return crossings(list(x), list(unimodal_fit(k / n, n)), level)


def unimodal_fit(phi: np.ndarray, n: np.ndarray) -> np.ndarray:
    """phi (ordered in x) fitted rising up to its largest estimate (the middle one of ties)
    and falling after it, each side by isotonic regression weighted by the packings n."""
    ties = np.flatnonzero(phi == phi.max())
    j = int(ties[len(ties) // 2])
    left = optimize.isotonic_regression(phi[:j + 1], weights=n[:j + 1], increasing=True).x
    right = optimize.isotonic_regression(phi[j:], weights=n[j:], increasing=False).x
    return np.concatenate([left[:-1], [max(left[-1], right[0])], right[1:]])
