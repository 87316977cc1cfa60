"""Numbers as the findings' text lines print them."""

from __future__ import annotations

import math
from typing import Any


def num(x: Any, fmt: str = ".3g") -> str:
    """x formatted, or '-' for None and non-finite floats."""
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:{fmt}}"
