"""Task-space motion control laws: inverse dynamics with J^+ and operational space (pure numpy).

Both laws servo the end effector to a ``TaskReference`` with the task-space PD(+I) servo of
seed 000 (IV. task space control),

    a_x = xdd_d + Kd (xd_d - xd) + Kp x_e (+ Ki int x_e dt),     x_e = x_d - x,

so that, with an exact model, the task error obeys ``e'' + Kd e' + Kp e = 0`` per axis
(``kp = w^2``, ``kd = 2 zeta w``: unit-mass error dynamics, seed 002 ch. 11.2.2.2). The
position error is ``p_d - p`` (m) and the orientation error is the SO(3) rotation vector
``log(R_d R^T)`` (rad, world frame; ``spatial.so3_error``), never a difference of Euler
angles. Tasks are 'position' (m = 3) or 'pose' (m = 6, ``[x y z rx ry rz]``), world-aligned
at the EE point (Pinocchio LOCAL_WORLD_ALIGNED).

* ``TaskSpaceInverseDynamics``: ``ddq = J^+ (a_x - Jdot dq) + (I - J^+ J) a_0`` and
  ``tau = M ddq + h + b dq`` (seed 000, task-space trajectory tracking with the
  pseudo-inverse; the null-space term is the seed's ``(I - J^+ J) beta``).
* ``OperationalSpace``: ``F = Lambda (a_x - Jdot dq)``, ``tau = J^T F + h + b dq + N^T tau_0``
  with ``Lambda = (J M^-1 J^T)^-1`` and ``N^T = I - J^T Jbar^T``, ``Jbar = M^-1 J^T Lambda``
  (seed 003, operational space control; equal to Khatib's ``J^T (Lambda a_x + mu + p)`` with
  ``mu + p = Lambda (J M^-1 h - Jdot dq)``, plus the null-space share of ``h``).

Null-space posture (redundant robots, n > m): the posture acceleration
``a_0 = ddq_p + kd_n (dq_p - dq) + kp_n (q_p - q)`` is applied as ``tau_0 = M a_0`` through the
dynamically consistent projection, so the self-motion follows ``N a_0`` and the end effector
feels nothing (``J M^-1 N^T = 0``). The posture is the law attribute ``posture``
(a ``JointReference``); ``None`` holds the configuration measured at ``reset``.

Singularities: ``J^+`` and ``Lambda`` use the filtered damped inverses of
``kinematics.damped_inverse_psd`` (exact above a threshold, bounded below it), so the torques
stay finite and bounded at and near singular configurations.
"""

import math

import numpy as np

from ..design import DEFAULT_NATURAL_FREQUENCY, gains_from_natural_frequency
from ..spatial import so3_error
from .base import ControlLaw, JointReference, SensorWrench
from .checks import (as_vector, check_state, check_task_reference, check_wrench, gain_vector,
                     shaped)
from .kinematics import damped_pinv, LAMBDA_EPS, PINV_EPS, TaskDynamics

#: Null-space projections: dynamically consistent (default) or kinematic (for comparison).
PROJECTIONS = ('dynamic', 'kinematic')


def _gain_property(name, size, cache, doc):
    """A gain vector attribute: validated, read-only, and clearing ``cache`` when assigned.

    The laws cache products of their gains (the servo's gain matrix, the posture set-point
    term), so a gain changes by assignment (``law.kp = ...``), never in place.
    """
    attr = '_' + name

    def set_gain(self, value):
        gains = gain_vector(value, getattr(self, size), name)
        gains.flags.writeable = False
        setattr(self, attr, gains)
        setattr(self, cache, None)
    return property(lambda self: getattr(self, attr), set_gain,
                    doc=doc + ' Read-only array: assign to change.')


def pd_gains(m, kp=None, kd=None, natural_frequency=DEFAULT_NATURAL_FREQUENCY,
             damping_ratio=1.0, what='task'):
    """Per-axis PD gains of unit-mass error dynamics.

    Explicit ``kp``/``kd`` win; otherwise ``kp = w^2`` and ``kd = 2 zeta w`` from
    ``natural_frequency`` (rad/s) and ``damping_ratio`` (seed 000 control-law partitioning,
    critical damping ``kv = 2 sqrt(kp)``). With ``kp`` given and ``kd`` not,
    ``kd = 2 zeta sqrt(kp)``.

    Parameters
    ----------
    m : int
        Number of axes.
    kp : float or array_like, shape (m,), optional
        1/s^2.
    kd : float or array_like, shape (m,), optional
        1/s.
    natural_frequency : float or array_like, shape (m,)
        rad/s (> 0).
    damping_ratio : float or array_like, shape (m,)
        (>= 0).
    what : str
        Name used in error messages.

    Returns
    -------
    kp, kd : ndarray, shape (m,)
    """
    zeta = gain_vector(damping_ratio, m, f'{what} damping_ratio')
    if kp is None:
        w = gain_vector(natural_frequency, m, f'{what} natural_frequency', allow_zero=False)
        kp_v, kd_v = gains_from_natural_frequency(w, zeta)
    else:
        kp_v = gain_vector(kp, m, f'{what} kp')
        kd_v = 2.0 * zeta * np.sqrt(kp_v)
    return kp_v, (kd_v if kd is None else gain_vector(kd, m, f'{what} kd'))


class TaskLaw(ControlLaw):
    """Common machinery of the task-space, force and impedance laws.

    ``update`` takes a ``TaskReference`` (``reference_kind = 'task'``) and, where it uses one, the
    measured wrench world-aligned at the EE point or as a raw ``SensorWrench``.

    Parameters
    ----------
    robot : robot_control_py.model.Robot or TaskDynamics
        The controller's model (a ``TaskDynamics`` may be shared between laws of the same task
        kind).
    task : {'position', 'pose'}
        Task dimension m = 3 or 6 (ignored when ``robot`` is a ``TaskDynamics``).
    posture_kp, posture_kd : float or array_like, shape (n,), optional
        Null-space posture gains (1/s^2, 1/s; multiplied by M). Default from
        ``posture_frequency`` and ``posture_damping_ratio``.
    posture_frequency : float
        rad/s (>= 0; 0 leaves only the posture damping ``posture_kd``).
    posture_damping_ratio : float
    projection : {'dynamic', 'kinematic'}
        Null-space projection (``kinematic`` is not dynamically consistent).
    friction : bool
        Compensate the model's viscous joint friction ``b dq``.
    lambda_eps : float
        Damping threshold of ``Lambda`` (see ``kinematics.damped_inverse_psd``).

    Attributes
    ----------
    dyn : TaskDynamics
        Model evaluated once per ``update``.
    posture : JointReference or None
        Null-space posture set-point; None holds the configuration measured at ``reset``.
    rejected : int
        Number of ``update`` calls refused for bad input.
    error : ndarray, shape (m,)
        Last task error ``x_d - x`` (m, rad).
    command : ndarray, shape (n,)
        Last returned torque, N m.
    """

    reference_kind = 'task'

    def __init__(self, robot, task='pose', *, posture_kp=None, posture_kd=None,
                 posture_frequency=5.0, posture_damping_ratio=1.0, projection='dynamic',
                 friction=True, lambda_eps=LAMBDA_EPS):
        self.dyn = robot if isinstance(robot, TaskDynamics) else TaskDynamics(
            robot, task, lambda_eps)
        self.n, self.m = self.dyn.n, self.dyn.m
        self._n_shape = (self.n,)
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got '{projection}'")
        self.projection = projection
        self.friction = bool(friction)
        if posture_kp is None:
            w = gain_vector(posture_frequency, self.n, 'posture_frequency')
            posture_kp = w * w
        self._posture = None
        self._posture_ff = None
        self.posture_kp = posture_kp
        if posture_kd is None:
            zeta = gain_vector(posture_damping_ratio, self.n, 'posture_damping_ratio')
            posture_kd = 2.0 * zeta * np.sqrt(self.posture_kp)
        self.posture_kd = posture_kd
        self._hold = None
        self._t_prev = None
        self.rejected = 0
        self.error = np.zeros(self.m)
        self.command = np.zeros(self.n)

    # -------------------------------------------------------------- posture

    posture_kp = _gain_property('posture_kp', 'n', '_posture_ff',
                                'Null-space posture stiffness per joint, 1/s^2, shape (n,).')
    posture_kd = _gain_property('posture_kd', 'n', '_posture_ff',
                                'Null-space posture damping per joint, 1/s, shape (n,).')

    @property
    def posture(self):
        """Null-space posture ``JointReference`` (None: hold q from ``reset``)."""
        return self._posture

    @posture.setter
    def posture(self, ref):
        self._posture_ff = None
        if ref is None:
            self._posture = None
            return
        if not isinstance(ref, JointReference):
            ref = JointReference.hold(ref)
        self._posture = JointReference(as_vector(ref.q, self.n, 'posture.q'),
                                       as_vector(ref.dq, self.n, 'posture.dq'),
                                       as_vector(ref.ddq, self.n, 'posture.ddq'))

    def posture_acceleration(self):
        """``a_0 = ddq_p + kd_n (dq_p - dq) + kp_n (q_p - q)``, shape (n,), rad/s^2."""
        if self._posture_ff is None:
            # The set-point part ddq_p + kd_n dq_p + kp_n q_p changes only with the posture;
            # the feedback part is [diag(kp_n) diag(kd_n)] [q; dq].
            ref = self._posture if self._posture is not None else self._hold
            self._posture_ff = ref.ddq + self.posture_kd * ref.dq + self.posture_kp * ref.q
            self._posture_gain = np.hstack((np.diag(self.posture_kp), np.diag(self.posture_kd)))
        d = self.dyn
        return self._posture_ff - self._posture_gain.dot(np.concatenate((d.q, d.dq)))

    def posture_torque(self):
        """Null-space torque ``N^T M a_0`` (N m, shape (n,)); zero when n <= m."""
        if self.n <= self.m:
            return np.zeros(self.n)
        return self.dyn.null_torque(self.dyn.M @ self.posture_acceleration(), self.projection)

    def operational_torque(self, a=None, wrench=None, coriolis=True):
        """``J^T (Lambda (a - Jdot dq) + wrench) + h + b dq + N^T M a_0``, shape (n,), N m.

        The operational-space torque of seed 003 (``tau = J^T F + N^T tau_0`` with
        ``F = Lambda (a - Jdot dq) + wrench`` and ``tau_0 = M a_0``) plus the model bias
        (``b dq`` only with ``friction``). With the dynamic projection on a redundant arm it
        is evaluated as ``M (a_0 + M^-1 J^T G) + h + b dq`` with
        ``G = Lambda (a - Jdot dq - J a_0) + wrench`` (``N^T M a_0 = M a_0 - J^T Lambda J a_0``
        and ``J^T G = M M^-1 J^T G``): one RNEA call, and ``Lambda`` applied through its
        Cholesky factor.

        Parameters
        ----------
        a : ndarray, shape (m,), optional
            Task acceleration, m/s^2 and rad/s^2 (None: no task inertia term).
        wrench : ndarray, shape (m,), optional
            Task wrench added to ``F``, N and N m.
        coriolis : bool
            False: the bias is ``g(q)`` instead of ``h(q, dq)`` (RNEA at rest).
        """
        d = self.dyn
        if self.n > self.m and self.projection == 'dynamic':
            a0 = self.posture_acceleration()
            x = -d.J.dot(a0) if a is None else a - d.jdot_dq - d.J.dot(a0)
            G = d.lambda_solve(x)
            if wrench is not None:
                G += wrench
            return d.inverse_dynamics(a0 + d.MinvJt.dot(G),
                                      d.friction if self.friction else None, coriolis)
        F = np.zeros(self.m) if a is None else d.lambda_solve(a - d.jdot_dq)
        if wrench is not None:
            F = F + wrench
        return d.J.T.dot(F) + self.posture_torque() + self.bias(coriolis)

    def bias(self, coriolis=True):
        """Model torque ``h(q, dq) + b dq`` (or ``h`` without friction), shape (n,), N m.

        ``coriolis=False``: ``g(q)`` instead of ``h(q, dq)``.
        """
        d = self.dyn
        b = d.h if coriolis else d.g
        return b + d.friction if self.friction else b.copy()

    # -------------------------------------------------------------- cycle

    def reset(self, state):
        """Start from ``state``: zero integrators, hold the measured posture (bumpless).

        Parameters
        ----------
        state : RobotState

        Raises
        ------
        ValueError
            On a wrong-size or non-finite state (nothing changes).
        """
        q, _ = check_state(state, self.n)
        self._hold = JointReference.hold(q)
        self._posture_ff = None
        self._t_prev = float(state.t)
        self._reset_integrators()

    def hold_configuration(self, q):
        """Hold ``q`` (rad, shape (n,)) in the null space while no ``posture`` is set.

        ``reset`` holds the measured configuration; a restart that must not move the posture
        (the control cycle's, after a wrench hold) gives the earlier one back with this.
        """
        self._hold = JointReference.hold(as_vector(q, self.n, 'q'))
        self._posture_ff = None

    def _reset_integrators(self):
        """Zero the law's integrator state (subclasses)."""

    def _check_reference(self, reference, state):
        return check_task_reference(reference, state)

    def _check_wrench(self, wrench):
        return check_wrench(wrench)

    def update(self, t, state, reference, wrench=None):
        """Compute joint torques for this control period.

        Parameters
        ----------
        t : float
            Time, s.
        state : RobotState
            Measured q (rad), dq (rad/s), shape (n,).
        reference : TaskReference (JointReference for ``JointImpedance``)
        wrench : ndarray, shape (6,), optional
            Measured EE wrench applied to the environment ``[f; m]`` (N, N m), world-aligned
            at the EE point.

        Returns
        -------
        ndarray, shape (n,)
            Joint torques, N m.

        Raises
        ------
        ValueError
            Wrong-size or non-finite input, or time running backwards: the call is counted in
            ``rejected`` and no law state changes.
        """
        try:
            q = shaped(getattr(state, 'q', None), self._n_shape, 'state.q')
            dq = shaped(getattr(state, 'dq', None), self._n_shape, 'state.dq')
            # The state's finiteness is checked with the reference's, in one reduction.
            ref = self._check_reference(reference, (q, dq))
            w = self._check_wrench(wrench)
            t = float(t)
            if not math.isfinite(t):
                raise ValueError(f't must be finite, got {t}')
            if self._t_prev is not None and t < self._t_prev:
                raise ValueError(f'time went backwards ({t} < {self._t_prev} s); '
                                 'call reset(state) after a clock jump')
        except ValueError:
            self.rejected += 1
            raise
        if self._t_prev is None:
            self.reset(state)
        dt = t - self._t_prev
        self._t_prev = t
        self.dyn.update(q, dq)
        if isinstance(w, SensorWrench):
            w = self.dyn.wrench_world(w.wrench)
        tau = self._compute(dt, ref, w)
        self.command = tau
        return tau.copy()

    def _compute(self, dt, ref, wrench):
        raise NotImplementedError


class _TaskServo(TaskLaw):
    """Task-space PD(+I) servo shared by the two motion laws."""

    def __init__(self, robot, kp=None, kd=None, *, ki=0.0, i_max=math.inf,
                 natural_frequency=DEFAULT_NATURAL_FREQUENCY, damping_ratio=1.0, task='pose',
                 wrench_feedforward=False, **options):
        super().__init__(robot, task, **options)
        self._servo_gain = None
        self.kp, self.kd = pd_gains(self.m, kp, kd, natural_frequency, damping_ratio)
        self.ki = ki
        self.i_max = gain_vector(i_max, self.m, 'i_max', allow_inf=True)
        self.wrench_feedforward = bool(wrench_feedforward)
        self.e_int = np.zeros(self.m)

    @property
    def uses_wrench(self):
        """The measured wrench is used only as the ``wrench_feedforward`` term."""
        return self.wrench_feedforward

    kp = _gain_property('kp', 'm', '_servo_gain', 'Task stiffness per axis, 1/s^2, shape (m,).')
    kd = _gain_property('kd', 'm', '_servo_gain', 'Task damping per axis, 1/s, shape (m,).')

    @property
    def ki(self):
        """Task integral gain per axis, 1/s^3, shape (m,)."""
        return self._ki

    @ki.setter
    def ki(self, value):
        self._ki = gain_vector(value, self.m, 'ki')
        self._integrate = bool(self._ki.any())

    def _reset_integrators(self):
        self.e_int = np.zeros(self.m)

    def task_acceleration(self, dt, ref):
        """Servo ``a_x = xdd_d + Kd (xd_d - xd) + Kp e + Ki int e``, shape (m,) (seed 000)."""
        p_d, R_d, twist, accel, _, _ = ref
        d = self.dyn
        if self._servo_gain is None:
            self._servo_gain = np.hstack((np.diag(self._kd), np.diag(self._kp)))
        # Error state x = [xd_d - xd; x_e] with x_e = [p_d - p; log(R_d R^T)], and
        # a_x = xdd_d + [diag(kd) diag(kp)] x: one matrix product for the PD.
        if self.m == 6:
            x = np.concatenate((twist - d.twist, p_d - d.p, so3_error(R_d, d.R)))
        else:
            x = np.concatenate((twist[:3] - d.twist[:3], p_d - d.p))
            accel = accel[:3]
        e = self.error = x[self.m:]
        a = accel + self._servo_gain.dot(x)
        if self._integrate:
            self.e_int = np.clip(self.e_int + e * dt, -self.i_max, self.i_max)
            a += self.ki * self.e_int
        return a

    def _wrench_torque(self, wrench):
        if self.wrench_feedforward and wrench is not None:
            return self.dyn.J.T @ wrench[:self.m]
        return 0.0


class TaskSpaceInverseDynamics(_TaskServo):
    """Task-space inverse dynamics with the (damped) pseudo-inverse.

    ``ddq = J^+ (a_x - Jdot dq) + (I - J^+ J) a_0``, ``tau = M ddq + h + b dq``
    (seed 000, "trajectory tracking in the task space", error dynamics
    ``x_e'' + Kv x_e' + Kp x_e = 0`` because ``J J^+ = I``). ``J^+`` is
    ``kinematics.damped_pinv`` (exact for singular values of J above ``sqrt(pinv_eps)``).
    The joint acceleration has the smallest norm among those that realise ``a_x``; the
    posture acceleration ``a_0`` only acts through ``I - J^+ J``.

    Parameters
    ----------
    robot : Robot or TaskDynamics
    kp, kd : float or array_like, shape (m,), optional
        Task gains, 1/s^2 and 1/s (``[x y z rx ry rz]`` for 'pose'). Default
        ``kp = w^2``, ``kd = 2 zeta w``.
    ki : float or array_like, shape (m,)
        Integral gain, 1/s^3 (default 0).
    i_max : float or array_like, shape (m,)
        Clamp of ``int e dt`` per axis (m s, rad s).
    natural_frequency, damping_ratio : float or array_like
        Design of the default gains (rad/s, -).
    task : {'position', 'pose'}
    wrench_feedforward : bool
        Add ``J^T F_tip`` of the measured wrench (seed 000's ``J^T f`` term); off by default
        (this is a free-space motion law).
    pinv_eps : float
        Threshold on the eigenvalues of ``J J^T`` (m^2).
    **options
        See ``TaskLaw`` (posture gains, ``friction``).
    """

    def __init__(self, robot, kp=None, kd=None, *, pinv_eps=PINV_EPS, **options):
        super().__init__(robot, kp, kd, **options)
        if not (math.isfinite(pinv_eps) and pinv_eps > 0.0):
            raise ValueError(f'pinv_eps must be positive, got {pinv_eps}')
        self.pinv_eps = float(pinv_eps)

    def _compute(self, dt, ref, wrench):
        d = self.dyn
        a = self.task_acceleration(dt, ref)
        Jp = damped_pinv(d.J, self.pinv_eps)
        ddq = Jp @ (a - d.jdot_dq)
        if self.n > self.m:
            a0 = self.posture_acceleration()
            ddq += a0 - Jp @ (d.J @ a0)
        tau = d.inverse_dynamics(ddq, d.friction if self.friction else None)   # M ddq + h
        return tau + self._wrench_torque(wrench)


class OperationalSpace(_TaskServo):
    """Operational-space control (Khatib) with a null-space posture task.

    ``tau = J^T Lambda (a_x - Jdot dq) + h + b dq + (I - J^T Jbar^T) M a_0`` with
    ``Lambda = (J M^-1 J^T)^-1`` and ``Jbar = M^-1 J^T Lambda`` (seed 003, "operational space
    control": ``tau = J^T F + (I - J^T Jbar^T) tau_0``, ``F = M_x xdd + C_x + G_x``). With an
    exact model the task acceleration is ``xdd = a_x`` (error dynamics
    ``e'' + Kd e' + Kp e = 0``) whatever the posture does, since ``J M^-1 N^T = 0``.

    ``Lambda`` is damped near singularities (``TaskDynamics.Lambda``): eigenvalues of
    ``J M^-1 J^T`` below ``lambda_eps`` are filtered, so ``|F| <= |a_x - Jdot dq| / lambda_eps``.

    Parameters
    ----------
    robot : Robot or TaskDynamics
    kp, kd, ki, i_max, natural_frequency, damping_ratio, task, wrench_feedforward
        As ``TaskSpaceInverseDynamics``.
    **options
        See ``TaskLaw`` (posture gains, ``projection``, ``friction``, ``lambda_eps``).

    Notes
    -----
    One cycle is ``TaskLaw.operational_torque(a_x)``: ``F = Lambda (a_x - Jdot dq - J a_0)``
    and ``tau = M (a_0 + M^-1 J^T F) + h + b dq`` (RNEA), which equals
    ``J^T Lambda (a_x - Jdot dq) + N^T M a_0 + h + b dq`` and needs no explicit ``Jbar``
    or ``Lambda`` (``Lambda`` is applied through the Cholesky factor of ``J M^-1 J^T``).
    """

    def _compute(self, dt, ref, wrench):
        a = self.task_acceleration(dt, ref)
        feedforward = self.wrench_feedforward and wrench is not None
        return self.operational_torque(a, wrench[:self.m] if feedforward else None)
