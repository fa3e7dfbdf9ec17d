"""robot_control_py.numeric: the cheap checks give what the numpy calls they replace give."""

import numpy as np
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from robot_control_py.numeric import all_finite, clip

#: Any float64, NaN, infinities and values whose squares overflow included.
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, st.integers(0, 9), elements=FLOATS))
def test_all_finite_is_the_exact_test(x):
    assert all_finite(x) == bool(np.isfinite(x).all())


def test_all_finite_on_the_edges():
    assert all_finite(np.full(7, 1e200))          # the squares overflow, the entries are fine
    assert all_finite(np.array([1.7e308, -1.7e308]))
    assert not all_finite(np.array([0.0, np.nan]))
    assert not all_finite(np.array([np.inf, -np.inf]))    # inf - inf is NaN: still caught
    assert all_finite(np.zeros(0))


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, 7, elements=FLOATS), st.floats(-1e3, 0.0), st.floats(0.0, 1e3))
def test_clip_is_np_clip(x, lower, upper):
    np.testing.assert_array_equal(clip(x, lower, upper), np.clip(x, lower, upper))
    lo, hi = np.full(7, lower), np.linspace(upper, upper + 1.0, 7)
    np.testing.assert_array_equal(clip(x, lo, hi), np.clip(x, lo, hi))
