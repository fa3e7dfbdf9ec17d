"""Vectorised per-joint PID with anti-windup, and a differenced-position velocity estimator.

Pure numpy (no rclpy, no MuJoCo). The PID follows ros-controls control_toolbox ``Pid``:
the integrator is kept as ``i_term`` (the integral of ``ki * error``, in output units), the
command is computed from the integrator state *before* this cycle's integration, and the
anti-windup strategies carry control_toolbox's names ('none', 'conditional_integration',
'back_calculation').

Theory: seed 002 (Modern Robotics ch. 11.4.1), PID control and its pseudocode
(``eint = eint + e*dt``; ``qdot = (q - qprev)/dt``); seed 002 (ch. 11.1), velocity from
differenced positions followed by a low-pass filter; seed 000 (PID servo with diagonal gains);
seed 001, actuator saturation.

Every array is one entry per joint, shape ``(n,)``. Gains are the diagonals of the diagonal
gain matrices of seed 000 (``Kp = diag(kp)``).
"""

import math

import numpy as np

from ..numeric import all_finite, clip

#: Anti-windup strategies, with control_toolbox's names.
ANTIWINDUP_STRATEGIES = ('none', 'conditional_integration', 'back_calculation')

#: What the derivative term acts on.
DERIVATIVE_SOURCES = ('error', 'measurement')


def as_joint_vector(value, name, n=None, *, nonnegative=True, allow_inf=False):
    """Validate a per-joint parameter given as a scalar or a vector.

    Parameters
    ----------
    value : float or array_like, shape (n,)
        The parameter. A scalar applies to every joint.
    name : str
        Name used in error messages.
    n : int, optional
        Number of joints, when known.
    nonnegative : bool
        Reject negative entries.
    allow_inf : bool
        Accept +-inf (used for limits meaning "no limit").

    Returns
    -------
    ndarray, shape () or (n,)
        A float array (0-d for a scalar).

    Raises
    ------
    ValueError
        With a message saying how to fix the value.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f'{name} must be a number or a sequence of numbers (one per joint); '
            f'got {value!r}') from None
    if arr.ndim == 2 and arr.shape[0] == arr.shape[1]:
        if np.count_nonzero(arr - np.diag(np.diag(arr))) == 0:
            hint = f'pass its diagonal instead, e.g. {name}=np.diag(K)'
        else:
            hint = 'only diagonal gain matrices are supported (seed 000); pass the diagonal'
        raise ValueError(f'{name} must be a scalar or a vector of shape (n,); {hint}')
    if arr.ndim > 1:
        raise ValueError(
            f'{name} must be a scalar or a vector of shape (n,), got shape {arr.shape}')
    if n is not None and arr.ndim == 1 and arr.shape[0] != n:
        raise ValueError(
            f'{name} has {arr.shape[0]} entries but the controller has {n} joints; '
            f'give one value per joint or a single scalar')
    if np.isnan(arr).any() or (not allow_inf and np.isinf(arr).any()):
        what = 'a number or +-inf (no limit)' if allow_inf else 'finite'
        raise ValueError(f'{name} must be {what}, got {value!r}')
    if nonnegative and (arr < 0).any():
        raise ValueError(
            f'{name} must be >= 0, got {value!r}; the error is reference - measured, so '
            f'stabilising gains are positive (use 0 to switch a term off)')
    return arr


def _size_of(*arrays):
    """Return the common length of the 1-d arrays among ``arrays``, or None."""
    n = None
    for arr in arrays:
        if arr is not None and arr.ndim == 1:
            if n is not None and arr.shape[0] != n:
                raise ValueError(
                    f'per-joint parameters disagree on the number of joints ({n} vs '
                    f'{arr.shape[0]}); give every vector parameter the same length')
            n = arr.shape[0]
    return n


class VelocityEstimator:
    """Joint velocity from differenced positions, with an optional first-order low-pass.

    ``v_raw = (q_k - q_{k-1}) / dt``; with a cut-off ``f_c`` the estimate is filtered by the
    exact discretisation of ``tau dv/dt + v = v_raw``, ``tau = 1 / (2 pi f_c)``:
    ``v_k = v_{k-1} + alpha (v_raw - v_{k-1})``, ``alpha = 1 - exp(-dt / tau)``.

    Seed 002 (Modern Robotics ch. 11.1): instead of a tachometer, difference the position
    signal at successive steps and add a low-pass filter to reduce high-frequency parts.

    Parameters
    ----------
    n : int, optional
        Number of joints; taken from the first ``reset``/``update`` when omitted.
    cutoff_hz : float, optional
        Low-pass cut-off frequency, Hz. None (default) means no filter (raw differences).

    Attributes
    ----------
    q_prev : ndarray, shape (n,) or None
        Position of the previous sample, rad.
    velocity : ndarray, shape (n,) or None
        Current estimate, rad/s.
    """

    def __init__(self, n=None, cutoff_hz=None):
        if cutoff_hz is not None:
            cutoff_hz = float(cutoff_hz)
            if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
                raise ValueError(
                    f'cutoff_hz must be a positive finite frequency in Hz, got {cutoff_hz}; '
                    f'use None for no filter')
        self.n = n
        self.cutoff_hz = cutoff_hz
        self.q_prev = None
        self.velocity = None
        self._dt_cached = None
        self._alpha = 1.0

    def reset(self, q, velocity=None):
        """Seed the estimator so that the next update differences against ``q``.

        Parameters
        ----------
        q : array_like, shape (n,)
            Current position, rad.
        velocity : array_like, shape (n,), optional
            Initial filter output, rad/s (default zeros).
        """
        self.q_prev = np.array(q, dtype=float).reshape(-1)
        self.n = self.q_prev.shape[0]
        if velocity is None:
            self.velocity = np.zeros(self.n)
        else:
            self.velocity = np.array(velocity, dtype=float).reshape(self.n)

    def update(self, q, dt):
        """Add a sample and return the velocity estimate.

        Parameters
        ----------
        q : array_like, shape (n,)
            Position at this sample, rad.
        dt : float
            Time since the previous sample, s. ``dt <= 0`` leaves the state unchanged.

        Returns
        -------
        ndarray, shape (n,)
            Velocity estimate, rad/s. A new array each call (never modified later).
        """
        if self.q_prev is None:
            self.reset(q)
            return self.velocity
        if dt <= 0.0:
            return self.velocity
        q = np.asarray(q, dtype=float)
        raw = (q - self.q_prev) / dt
        self.q_prev = q.copy()
        if self.cutoff_hz is None:
            self.velocity = raw
        else:
            if dt != self._dt_cached:
                self._alpha = -math.expm1(-2.0 * math.pi * self.cutoff_hz * dt)
                self._dt_cached = dt
            self.velocity = self.velocity + self._alpha * (raw - self.velocity)
        return self.velocity


class Pid:
    """Vectorised per-joint PID, like ros-controls control_toolbox ``Pid``.

    ``u = clip(ff + kp e + i_term + kd d, u_min, u_max)`` with ``d = de/dt`` (derivative on
    error) or ``d = -dy/dt`` (derivative on measurement), then the integrator is advanced:

    * 'none': ``i_term += ki e dt``;
    * 'conditional_integration': the same, except on joints that are saturated with the error
      pushing further into the limit (``e * (u_unsat - u) > 0``), where it is frozen;
    * 'back_calculation': ``i_term += dt (ki e + (u - u_unsat) / T_t)`` (tracking time
      constant ``T_t``, tracking gain ``1/T_t``), on joints with ``ki > 0``.

    Finally ``i_term`` is clamped to ``[i_min, i_max]``. Seed 002 (Modern Robotics ch. 11.4.1),
    PID control and the note that "integrator anti-windup places limit on how large the error
    integral is allowed to grow"; seed 001, actuator saturation.

    Parameters
    ----------
    kp, ki, kd : float or array_like, shape (n,)
        Proportional (output/rad), integral (output/(rad s)) and derivative (output s/rad)
        gains, >= 0.
    n : int, optional
        Number of joints. Inferred from any vector parameter, else from the first
        ``compute``/``reset`` call.
    u_min, u_max : float or array_like, shape (n,), optional
        Output saturation (default none). Applied to the whole output, feed-forward included.
    i_min, i_max : float or array_like, shape (n,), optional
        Clamp of ``i_term`` in output units (default none).
    antiwindup : {'none', 'conditional_integration', 'back_calculation'}
        Anti-windup strategy (control_toolbox names).
    tracking_time_constant : float or array_like, shape (n,), optional
        ``T_t`` of 'back_calculation', s. None or 0 picks control_toolbox's default per joint:
        ``sqrt(kd / ki)`` if ``kd > 0`` else ``kp / ki`` (Astrom-Hagglund ``sqrt(Ti Td)``).
    derivative_on : {'error', 'measurement'}
        'measurement' uses ``-dy/dt`` (no derivative kick on set-point steps; the reference
        velocity is then not fed through ``kd``).
    derivative_cutoff_hz : float, optional
        Low-pass cut-off of the internal differencing used when no rate is passed.

    Attributes
    ----------
    i_term : ndarray, shape (n,)
        Integrator state (``integral of ki e dt``), output units. May be set directly.
    command : ndarray, shape (n,)
        Last (saturated) output.
    command_unsat : ndarray, shape (n,)
        Last output before saturation.
    saturated : ndarray of bool, shape (n,)
        Joints whose last output was clipped.
    derivative : ndarray, shape (n,)
        Rate used by the last derivative term (de/dt or -dy/dt).

    Notes
    -----
    As in control_toolbox the output uses the integral up to the previous sample and the
    integrator is advanced afterwards; seed 002's pseudocode integrates first. The two differ
    by one sample of ``ki e dt`` (an O(dt) lag of the integral term).

    Differences from control_toolbox: ``dt == 0`` computes the output without integrating
    (control_toolbox returns the previous command); non-finite inputs raise ``ValueError``
    instead of returning NaN; conditional integration tests the side of the saturation,
    ``e * (u_unsat - u) > 0``, rather than the sign of ``u_unsat`` (identical for limits that
    straddle zero, and correct with a feed-forward).
    """

    def __init__(self, kp, ki=0.0, kd=0.0, *, n=None, u_min=None, u_max=None, i_min=None,
                 i_max=None, antiwindup='none', tracking_time_constant=None,
                 derivative_on='error', derivative_cutoff_hz=None):
        if antiwindup not in ANTIWINDUP_STRATEGIES:
            raise ValueError(
                f'antiwindup must be one of {ANTIWINDUP_STRATEGIES}, got {antiwindup!r}')
        if derivative_on not in DERIVATIVE_SOURCES:
            raise ValueError(
                f'derivative_on must be one of {DERIVATIVE_SOURCES}, got {derivative_on!r}')
        self.antiwindup = antiwindup
        self.derivative_on = derivative_on
        self._n = None if n is None else int(n)
        self._raw = {}
        self._estimator = VelocityEstimator(cutoff_hz=derivative_cutoff_hz)
        self.i_term = None
        self.command = None
        self.command_unsat = None
        self.saturated = None
        self.derivative = None
        self.set_limits(u_min, u_max, i_min, i_max)
        self.set_gains(kp, ki, kd, tracking_time_constant)

    # -- configuration ------------------------------------------------------------------

    @property
    def n(self):
        """Number of joints, or None until known."""
        return self._n

    def set_gains(self, kp, ki=0.0, kd=0.0, tracking_time_constant=None):
        """Change the gains; ``i_term`` is kept, so the change is bumpless.

        Parameters
        ----------
        kp, ki, kd : float or array_like, shape (n,)
            Gains, >= 0 and finite.
        tracking_time_constant : float or array_like, shape (n,), optional
            See the class docstring.

        Raises
        ------
        ValueError
            If a gain is negative, non-finite or of the wrong shape.
        """
        kp = as_joint_vector(kp, 'kp', self._n)
        ki = as_joint_vector(ki, 'ki', self._n)
        kd = as_joint_vector(kd, 'kd', self._n)
        tt = None
        if tracking_time_constant is not None:
            tt = as_joint_vector(tracking_time_constant, 'tracking_time_constant', self._n)
        n = _size_of(kp, ki, kd, tt, *[v for v in self._raw.values() if v is not None])
        raw = dict(self._raw, kp=kp, ki=ki, kd=kd, tt=tt)
        self._check_tracking(raw)
        self._raw = raw
        if self._n is None and n is not None:
            self._n = n
        self._bind(self._n)

    def set_limits(self, u_min=None, u_max=None, i_min=None, i_max=None):
        """Set the output saturation and the integrator clamp (None = no limit).

        Raises
        ------
        ValueError
            If a limit is NaN, of the wrong shape, or a lower limit exceeds the upper one.
        """
        lim = {}
        for key, val, default in (('u_min', u_min, -np.inf), ('u_max', u_max, np.inf),
                                  ('i_min', i_min, -np.inf), ('i_max', i_max, np.inf)):
            lim[key] = as_joint_vector(default if val is None else val, key, self._n,
                                       nonnegative=False, allow_inf=True)
        for lo, hi in (('u_min', 'u_max'), ('i_min', 'i_max')):
            if (lim[lo] > lim[hi]).any():
                raise ValueError(f'{lo} must be <= {hi}, got {lo}={lim[lo]} and {hi}={lim[hi]}')
        gains = [self._raw.get(k) for k in ('kp', 'ki', 'kd', 'tt')]
        n = _size_of(*lim.values(), *[g for g in gains if g is not None])
        self._raw.update(lim)
        if self._n is None and n is not None:
            self._n = n
        if 'kp' in self._raw:
            self._bind(self._n)

    def _check_tracking(self, raw):
        """Resolve the back-calculation tracking time constant per joint into raw['tt_eff']."""
        if self.antiwindup != 'back_calculation':
            return
        kp, ki, kd = np.broadcast_arrays(raw['kp'], raw['ki'], raw['kd'])
        ki_safe = np.where(ki > 0, ki, 1.0)
        default = np.where(kd > 0, np.sqrt(kd / ki_safe), kp / ki_safe)
        if raw['tt'] is None:
            tt = default
        else:
            tt, default = np.broadcast_arrays(raw['tt'], default)
            tt = np.where(tt > 0, tt, default)
        if ((ki > 0) & ~(tt > 0)).any():
            raise ValueError(
                'back_calculation needs a positive tracking time constant; with kp = kd = 0 '
                'there is no default, so pass tracking_time_constant (s), e.g. 0.1')
        raw['tt_eff'] = tt

    def _bind(self, n):
        """Broadcast the parameters to ``(n,)`` and allocate the state (n None: 0-d only)."""
        shape = () if n is None else (n,)

        def vec(key):
            return np.broadcast_to(self._raw[key], shape).astype(float)
        self._n = n
        self.kp, self.ki, self.kd = vec('kp'), vec('ki'), vec('kd')
        self.u_min, self.u_max = vec('u_min'), vec('u_max')
        self.i_min, self.i_max = vec('i_min'), vec('i_max')
        self._use_d = bool((self.kd > 0).any())
        self._use_i = bool((self.ki > 0).any())
        self._limit_u = bool(np.isfinite(self.u_min).any() or np.isfinite(self.u_max).any())
        self._limit_i = bool(np.isfinite(self.i_min).any() or np.isfinite(self.i_max).any())
        if self.antiwindup == 'back_calculation':
            tt = np.broadcast_to(self._raw['tt_eff'], shape)
            # tracking gain 1/T_t, zero where there is no integral action (as control_toolbox)
            self.tracking_gain = np.where(self.ki > 0, 1.0 / np.where(tt > 0, tt, 1.0), 0.0)
        else:
            self.tracking_gain = np.zeros(shape)
        if n is None:
            return
        if self.i_term is None or self.i_term.shape != (n,):
            self.i_term = np.zeros(n)
            self.command = np.zeros(n)
            self.command_unsat = np.zeros(n)
            self.saturated = np.zeros(n, dtype=bool)
            self.derivative = np.zeros(n)

    # -- run time -----------------------------------------------------------------------

    def reset(self, i_term=None, x_prev=None, n=None):
        """Reset the integrator and the differencing state (bumpless start).

        Parameters
        ----------
        i_term : array_like, shape (n,), optional
            Initial integrator value in output units (default zeros). Setting it to
            ``u_prev - (kp e + kd d)`` continues a previous controller's output bumplessly.
        x_prev : array_like, shape (n,), optional
            Current value of whatever the internal differencing acts on (the error for
            ``derivative_on='error'``, the measurement otherwise), so that the first
            derivative is not a jump. Without it the first differenced rate is 0.
        n : int, optional
            Number of joints, if not known yet.
        """
        if n is not None and self._n is None:
            self._bind(int(n))
        if i_term is not None:
            i_term = np.array(i_term, dtype=float).reshape(-1)
            if self._n is None:
                self._bind(i_term.shape[0])
            if i_term.shape != (self._n,) or not np.isfinite(i_term).all():
                raise ValueError(
                    f'i_term must be finite with shape ({self._n},), got {i_term!r}')
        if self._n is not None:
            self.i_term = np.zeros(self._n) if i_term is None else i_term
            if self._limit_i:
                self.i_term = np.clip(self.i_term, self.i_min, self.i_max)
            self.command = np.zeros(self._n)
            self.command_unsat = np.zeros(self._n)
            self.saturated = np.zeros(self._n, dtype=bool)
            self.derivative = np.zeros(self._n)
        if x_prev is None:
            self._estimator.q_prev = None
        else:
            self._estimator.reset(x_prev)

    def compute(self, error, error_dot=None, dt=0.0, *, feedforward=None, measured=None,
                measured_dot=None):
        """Compute one command.

        Parameters
        ----------
        error : array_like, shape (n,)
            ``reference - measured``, rad (or the controlled quantity's unit).
        error_dot : array_like, shape (n,), optional
            Rate of the error. When None (and ``derivative_on='error'``) the error is
            differenced internally (optionally low-pass filtered).
        dt : float
            Time since the previous call, s. 0 computes without integrating.
        feedforward : array_like, shape (n,), optional
            Added to the output before saturation (e.g. gravity or reference velocity).
        measured : array_like, shape (n,), optional
            Measurement, differenced for ``derivative_on='measurement'`` when
            ``measured_dot`` is not given.
        measured_dot : array_like, shape (n,), optional
            Rate of the measurement, used for ``derivative_on='measurement'``.

        Returns
        -------
        ndarray, shape (n,)
            Saturated command, in the gains' output unit.

        Raises
        ------
        ValueError
            On a negative ``dt``, a shape mismatch or a non-finite input.
        """
        e = np.asarray(error, dtype=float)
        if e.ndim == 0:
            e = e.reshape(1)
        if self._n is None:
            self._bind(e.shape[0])
        if e.shape != (self._n,):
            raise ValueError(f'error must have shape ({self._n},), got {e.shape}')
        if dt < 0.0:
            raise ValueError(f'dt must be >= 0, got {dt}; call reset() after a clock jump')
        if not all_finite(e):
            raise ValueError(f'non-finite error {e}; check the measured state and reference')

        u = self.kp * e + self.i_term
        if self._use_d:
            if self.derivative_on == 'error':
                if error_dot is None:
                    d = self._estimator.update(e, dt)
                else:
                    d = np.asarray(error_dot, dtype=float)
            elif measured_dot is not None:
                d = -np.asarray(measured_dot, dtype=float)
            elif measured is not None:
                d = -self._estimator.update(measured, dt)
            else:
                raise ValueError("derivative_on='measurement' needs measured_dot or measured")
            if d.shape != (self._n,) or not all_finite(d):
                raise ValueError(f'rate must be finite with shape ({self._n},), got {d}')
            u = u + self.kd * d
            self.derivative = d
        if feedforward is not None:
            u = u + feedforward
        if self._limit_u:
            u_sat = clip(u, self.u_min, self.u_max)
        else:
            u_sat = u

        if self._use_i and dt > 0.0:
            if self.antiwindup == 'none':
                self.i_term = self.i_term + (self.ki * dt) * e
            elif self.antiwindup == 'conditional_integration':
                # freeze where saturated and the error drives further into the limit
                push = e * (u - u_sat) > 0.0
                self.i_term = self.i_term + np.where(push, 0.0, (self.ki * dt) * e)
            else:
                self.i_term = self.i_term + dt * (self.ki * e
                                                  + self.tracking_gain * (u_sat - u))
            if self._limit_i:
                self.i_term = clip(self.i_term, self.i_min, self.i_max)

        self.command_unsat = u
        self.command = u_sat
        self.saturated = u_sat != u
        return u_sat
