"""Component-major vector algebra for 2D (vectors (2, M), spins (1, M)) and 3D ((3, M)).

In 2D a spin/torque is the z component only, so the cross products change shape:
vector x spin -> vector, vector x vector -> spin.
"""

from __future__ import annotations

import numpy as np


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of two (d, M) arrays -> (M,)."""
    out = a[0] * b[0]
    for k in range(1, a.shape[0]):
        out += a[k] * b[k]
    return out


def cross_vs(a: np.ndarray, s: np.ndarray) -> np.ndarray:
    """a x s for a vector a and a spin s: (2,M)x(1,M) -> (2,M) or (3,M)x(3,M) -> (3,M)."""
    out = np.empty_like(a)
    if a.shape[0] == 2:
        np.multiply(a[1], s[0], out=out[0])
        np.multiply(a[0], s[0], out=out[1])
        np.negative(out[1], out=out[1])
        return out
    np.multiply(a[1], s[2], out=out[0])
    out[0] -= a[2] * s[1]
    np.multiply(a[2], s[0], out=out[1])
    out[1] -= a[0] * s[2]
    np.multiply(a[0], s[1], out=out[2])
    out[2] -= a[1] * s[0]
    return out


def cross_vv(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two vectors: (2,M)x(2,M) -> (1,M) spin; (3,M)x(3,M) -> (3,M)."""
    if a.shape[0] == 2:
        return (a[0] * b[1] - a[1] * b[0])[None, :]
    return cross_vs(a, b)


def spin_dim(dim: int) -> int:
    """Number of angular components: 1 in 2D (z), 3 in 3D."""
    return 1 if dim == 2 else 3
