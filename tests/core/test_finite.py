"""`stepmpc.finite.all_finite` answers as `np.isfinite(values).all()` does: for a non-finite entry
anywhere, for values near the float range's end (whose squares or sums would overflow), and empty."""

import numpy as np
import pytest

from stepmpc.finite import all_finite


@pytest.mark.parametrize("n", [1, 3, 51, 130])
def test_all_finite_agrees_with_numpy(n):
    rng = np.random.default_rng(n)
    values = rng.normal(0.0, 1e3, n)
    assert all_finite(values)
    for bad in (np.inf, -np.inf, np.nan):
        for i in {0, n // 2, n - 1}:
            broken = values.copy()
            broken[i] = bad
            assert not all_finite(broken) and not np.isfinite(broken).all()


def test_all_finite_at_the_ends_of_the_range_and_empty():
    huge = np.full(10, np.finfo(float).max)
    assert all_finite(huge) and all_finite(-huge)
    assert all_finite(np.array([5e-324, -0.0, 0.0]))
    assert all_finite(np.zeros(0))
