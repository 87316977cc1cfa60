"""Where a sampled signal first exceeds a level: the one rule behind theta_a (tilt,
point-tilt) and the point-load threshold."""

from __future__ import annotations

import math

import numpy as np


def first_crossing(signal: np.ndarray, at: np.ndarray, level: float) -> float:
    """`at` where `signal` first exceeds `level`, linearly interpolated between the samples
    around it; at[0] when the first sample already does; NaN when it never does."""
    signal, at = np.asarray(signal, float), np.asarray(at, float)
    above = np.nonzero(signal > level)[0]
    if above.size == 0:
        return math.nan
    i = int(above[0])
    if i == 0:
        return float(at[0])
    f = (level - signal[i - 1]) / (signal[i] - signal[i - 1])
    return float(at[i - 1] + f * (at[i] - at[i - 1]))
