"""Gain design, stability checks and analytic error responses for joint servos.

Plain numpy functions (no rclpy). Scalars or numpy arrays (per joint, broadcasting) are
accepted wherever a docstring says ``float or ndarray``.

Sign conventions: the error is ``e = reference - measured``. A load ``d`` (disturbance
torque or force, gravity ``g(q)`` included) opposes the actuator, ``m xdd + b xd = u - d``
(seed 001, ``J_eff thdd + B_eff thd = u - d``).

Sources: seed 000 (mass-spring-damper, control law partitioning, PID matrix condition),
seed 001 (independent joint control: gain table for ``xdd + xd = f``, bandwidth rule
``w <= w_n / 2``), seed 002 (Modern Robotics ch. 11.2-11.4: first/second-order error dynamics,
overshoot, settling time, P/PI velocity control, PID third-order stability bound),
seed 003 (steady-state error ``Kp^-1 g(q)`` of PD without gravity compensation).
"""

import math

import numpy as np

#: Below this distance from 1 the damping ratio counts as critical in the closed forms.
_CRITICAL_TOL = 1e-12
#: Natural frequency the controllers design for by default, rad/s (nodes and laws alike):
#: well below pi times a 1 kHz state rate, and a 2 % settling time of 5.8 / w = 0.29 s.
DEFAULT_NATURAL_FREQUENCY = 20.0


def _pos(x, name):
    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f'{name} must be positive and finite, got {x!r}')
    return arr


def _nonneg(x, name):
    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f'{name} must be >= 0 and finite, got {x!r}')
    return arr


def _out(arr):
    """Return a Python float for 0-d results, the array otherwise."""
    arr = np.asarray(arr)
    return float(arr) if arr.ndim == 0 else arr


# -- gain design -------------------------------------------------------------------------

def critical_damping_gains(w, m=1.0, b=0.0, k=0.0):
    """PD gains that give the mass-spring-damper a critically damped closed loop.

    Plant ``m xdd + b xd + k x = f`` with ``f = -kv xd - kp x``; closed loop
    ``m xdd + (b + kv) xd + (k + kp) x = 0``. Choosing the closed-loop stiffness
    ``k' = m w^2`` gives ``kp = k' - k`` and critical damping ``b' = 2 sqrt(m k')`` gives
    ``kv = 2 sqrt(m k') - b`` (seed 000, "How to choose the gains"). Seed 001's table for
    ``xdd + xd = f`` (m = 1, b = 1): w = 4, 8, 12 give (kp, kd) = (16, 7), (64, 15), (144, 23).

    Parameters
    ----------
    w : float or ndarray
        Desired closed-loop natural frequency, rad/s (> 0).
    m : float or ndarray
        Mass or inertia (kg or kg m^2, > 0).
    b : float or ndarray
        Plant damping, N s/m or N m s/rad.
    k : float or ndarray
        Plant stiffness, N/m or N m/rad.

    Returns
    -------
    kp, kd : float or ndarray
        Proportional and derivative gains (may be negative if the plant already exceeds the
        target stiffness or damping).
    """
    w = _pos(w, 'w')
    m = _pos(m, 'm')
    k_closed = m * w ** 2
    kp = k_closed - np.asarray(k, dtype=float)
    kd = 2.0 * np.sqrt(m * k_closed) - np.asarray(b, dtype=float)
    return _out(kp), _out(kd)


def gains_from_natural_frequency(w, zeta=1.0, inertia=1.0, damping=0.0):
    """PD gains for a given natural frequency and damping ratio.

    For ``J xdd + B xd = u`` with ``u = kp e + kd ed``: ``kp = w^2 J``,
    ``kd = 2 zeta w J - B``. Seed 001, independent joint PD (``K Kp = w^2 J_eff``,
    ``K Kv = 2 zeta w J_eff - B_eff``; pass ``J_eff`` and ``B_eff`` and divide by ``K``).

    Parameters
    ----------
    w : float or ndarray
        Natural frequency, rad/s (> 0).
    zeta : float or ndarray
        Damping ratio (>= 0).
    inertia : float or ndarray
        ``J`` (> 0).
    damping : float or ndarray
        ``B`` (>= 0).

    Returns
    -------
    kp, kd : float or ndarray
    """
    w = _pos(w, 'w')
    zeta = _nonneg(zeta, 'zeta')
    inertia = _pos(inertia, 'inertia')
    damping = _nonneg(damping, 'damping')
    return _out(w ** 2 * inertia), _out(2.0 * zeta * w * inertia - damping)


def natural_frequency_and_damping(kp, kd, m=1.0, b=0.0, k=0.0):
    """Natural frequency and damping ratio of ``m xdd + (b + kd) xd + (k + kp) x = 0``.

    ``w_n = sqrt((k + kp) / m)``, ``zeta = (b + kd) / (2 sqrt((k + kp) m))`` (seed 002,
    ch. 11.4.1, PD control and second-order error dynamics).

    Returns
    -------
    w_n : float or ndarray
        rad/s.
    zeta : float or ndarray
        Dimensionless.

    Raises
    ------
    ValueError
        If the closed-loop stiffness ``k + kp`` is not positive.
    """
    m = _pos(m, 'm')
    stiff = np.asarray(kp, dtype=float) + np.asarray(k, dtype=float)
    if np.any(stiff <= 0):
        raise ValueError(f'closed-loop stiffness k + kp must be > 0, got {stiff}')
    w_n = np.sqrt(stiff / m)
    zeta = (np.asarray(b, dtype=float) + np.asarray(kd, dtype=float)) / (2.0 * np.sqrt(stiff * m))
    return _out(w_n), _out(zeta)


# -- stability ---------------------------------------------------------------------------

def pid_ki_upper_bound(kp, kd, m, b=0.0):
    """Largest stable integral gain of a PID on ``m xdd + b xd = u``: ``(b + kd) kp / m``.

    Error dynamics ``m e''' + (b + kd) e'' + kp e' + ki e = 0``; Routh-Hurwitz for the
    third-order characteristic polynomial gives ``kd > -b``, ``kp > 0`` and
    ``(b + kd) kp / m > ki > 0`` (seed 002, ch. 11.4.1, PID control and third-order error
    dynamics).

    Returns
    -------
    float or ndarray
        Upper bound on ``ki`` (strict).
    """
    m = _pos(m, 'm')
    return _out((np.asarray(b, dtype=float) + np.asarray(kd, dtype=float))
                * np.asarray(kp, dtype=float) / m)


def is_pid_stable(kp, ki, kd, m, b=0.0):
    """Whether a PID on ``m xdd + b xd = u`` has stable error dynamics (seed 002).

    ``ki = 0`` is treated as PD (second order: ``b + kd > 0`` and ``kp > 0``); otherwise the
    third-order conditions of ``pid_ki_upper_bound`` apply.

    Returns
    -------
    bool or ndarray of bool
    """
    kp = np.asarray(kp, dtype=float)
    ki = np.asarray(ki, dtype=float)
    damp = np.asarray(b, dtype=float) + np.asarray(kd, dtype=float)
    second = (damp > 0) & (kp > 0)
    third = second & (ki > 0) & (ki < pid_ki_upper_bound(kp, kd, m, b))
    ok = np.where(ki == 0, second, third)
    return bool(ok) if ok.ndim == 0 else ok


def _diag_or_matrix(K, name):
    K = np.asarray(K, dtype=float)
    if K.ndim == 1:
        return K.copy()
    if K.ndim == 2 and K.shape[0] == K.shape[1]:
        if not np.allclose(K, K.T):
            raise ValueError(f'{name} must be symmetric (gain matrices are), got {K}')
        return np.linalg.eigvalsh(K)
    raise ValueError(f'{name} must be a diagonal (n,) or a symmetric (n, n) matrix')


def pid_matrix_bound(Kp, Kv):
    """Right-hand side of the PID matrix condition: ``min eig(Kv) * min eig(Kp)``.

    Parameters
    ----------
    Kp, Kv : ndarray, shape (n,) or (n, n)
        Diagonals or symmetric gain matrices.

    Returns
    -------
    float
    """
    return float(_diag_or_matrix(Kv, 'Kv').min() * _diag_or_matrix(Kp, 'Kp').min())


def pid_matrix_condition(Kp, Kv, Ki):
    """Seed 000 condition for zero steady-state error of the multi-joint PID servo.

    "The largest eigenvalue of Ki is less than the product of the two smallest eigenvalues
    respectively of Kv and Kp" (seed 000, remarks on PID control) for the error dynamics
    ``edd + Kv ed + Kp e + Ki int(e) = 0``. For diagonal gains this is a sufficient
    (conservative) version of the per-joint bound ``ki < kv kp`` (``pid_ki_upper_bound`` with
    ``m = 1``, ``b = 0``).

    Parameters
    ----------
    Kp, Kv, Ki : ndarray, shape (n,) or (n, n)
        Diagonals or symmetric gain matrices.

    Returns
    -------
    bool
    """
    return bool(_diag_or_matrix(Ki, 'Ki').max() < pid_matrix_bound(Kp, Kv))


def max_bandwidth(w_resonance):
    """Largest advisable closed-loop natural frequency: ``w_res / 2`` (seed 001, choice of w).

    Parameters
    ----------
    w_resonance : float or ndarray
        Lowest structural resonance ``w_n`` of the joint/robot, rad/s.

    Returns
    -------
    float or ndarray
        rad/s.
    """
    return _out(_pos(w_resonance, 'w_resonance') / 2.0)


def check_bandwidth(w, w_resonance):
    """Whether ``w <= w_res / 2`` (seed 001: "w <= w_n/2, w_n: lowest frequency").

    Returns
    -------
    bool or ndarray of bool
    """
    ok = np.asarray(w, dtype=float) <= max_bandwidth(w_resonance)
    return bool(ok) if ok.ndim == 0 else ok


def pi_damping_ratio(kp, ki):
    """Damping ratio of PI velocity control, ``zeta = kp / (2 sqrt(ki))``.

    Error dynamics ``edd + kp ed + ki e = 0`` (seed 002, ch. 11.3, PI control and
    second-order error dynamics).
    """
    return _out(_nonneg(kp, 'kp') / (2.0 * np.sqrt(_pos(ki, 'ki'))))


def pi_natural_frequency(ki):
    """Natural frequency of PI velocity control, ``w_n = sqrt(ki)``, rad/s (seed 002)."""
    return _out(np.sqrt(_pos(ki, 'ki')))


# -- analytic error responses ------------------------------------------------------------

def first_order_error_response(t, tau, e0=1.0, e_ss=0.0):
    """Error of first-order dynamics ``tau ed + e = e_ss``: ``e_ss + (e0 - e_ss) exp(-t/tau)``.

    Seed 002 (ch. 11.2.2.1 and ch. 11.3, P control: ``tau = 1/Kp``; on a ramp of slope ``c``
    ``e_ss = c/Kp``).

    Parameters
    ----------
    t : float or ndarray
        Time, s.
    tau : float
        Time constant, s (> 0).
    e0, e_ss : float
        Initial and steady-state error.

    Returns
    -------
    float or ndarray
    """
    tau = float(_pos(tau, 'tau'))
    t = np.asarray(t, dtype=float)
    return _out(e_ss + (e0 - e_ss) * np.exp(-t / tau))


def second_order_error_constants(w, zeta, e0=1.0, edot0=0.0):
    """Roots and constants of the homogeneous second-order error response.

    ``edd + 2 zeta w ed + w^2 e = 0`` (seed 002, ch. 11.2.2.2):

    * overdamped, ``e = c1 exp(s1 t) + c2 exp(s2 t)``, ``s1,2 = -zeta w +- w sqrt(zeta^2 - 1)``,
      ``c1 = (edot0 - s2 e0) / (s1 - s2)``, ``c2 = (s1 e0 - edot0) / (s1 - s2)``
      (``e0 = 1, edot0 = 0``: the seed's ``1/2 +- zeta / (2 sqrt(zeta^2 - 1))``);
    * critically damped, ``e = (c1 + c2 t) exp(-w t)``, ``c1 = e0``, ``c2 = edot0 + w e0``;
    * underdamped, ``e = exp(-zeta w t) (c1 cos(w_d t) + c2 sin(w_d t))``,
      ``w_d = w sqrt(1 - zeta^2)``, ``c1 = e0``, ``c2 = (edot0 + zeta w e0) / w_d``.
      (The seed prints ``c1 = 1/zeta`` and ``c2 = w_n/sqrt(1 - zeta^2)``, which do not satisfy
      ``e(0) = 1, ed(0) = 0``; these are derived from the initial conditions.)

    Parameters
    ----------
    w : float
        Natural frequency, rad/s (> 0).
    zeta : float
        Damping ratio (>= 0).
    e0, edot0 : float
        Initial error and error rate.

    Returns
    -------
    kind : str
        'overdamped', 'critical' or 'underdamped'.
    c1, c2 : float
    s1, s2 : complex
        Roots of ``s^2 + 2 zeta w s + w^2``.
    """
    w = float(_pos(w, 'w'))
    zeta = float(_nonneg(zeta, 'zeta'))
    if abs(zeta - 1.0) <= _CRITICAL_TOL:
        return 'critical', e0, edot0 + w * e0, complex(-w), complex(-w)
    if zeta > 1.0:
        root = w * math.sqrt(zeta * zeta - 1.0)
        s1, s2 = -zeta * w + root, -zeta * w - root
        c1 = (edot0 - s2 * e0) / (s1 - s2)
        c2 = (s1 * e0 - edot0) / (s1 - s2)
        return 'overdamped', c1, c2, complex(s1), complex(s2)
    w_d = w * math.sqrt(1.0 - zeta * zeta)
    return ('underdamped', e0, (edot0 + zeta * w * e0) / w_d,
            complex(-zeta * w, w_d), complex(-zeta * w, -w_d))


def second_order_error_response(t, w, zeta, e0=1.0, edot0=0.0):
    """Closed-form solution of ``edd + 2 zeta w ed + w^2 e = 0``.

    Seed 002 (ch. 11.2.2.2) closed forms, with the constants of
    ``second_order_error_constants``. The overdamped case is evaluated as
    ``exp(-zeta w t) (e0 cosh(beta t) + (edot0 + zeta w e0) sinh(beta t) / beta)``,
    ``beta = w sqrt(zeta^2 - 1)`` (algebraically the same), which stays accurate near
    ``zeta = 1`` and does not overflow.

    Parameters
    ----------
    t : float or ndarray
        Time since the initial condition, s.
    w : float
        Natural frequency, rad/s (> 0).
    zeta : float
        Damping ratio (>= 0).
    e0, edot0 : float
        Initial error and error rate.

    Returns
    -------
    float or ndarray
        Error at ``t``.
    """
    kind, c1, c2, s1, _ = second_order_error_constants(w, zeta, e0, edot0)
    t = np.asarray(t, dtype=float)
    if kind == 'critical':
        return _out((c1 + c2 * t) * np.exp(-w * t))
    sigma = zeta * w
    if kind == 'underdamped':
        w_d = s1.imag
        return _out(np.exp(-sigma * t) * (c1 * np.cos(w_d * t) + c2 * np.sin(w_d * t)))
    beta = s1.real + sigma
    slow = np.exp((beta - sigma) * t)            # exp(s1 t)
    fast = np.expm1(-2.0 * beta * t)             # exp(-2 beta t) - 1
    cosh_part = 0.5 * slow * (2.0 + fast)        # exp(-sigma t) cosh(beta t)
    sinh_part = -0.5 * slow * fast / beta        # exp(-sigma t) sinh(beta t) / beta
    return _out(e0 * cosh_part + (edot0 + sigma * e0) * sinh_part)


def settling_time_first_order(tau, tol=0.02):
    """2 % settling time of first-order error dynamics: ``-ln(tol) tau`` (3.91 tau ~ 4 tau).

    Seed 002 (ch. 11.2.2.1): ``0.02 = exp(-t/tau)`` gives ``t = 3.9 tau``.
    """
    return _out(-math.log(tol) * _pos(tau, 'tau'))


def settling_time_second_order(w, zeta):
    """Approximate 2 % settling time of second-order error dynamics, ``4 / (zeta w)``.

    The envelope ``exp(-zeta w t)`` reaches 2 % at ``3.9 / (zeta w)`` (seed 002, "2 % settling
    time 4 t_c = 4 / (zeta w_n)"). For ``0.1 <= zeta <= 0.9`` it is within about 20 % of the
    exact value (which jumps as successive peaks leave the band: within 5 % at zeta = 0.1, 0.2,
    0.5, 0.7, 0.9); it underestimates the critically damped (exact ``5.83 / w``) and
    overdamped responses. See ``settling_time_second_order_exact``.
    """
    return _out(4.0 / (_pos(zeta, 'zeta') * _pos(w, 'w')))


def settling_time_second_order_exact(w, zeta, e0=1.0, edot0=0.0, tol=0.02):
    """Exact 2 % settling time from the closed-form response (numerical).

    First time ``T`` after which ``|e(t)| <= tol |e0|`` for all ``t >= T`` (seed 002,
    definition of settling time), found on a dense grid and refined by bisection.

    Parameters
    ----------
    w : float
        Natural frequency, rad/s (> 0).
    zeta : float
        Damping ratio (> 0).
    e0, edot0 : float
        Initial conditions (``e0 != 0``).
    tol : float
        Band, fraction of ``|e0|``.

    Returns
    -------
    float
        Settling time, s.
    """
    w = float(_pos(w, 'w'))
    zeta = float(_pos(zeta, 'zeta'))
    if e0 == 0:
        raise ValueError('e0 must be nonzero: the band is a fraction of |e0 - e_ss|')
    band = tol * abs(e0)
    kind, c1, c2, s1, _ = second_order_error_constants(w, zeta, e0, edot0)
    # horizon where an upper bound A exp(-rate t) of |e| is inside the band
    # (critical: t exp(-w t) <= 2 / (e w) exp(-w t / 2))
    rate = -s1.real
    if kind == 'critical':
        amp, rate_eff = abs(c1) + abs(c2) * 2.0 / (math.e * rate), rate / 2.0
    else:
        amp, rate_eff = abs(c1) + abs(c2), rate
    horizon = max(math.log(max(amp, band) / band) / rate_eff, 1.0 / rate) * 1.2
    steps = 20000
    if kind == 'underdamped':
        steps = max(steps, int(horizon * s1.imag / (2 * math.pi) * 200))
    t = np.linspace(0.0, horizon, steps + 1)
    outside = np.abs(second_order_error_response(t, w, zeta, e0, edot0)) > band
    if not outside.any():
        return 0.0
    k = int(np.flatnonzero(outside)[-1])
    lo, hi = t[k], t[min(k + 1, steps)]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if abs(second_order_error_response(mid, w, zeta, e0, edot0)) > band:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def overshoot_second_order(zeta):
    """Percent overshoot of the unit error response (``e0 = 1``, ``ed0 = 0``).

    ``100 exp(-pi zeta / sqrt(1 - zeta^2))`` for ``zeta < 1``, 0 otherwise; the error's
    first minimum at ``t = pi / w_d``, in the seed 002 overshoot definition
    ``|(e_min - e_ss) / (e0 - e_ss)| 100 %``.
    """
    zeta = _nonneg(zeta, 'zeta')
    with np.errstate(divide='ignore', invalid='ignore'):
        ov = np.where(zeta < 1.0,
                      100.0 * np.exp(-math.pi * zeta / np.sqrt(np.abs(1.0 - zeta ** 2))), 0.0)
    return _out(ov)


# -- steady-state errors -----------------------------------------------------------------

def steady_state_error_p_velocity_ramp(c, kp):
    """P velocity control on a ramp ``qd_d = c``: ``e_ss = c / kp`` (seed 002, ch. 11.3)."""
    return _out(np.asarray(c, dtype=float) / _pos(kp, 'kp'))


def steady_state_error_pd_disturbance(d, kp):
    """PD under a constant load ``d`` (``m xdd + b xd = u - d``): ``e_ss = d / kp``.

    Seed 000 (disturbance rejection, ``e = a_dist / kp``); seed 001 (``e_ss = d / (K Kp)``
    with ``kp`` the loop gain ``K Kp``). An integral term removes it.
    """
    return _out(np.asarray(d, dtype=float) / _pos(kp, 'kp'))


def steady_state_error_joint_pd(kp, g):
    """Joint PD without gravity compensation: ``e_ss = Kp^-1 g(q)`` (seed 003).

    Parameters
    ----------
    kp : ndarray, shape (n,) or (n, n)
        Diagonal of ``Kp`` or the full matrix.
    g : ndarray, shape (n,)
        Gravity torque at the rest configuration, N m. At rest ``Kp e = g(q)``; since ``q``
        itself depends on ``e`` this is the fixed point ``e = Kp^-1 g(q_d - e)``.

    Returns
    -------
    ndarray, shape (n,)
        rad.
    """
    kp = np.asarray(kp, dtype=float)
    g = np.asarray(g, dtype=float)
    if kp.ndim == 2:
        return np.linalg.solve(kp, g)
    return g / _pos(kp, 'kp')


def sampled_second_order_error_response(w, zeta, steps, dt):
    """Unit error response of ``edd + 2 zeta w ed + w^2 e = 0`` as a sampled loop runs it.

    The controller holds its acceleration ``-w^2 e_k - 2 zeta w v_k`` over each period
    (zero-order hold) and the sim integrates it semi-implicitly, so the recursion is
    ``v_{k+1} = v_k + dt a_k``, ``e_{k+1} = e_k + dt v_{k+1}``; it differs from
    ``second_order_error_response`` by O(w dt).

    Parameters
    ----------
    w : float
        Natural frequency, rad/s.
    zeta : float
        Damping ratio.
    steps : int
        Number of samples.
    dt : float
        Control period, s.

    Returns
    -------
    ndarray, shape (steps,)
        ``e_k`` for ``e_0 = 1``, ``ed_0 = 0``.
    """
    kp, kd = w * w, 2.0 * zeta * w
    e, v = 1.0, 0.0
    out = np.empty(int(steps))
    for k in range(out.size):
        out[k] = e
        v += dt * (-kp * e - kd * v)
        e += dt * v
    return out


# -- delay margin (a loop slower than its state rate) ---------------------------------------

#: Share of its delay margin a controller claims as the command age it tolerates
#: (JointCommand.max_age): the modes are estimated per axis, and the margin is a limit.
DELAY_MARGIN_SHARE = 0.5


def pd_delay_margin(kp, kd):
    """Largest loop delay that unit-mass PD error dynamics tolerate, s.

    ``e'' = -(kp e(t - tau) + kd e'(t - tau))``: the loop ``L(s) = (kp + kd s) e^(-s tau) /
    s^2`` crosses 0 dB at ``w_c^2 = (kd^2 + sqrt(kd^4 + 4 kp^2)) / 2`` with the phase margin
    ``pm = atan2(kd w_c, kp)``; it is stable iff ``tau < pm / w_c``. With ``kp = w^2``,
    ``kd = 2 zeta w``: ``w_c = w sqrt(2 zeta^2 + sqrt(4 zeta^4 + 1))``, and for ``zeta = 1``
    ``tau_max = 0.647 / w``: the time delays of seed 001 that limit the bandwidth.

    Parameters
    ----------
    kp, kd : float or ndarray
        Gains of unit-mass error dynamics, 1/s^2 and 1/s (>= 0, not both 0).

    Returns
    -------
    float or ndarray
        s; 0 for an undamped loop (``kd = 0``).
    """
    kp, kd = _nonneg(kp, 'kp'), _nonneg(kd, 'kd')
    if np.any((kp == 0.0) & (kd == 0.0)):
        raise ValueError('kp and kd are both 0: no loop')
    wc = np.sqrt((kd * kd + np.sqrt(kd ** 4 + 4.0 * kp * kp)) / 2.0)
    return _out(np.arctan2(kd * wc, kp) / wc)


# -- sampled-loop stability (the state rate) ----------------------------------------------

#: Control periods between the state a command is computed from and the period it acts in:
#: 0 in lockstep, 1 in real time (the sim applies the newest command at each period, which
#: answers the state before). The checks use 1, the worse case.
COMMAND_DELAY = 1


def _radius(M):
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def sampled_pid_radius(kp, kd, dt, ki=0.0, delay=COMMAND_DELAY):
    """Spectral radius of unit-mass PID error dynamics as the sampled loop runs them.

    The plant ``edd = -u`` is integrated semi-implicitly like the sim (``v += dt a``,
    ``e += dt v``) with ``u = kp e + kd v + ki I`` (``I += dt e``) held over each period and
    computed from the state ``delay`` periods before. The loop is stable iff the radius is
    below 1 (seed 002, 11.4.1's bound is the ``dt -> 0`` limit of this one).

    Parameters
    ----------
    kp, kd, ki : float
        Gains of unit-mass error dynamics, 1/s^2, 1/s, 1/s^3.
    dt : float
        Control period, s.
    delay : int
        0 or 1.

    Returns
    -------
    float
    """
    plant = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [dt, 0.0, 1.0]])    # [e, v, I]
    feed = np.array([[dt * dt], [dt], [0.0]]) @ np.array([[kp, kd, ki]])
    return _closed_loop_radius(plant, feed, delay, integral=ki != 0.0)


def _closed_loop_radius(plant, feed, delay, integral):
    """Radius of ``x+ = plant x - feed x_(k - delay)``; the last state is an integrator,
    left out without integral action (it would only add the eigenvalue 1 of ``I``)."""
    if not integral:
        plant, feed = plant[:-1, :-1], feed[:-1, :-1]
    k = plant.shape[0]
    if delay == 0:
        return _radius(plant - feed)
    return _radius(np.block([[plant, -feed], [np.eye(k), np.zeros((k, k))]]))


def sampled_velocity_pi_radius(kp, ki, dt, delay=COMMAND_DELAY):
    """Spectral radius of velocity-input PI control (MR 11.3) as the sampled loop runs it.

    ``e' = -u``, ``u = kp e + ki I`` held over each period, from the state ``delay`` periods
    before (an ideal velocity drive).
    """
    plant = np.array([[1.0, 0.0], [dt, 1.0]])                                # [e, I]
    feed = np.array([[dt], [0.0]]) @ np.array([[kp, ki]])
    return _closed_loop_radius(plant, feed, delay, integral=ki != 0.0)


def force_loop_radius(k_fp, k_fi, dt):
    """Spectral radius of the PI force loop against a stiff contact (MR 11.5).

    One cycle of the loop is ``F[k+1] = F_d + k_fp e[k] + k_fi I[k]`` with ``e = F_d - F``,
    ``I += dt e`` (the contact follows the commanded force within a period), so
    ``e[k+1] = -k_fp e[k] - k_fi I[k]``: stable iff the radius is below 1 (``k_fp < 1`` for
    ``k_fi = 0``).
    """
    if k_fi == 0.0:
        return abs(k_fp)
    return _radius(np.array([[-(k_fp + k_fi * dt), -k_fi], [dt, 1.0]]))


def max_stable_natural_frequency(dt, zeta=1.0, delay=COMMAND_DELAY):
    """Largest ``w`` (rad/s) with ``kp = w^2``, ``kd = 2 zeta w`` stable in the sampled loop."""
    lo, hi = 0.0, 10.0 / dt
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if sampled_pid_radius(mid * mid, 2.0 * zeta * mid, dt, delay=delay) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def sampled_stability_problem(kp, kd, dt, ki=0.0, inertia=1.0, labels=None, what='gains'):
    """Why PID gains make the sampled loop unstable ('' if they do not), per axis.

    Parameters
    ----------
    kp, kd, ki : float or array_like, shape (m,)
        Gains in the units of ``inertia`` (N m/rad with kg m^2, or unit-mass 1/s^2).
    dt : float
        Control period, s.
    inertia : float or array_like, shape (m,)
        The smallest inertia each axis may have (kg m^2, kg; 1 for unit-mass gains).
    labels : sequence of str, optional
        Axis names for the message.
    what : str
        What the gains are, for the message.
    """
    kp, kd, ki, inertia = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                                for x in (kp, kd, ki, inertia)))
    for i in range(kp.size):
        kpi, kdi, kii, m = kp.flat[i], kd.flat[i], ki.flat[i], inertia.flat[i]
        r = sampled_pid_radius(kpi / m, kdi / m, dt, kii / m)
        if r >= 1.0:
            label = labels[i] if labels is not None else f'axis {i}'
            return (f'{what} on {label} (kp {kpi:g}, kd {kdi:g}, ki {kii:g}, inertia {m:.3g}) '
                    f'make the loop sampled at {1.0 / dt:g} Hz unstable (spectral radius '
                    f'{r:.3f} >= 1, with the one-period command delay of real time); lower '
                    f'them (for critical damping w < {max_stable_natural_frequency(dt):.0f} '
                    f'rad/s)')
    return ''
