"""Where phi crosses an iso-level along each row (P* at fixed Delta-theta) of a diagram, from a
fit of the edge to every run rather than interpolation between neighbouring points' estimates.

A row's phi(x), x = log10 P*, is taken as rising up to its largest estimate and falling after
it (the paper's window; an island has the same shape), split at that point as
`isoline.monotone_crossings` splits it. Each side is a scaled logistic edge

    phi(x) = A * expit((x - x_c) / w + logit(level / A))      (rising; a falling side mirrored)

whose parameters are the crossing x_c itself, the plateau A in (level, 1) (free: a window
tops out below 1 and an island's peak may be just above the level) and the edge width w. Every
point enters as a binomial k of its own n decided runs.

Why not maximum likelihood: a grid row rarely has more than one point inside an edge, and a
step (w -> 0) placed exactly at that point fits it perfectly, so the likelihood always
prefers the narrowest edge and the crossing collapses onto the point. The fit is therefore
Bayesian on a grid: x_c uniform where the side's data put it (`_range`), A uniform in
(level, 1), w log-uniform in [W_MIN, W_MAX] and shared by all rising sides of the diagram
(and one by all falling sides), since the other rows tell how wide an edge is. Integrating
over x_c charges a narrow edge for the narrow range of x_c that fits it. The crossing is the
posterior mean of x_c (the estimate of least squared error under the prior), its interval
the equal-tailed posterior interval.

Degenerate sides:
- no point of the side at phi >= level, or none below it: no crossing in the row's range
  (NaN, method "none"), exactly as the interpolation says;
- perfect separation (zeros up to a gap, a plateau after it, no point inside the edge): not a
  degenerate fit here; x_c's posterior is flat across the gap and falls off within about w
  of its ends, so the crossing is about the middle of the gap and the interval that gap.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

W_MIN, W_MAX = 0.02, 1.0  # the prior range of edge widths [decades of P*]
N_WIDTH, N_PLATEAU, N_X = 7, 8, 61  # grid sizes of w, A and x_c


@dataclass(frozen=True)
class Edge:
    x: float  # log10 P* of the crossing (NaN: none on this side inside the row's range)
    lo: float  # its posterior interval (NaN without a crossing)
    hi: float
    method: str  # "fit" or "none"


NONE = Edge(math.nan, math.nan, math.nan, "none")


@dataclass(frozen=True)
class Fit:
    crossings: dict[Hashable, tuple[Edge, Edge]]  # per row: (rising, falling)
    width_up: float  # posterior mean of the shared edge widths [decades]; NaN: no side
    width_down: float


Side = tuple[np.ndarray, np.ndarray, np.ndarray]  # x (rising), k, n; sorted by x


def _split(xs, ks, ns, level: float) -> tuple[Side | None, Side | None]:
    """A row's rising side and its falling side mirrored (x -> -x), None for a side that does
    not cross the level (every point on one side of it)."""
    order = np.argsort(xs)
    x, k, n = (np.asarray(v, float)[order] for v in (xs, ks, ns))
    good = n > 0
    x, k, n = x[good], k[good], n[good]
    if not len(x):
        return None, None
    phi = k / n
    ties = np.flatnonzero(phi == phi.max())
    j = int(ties[len(ties) // 2])
    if phi[j] < level:
        return None, None
    rise = (x[:j + 1], k[:j + 1], n[:j + 1])
    fall = (-x[j:][::-1], k[j:][::-1], n[j:][::-1])
    return tuple(s if (s[1] / s[2] < level).any() else None for s in (rise, fall))


def _range(side: Side, level: float) -> tuple[float, float]:
    """Where x_c can lie (its prior range): from the point before the first that slid at all
    (every point further out is a zero too) to the point after the first one at phi >= level
    past the last one below it (one more point: a noisy 7/16 may still lie below the edge).
    Outside, the posterior is negligible; the grid of x_c stays fine where it matters."""
    x, k, n = side
    phi = k / n
    first = int(np.flatnonzero(k > 0)[0])
    last_below = int(np.flatnonzero(phi < level)[-1])
    above = last_below + 1 + int(np.flatnonzero(phi[last_below + 1:] >= level)[0])
    return float(x[max(first - 1, 0)]), float(x[min(above + 1, len(x) - 1)])


def _posteriors(sides: list[Side], level: float, confidence: float
                ) -> tuple[list[Edge], float]:
    """The crossings of sides sharing one edge width, and the width's posterior mean."""
    m = max(len(s[0]) for s in sides)
    x = np.array([np.pad(s[0], (0, m - len(s[0])), mode="edge") for s in sides])
    k = np.array([np.pad(s[1], (0, m - len(s[1]))) for s in sides])
    n = np.array([np.pad(s[2], (0, m - len(s[2]))) for s in sides])
    lo, hi = np.array([_range(s, level) for s in sides]).T
    t = np.linspace(0.0, 1.0, N_X)
    xc = lo[:, None] + t[None, :] * (hi - lo)[:, None]  # (S, G)
    a = level + (1.0 - level) * (np.arange(N_PLATEAU) + 0.5) / N_PLATEAU  # (H,)
    w = np.geomspace(W_MIN, W_MAX, N_WIDTH)  # (W,)
    # z[s, g, h, w, m]
    z = ((x[:, None, None, None, :] - xc[:, :, None, None, None]) / w[None, None, None, :, None]
         + special.logit(level / a)[None, None, :, None, None])
    e = np.exp(-np.clip(z, -60.0, 60.0).astype(np.float32))  # p within ~1e-26 of 0
    a5 = a[None, None, :, None, None].astype(np.float32)
    log_p = np.log(a5) - np.log1p(e)
    log_q = np.log1p(-np.minimum(a5 / (1.0 + e), np.float32(1.0 - 1e-6)))
    kk, nn = k[:, None, None, None, :], n[:, None, None, None, :]
    ll = np.sum(kk * log_p + (nn - kk) * log_q, axis=-1)  # (S, G, H, W)
    # the trapezoid rule in x_c; A's and w's grids are uniform in their prior
    wt = np.full(N_X, 1.0)
    wt[[0, -1]] = 0.5
    lw = np.log(wt)[None, :, None, None]
    ev = special.logsumexp(ll + lw, axis=(1, 2))  # (S, W): evidence of each side per width
    log_w = ev.sum(0)
    post_w = np.exp(log_w - special.logsumexp(log_w))  # (W,)
    # p(x_c | side) = sum_w p(w | all) p(x_c | side, w)
    cond = np.exp(special.logsumexp(ll + lw, axis=2) - ev[:, None, :])  # (S, G, W)
    px = np.einsum("sgw,w->sg", cond, post_w)
    px /= px.sum(1, keepdims=True)
    cdf = np.cumsum(px, 1)
    tail = (1.0 - confidence) / 2.0
    out = []
    for i in range(len(sides)):
        mean = float(px[i] @ xc[i])
        q = np.interp([tail, 1.0 - tail], cdf[i], xc[i])
        out.append(Edge(mean, float(q[0]), float(q[1]), "fit"))
    return out, float(post_w @ w)


def diagram_crossings(rows: dict[Hashable, tuple[Sequence[float], Sequence[int],
                                                 Sequence[int]]],
                      level: float, confidence: float = 0.95) -> Fit:
    """Each row's (rising, falling) crossing of `level`, with its posterior interval at
    `confidence`, from rows of (x = log10 P*, slid, decided) per point."""
    split = {r: _split(*v, level) for r, v in rows.items()}
    out: dict[Hashable, list[Edge]] = {r: [NONE, NONE] for r in rows}
    widths = []
    for side in (0, 1):
        keys = [r for r in rows if split[r][side] is not None]
        if not keys:
            widths.append(math.nan)
            continue
        edges, width = _posteriors([split[r][side] for r in keys], level, confidence)
        widths.append(width)
        for r, e in zip(keys, edges, strict=True):
            out[r][side] = e if side == 0 else Edge(-e.x, -e.hi, -e.lo, e.method)
    return Fit({r: (v[0], v[1]) for r, v in out.items()}, widths[0], widths[1])


def edge_crossings(xs, ks, ns, level: float, confidence: float = 0.95) -> tuple[Edge, Edge]:
    """One row on its own (its edge width from itself alone)."""
    return diagram_crossings({0: (xs, ks, ns)}, level, confidence).crossings[0]
