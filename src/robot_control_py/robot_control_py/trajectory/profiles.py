"""Time scalings and trajectory segments (pure numpy, no rclpy).

A trajectory is a sequence of segments. Every segment has

* ``t0`` (s, absolute start time), ``duration`` (s) and ``t_end``;
* ``kind``: ``'joint'`` or ``'task'``;
* ``sample(t)``: joint segments return ``(q, dq, ddq)``, arrays of shape
  ``(n,)`` in rad, rad/s, rad/s^2; task segments return a
  :class:`~robot_control_py.laws.base.TaskReference` (world frame, twist and
  acceleration ordered ``[linear; angular]``);
* ``reference(t)``: the same as a ``JointReference`` or ``TaskReference``;
* ``end_reference()``: the set-point at ``t_end`` (used to chain segments).

Outside ``[t0, t_end]`` a segment is clamped: before the start it holds its
start point, after the end its end point, both with zero velocity and
acceleration.

Joint segments also give ``position_range()``, ``peak_velocity()`` and
``peak_acceleration()`` (per joint, analytic) for :mod:`.validation`.

Time scalings ``s(t)`` from 0 to 1 follow Modern Robotics (Lynch and Park),
chapter 9.2: cubic and quintic (minimum jerk) polynomials (9.2.2.1), the trapezoidal
velocity profile (9.2.2.2). Via-point splines follow chapter 9.3.
"""

import bisect
import math

import numpy as np

from ..laws.base import JointReference, TaskReference
from ..spatial import so3_exp, so3_log
from .validation import TrajectoryError, check_duration


# ---------------------------------------------------------------- time scalings

def _smoothstep(x):
    """Quintic 10x^3 - 15x^4 + 6x^5 and its first two derivatives in x."""
    return (x ** 3 * (10.0 + x * (-15.0 + 6.0 * x)),
            30.0 * x ** 2 * (1.0 - x) ** 2,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


class TimeScaling:
    """A scalar time scaling ``s(tau)`` from ``s(0) = 0`` to ``s(T) = 1``.

    Calling it returns ``(s, ds/dt, d2s/dt2)`` (1, 1/s, 1/s^2) at ``tau``
    seconds after the start, clamped to ``[0, T]`` (at rest outside).
    """

    duration = 0.0

    def __call__(self, tau):
        if tau < 0.0:
            return 0.0, 0.0, 0.0
        if tau > self.duration:
            return 1.0, 0.0, 0.0
        return self._eval(tau)

    def _eval(self, tau):
        raise NotImplementedError

    def peak_velocity(self):
        """Largest ``|ds/dt|``, 1/s."""
        raise NotImplementedError

    def peak_acceleration(self):
        """Largest ``|d2s/dt2|``, 1/s^2."""
        raise NotImplementedError


class CubicScaling(TimeScaling):
    """Cubic time scaling ``s = 3 x^2 - 2 x^3``, ``x = tau / T`` (Modern Robotics 9.2.2.1).

    Rest to rest; the acceleration jumps at both ends.

    Parameters
    ----------
    duration : float
        Duration ``T``, s.
    """

    def __init__(self, duration):
        self.duration = check_duration(duration, 'cubic time scaling')

    def _eval(self, tau):
        T = self.duration
        x = tau / T
        return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x) / T, (6.0 - 12.0 * x) / T ** 2

    def peak_velocity(self):
        return 1.5 / self.duration

    def peak_acceleration(self):
        return 6.0 / self.duration ** 2


class QuinticScaling(TimeScaling):
    """Quintic (minimum-jerk) time scaling ``s = 10 x^3 - 15 x^4 + 6 x^5``.

    Zero velocity and acceleration at both ends; peak velocity ``1.875 / T``
    at mid-time, peak acceleration ``(10 / sqrt(3)) / T^2`` (Modern Robotics 9.2.2.1).

    Parameters
    ----------
    duration : float
        Duration ``T``, s.
    """

    def __init__(self, duration):
        self.duration = check_duration(duration, 'quintic time scaling')

    def _eval(self, tau):
        T = self.duration
        s, ds, dds = _smoothstep(tau / T)
        return s, ds / T, dds / T ** 2

    def peak_velocity(self):
        return 1.875 / self.duration

    def peak_acceleration(self):
        return 10.0 / math.sqrt(3.0) / self.duration ** 2


class TrapezoidalScaling(TimeScaling):
    """Trapezoidal velocity profile (Modern Robotics 9.2.2.2), in units of ``s``.

    Constant acceleration ``a`` to the cruise velocity ``v``, cruise, constant
    deceleration. ``T = 1/v + v/a``. When ``v^2 > a`` the cruise velocity is
    never reached and the profile is triangular: peak ``sqrt(a)``, ``T = 2/sqrt(a)``.

    Parameters
    ----------
    velocity : float
        Cruise velocity of ``s``, 1/s.
    acceleration : float
        Acceleration of ``s``, 1/s^2.
    """

    def __init__(self, velocity, acceleration):
        v, a = float(velocity), float(acceleration)
        if not (math.isfinite(v) and v > 0.0 and math.isfinite(a) and a > 0.0):
            raise TrajectoryError(
                f'trapezoidal profile needs a positive velocity and acceleration, got {v}, {a}')
        self.triangular = v * v > a
        if self.triangular:
            v = math.sqrt(a)
        self.velocity, self.acceleration = v, a
        self.t_blend = v / a
        self.duration = 1.0 / v + v / a

    @classmethod
    def for_limits(cls, distances, v_max, a_max, duration=None):
        """Synchronised profile for several coordinates moving together.

        Every coordinate ``i`` moves ``distances[i] * s(t)``; the profile is the
        fastest one with ``|distances[i]| * ds/dt <= v_max[i]`` and
        ``|distances[i]| * d2s/dt2 <= a_max[i]`` for all ``i``, so all
        coordinates start and finish together (a straight line in joint space).
        For one coordinate ``T = d/v + v/a`` (or ``2 sqrt(d/a)`` if triangular).

        Parameters
        ----------
        distances : array_like, shape (n,)
            Distance of each coordinate (rad or m; sign ignored).
        v_max, a_max : float or array_like, shape (n,)
            Velocity and acceleration limits of each coordinate (positive).
        duration : float, optional
            Stretch the profile to last exactly this long (s, at least the
            minimum time) by lowering the cruise velocity.

        Returns
        -------
        TrapezoidalScaling
        """
        d = np.abs(np.asarray(distances, dtype=float).reshape(-1))
        v = np.broadcast_to(np.asarray(v_max, dtype=float), d.shape)
        a = np.broadcast_to(np.asarray(a_max, dtype=float), d.shape)
        if np.any(~(v > 0.0)) or np.any(~(a > 0.0)):
            raise TrajectoryError('trapezoidal profile: velocity and acceleration limits must '
                                  f'be positive, got {v.tolist()} and {a.tolist()}')
        moving = d > 1e-12
        if not np.any(moving):
            if duration is None:
                raise TrajectoryError(
                    'trapezoidal profile: the target equals the start, nothing to move; '
                    'give a duration or use a hold')
            T = check_duration(duration, 'trapezoidal profile')
            return cls(2.0 / T, 4.0 / T ** 2)
        sv = float(np.min(v[moving] / d[moving]))
        sa = float(np.min(a[moving] / d[moving]))
        fastest = cls(sv, sa)
        if duration is None:
            return fastest
        T = check_duration(duration, 'trapezoidal profile')
        if T < fastest.duration * (1.0 - 1e-12):
            raise TrajectoryError(
                f'trapezoidal profile: {T:g} s is too short, the limits need at least '
                f'{fastest.duration:.4g} s; raise the duration or the limits')
        # Smaller root of v^2 - a T v + a = 0, i.e. 1/v + v/a = T.
        disc = max(0.0, sa * sa * T * T - 4.0 * sa)
        sv = (sa * T - math.sqrt(disc)) / 2.0
        return cls(sv, sa)

    def _eval(self, tau):
        v, a, tb, T = self.velocity, self.acceleration, self.t_blend, self.duration
        if tau < tb:
            return 0.5 * a * tau * tau, a * tau, a
        if tau <= T - tb:
            return v * (tau - 0.5 * tb), v, 0.0
        r = T - tau
        return 1.0 - 0.5 * a * r * r, a * r, -a

    def peak_velocity(self):
        return self.velocity

    def peak_acceleration(self):
        return self.acceleration


# ---------------------------------------------------------------- joint segments

class JointSegment:
    """Base class of joint-space segments.

    Subclasses implement ``_eval(tau)`` for ``tau`` in ``[0, duration]`` and the
    three range methods. Attributes: ``t0`` (s), ``duration`` (s), ``n``.
    """

    kind = 'joint'
    t0 = 0.0
    duration = 0.0
    n = 0

    @property
    def t_end(self):
        """End time, s."""
        return self.t0 + self.duration

    def sample(self, t):
        """Set-point at time ``t``.

        Parameters
        ----------
        t : float
            Absolute time, s.

        Returns
        -------
        q, dq, ddq : ndarray, shape (n,)
            Position (rad), velocity (rad/s), acceleration (rad/s^2); clamped
            (at rest) outside ``[t0, t_end]``.
        """
        tau = t - self.t0
        if tau < 0.0 or tau > self.duration:
            q = self._eval(0.0 if tau < 0.0 else self.duration)[0]
            return q, np.zeros(self.n), np.zeros(self.n)
        return self._eval(tau)

    def reference(self, t):
        """Return ``sample(t)`` as a ``JointReference``."""
        return JointReference(*self.sample(t))

    def end_reference(self):
        """Set-point at ``t_end`` (not clamped), a ``JointReference``."""
        return JointReference(*self._eval(self.duration))

    def position_range(self):
        """Lowest and highest position of each joint over the segment, each (n,), rad."""
        raise NotImplementedError

    def peak_velocity(self):
        """Largest ``|dq|`` of each joint over the segment, shape (n,), rad/s."""
        raise NotImplementedError

    def peak_acceleration(self):
        """Largest ``|ddq|`` of each joint over the segment, shape (n,), rad/s^2."""
        raise NotImplementedError

    def __repr__(self):
        return f'{type(self).__name__}(t0={self.t0:g}, duration={self.duration:g}, n={self.n})'


def _vec(x, n=None, what='vector'):
    v = np.asarray(x, dtype=float).reshape(-1).copy()
    if n is not None and v.size != n:
        raise TrajectoryError(f'{what} has {v.size} values, expected {n}')
    if not np.all(np.isfinite(v)):
        raise TrajectoryError(f'{what} has non-finite values: {v.tolist()}')
    return v


class Hold(JointSegment):
    """Hold a joint position at rest.

    Parameters
    ----------
    q : array_like, shape (n,)
        Held position, rad.
    duration : float
        Duration, s.
    t0 : float
        Start time, s.
    """

    def __init__(self, q, duration, t0=0.0):
        self.q = _vec(q, what='hold position')
        self.n = self.q.size
        self.duration = check_duration(duration, 'hold')
        self.t0 = float(t0)

    def _eval(self, tau):
        return self.q.copy(), np.zeros(self.n), np.zeros(self.n)

    def position_range(self):
        return self.q.copy(), self.q.copy()

    def peak_velocity(self):
        return np.zeros(self.n)

    def peak_acceleration(self):
        return np.zeros(self.n)


class Polynomial(JointSegment):
    """One polynomial per joint in ``tau = t - t0``.

    Parameters
    ----------
    coeffs : array_like, shape (n, k)
        Coefficients in ascending powers: ``q_j(tau) = sum_i coeffs[j, i] tau^i``.
    duration : float
        Duration, s.
    t0 : float
        Start time, s.
    """

    def __init__(self, coeffs, duration, t0=0.0):
        c = np.atleast_2d(np.asarray(coeffs, dtype=float))
        if c.ndim != 2 or not np.all(np.isfinite(c)):
            raise TrajectoryError(f'polynomial coefficients must be a finite (n, k) array, '
                                  f'got shape {c.shape}')
        if c.shape[1] < 4:      # pad so that the third derivative exists
            c = np.hstack([c, np.zeros((c.shape[0], 4 - c.shape[1]))])
        self.c0 = c
        self.c1 = c[:, 1:] * np.arange(1, c.shape[1])
        self.c2 = self.c1[:, 1:] * np.arange(1, c.shape[1] - 1)
        self.c3 = self.c2[:, 1:] * np.arange(1, c.shape[1] - 2)
        self.n = c.shape[0]
        self.duration = check_duration(duration, type(self).__name__.lower())
        self.t0 = float(t0)

    @staticmethod
    def _val(c, x):
        y = c[:, -1].copy()
        for i in range(c.shape[1] - 2, -1, -1):
            y = y * x + c[:, i]
        return y

    def _eval(self, tau):
        return self._val(self.c0, tau), self._val(self.c1, tau), self._val(self.c2, tau)

    def _extremes(self, c, dc):
        """Min and max over [0, T] of each row polynomial ``c`` with derivative ``dc``."""
        T = self.duration
        lo, hi = np.empty(self.n), np.empty(self.n)
        for j in range(self.n):
            cand = [0.0, T]
            d = np.trim_zeros(dc[j], 'b')
            if d.size > 1:
                for r in np.roots(d[::-1]):
                    if abs(r.imag) <= 1e-9 * max(1.0, T) and 0.0 < r.real < T:
                        cand.append(r.real)
            vals = np.polynomial.polynomial.polyval(np.array(cand), c[j])
            lo[j], hi[j] = vals.min(), vals.max()
        return lo, hi

    def position_range(self):
        return self._extremes(self.c0, self.c1)

    def peak_velocity(self):
        lo, hi = self._extremes(self.c1, self.c2)
        return np.maximum(-lo, hi)

    def peak_acceleration(self):
        lo, hi = self._extremes(self.c2, self.c3)
        return np.maximum(-lo, hi)


class Cubic(Polynomial):
    """Cubic polynomial from ``(q0, dq0)`` to ``(q1, dq1)`` in ``duration``.

    With zero boundary velocities this is the cubic time scaling of Modern
    Robotics 9.2.2.1 applied to ``q1 - q0``; the acceleration is not zero at
    the ends.

    Parameters
    ----------
    q0, q1 : array_like, shape (n,)
        Start and end positions, rad.
    duration : float
        Duration ``T``, s.
    dq0, dq1 : array_like, shape (n,), optional
        Start and end velocities, rad/s (default zero).
    t0 : float
        Start time, s.
    """

    def __init__(self, q0, q1, duration, dq0=None, dq1=None, t0=0.0):
        q0 = _vec(q0, what='start position')
        n = q0.size
        q1 = _vec(q1, n, 'target position')
        v0 = np.zeros(n) if dq0 is None else _vec(dq0, n, 'start velocity')
        v1 = np.zeros(n) if dq1 is None else _vec(dq1, n, 'end velocity')
        T = check_duration(duration, 'cubic')
        d = q1 - q0
        c = np.stack([q0, v0,
                      (3.0 * d - (2.0 * v0 + v1) * T) / T ** 2,
                      (-2.0 * d + (v0 + v1) * T) / T ** 3], axis=1)
        super().__init__(c, T, t0)


class Quintic(Polynomial):
    """Quintic polynomial with boundary positions, velocities and accelerations.

    With zero boundary velocities and accelerations this is the minimum-jerk
    point-to-point motion (Modern Robotics 9.2.2.1): peak velocity
    ``1.875 |q1 - q0| / T`` at ``T / 2``.

    Parameters
    ----------
    q0, q1 : array_like, shape (n,)
        Start and end positions, rad.
    duration : float
        Duration ``T``, s.
    dq0, dq1 : array_like, shape (n,), optional
        Start and end velocities, rad/s (default zero).
    ddq0, ddq1 : array_like, shape (n,), optional
        Start and end accelerations, rad/s^2 (default zero).
    t0 : float
        Start time, s.
    """

    def __init__(self, q0, q1, duration, dq0=None, dq1=None, ddq0=None, ddq1=None, t0=0.0):
        q0 = _vec(q0, what='start position')
        n = q0.size
        q1 = _vec(q1, n, 'target position')
        z = np.zeros(n)
        v0 = z if dq0 is None else _vec(dq0, n, 'start velocity')
        v1 = z if dq1 is None else _vec(dq1, n, 'end velocity')
        a0 = z if ddq0 is None else _vec(ddq0, n, 'start acceleration')
        a1 = z if ddq1 is None else _vec(ddq1, n, 'end acceleration')
        T = check_duration(duration, 'quintic')
        d = q1 - q0
        c = np.stack([
            q0, v0, 0.5 * a0,
            (20.0 * d - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T ** 2) / (2 * T ** 3),
            (-30.0 * d + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T ** 2)
            / (2 * T ** 4),
            (12.0 * d - 6.0 * (v1 + v0) * T + (a1 - a0) * T ** 2) / (2 * T ** 5)], axis=1)
        super().__init__(c, T, t0)


class Trapezoidal(JointSegment):
    """Synchronised trapezoidal-velocity motion from ``q0`` to ``q1``, rest to rest.

    All joints follow one :class:`TrapezoidalScaling` (a straight line in joint
    space), the fastest that keeps every joint within its velocity and
    acceleration limits, so they all finish together. The joint that limits
    both takes ``T = d/v + v/a``; when the distance is short
    (``d < v^2 / a``) the profile is triangular, ``T = 2 sqrt(d / a)``.

    Parameters
    ----------
    q0, q1 : array_like, shape (n,)
        Start and end positions, rad.
    v_max, a_max : float or array_like, shape (n,)
        Velocity (rad/s) and acceleration (rad/s^2) limits per joint.
    t0 : float
        Start time, s.
    duration : float, optional
        Stretch to exactly this duration, s (at least the minimum time).
    """

    def __init__(self, q0, q1, v_max, a_max, t0=0.0, duration=None):
        self.q0 = _vec(q0, what='start position')
        self.n = self.q0.size
        self.q1 = _vec(q1, self.n, 'target position')
        self.delta = self.q1 - self.q0
        self.scaling = TrapezoidalScaling.for_limits(self.delta, v_max, a_max, duration)
        self.duration = self.scaling.duration
        self.t0 = float(t0)

    @property
    def triangular(self):
        """True when the cruise velocity is never reached."""
        return self.scaling.triangular

    def _eval(self, tau):
        s, ds, dds = self.scaling(tau)
        return self.q0 + s * self.delta, ds * self.delta, dds * self.delta

    def position_range(self):
        return np.minimum(self.q0, self.q1), np.maximum(self.q0, self.q1)

    def peak_velocity(self):
        return np.abs(self.delta) * self.scaling.peak_velocity()

    def peak_acceleration(self):
        return np.abs(self.delta) * self.scaling.peak_acceleration()


def via_point_velocities(times, positions, dq0=None, dq1=None):
    """Via-point velocities by the heuristic of Craig (Modern Robotics 9.3).

    At an interior via point, a joint's velocity is the mean of the slopes of
    the two adjacent straight segments when they have the same sign, and zero
    when the joint reverses (or pauses) there.

    Parameters
    ----------
    times : array_like, shape (m,)
        Knot times, s, strictly increasing.
    positions : array_like, shape (m, n)
        Knot positions, rad.
    dq0, dq1 : array_like, shape (n,), optional
        Velocities at the first and last knot, rad/s (default zero).

    Returns
    -------
    ndarray, shape (m, n)
        Knot velocities, rad/s.
    """
    t = np.asarray(times, dtype=float)
    Q = np.asarray(positions, dtype=float)
    slopes = np.diff(Q, axis=0) / np.diff(t)[:, None]
    V = np.zeros_like(Q)
    left, right = slopes[:-1], slopes[1:]
    V[1:-1] = np.where(left * right > 0.0, 0.5 * (left + right), 0.0)
    if dq0 is not None:
        V[0] = dq0
    if dq1 is not None:
        V[-1] = dq1
    return V


def spline_velocities(times, positions, dq0=None, dq1=None):
    """Knot velocities of the clamped cubic spline (C2: continuous acceleration).

    Solves the tridiagonal system that makes the acceleration of adjacent
    cubic Hermite pieces equal at every interior knot, with the end
    velocities fixed ("clamped"; zero by default, so the motion is rest to rest).

    Parameters
    ----------
    times : array_like, shape (m,)
        Knot times, s, strictly increasing.
    positions : array_like, shape (m, n)
        Knot positions, rad.
    dq0, dq1 : array_like, shape (n,), optional
        Velocities at the first and last knot, rad/s (default zero).

    Returns
    -------
    ndarray, shape (m, n)
        Knot velocities, rad/s.
    """
    t = np.asarray(times, dtype=float)
    Q = np.asarray(positions, dtype=float)
    m, n = Q.shape
    V = np.zeros((m, n))
    if dq0 is not None:
        V[0] = dq0
    if dq1 is not None:
        V[-1] = dq1
    if m < 3:
        return V
    h = np.diff(t)
    d = np.diff(Q, axis=0)
    A = np.zeros((m - 2, m - 2))
    b = 3.0 * (d[:-1] / h[:-1, None] ** 2 + d[1:] / h[1:, None] ** 2)
    for k in range(1, m - 1):
        i = k - 1
        A[i, i] = 2.0 * (1.0 / h[k - 1] + 1.0 / h[k])
        if i > 0:
            A[i, i - 1] = 1.0 / h[k - 1]
        if i < m - 3:
            A[i, i + 1] = 1.0 / h[k]
    b[0] -= V[0] / h[0]
    b[-1] -= V[-1] / h[-1]
    V[1:-1] = np.linalg.solve(A, b)
    return V


class ViaPoints(JointSegment):
    """Spline through via points with continuous velocity (Modern Robotics 9.3).

    A JointTrajectory-like list of knots, one cubic or quintic piece between
    consecutive knots. Knot velocities come from ``velocities`` when given,
    else from ``method``:

    * ``'cubic'``: Craig's heuristic (:func:`via_point_velocities`), C1;
    * ``'quintic'``: the same velocities, and accelerations by central
      differences of them (zero at the ends), C2;
    * ``'spline'``: the clamped cubic spline (:func:`spline_velocities`), C2.

    Parameters
    ----------
    times : array_like, shape (m,)
        Absolute knot times, s, strictly increasing; ``times[0]`` is the start.
    positions : array_like, shape (m, n)
        Knot positions, rad; ``positions[0]`` is the start position.
    method : {'cubic', 'quintic', 'spline'}
    velocities : array_like, shape (m, n), optional
        Knot velocities, rad/s (overrides ``method``'s choice).
    dq0, dq1 : array_like, shape (n,), optional
        Start and end velocities, rad/s (default zero).
    ddq0, ddq1 : array_like, shape (n,), optional
        Start and end accelerations for ``'quintic'``, rad/s^2 (default zero).
    accelerations : array_like, shape (m, n), optional
        Knot accelerations for ``'quintic'``, rad/s^2 (override the central differences
        and ``ddq0``, ``ddq1``): each piece is then the quintic with the given position,
        velocity and acceleration at both knots (C2 through the given values).
    """

    METHODS = ('cubic', 'quintic', 'spline')

    def __init__(self, times, positions, method='cubic', velocities=None,
                 dq0=None, dq1=None, ddq0=None, ddq1=None, accelerations=None):
        if method not in self.METHODS:
            raise TrajectoryError(
                f"via points: method must be one of {', '.join(self.METHODS)}, got '{method}'")
        t = np.asarray(times, dtype=float).reshape(-1)
        Q = np.atleast_2d(np.asarray(positions, dtype=float))
        if t.size < 2 or Q.shape[0] != t.size:
            raise TrajectoryError(
                f'via points: need at least 2 knots with one time each, got {t.size} times '
                f'and {Q.shape[0]} positions')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(Q))):
            raise TrajectoryError('via points: times and positions must be finite')
        if np.any(np.diff(t) <= 0.0):
            raise TrajectoryError('via points: knot times must increase strictly')
        n = Q.shape[1]
        if velocities is not None:
            V = np.asarray(velocities, dtype=float).reshape(t.size, n)
        elif method == 'spline':
            V = spline_velocities(t, Q, dq0, dq1)
        else:
            V = via_point_velocities(t, Q, dq0, dq1)
        self.method, self.times, self.positions, self.velocities = method, t, Q, V
        self.n, self.t0, self.duration = n, float(t[0]), float(t[-1] - t[0])
        if accelerations is not None and method != 'quintic':
            raise TrajectoryError(f"via points: knot accelerations need the quintic method, "
                                  f"got '{method}'")
        if method == 'quintic':
            if accelerations is not None:
                A = np.asarray(accelerations, dtype=float).reshape(t.size, n)
                if not np.all(np.isfinite(A)):
                    raise TrajectoryError('via points: knot accelerations must be finite')
            else:
                A = np.zeros_like(Q)
                A[1:-1] = (V[2:] - V[:-2]) / (t[2:] - t[:-2])[:, None]
                if ddq0 is not None:
                    A[0] = ddq0
                if ddq1 is not None:
                    A[-1] = ddq1
            self.accelerations = A
            self.pieces = [Quintic(Q[k], Q[k + 1], t[k + 1] - t[k], V[k], V[k + 1],
                                   A[k], A[k + 1], t0=t[k]) for k in range(t.size - 1)]
        else:
            self.accelerations = None
            self.pieces = [Cubic(Q[k], Q[k + 1], t[k + 1] - t[k], V[k], V[k + 1], t0=t[k])
                           for k in range(t.size - 1)]

    def _eval(self, tau):
        t = self.t0 + tau
        k = min(max(bisect.bisect_right(self.times, t) - 1, 0), len(self.pieces) - 1)
        piece = self.pieces[k]
        return piece._eval(t - piece.t0)

    def position_range(self):
        ranges = [p.position_range() for p in self.pieces]
        return (np.min([r[0] for r in ranges], axis=0), np.max([r[1] for r in ranges], axis=0))

    def peak_velocity(self):
        return np.max([p.peak_velocity() for p in self.pieces], axis=0)

    def peak_acceleration(self):
        return np.max([p.peak_acceleration() for p in self.pieces], axis=0)


# ---------------------------------------------------------------- task segments

def _pose(p, R, what):
    p = _vec(p, 3, f'{what} position')
    R = np.asarray(R, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(R)):
        raise TrajectoryError(f'{what} rotation has non-finite entries')
    if np.linalg.norm(R.T @ R - np.eye(3)) > 1e-6 or np.linalg.det(R) < 0.0:
        raise TrajectoryError(f'{what} rotation is not a rotation matrix (R^T R = I, det R = 1)')
    return p, R


class TaskSegment:
    """Base class of task-space segments (world frame).

    Every task segment carries a desired wrench (the wrench the end effector
    applies to the environment, ``[f; m]``, N and N m) and the per-axis
    selection ``motion_axes`` (True = motion controlled, False = force
    controlled). The wrench can ramp from ``wrench_start`` to ``wrench`` with a
    quintic over the first ``wrench_ramp`` seconds.

    Subclasses set ``duration`` and implement ``_eval(tau) -> (p, R, twist, accel)``.

    Parameters
    ----------
    duration : float
        Duration, s.
    t0 : float
        Start time, s.
    wrench : array_like, shape (6,), optional
        Desired wrench ``[fx fy fz mx my mz]`` (default zero).
    motion_axes : array_like of bool, shape (6,), optional
        ``[x y z rx ry rz]`` selection (default all True).
    wrench_start : array_like, shape (6,), optional
        Wrench at ``t0`` (default: ``wrench``, no ramp).
    wrench_ramp : float
        Duration of the wrench ramp, s (0: the wrench steps at ``t0``).
    """

    kind = 'task'

    def __init__(self, duration, t0=0.0, wrench=None, motion_axes=None,
                 wrench_start=None, wrench_ramp=0.0):
        self.duration = check_duration(duration, type(self).__name__)
        self.t0 = float(t0)
        self.wrench = np.zeros(6) if wrench is None else _vec(wrench, 6, 'wrench')
        self.wrench_start = (self.wrench.copy() if wrench_start is None
                             else _vec(wrench_start, 6, 'start wrench'))
        axes = np.ones(6, dtype=bool) if motion_axes is None else np.asarray(motion_axes)
        if axes.shape != (6,) or axes.dtype != bool:
            raise TrajectoryError(
                f'motion_axes must be 6 booleans [x y z rx ry rz], got {motion_axes!r}')
        self.motion_axes = axes.copy()
        self.wrench_ramp = float(wrench_ramp)
        if not (math.isfinite(self.wrench_ramp) and 0.0 <= self.wrench_ramp <= self.duration):
            raise TrajectoryError(
                f'wrench_ramp must be between 0 and the segment duration {self.duration:g} s, '
                f'got {wrench_ramp}')

    @property
    def t_end(self):
        """End time, s."""
        return self.t0 + self.duration

    def _wrench(self, tau):
        if self.wrench_ramp <= 0.0 or tau >= self.wrench_ramp:
            return self.wrench.copy()
        s = _smoothstep(max(tau, 0.0) / self.wrench_ramp)[0]
        return self.wrench_start + s * (self.wrench - self.wrench_start)

    def _reference(self, tau, at_rest):
        p, R, twist, accel = self._eval(tau)
        if at_rest:
            twist, accel = np.zeros(6), np.zeros(6)
        return TaskReference(p, R, twist, accel, self._wrench(tau), self.motion_axes.copy())

    def sample(self, t):
        """Set-point at time ``t``.

        Parameters
        ----------
        t : float
            Absolute time, s.

        Returns
        -------
        TaskReference
            Pose, twist ``[v; w]`` (m/s, rad/s), acceleration (m/s^2, rad/s^2),
            wrench and motion axes, world frame; clamped (at rest) outside
            ``[t0, t_end]``.
        """
        tau = t - self.t0
        if tau < 0.0:
            return self._reference(0.0, True)
        if tau > self.duration:
            return self._reference(self.duration, True)
        return self._reference(tau, False)

    reference = sample

    def end_reference(self):
        """Set-point at ``t_end`` (not clamped), a ``TaskReference``."""
        return self._reference(self.duration, False)

    def __repr__(self):
        return f'{type(self).__name__}(t0={self.t0:g}, duration={self.duration:g})'


class TaskHold(TaskSegment):
    """Hold an end-effector pose at rest (optionally pressing with a wrench).

    Parameters
    ----------
    position : array_like, shape (3,)
        Position, m, world frame.
    rotation : array_like, shape (3, 3)
        Orientation, world from end effector.
    duration, t0, wrench, motion_axes, wrench_start, wrench_ramp
        See :class:`TaskSegment`.
    """

    def __init__(self, position, rotation, duration, t0=0.0, **wrench):
        super().__init__(duration, t0, **wrench)
        self.position, self.rotation = _pose(position, rotation, 'hold')

    def _eval(self, tau):
        return self.position.copy(), self.rotation.copy(), np.zeros(6), np.zeros(6)


class CartesianLine(TaskSegment):
    """Straight line in position with slerp in orientation, one shared time scaling.

    ``p(t) = p0 + s(t) (p1 - p0)`` and ``R(t) = R0 exp([w] s(t))`` with
    ``w = log(R0^T R1)`` (the constant-axis geodesic on SO(3), Modern Robotics
    9.2.1). In the world frame the twist is ``[(p1 - p0) ds; R0 w ds]`` and the
    acceleration ``[(p1 - p0) dds; R0 w dds]``.

    Parameters
    ----------
    p0, p1 : array_like, shape (3,)
        Start and end positions, m, world frame.
    R0, R1 : array_like, shape (3, 3)
        Start and end orientations, world from end effector.
    duration : float, optional
        Duration, s, for the default quintic scaling.
    scaling : TimeScaling, optional
        Explicit time scaling (e.g. :meth:`TrapezoidalScaling.for_limits` with
        ``distances=[|p1 - p0|, angle]``); overrides ``duration``.
    t0 : float
        Start time, s.
    **wrench
        ``wrench``, ``motion_axes``, ``wrench_start``, ``wrench_ramp``, see
        :class:`TaskSegment`.
    """

    def __init__(self, p0, R0, p1, R1, duration=None, scaling=None, t0=0.0, **wrench):
        self.p0, self.R0 = _pose(p0, R0, 'line start')
        self.p1, self.R1 = _pose(p1, R1, 'line end')
        if scaling is None:
            if duration is None:
                raise TrajectoryError('line: give a duration or a time scaling')
            scaling = QuinticScaling(duration)
        self.scaling = scaling
        super().__init__(scaling.duration, t0, **wrench)
        self.delta = self.p1 - self.p0
        self.axis = so3_log(self.R0.T @ self.R1)       # rotation vector in the R0 frame
        self.omega = self.R0 @ self.axis               # the same in the world frame
        self.angle = float(np.linalg.norm(self.axis))

    @classmethod
    def with_limits(cls, p0, R0, p1, R1, v_max, w_max, a_max, alpha_max, duration=None,
                    t0=0.0, **wrench):
        """Line with a trapezoidal scaling within Cartesian limits.

        Parameters
        ----------
        p0, R0, p1, R1
            As in the class.
        v_max, a_max : float
            Linear velocity (m/s) and acceleration (m/s^2) limits.
        w_max, alpha_max : float
            Angular velocity (rad/s) and acceleration (rad/s^2) limits.
        duration : float, optional
            Stretch to this duration, s.
        t0, **wrench
            As in the class.
        """
        p0, R0 = _pose(p0, R0, 'line start')
        p1, R1 = _pose(p1, R1, 'line end')
        dist = [np.linalg.norm(p1 - p0), np.linalg.norm(so3_log(R0.T @ R1))]
        scaling = TrapezoidalScaling.for_limits(dist, [v_max, w_max], [a_max, alpha_max],
                                                duration)
        return cls(p0, R0, p1, R1, scaling=scaling, t0=t0, **wrench)

    def _eval(self, tau):
        s, ds, dds = self.scaling(tau)
        p = self.p0 + s * self.delta
        R = self.R0 @ so3_exp(s * self.axis)
        twist = np.concatenate([ds * self.delta, ds * self.omega])
        accel = np.concatenate([dds * self.delta, dds * self.omega])
        return p, R, twist, accel


def _brake_scaling(tau, T):
    """``g(tau)`` with ``g' = 1 - s(tau/T)``, s the quintic: velocity 1 -> 0, ``g(T) = T/2``."""
    x = min(max(tau / T, 0.0), 1.0)
    s, ds, _ = _smoothstep(x)
    big_s = x ** 4 * (2.5 + x * (-3.0 + x))      # integral of the smoothstep
    return tau - T * big_s if x < 1.0 else 0.5 * T, 1.0 - s, -ds / T


class TaskBrake(TaskSegment):
    """Bring a moving end effector to rest smoothly along its current twist.

    The linear velocity ``v0`` and angular velocity ``w0`` (world frame) both
    fall to zero as ``1 - s(t/T)`` (s the quintic scaling), so the position
    moves ``v0 T / 2`` along ``v0`` and the orientation turns ``|w0| T / 2``
    about the fixed world axis ``w0 / |w0|``. Peak deceleration is
    ``1.875 |v0| / T``. Used by :class:`~.scenario.Planner` before a segment
    that cannot start with a velocity.

    Parameters
    ----------
    position : array_like, shape (3,)
        Start position, m.
    rotation : array_like, shape (3, 3)
        Start orientation, world from end effector.
    twist : array_like, shape (6,)
        Start twist ``[v0; w0]``, m/s and rad/s, world frame.
    duration : float
        Braking time ``T``, s.
    t0, **wrench
        See :class:`TaskSegment`.
    """

    def __init__(self, position, rotation, twist, duration, t0=0.0, **wrench):
        super().__init__(duration, t0, **wrench)
        self.position, self.rotation = _pose(position, rotation, 'brake start')
        self.twist = _vec(twist, 6, 'start twist')

    def _eval(self, tau):
        g, dg, ddg = _brake_scaling(tau, self.duration)
        p = self.position + g * self.twist[:3]
        R = so3_exp(g * self.twist[3:]) @ self.rotation
        return p, R, dg * self.twist, ddg * self.twist


class JointBrake(Quintic):
    """Bring moving joints to rest: quintic from ``(q0, dq0, ddq0)`` to rest.

    The target is ``q0 + dq0 T / 2`` (where a velocity falling as ``1 - s`` ends),
    peak deceleration about ``1.875 |dq0| / T``.

    Parameters
    ----------
    q0, dq0 : array_like, shape (n,)
        Start position (rad) and velocity (rad/s).
    duration : float
        Braking time ``T``, s.
    ddq0 : array_like, shape (n,), optional
        Start acceleration, rad/s^2.
    t0 : float
        Start time, s.
    """

    def __init__(self, q0, dq0, duration, ddq0=None, t0=0.0):
        q0 = _vec(q0, what='start position')
        dq0 = _vec(dq0, q0.size, 'start velocity')
        T = check_duration(duration, 'brake')
        super().__init__(q0, q0 + 0.5 * T * dq0, T, dq0=dq0, ddq0=ddq0, t0=t0)


_PLANES = {'xy': (0, 1), 'yz': (1, 2), 'xz': (0, 2), 'yx': (1, 0), 'zy': (2, 1), 'zx': (2, 0)}


class FigureEight(TaskSegment):
    """Figure-eight (Lissajous 1:2) in a plane, smooth start and stop.

    ``p(t) = c + a sin(phi) u + b sin(2 phi) v`` with constant orientation.
    The phase rate ``dphi/dt`` rises from 0 to ``2 pi / period`` with a quintic
    over the first ``ramp`` seconds and falls back to 0 over the last
    ``ramp`` seconds, so the figure starts and ends at ``c`` at rest, with a
    continuous acceleration. Total phase ``2 pi cycles``, duration
    ``cycles * period + ramp``. Derivatives are analytic.

    Parameters
    ----------
    center : array_like, shape (3,)
        Centre and start point ``c``, m, world frame.
    rotation : array_like, shape (3, 3)
        Constant orientation, world from end effector.
    a, b : float
        Half-width along ``u`` and half-height along ``v``, m.
    period : float
        Period of one loop at full speed, s.
    cycles : int
        Number of loops (>= 1).
    ramp : float, optional
        Phase ramp time, s, at most ``cycles * period`` (default ``period / 2``).
    plane : str or tuple of two array_like, shape (3,)
        ``'yz'`` (default, vertical plane facing the robot: ``u = y``, ``v = z``),
        ``'xy'``, ``'xz'``, or two orthonormal world vectors ``(u, v)``.
    t0, **wrench
        See :class:`TaskSegment`.
    """

    def __init__(self, center, rotation, a, b, period, cycles=1, ramp=None, plane='yz',
                 t0=0.0, **wrench):
        self.center, self.rotation = _pose(center, rotation, 'figure-eight')
        self.a, self.b = float(a), float(b)
        if not (math.isfinite(self.a) and math.isfinite(self.b)):
            raise TrajectoryError('figure eight: a and b must be finite (m)')
        self.period = check_duration(period, 'figure eight period')
        self.cycles = int(cycles)
        if self.cycles < 1 or self.cycles != cycles:
            raise TrajectoryError(
                f'figure eight: cycles must be a whole number >= 1, got {cycles}')
        self.ramp = 0.5 * self.period if ramp is None else check_duration(ramp, 'figure ramp')
        if self.ramp > self.cycles * self.period:
            raise TrajectoryError(
                f'figure eight: ramp {self.ramp:g} s is longer than cycles * period '
                f'= {self.cycles * self.period:g} s')
        if isinstance(plane, str):
            if plane not in _PLANES:
                raise TrajectoryError(
                    f"figure eight: plane must be one of {', '.join(_PLANES)}, got '{plane}'")
            eye = np.eye(3)
            self.u, self.v = eye[_PLANES[plane][0]], eye[_PLANES[plane][1]]
        else:
            self.u, self.v = _vec(plane[0], 3, 'plane u'), _vec(plane[1], 3, 'plane v')
            if (abs(np.linalg.norm(self.u) - 1) > 1e-9 or abs(np.linalg.norm(self.v) - 1) > 1e-9
                    or abs(self.u @ self.v) > 1e-9):
                raise TrajectoryError('figure eight: plane vectors must be orthonormal')
        self.omega = 2.0 * math.pi / self.period
        super().__init__(self.cycles * self.period + self.ramp, t0, **wrench)

    def phase(self, tau):
        """Phase and its derivatives ``(phi, dphi, ddphi)`` (rad, rad/s, rad/s^2)."""
        T, Tr, w = self.duration, self.ramp, self.omega
        tau = min(max(tau, 0.0), T)
        if tau < Tr:
            x = tau / Tr
            s, ds, _ = _smoothstep(x)
            return w * Tr * x ** 4 * (2.5 + x * (-3.0 + x)), w * s, w * ds / Tr
        if tau <= T - Tr:
            return w * (tau - 0.5 * Tr), w, 0.0
        x = (T - tau) / Tr
        s, ds, _ = _smoothstep(x)
        total = 2.0 * math.pi * self.cycles
        return total - w * Tr * x ** 4 * (2.5 + x * (-3.0 + x)), w * s, -w * ds / Tr

    def _eval(self, tau):
        phi, dphi, ddphi = self.phase(tau)
        s1, c1, s2, c2 = math.sin(phi), math.cos(phi), math.sin(2 * phi), math.cos(2 * phi)
        a, b, u, v = self.a, self.b, self.u, self.v
        p = self.center + a * s1 * u + b * s2 * v
        vel = a * c1 * dphi * u + 2.0 * b * c2 * dphi * v
        acc = (a * (c1 * ddphi - s1 * dphi ** 2) * u
               + b * (2.0 * c2 * ddphi - 4.0 * s2 * dphi ** 2) * v)
        zero = np.zeros(3)
        return p, self.rotation.copy(), np.concatenate([vel, zero]), np.concatenate([acc, zero])


# ---------------------------------------------------------------- sequences

class MultiSegment:
    """A sequence of segments of one kind, played one after the other.

    At time ``t`` the last segment with ``t0 <= t`` is active; before the first
    segment its start is held, after the last its end (at rest).

    Parameters
    ----------
    segments : list of segments
        Joint or task segments (not mixed), in time order, each starting when
        the previous one ends.
    """

    def __init__(self, segments):
        self.segments = list(segments)
        if not self.segments:
            raise TrajectoryError('a trajectory needs at least one segment')
        kinds = {s.kind for s in self.segments}
        if len(kinds) != 1:
            raise TrajectoryError('a trajectory cannot mix joint and task segments')
        self.kind = kinds.pop()
        for k in range(1, len(self.segments)):
            prev, seg = self.segments[k - 1], self.segments[k]
            if abs(seg.t0 - prev.t_end) > 1e-9 * max(1.0, abs(seg.t0)):
                raise TrajectoryError(
                    f'segment {k + 1} starts at {seg.t0:g} s but segment {k} ends at '
                    f'{prev.t_end:g} s; segments must follow each other without gaps')
        self._starts = [s.t0 for s in self.segments]

    @property
    def t0(self):
        """Start time, s."""
        return self.segments[0].t0

    @property
    def t_end(self):
        """End time, s."""
        return self.segments[-1].t_end

    @property
    def duration(self):
        """Total duration, s."""
        return self.t_end - self.t0

    def active(self, t):
        """Index of the segment active at ``t``."""
        k = bisect.bisect_right(self._starts, t) - 1
        return min(max(k, 0), len(self.segments) - 1)

    def sample(self, t):
        """Set-point at ``t``: ``(q, dq, ddq)`` for joint, ``TaskReference`` for task."""
        return self.segments[self.active(t)].sample(t)

    def reference(self, t):
        """Set-point at ``t`` as a ``JointReference`` or ``TaskReference``."""
        return self.segments[self.active(t)].reference(t)

    def end_reference(self):
        """Set-point at ``t_end``."""
        return self.segments[-1].end_reference()

    def done(self, t):
        """True once ``t`` is past the end."""
        return t >= self.t_end

    def __repr__(self):
        return f'MultiSegment({self.segments!r})'
