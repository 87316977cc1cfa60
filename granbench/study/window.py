"""The paper's bounded window as a test: in a row of P* at one Delta-theta, is phi at the
lightest and at the heaviest P* below the row's largest phi? One-sided Fisher exact test per
end (scipy). `findings` reports it; the adaptive design's `window_alpha` rule aims packings
at the ends (and the top) where it is not yet decided."""

from __future__ import annotations

import functools
from collections.abc import Sequence

from scipy import stats

ALPHA = 0.05  # an end is "below the maximum" at this one-sided p


@functools.lru_cache(maxsize=65536)
def end_p(k_end: int, n_end: int, k_top: int, n_top: int) -> float:
    """p that phi at an end (k_end slid of n_end) is below phi at the top (k_top of n_top)."""
    table = [[k_end, n_end - k_end], [k_top, n_top - k_top]]
    return float(stats.fisher_exact(table, alternative="less").pvalue)


def top_index(ks: Sequence[int], ns: Sequence[int]) -> int:
    """The top of a row in P* order (every n > 0): its first largest phi."""
    phis = [k / n for k, n in zip(ks, ns, strict=True)]
    return phis.index(max(phis))


def row_test(ks: Sequence[int], ns: Sequence[int]) -> tuple[int, float, float]:
    """For a row in P* order (every n > 0): the index of the top (`top_index`) and the p of
    the lightest and of the heaviest end (1 where the end is the top)."""
    top = top_index(ks, ns)
    last = len(ks) - 1
    light = 1.0 if top == 0 else end_p(ks[0], ns[0], ks[top], ns[top])
    heavy = 1.0 if top == last else end_p(ks[last], ns[last], ks[top], ns[top])
    return top, light, heavy


def could_show(k_end: int, n_end: int, k_top: int, n_top: int, cap: int,
               alpha: float) -> bool:
    """Whether more packings could still show the end below the top: the test is not
    decided yet, and at the current estimates with both points at `cap` packings it would
    be (so packings are not spent on an end whose phi is plainly near the top's)."""
    if end_p(k_end, n_end, k_top, n_top) <= alpha:
        return False
    if n_end >= cap and n_top >= cap:
        return False
    proj_end = round(k_end / n_end * cap)
    proj_top = round(k_top / n_top * cap)
    return end_p(proj_end, cap, proj_top, cap) <= alpha
