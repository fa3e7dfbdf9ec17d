"""Cheap numpy checks for the per-period paths.

A control period on a 7-joint arm makes dozens of numpy calls on 7-vectors, and numpy's
Python wrappers (``np.clip``, ``ndarray.all``) cost more than the arithmetic: 1-3 us each
here against 0.3-0.5 us for a plain ufunc or ``dot``. Same results as the numpy calls they
replace.
"""

import math

import numpy as np


def all_finite(x):
    """True when every entry of the 1-D float array ``x`` is finite.

    ``x . x`` is finite only when every entry is; when it is not (a NaN, an inf, or huge
    finite entries whose squares overflow) the exact test decides.
    """
    return math.isfinite(x.dot(x)) or bool(np.isfinite(x).all())


def clip(x, lower, upper):
    """``np.clip(x, lower, upper)`` (a new array; NaN stays NaN) for ``lower <= upper``."""
    return np.minimum(np.maximum(x, lower), upper)


__all__ = ['all_finite', 'clip']
