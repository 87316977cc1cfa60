"""The edge fit of the iso-line (granbench.study.edgefit) on synthetic Bernoulli rows: it
recovers known crossings within its intervals about as often as their level says, and its
degenerate rows (no crossing, perfect separation) give what the module promises."""

from __future__ import annotations

import math

import numpy as np

from granbench.bench import sampling as bs
from granbench.study import edgefit, isoline

X = [math.log10(p) for p in bs.P_STAR]  # the paper's fig. 3(a) P* grid


def drawn(surface: bs.Surface, rng: np.random.Generator, n: int = 16):
    """Every Delta-theta row of the grid with n Bernoulli packings per point."""
    return {dt: (X, [int(rng.binomial(n, surface.phi(dt, x))) for x in X], [n] * len(X))
            for dt in bs.DT}


def test_known_crossings_fall_in_their_intervals_at_about_the_nominal_rate():
    rng = np.random.default_rng(11)
    inside, total, errors, interp = 0, 0, [], []
    for _ in range(25):
        surface = bs.random_surface("window", rng)
        rows = drawn(surface, rng)
        fit = edgefit.diagram_crossings(rows, 0.4, confidence=0.8)
        assert 0.02 <= fit.width_up <= 0.3 and 0.02 <= fit.width_down <= 0.3
        for dt, (rise, fall) in fit.crossings.items():
            truth = surface.crossings(dt, 0.4)
            guess = isoline.monotone_crossings(*rows[dt], 0.4)
            for edge, true, other in zip((rise, fall), truth, guess, strict=True):
                if math.isnan(true) or math.isnan(edge.x):
                    continue
                assert edge.lo <= edge.x <= edge.hi
                total += 1
                inside += edge.lo <= true <= edge.hi
                errors.append(edge.x - true)
                interp.append(other - true)
    assert total > 150
    assert 0.7 <= inside / total <= 0.92, (inside, total)  # nominal 0.8; binomial sd 0.03
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms < 0.08  # decades
    assert rms < float(np.sqrt(np.nanmean(np.square(interp))))  # closer than interpolation


def test_rows_without_a_crossing_give_none_like_the_interpolation():
    rows = {0: (X, [0] * 8, [16] * 8),  # nothing slides
            1: (X, [16, 15, 16, 14, 16, 15, 16, 16], [16] * 8),  # above the level everywhere
            2: (X, [0, 0, 3, 5, 4, 2, 0, 0], [16] * 8)}  # at most 5/16 < 0.4
    fit = edgefit.diagram_crossings(rows, 0.4)
    for r in rows:
        assert fit.crossings[r] == (edgefit.NONE, edgefit.NONE)
        assert all(math.isnan(v) for v in isoline.monotone_crossings(*rows[r], 0.4))
    assert math.isnan(fit.width_up) and math.isnan(fit.width_down)


def test_perfect_separation_puts_the_crossing_inside_the_gap_with_the_gap_as_interval():
    # zeros up to P* 0.2, 15/16 from 0.4 to 2, zeros from 4: no point inside either edge
    rows = {0: (X, [0, 0, 15, 15, 15, 15, 0, 0], [16] * 8)}
    rise, fall = edgefit.diagram_crossings(rows, 0.4, confidence=0.95).crossings[0]
    for edge, (a, b) in ((rise, (X[1], X[2])), (fall, (X[5], X[6]))):
        assert edge.method == "fit"
        assert a < edge.x < b
        slack = 0.05  # the posterior falls off within about an edge width of the points
        assert a - slack <= edge.lo < edge.hi <= b + slack
        assert edge.hi - edge.lo > 0.6 * (b - a)  # the whole gap is plausible


def test_the_interval_narrows_with_packings():
    """The same edges drawn with 4 and with 64 packings per point: the intervals at 64 are
    much narrower (binomial noise shrinks as 1 / sqrt(n), down to what the grid's spacing
    leaves) and still hold most of the true crossings."""
    surface = bs.Surface("window", -0.2, 0.5, 7.0, 0.15, 0.9)
    width, held = {}, {}
    for n in (4, 64):
        rows = drawn(surface, np.random.default_rng(5), n)
        fit = edgefit.diagram_crossings(rows, 0.4, confidence=0.95).crossings
        spans = [(e.hi - e.lo, e.lo <= t <= e.hi) for dt, r in fit.items()
                 for e, t in zip(r, surface.crossings(dt, 0.4), strict=True)
                 if not math.isnan(e.x) and not math.isnan(t)]
        assert len(spans) >= 8
        width[n] = float(np.mean([s for s, _ in spans]))
        held[n] = float(np.mean([h for _, h in spans]))
    assert width[64] < 0.6 * width[4], width
    assert held[64] >= 0.75 and held[4] >= 0.75, held
