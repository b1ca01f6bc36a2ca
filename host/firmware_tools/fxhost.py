"""Host-side twins of the firmware fixed-point helpers (float -> scaled integers)."""
from __future__ import annotations

import math


def gain_from_float(k: float) -> tuple[int, int]:
    """(mantissa, shift) with K = m * 2**-shift, |m| in [2**13, 2**14) (14-bit precision).

    Raises ValueError for NaN/inf or |k| >= 2**14."""
    if not math.isfinite(k):
        raise ValueError(f"gain {k!r} is not finite")
    if k == 0:
        return (0, 0)
    a = abs(k)
    if a >= 16384:
        raise ValueError(f"gain {k!r} too large (|k| must be < 16384)")
    s = 0
    while a * (1 << s) < 8192 and s < 44:
        s += 1
    m = int(round(k * (1 << s)))
    if abs(m) >= 16384:
        s -= 1
        m = int(round(k * (1 << s)))
    return (m, s)
