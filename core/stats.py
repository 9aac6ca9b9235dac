"""Summary statistics of timing and count samples, as every report of this project gives them."""

from __future__ import annotations

import numpy as np


def median_p99(samples, scale: float = 1.0, digits: int | None = None) -> dict[str, float | None]:
    """{"median", "p99"} of `samples` times `scale` (e.g. 1e6 for seconds to microseconds),
    rounded to `digits` if given; None for both when there are no samples."""
    values = np.asarray(samples, dtype=float) * scale
    if values.size == 0:
        return {"median": None, "p99": None}
    median, p99 = float(np.median(values)), float(np.percentile(values, 99))
    if digits is not None:
        median, p99 = round(median, digits), round(p99, digits)
    return {"median": median, "p99": p99}
