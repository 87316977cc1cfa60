"""From records to the paper's quantities: sliding probability with Wilson intervals."""

from __future__ import annotations

import math

import pandas as pd


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def sliding_probability(table: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """phi = slid / ok runs per grid point, with the Wilson interval and the failures."""
    rows = []
    for point, g in table.groupby(keys, sort=True):
        ok = g[g.status == "ok"]
        n, k = len(ok), int((ok.get("outcome") == "slid").sum()) if len(ok) else 0
        lo, hi = wilson(k, n)
        values = point if isinstance(point, tuple) else (point,)
        rows.append({**dict(zip(keys, values, strict=True)), "n": n, "slid": k,
                     "phi": k / n if n else math.nan, "phi_lo": lo, "phi_hi": hi,
                     "failed": int((g.status != "ok").sum())})
    return pd.DataFrame(rows)
