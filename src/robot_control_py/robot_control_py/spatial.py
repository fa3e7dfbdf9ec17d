"""Rotations and wrenches: the one place for SO(3) maps, quaternions and wrench transforms.

Pure numpy (and Pinocchio's ``log3``); every layer above (laws, trajectories, the sim, the
ROS conversions, the results) uses these and writes none of them again.

Conventions (see ``laws.base``): rotation matrices map body to world; quaternions are
``[x, y, z, w]`` (geometry_msgs order); wrenches are ``[f; m]``, N and N m.
"""

import math

import numpy as np
import pinocchio as pin

#: A quaternion whose norm is off by more than this is not a unit quaternion.
QUATERNION_TOLERANCE = 1e-3


def hat(w):
    """Return the skew-symmetric matrix ``[w]``, shape (3, 3), of ``w``, shape (3,)."""
    return np.array([[0.0, -w[2], w[1]],
                     [w[2], 0.0, -w[0]],
                     [-w[1], w[0], 0.0]])


def cross(a, b):
    """3-vector cross product ``a x b`` (np.cross is slow for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def so3_exp(w):
    """Rotation matrix of a rotation vector (Rodrigues, Modern Robotics 3.2.3).

    Parameters
    ----------
    w : array_like, shape (3,)
        Rotation vector (axis times angle), rad.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    w = np.asarray(w, dtype=float)
    theta = float(np.linalg.norm(w))
    W = hat(w)
    if theta < 1e-8:
        return np.eye(3) + W + 0.5 * W @ W
    return (np.eye(3) + math.sin(theta) / theta * W
            + (1.0 - math.cos(theta)) / theta ** 2 * W @ W)


def so3_log(R):
    """Rotation vector of a rotation matrix, angle in [0, pi] (Modern Robotics 3.2.3.3).

    Parameters
    ----------
    R : array_like, shape (3, 3)
        Rotation matrix.

    Returns
    -------
    ndarray, shape (3,)
        Rotation vector ``w`` with ``so3_exp(w) == R``, rad.
    """
    return pin.log3(np.asarray(R, dtype=float))


def so3_error(R_d, R):
    """Orientation error as a rotation vector in the world frame.

    ``e_R = log(R_d R^T)``: the axis-angle rotation, expressed in the world frame, that takes
    the current orientation ``R`` to the desired ``R_d`` (``R_d = exp([e_R]) R``). It is the
    SO(3) counterpart of ``x_d - x`` (seed 000, task-space error ``x_e = x_d - x``), and its
    rate is ``w_d - w`` to first order in the error (exactly when the error axis is fixed).

    Parameters
    ----------
    R_d, R : ndarray, shape (3, 3)
        Desired and current rotation matrices (world from end effector).

    Returns
    -------
    ndarray, shape (3,)
        Rotation vector, rad, norm in [0, pi].
    """
    return pin.log3(R_d.dot(R.T))


def pose_error(p_d, R_d, p, R):
    """Pose error ``[p_d - p; log(R_d R^T)]``, shape (6,), m and rad, world frame.

    Parameters
    ----------
    p_d, p : ndarray, shape (3,)
        Desired and current end-effector positions, m.
    R_d, R : ndarray, shape (3, 3)
        Desired and current orientations.

    Returns
    -------
    ndarray, shape (6,)
    """
    return np.concatenate((p_d - p, so3_error(R_d, R)))


def pose_vector(p, R):
    """``[p; log(R)]``, shape (6,): a pose as position (m) and rotation vector (rad)."""
    out = np.empty(6)
    out[:3] = p
    out[3:] = pin.log3(np.asarray(R, dtype=float))
    return out


def rpy_matrix(rpy):
    """Rotation matrix of roll-pitch-yaw angles (URDF/ROS: ``Rz(y) Ry(p) Rx(r)``).

    Parameters
    ----------
    rpy : array_like, shape (3,)
        Roll, pitch, yaw about the fixed world x, y, z axes, rad.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def quaternion_matrix(quaternion):
    """Rotation matrix of a quaternion ``[x, y, z, w]`` (geometry_msgs order), normalised.

    Parameters
    ----------
    quaternion : array_like, shape (4,)

    Returns
    -------
    ndarray, shape (3, 3)

    Raises
    ------
    ValueError
        If the quaternion is zero or not finite.
    """
    q = np.asarray(quaternion, dtype=float).reshape(4)
    norm = np.linalg.norm(q)
    if not (np.isfinite(norm) and norm > 1e-9):
        raise ValueError(f'quaternion [x, y, z, w] must be non-zero, got {q.tolist()}')
    x, y, z, w = q / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def unit_quaternion_problem(quaternion):
    """Why ``quaternion`` ``[x, y, z, w]`` is not a unit quaternion, or None if it is.

    Unit within ``QUATERNION_TOLERANCE`` and finite.
    """
    q = np.asarray(quaternion, dtype=float).reshape(-1)
    if q.size != 4 or not np.all(np.isfinite(q)):
        return f'orientation must be 4 finite numbers [x, y, z, w], got {q.tolist()}'
    with np.errstate(over='ignore'):        # 1e308: the norm is inf, and refused
        norm = float(np.linalg.norm(q))
    if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
        return f'orientation quaternion has norm {norm:.6f}, expected 1'
    return None


def matrix_quaternion(R, previous=None):
    """Unit quaternion ``[x, y, z, w]`` of rotation ``R``, in the hemisphere of ``previous``.

    Parameters
    ----------
    R : array_like, shape (3, 3)
    previous : ndarray, shape (4,), optional
        The sign is chosen so that ``q . previous >= 0`` (no flips along a stream).

    Returns
    -------
    ndarray, shape (4,)
    """
    q = pin.Quaternion(np.asarray(R, dtype=float))
    q.normalize()
    out = np.array([q.x, q.y, q.z, q.w])
    if previous is not None and float(out @ previous) < 0.0:
        out = -out
    return out


def transform_wrench(wrench, rotation, from_point, to_point):
    """Re-express a wrench ``[f; m]`` in another frame and about another point.

    Parameters
    ----------
    wrench : array_like, shape (6,)
        ``[f; m]`` in frame A, moment about ``from_point``; N, N m.
    rotation : array_like, shape (3, 3)
        Rotation from frame A to frame B (columns: A's axes in B).
    from_point, to_point : array_like, shape (3,)
        Reference points of the moment, in frame B, m.

    Returns
    -------
    ndarray, shape (6,)
        ``[R f; R m + (from_point - to_point) x R f]`` in frame B.
    """
    w = np.asarray(wrench, dtype=float)
    R = np.asarray(rotation, dtype=float)
    f = R @ w[:3]
    out = np.empty(6)
    out[:3] = f
    out[3:] = R @ w[3:] + cross(np.asarray(from_point) - np.asarray(to_point), f)
    return out
