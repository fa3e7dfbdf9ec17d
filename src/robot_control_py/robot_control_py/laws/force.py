"""Force control and hybrid motion-force control (pure numpy; Modern Robotics 11.5 and 11.6).

Wrenches are ``[f; m]`` (N, N m), world-aligned at the EE point, and are the wrench the end
effector applies to the environment (MR's ``F_tip``): pressing down on a table is
``f_z < 0``. The reference's ``wrench`` is the desired ``F_d`` in the same convention and the
measured wrench passed to ``update`` is ``F_tip`` (``/ft_sensor/wrench`` in world axes). The
force error is ``F_e = F_d - F_tip``. No law differentiates the measured force (seed 002,
11.5: force measurements are noisy, their derivative is meaningless).

* ``ForceControl`` (MR 11.5, eq. 11.54 with damping):
  ``tau = g(q) + J^T (F_d + K_fp F_e + K_fi int F_e dt - K_damp V)``.
* ``HybridMotionForce`` (MR 11.6, eq. 11.61): natural constraints ``A V = 0`` (k x m),
  ``P = I - A^T (A Lambda^-1 A^T)^-1 A Lambda^-1`` and
  ``tau = J^T (P Lambda a + (I - P) F_f - Lambda Jdot dq) + h + b dq + N^T M a_0``, with the
  motion servo ``a = xdd_d + Kd V_e + Kp X_e (+ Ki int X_e)`` and the force servo
  ``F_f = S (F_d + K_fp F_e + K_fi int F_e - K_damp V)`` (S: orthogonal projector onto the
  force directions). The bias ``J^T (-Lambda Jdot dq) + h``
  is MR's ``J^T eta`` (``eta = Lambda (J M^-1 h - Jdot dq)``) plus the null-space share of
  ``h`` for a redundant arm, whose self-motion the posture task ``a_0`` holds.
"""

import math

import numpy as np

from ..design import DEFAULT_NATURAL_FREQUENCY
from .checks import broadcast, check_wrench, gain_vector
from .kinematics import damped_inverse_psd
from .task_space import pd_gains, TaskLaw


#: Defaults of the force servo, the hybrid_force_controller's too: K_fp (< 1 against stiff
#: contacts, MR 11.5), K_fi (1/s), K_damp per axis (N s/m, N m s/rad) and the clamp of the
#: force integral (N s, N m s).
K_FP = 0.3
K_FI = 10.0
K_DAMP = (20.0, 20.0, 20.0, 1.0, 1.0, 1.0)
I_MAX = 5.0
#: Reference speed along the motion directions above which the hybrid law's friction
#: compensation acts fully (it fades in linearly below), m/s.
FRICTION_GATE_SPEED = 1e-3


def constraint_from_normal(normal, task='pose'):
    """Natural constraint of a frictionless point contact with a surface of unit normal ``n``.

    The contact point cannot move along the normal: ``A V = n . v = 0`` with
    ``A = [n^T, 0, 0, 0]`` (pose task) or ``[n^T]`` (position task), world frame. The robot
    can then push along ``n`` only (MR 11.6, the chalkboard: ``k = 1``).

    Parameters
    ----------
    normal : array_like, shape (3,)
        Surface normal (any non-zero length; normalised here), world frame.
    task : {'position', 'pose'}

    Returns
    -------
    ndarray, shape (1, m)
    """
    n = np.asarray(normal, dtype=float).reshape(-1)
    if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
        raise ValueError(f'normal must be a finite non-zero 3-vector, got {normal}')
    m = 3 if task == 'position' else 6
    A = np.zeros((1, m))
    A[0, :3] = n / np.linalg.norm(n)
    return A


def constraint_from_axes(motion_axes, m=6):
    """Natural constraints ``A`` from a per-axis selection (False = force-controlled axis).

    One row ``e_i^T`` per force-controlled axis: ``A V = 0`` says that those twist
    components are held at zero by the environment (MR 11.6, eraser example).

    Parameters
    ----------
    motion_axes : array_like of bool, shape (6,)
        ``[x y z rx ry rz]``, True = motion.
    m : int
        Task dimension (3 uses the first three entries).

    Returns
    -------
    ndarray, shape (k, m)
    """
    axes = np.asarray(motion_axes, dtype=bool).reshape(-1)[:m]
    return np.eye(m)[~axes]


def projection_matrix(A, lambda_inv, eps=1e-9):
    """MR eq. 11.60: ``P = I - A^T (A Lambda^-1 A^T)^-1 A Lambda^-1``, shape (m, m).

    ``P`` projects a task wrench onto the wrenches that move the end effector tangent to the
    constraints; ``I - P`` onto those that act against them. Properties:
    ``P^2 = P``, ``P A^T = 0`` (``A^T`` is annihilated) and ``A Lambda^-1 P = 0`` (so
    ``P Lambda a`` produces no acceleration against the constraint).

    Parameters
    ----------
    A : ndarray, shape (k, m)
        Natural constraints ``A V = 0``; k = 0 gives ``P = I``.
    lambda_inv : ndarray, shape (m, m)
        ``J M^-1 J^T``.
    eps : float
        Damping threshold of ``(A Lambda^-1 A^T)^-1`` (singular constraint directions).

    Returns
    -------
    ndarray, shape (m, m)
    """
    m = lambda_inv.shape[0]
    if A.shape[0] == 0:
        return np.eye(m)
    ALi, inv = _constraint_inertia(A, lambda_inv, eps)
    return np.eye(m) - A.T @ (inv @ ALi)


def constraint_wrench(A, lambda_inv, F, eps=1e-9):
    """``(I - P) F = A^T (A Lambda^-1 A^T)^-1 A Lambda^-1 F``, shape (m,) (MR eq. 11.60).

    The part of the task wrench ``F`` that acts against the constraints ``A V = 0``, without
    forming ``P`` (``projection_matrix``, same damping ``eps``).
    """
    if A.shape[0] == 0:
        return np.zeros(lambda_inv.shape[0])
    ALi, inv = _constraint_inertia(A, lambda_inv, eps)
    return A.T.dot(inv.dot(ALi.dot(F)))


def _constraint_inertia(A, lambda_inv, eps):
    """``A Lambda^-1`` and the damped ``(A Lambda^-1 A^T)^-1`` of ``P`` (k >= 1 rows)."""
    ALi = A.dot(lambda_inv)
    inv, _ = damped_inverse_psd(ALi.dot(A.T), eps)
    return ALi, inv


class _ForceServo(TaskLaw):
    """The PI force servo with anti-windup, shared by the two force laws."""

    uses_wrench = True

    def __init__(self, robot, task='pose', *, k_fp=K_FP, k_fi=K_FI, k_damp=K_DAMP,
                 i_max=I_MAX, **options):
        super().__init__(robot, task, **options)
        self.k_fp = gain_vector(k_fp, self.m, 'k_fp')
        self.k_fi = gain_vector(k_fi, self.m, 'k_fi')
        self.k_damp = gain_vector(broadcast(k_damp, self.m, 'k_damp', longer=(6,)), self.m,
                                  'k_damp')
        self.i_max = gain_vector(i_max, self.m, 'i_max', allow_inf=True)
        self.f_int = np.zeros(self.m)
        self.force_error = np.zeros(self.m)

    def _reset_integrators(self):
        self.f_int = np.zeros(self.m)

    def _check_wrench(self, wrench):
        return check_wrench(wrench, required=True)

    def force_command(self, dt, F_d, F_tip, selector=None):
        """``F_d + K_fp F_e + K_fi int F_e - K_damp V`` (MR eq. 11.54 with damping), shape (m,).

        ``selector`` (m, m), the orthogonal projector onto the force-controlled directions,
        restricts the whole command to them (hybrid control: the measured wrench along a
        motion direction, e.g. friction, and damping there must not reach the force loop);
        the integral is clamped per axis to ``+-i_max`` (N s).
        """
        Fe = F_d - F_tip
        V = self.dyn.task_twist()
        if selector is not None:
            Fe = selector @ Fe
            F_d = selector @ F_d
            V = selector @ V
        self.force_error = Fe
        if self.k_fi.any():
            # An axis that became a motion axis drops its integral (selector @ f_int).
            f_int = self.f_int if selector is None else selector @ self.f_int
            self.f_int = np.clip(f_int + Fe * dt, -self.i_max, self.i_max)
        return F_d + self.k_fp * Fe + self.k_fi * self.f_int - self.k_damp * V


class ForceControl(_ForceServo):
    """PI force control with feedforward, gravity compensation and velocity damping.

    MR 11.5 (seed 002): ``tau = g(q) + J^T (F_d + K_fp F_e + K_fi int F_e dt - K_damp V)``,
    ``F_e = F_d - F_tip``. In static contact the robot obeys ``g + J^T F_tip = tau``, so
    ``F_tip -> F_d`` with zero steady-state error thanks to the integral (the
    feedforward alone, ``K_fp = K_fi = 0``, gives ``F_tip = F_d`` with a perfect model).
    ``K_damp`` (MR's velocity damping) keeps the end effector from accelerating where there
    is nothing to push against. On a redundant arm an optional null-space posture
    (``N^T M a_0``, see ``TaskLaw``) damps the self-motion that ``J^T`` cannot reach; set
    ``posture=False`` for MR's law exactly.

    Against a stiff contact the measured force follows the commanded one within a cycle or
    two, so one cycle of the loop is ``F_tip[k+1] ~ (1 + K_fp) F_d - K_fp F_tip[k]``: keep
    ``K_fp < 1`` (MR: the proportional gain is limited by contact stiffness and delay), and
    let ``K_fi`` remove the error that model errors leave.

    Parameters
    ----------
    robot : Robot or TaskDynamics
    task : {'position', 'pose'}
        Force only (m = 3) or force and moment (m = 6).
    k_fp : float or array_like, shape (m,)
        Proportional force gain (dimensionless; default ``K_FP``).
    k_fi : float or array_like, shape (m,)
        Integral force gain, 1/s (default ``K_FI``).
    k_damp : float or array_like, shape (m,) or (6,)
        Velocity damping, N s/m and N m s/rad (default ``K_DAMP``: 20 and 1).
    i_max : float or array_like, shape (m,)
        Clamp of ``int F_e dt`` (N s, N m s), anti-windup (default ``I_MAX``).
    gravity : {'gravity', 'full'}
        Bias compensation: ``g(q)`` (MR) or ``h(q, dq) = C dq + g`` (both add ``b dq`` when
        ``friction``).
    posture : bool
        Add the null-space posture torque (redundant arms only).
    **options
        See ``TaskLaw``.
    """

    def __init__(self, robot, task='pose', *, gravity='gravity', posture=True, **options):
        super().__init__(robot, task, **options)
        if gravity not in ('gravity', 'full'):
            raise ValueError(f"gravity must be 'gravity' or 'full', got '{gravity}'")
        self.gravity = gravity
        self.use_posture = bool(posture)

    def _compute(self, dt, ref, wrench):
        F = self.force_command(dt, ref.wrench[:self.m], wrench[:self.m])
        full = self.gravity == 'full'
        if self.use_posture:
            # J^T F + N^T M a_0 + g (or h): one RNEA call on a redundant arm.
            return self.operational_torque(wrench=F, coriolis=full)
        return self.dyn.J.T.dot(F) + self.bias(full)


class HybridMotionForce(_ForceServo):
    """Hybrid motion-force control, MR 11.6 eq. 11.61.

    ``tau = J^T (P Lambda a + (I - P) F_f - Lambda Jdot dq) + h + b dq + N^T M a_0``

    * natural constraints ``A V = 0`` (``A``: k x m), from ``constraint`` (a fixed matrix, or
      a surface normal, see ``constraint_from_normal``) or, by default, from the reference's
      ``motion_axes`` each cycle (one row ``e_i^T`` per force axis,
      ``constraint_from_axes``);
    * ``P = I - A^T (A Lambda^-1 A^T)^-1 A Lambda^-1`` (MR eq. 11.60, exact ``Lambda^-1``);
    * motion servo (artificial motion constraints): ``a = (I - S)(xdd_d + Kd (V_d - V) +
      Kp X_e (+ Ki int X_e))``, ``X_e = [p_d - p; log(R_d R^T)]``. MR feeds ``a`` unprojected
      and lets ``P`` remove its constraint part in the ``Lambda`` metric; an error along a
      constraint (a set-point 2 mm off the surface) then leaked into the motion axes through
      ``Lambda``'s coupling (1.5 mm, 8 mrad), so it is removed here first;
    * force servo (artificial force constraints): ``F_f = S (F_d + K_fp F_e + K_fi int F_e -
      K_damp V)``, applied through ``I - P``; ``S = A^T (A A^T)^-1 A`` is the orthogonal
      projector onto the force directions ``span(A^T)``, so the desired wrench, the force
      error (friction along a motion direction, say), its integral and the velocity damping
      only act there. For a constraint along coordinate axes ``(I - P) S = S``.

    * friction compensation (not in MR 11.6, whose constraint is frictionless): while the
      reference moves tangentially (speed ``v_t`` of ``(I - S) V_d``), the measured friction
      is fed forward along the commanded direction,
      ``F_c = g [|f_t| v_t / |v_t|; m_t]`` with ``[f_t; m_t] = (I - S) F_tip`` (the friction
      of the contact and its moment about the EE point) and the gate
      ``g = min(1, |v_t| / FRICTION_GATE_SPEED)``, low-pass filtered with the time constant
      ``friction_time_constant``, so that friction does not drag the motion servo (at
      mu = 0.3 and 10 N the servo at ``natural_frequency`` 20 lags 6 mm and tilts 28 mrad
      without it). A contact that sticks while the reference moves reads a growing ``|f_t|``
      and breaks free; a sliding one reads ``mu f_n`` whatever is fed forward. The filter
      matters where the arm's inertia couples tangential forces into the normal one (the
      normal force of a sliding contact is ``f_n / (1 - mu c.e)``, ``c = -W_tn / W_nn`` of
      the contact point's mobility ``W = J M^-1 J^T``, ``|c|`` up to 1.5 on the panda): fed
      back one cycle late and unfiltered, the compensation's own share of that coupling has
      a loop gain ``-mu c.e / (1 - mu c.e)``, beyond -1 from ``mu c.e = 0.5``. ``|f_t|`` is
      bounded by ``friction_compensation`` times the measured force along the force
      directions, so a motion axis blocked by an obstacle is never pushed harder and harder;
      nothing is compensated at rest, out of contact or without force axes.

    With a rigid flat constraint (``A`` constant) and an exact model the contact wrench is
    ``F_tip = (I - P) F_f`` and the end effector accelerates as ``Lambda^-1 P Lambda a = a``
    (MR 11.6; ``a`` is already tangent to the constraint).

    Parameters
    ----------
    robot : Robot or TaskDynamics
    kp, kd : float or array_like, shape (m,), optional
        Motion gains, 1/s^2 and 1/s (default from ``natural_frequency``, ``damping_ratio``).
    ki : float or array_like, shape (m,)
        Motion integral gain, 1/s^3.
    k_fp, k_fi, k_damp, i_max
        Force servo, as ``ForceControl`` (``i_max`` clamps the force integral).
    constraint : array_like, shape (k, m) or (3,), optional
        Fixed natural constraints ``A``, or a surface normal (3,). None: from
        ``reference.motion_axes``.
    friction_compensation : float
        Largest ratio (>= 0, dimensionless, a friction coefficient) of the compensated
        tangential force to the measured force along the force directions; 0 switches the
        compensation off (MR's law). Default 1.0 (above any chalk, wood or steel contact).
    friction_time_constant : float
        Time constant of the compensation's first-order filter, s (>= 0; default 0.01;
        0 = unfiltered).
    task : {'position', 'pose'}
    **options
        See ``TaskLaw`` (posture, ``friction``, ``lambda_eps``).

    Attributes
    ----------
    P : ndarray, shape (m, m)
        Projection of the last cycle (formed on access).
    A : ndarray, shape (k, m)
        Constraint matrix of the last cycle.

    Notes
    -----
    The servo's ``a`` satisfies ``A a = 0``, so with the exact ``Lambda``
    ``P Lambda a = Lambda a`` and the cycle is ``TaskLaw.operational_torque(a, (I - P) F_f)``
    (one RNEA call, ``Lambda`` through its Cholesky factor, ``(I - P) F_f`` by
    ``constraint_wrench``). Where ``Lambda`` is filtered, ``P Lambda a`` is formed.
    """

    def __init__(self, robot, kp=None, kd=None, *, ki=0.0,
                 natural_frequency=DEFAULT_NATURAL_FREQUENCY, damping_ratio=1.0,
                 constraint=None, task='pose', k_fp=K_FP, k_fi=K_FI, k_damp=K_DAMP,
                 i_max=I_MAX, motion_i_max=math.inf, friction_compensation=1.0,
                 friction_time_constant=0.01, **options):
        super().__init__(robot, task, k_fp=k_fp, k_fi=k_fi, k_damp=k_damp, i_max=i_max,
                         **options)
        for label, value in (('friction_compensation', friction_compensation),
                             ('friction_time_constant', friction_time_constant)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{label} must be >= 0, got {value}')
        self.friction_compensation = float(friction_compensation)
        self.friction_time_constant = float(friction_time_constant)
        self.F_c = np.zeros(self.m)
        self.kp, self.kd = pd_gains(self.m, kp, kd, natural_frequency, damping_ratio)
        self.ki = gain_vector(ki, self.m, 'ki')
        self.motion_i_max = gain_vector(motion_i_max, self.m, 'motion_i_max', allow_inf=True)
        self.e_int = np.zeros(self.m)
        self.set_constraint(constraint)
        self.A = np.zeros((0, self.m))
        self._lambda_inv = None
        self._S = np.zeros((self.m, self.m))

    def _reset_integrators(self):
        super()._reset_integrators()
        self.e_int = np.zeros(self.m)
        self.F_c = np.zeros(self.m)

    def set_constraint(self, constraint):
        """Set the fixed natural constraints (see ``constraint``), from the next cycle on.

        Parameters
        ----------
        constraint : array_like, shape (k, m) or (3,), or None
            ``A``, a surface normal (3,), or None to take them from ``motion_axes``.

        Raises
        ------
        ValueError
            Wrong shape, non-finite or dependent rows (nothing changes then).
        """
        # The selection cache (motion_axes -> A, S) is rebuilt on the next cycle.
        self._axes_key = None
        if constraint is None:
            self.constraint = None
            return
        A = np.asarray(constraint, dtype=float)
        if A.shape == (3,):
            A = constraint_from_normal(A, self.dyn.task)
        if A.ndim != 2 or A.shape[1] != self.m or not np.all(np.isfinite(A)):
            raise ValueError(f'constraint must be a surface normal (3,) or a (k, {self.m}) '
                             f'matrix, got shape {A.shape}')
        if np.linalg.matrix_rank(A) != A.shape[0]:
            raise ValueError('constraint rows must be linearly independent')
        self.constraint = A
        self._S_fixed = A.T @ np.linalg.solve(A @ A.T, A)

    @property
    def P(self):
        """``P`` of the last cycle, shape (m, m) (identity before the first)."""
        if self._lambda_inv is None:
            return np.eye(self.m)
        return projection_matrix(self.A, self._lambda_inv)

    def _compute(self, dt, ref, wrench):
        d = self.dyn
        m = self.m
        p_d, R_d, twist, accel, F_d, axes = ref
        if self.constraint is not None:
            A, S = self.constraint, self._S_fixed
        else:
            key = axes.tobytes()
            if key != self._axes_key:           # the selection changed: rebuild A and S
                self.A = constraint_from_axes(axes, m)
                self._S = self.A.T @ self.A     # orthonormal rows: S = A^T A
                self._axes_key = key
            A, S = self.A, self._S
        self.A = A
        self._lambda_inv = d.lambda_inv
        # Motion servo; the error along the constraints is not fed back (P removes it).
        e = d.task_error(p_d, R_d)
        self.error = e
        a = accel[:m] + self.kd * (twist[:m] - d.task_twist()) + self.kp * e
        if self.ki.any():
            # Integrate the motion directions only (no windup against the constraint).
            e_int = self.e_int + (e - S @ e) * dt
            self.e_int = np.clip(e_int - S @ e_int, -self.motion_i_max, self.motion_i_max)
            a += self.ki * self.e_int
        # Keep the servo to the motion directions: an error along a constraint would reach
        # the motion axes through the coupling of Lambda in P Lambda a.
        a -= S @ a
        # Force servo, in the constrained directions only.
        F_f = self.force_command(dt, F_d[:m], wrench[:m], S)
        F_c = self.friction_wrench(dt, wrench[:m], S, twist[:m])
        # F = P Lambda a + (I - P) F_f - Lambda Jdot dq (+ F_c).
        if d.lambda_damped:
            # Lambda is filtered (near a singularity): P Lambda a != Lambda a.
            lam = d.Lambda
            P = projection_matrix(A, self._lambda_inv)
            F = P.dot(lam.dot(a) - F_f) + F_f - lam.dot(d.jdot_dq)
            return self.operational_torque(wrench=F if F_c is None else F + F_c)
        # With the exact Lambda, P Lambda a = Lambda a since A a = 0.
        F = constraint_wrench(A, self._lambda_inv, F_f)
        return self.operational_torque(a, F if F_c is None else F + F_c)

    def friction_wrench(self, dt, F_tip, S, V_d):
        """Friction compensation ``F_c`` (see the class docstring), shape (m,), or None.

        Parameters
        ----------
        dt : float
            Time since the last cycle, s (the filter's step).
        F_tip : ndarray, shape (m,)
            Measured wrench applied to the environment, world-aligned at the EE point.
        S : ndarray, shape (m, m)
            Orthogonal projector onto the force directions.
        V_d : ndarray, shape (m,)
            Reference twist, m/s and rad/s.
        """
        if self.friction_compensation <= 0.0:
            return None
        raw = np.zeros(self.m)
        if S.any():
            v = V_d - S.dot(V_d)
            speed = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
            if speed > 0.0:
                along = S.dot(F_tip)
                raw = F_tip - along
                f_n = math.sqrt(along[0] ** 2 + along[1] ** 2 + along[2] ** 2)
                f_t = min(math.sqrt(raw[0] ** 2 + raw[1] ** 2 + raw[2] ** 2),
                          self.friction_compensation * f_n)
                raw[:3] = (f_t / speed) * v[:3]
                raw *= min(1.0, speed / FRICTION_GATE_SPEED)
        tau = self.friction_time_constant
        if tau > 0.0:
            raw = self.F_c + (1.0 - math.exp(-dt / tau)) * (raw - self.F_c)
        self.F_c = raw
        return raw if raw.any() else None
