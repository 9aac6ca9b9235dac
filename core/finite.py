"""One finiteness test for the per-tick checks (packets, commands, the TSC's inputs).

`np.isfinite(values).all()` makes a boolean array and reduces it through numpy's Python-level
`_methods._all`: about three times the cost of one BLAS dot product on these small vectors, and
the checks run several times a tick on both sides of the link.
"""

from __future__ import annotations

import math

import numpy as np


def all_finite(values: np.ndarray) -> bool:
    """Whether every entry of the float array `values` (1-D) is finite: the dot product with a
    zero vector is 0 when every entry is finite (0 x finite = 0, and the sum of zeros cannot
    overflow) and NaN as soon as one is infinite or NaN (0 x inf = NaN, NaN propagates). The same
    answer as `np.isfinite(values).all()`, in one call."""
    return math.isfinite(values.dot(_zeros(values.shape[0])))


_ZEROS: dict[int, np.ndarray] = {}


def _zeros(n: int) -> np.ndarray:
    """A read-only zero vector of length n, made once per length."""
    zeros = _ZEROS.get(n)
    if zeros is None:
        zeros = _ZEROS[n] = np.zeros(n)
        zeros.setflags(write=False)
    return zeros
