"""Input checks of the pure laws: wrong size or non-finite input raises ``ValueError``.

Every law validates its inputs with these before any of its state changes, and the ROS
boundary (``robot_control_py.conversions``) reuses them, so a check is written once.
"""

import math
from typing import NamedTuple

import numpy as np

from .base import SensorWrench


def as_vector(value, size, what):
    """Return ``value`` as a finite float vector of shape ``(size,)`` or raise ValueError.

    Finiteness is checked on the sum (one reduction per cycle), which also refuses vectors
    whose entries are finite but so large (~1e308) that they overflow.
    """
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{what} must be a numeric vector of length {size}') from None
    if v.shape != (size,):
        raise ValueError(f'{what} must have shape ({size},), got {v.shape}')
    if not math.isfinite(v.sum()):
        raise ValueError(f'{what} must be finite, got {v}')
    return v


def broadcast(value, size, what, longer=()):
    """One value for every entry, or ``size`` values: a float array of shape ``(size,)``.

    Parameters
    ----------
    value : float or array_like
        A scalar, 1 value, ``size`` values, or (when its length is in ``longer``) more values
        of which the first ``size`` are used (a 6-axis gain given to a 3-axis task).
    size : int
    what : str
        Name for the message.
    longer : tuple of int
        Longer lengths that are cut to ``size``.

    Raises
    ------
    ValueError
        Not numeric, or another length.
    """
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f'{what} must be a number or {size} numbers') from None
    if v.size == 1:
        return np.full(size, v[0])
    if v.size == size:
        return v.copy()
    if v.size in longer:
        return v[:size].copy()
    raise ValueError(f'{what} must be a scalar or have shape ({size},), got ({v.size},)')


def gain_vector(value, size, what, allow_zero=True, allow_inf=False):
    """Broadcast a scalar or per-axis gain to shape ``(size,)``; reject negative/non-finite.

    ``allow_inf`` accepts ``+inf`` (limits such as an integrator clamp); NaN is always refused.
    """
    v = broadcast(value, size, what)
    if np.any(np.isnan(v)) or (not allow_inf and not np.all(np.isfinite(v))):
        raise ValueError(f'{what} must be finite, got {v}')
    if np.any(v < 0.0) or (not allow_zero and np.any(v == 0.0)):
        raise ValueError(f'{what} must be {"" if allow_zero else "strictly "}positive, got {v}')
    return v.copy()


def check_state(state, n):
    """Validate a ``RobotState``; return ``(q, dq)``, each shape (n,), or raise ValueError."""
    q = as_vector(getattr(state, 'q', None), n, 'state.q')
    dq = as_vector(getattr(state, 'dq', None), n, 'state.dq')
    t = getattr(state, 't', 0.0)
    if not math.isfinite(float(t)):
        raise ValueError(f'state.t must be finite, got {t}')
    return q, dq


def check_rotation(R, what='rotation', tol=1e-6):
    """Return ``R`` as a (3, 3) rotation matrix or raise ValueError (tolerance on R R^T = I)."""
    try:
        R = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{what} must be a 3x3 rotation matrix') from None
    if R.shape != (3, 3) or not math.isfinite(R.sum()):
        raise ValueError(f'{what} must be a finite 3x3 rotation matrix, got shape {R.shape}')
    _check_orthonormal(R, what, tol)
    return R


def _check_orthonormal(R, what, tol):
    # Plain float arithmetic on the 9 entries: cheaper than numpy for a 3x3.
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = R.tolist()
    det = a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)
    gram = (a0 * a0 + a1 * a1 + a2 * a2 - 1.0, b0 * b0 + b1 * b1 + b2 * b2 - 1.0,
            c0 * c0 + c1 * c1 + c2 * c2 - 1.0, a0 * b0 + a1 * b1 + a2 * b2,
            a0 * c0 + a1 * c1 + a2 * c2, b0 * c0 + b1 * c1 + b2 * c2)
    # Written so that NaN fails too: this check also covers the matrix's finiteness.
    if not (det > 0.0 and max(gram) <= tol and min(gram) >= -tol):
        if not np.all(np.isfinite(R)):
            raise ValueError(f'{what} must be finite, got {R.tolist()}')
        raise ValueError(f'{what} is not a rotation matrix (R R^T != I or det < 0)')


def shaped(value, shape, what):
    """Return ``value`` as a float array of ``shape`` or raise ValueError (no finiteness check).

    Pair it with ``require_finite``, which checks several arrays in one reduction.
    """
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{what} must be numeric with shape {shape}') from None
    if v.shape != shape:
        raise ValueError(f'{what} must have shape {shape}, got {v.shape}')
    return v


def require_finite(arrays, names):
    """Raise ValueError unless every array of ``arrays`` is finite.

    Parameters
    ----------
    arrays : sequence of ndarray
        1-D arrays (pass ``R.ravel()`` for a matrix).
    names : sequence of str
        Their names, for the message.

    Notes
    -----
    One concatenation and one sum cover all arrays, which also refuses entries so large
    (~1e308) that they overflow; the culprit is looked up only on failure.
    """
    if math.isfinite(np.concatenate(arrays).sum()):
        return
    for name, a in zip(names, arrays):
        if not np.all(np.isfinite(a)):
            raise ValueError(f'{name} must be finite, got {a}')
    raise ValueError(f'{", ".join(names)}: values too large (their sum overflows)')


_STATE_FIELDS = ('state.q', 'state.dq')
_REFERENCE_FIELDS = ('reference.position', 'reference.twist', 'reference.accel',
                     'reference.wrench')


class CheckedTaskReference(NamedTuple):
    """A validated task reference (the fields of ``laws.base.TaskReference``).

    Attributes
    ----------
    position : ndarray, shape (3,)
        m, world frame.
    rotation : ndarray, shape (3, 3)
        World from EE.
    twist, accel, wrench : ndarray, shape (6,)
        ``[v; w]`` (m/s, rad/s), ``[a; alpha]``, ``[f; m]`` (N, N m), world frame.
    motion_axes : ndarray of bool, shape (6,)
        True = motion controlled.
    """

    position: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    wrench: np.ndarray
    motion_axes: np.ndarray


def check_task_reference(ref, state=None):
    """Validate a ``TaskReference``.

    Parameters
    ----------
    ref : TaskReference
        Or any object with its attributes.
    state : (ndarray, ndarray), optional
        The measured ``(q, dq)``, already shaped: their finiteness is checked in the same
        reduction as the reference's.

    Returns
    -------
    CheckedTaskReference

    Raises
    ------
    ValueError
        On a wrong size, a non-finite value or a non-rotation matrix.
    """
    p = shaped(getattr(ref, 'position', None), (3,), 'reference.position')
    R = shaped(getattr(ref, 'rotation', None), (3, 3), 'reference.rotation')
    twist = shaped(getattr(ref, 'twist', None), (6,), 'reference.twist')
    accel = shaped(getattr(ref, 'accel', None), (6,), 'reference.accel')
    wrench = shaped(getattr(ref, 'wrench', None), (6,), 'reference.wrench')
    # The rotation's finiteness is part of its orthonormality check.
    if state is None:
        require_finite((p, twist, accel, wrench), _REFERENCE_FIELDS)
    else:
        require_finite((state[0], state[1], p, twist, accel, wrench),
                       _STATE_FIELDS + _REFERENCE_FIELDS)
    _check_orthonormal(R, 'reference.rotation', 1e-6)
    axes = np.asarray(getattr(ref, 'motion_axes', None))
    if axes.shape != (6,):
        raise ValueError(f'reference.motion_axes must have shape (6,), got {axes.shape}')
    if axes.dtype != bool:
        axes = axes.astype(bool)
    return CheckedTaskReference(p, R, twist, accel, wrench, axes)


def check_wrench(wrench, required=False):
    """Validate a measured wrench ``[f; m]`` (applied to the environment).

    Parameters
    ----------
    wrench : array_like, shape (6,), or SensorWrench, or None
        World-aligned at the EE point, or the raw sensor reading (``laws.base``).
    required : bool
        Refuse None.

    Returns
    -------
    ndarray, shape (6,), or SensorWrench, or None
        None when ``wrench`` is None and not ``required``.
    """
    if wrench is None:
        if required:
            raise ValueError('this law needs the measured wrench (6,), got None')
        return None
    if isinstance(wrench, SensorWrench):
        return SensorWrench(as_vector(wrench.wrench, 6, 'wrench'))
    return as_vector(wrench, 6, 'wrench')
