"""Joint-space torque control laws: PID, PD + gravity, feed-forward, computed torque.

Pure numpy (no rclpy, no MuJoCo). Each law is a ``ControlLaw`` returning joint efforts (N m),
shape ``(n,)``, from a ``RobotState`` and a ``JointReference``. The error is
``e = q_d - q`` (rad) and ``edot = dq_d - dq`` (rad/s); gains are the diagonals of the
diagonal gain matrices ``Kp, Ki, Kd`` of seed 000.

The model-based laws take a dynamics provider ``model`` (see ``DynamicsModel``) and use
whatever model they are given: a deliberately wrong model (e.g. a Pinocchio model built with
a ``model_error`` scale by ``robot_control_py.model``) is handled by that object, not here.
The measured wrench passed to ``update`` is not used by these laws.
"""

from typing import Protocol, runtime_checkable

import numpy as np

from .base import ControlLaw
from .pid import Pid, VelocityEstimator

#: Where the laws take the joint velocity from.
VELOCITY_SOURCES = ('measured', 'difference')


@runtime_checkable
class DynamicsModel(Protocol):
    """Dynamics provider used by the model-based laws (rigid-body model, joint space).

    The robot obeys ``M(q) ddq + nle(q, dq) + friction(dq) = tau`` (seed 000 / seed 002
    ``tau = M(theta) ddtheta + h(theta, dtheta)``, ``h = nle + friction``). All vectors have
    shape ``(n,)`` in the model's joint order, SI units. ``robot_control_py.model`` provides a
    Pinocchio-backed implementation with these method names; tests use small analytic ones.
    """

    def mass(self, q):
        """Joint-space inertia ``M(q)``, shape (n, n), kg m^2, symmetric positive definite."""

    def nle(self, q, dq):
        """Coriolis, centrifugal and gravity torques ``C(q, dq) dq + g(q)``, shape (n,), N m."""

    def gravity(self, q):
        """Gravity torques ``g(q)``, shape (n,), N m (the torque that holds the robot still)."""

    def friction(self, dq):
        """Viscous joint friction torque, e.g. ``B dq``, shape (n,), N m.

        Returned with the sign it has on the left-hand side of the dynamics, i.e. the torque the
        actuators must add to overcome friction (positive along ``dq`` for ``B > 0``).
        """


def _check_model(model):
    missing = [m for m in ('mass', 'nle', 'gravity', 'friction')
               if not callable(getattr(model, m, None))]
    if missing:
        raise TypeError(
            f'model must provide mass(q), nle(q, dq), gravity(q) and friction(dq) '
            f'(see DynamicsModel); {type(model).__name__} lacks {", ".join(missing)}')
    return model


class JointFeedbackLaw(ControlLaw):
    """Base of the feedback laws: time step, velocity source and the PID servo.

    Parameters
    ----------
    kp, ki, kd : float or array_like, shape (n,)
        Servo gains (units depend on the subclass).
    velocity : {'measured', 'difference'}
        Use ``state.dq`` (default) or differenced positions (seed 002, ch. 11.1).
    velocity_cutoff_hz : float, optional
        Low-pass cut-off of the differenced velocity, Hz (``velocity='difference'`` only).
    **pid_options
        Passed to ``Pid``: ``n``, ``u_min``, ``u_max``, ``i_min``, ``i_max``, ``antiwindup``,
        ``tracking_time_constant``, ``derivative_on``.

    Attributes
    ----------
    pid : Pid
        The servo (its ``i_term`` is the integrator state).
    velocity_estimator : VelocityEstimator
        Differenced-position estimator (seeded with ``state.q`` by ``reset``).
    """

    def __init__(self, kp, ki=0.0, kd=0.0, *, velocity='measured', velocity_cutoff_hz=None,
                 **pid_options):
        if velocity not in VELOCITY_SOURCES:
            raise ValueError(f'velocity must be one of {VELOCITY_SOURCES}, got {velocity!r}')
        self.pid = Pid(kp, ki, kd, **pid_options)
        self.velocity_source = velocity
        self.velocity_estimator = VelocityEstimator(cutoff_hz=velocity_cutoff_hz)
        self._t_prev = None

    def reset(self, state):
        """Zero the integrator and seed the velocity filter with ``state.q`` (bumpless start).

        Parameters
        ----------
        state : RobotState
            Measured state at the hand-over instant.
        """
        q = np.asarray(state.q, dtype=float)
        self.pid.reset(n=q.shape[0])
        self.velocity_estimator.reset(q)
        self._t_prev = float(state.t)

    def _step(self, t, state):
        """Advance the clock; return ``(dt, dq)`` for this cycle (auto-reset on first call)."""
        dt = self.advance(t, state)
        if self.velocity_source == 'measured':
            return dt, state.dq
        return dt, self.velocity_estimator.update(state.q, dt)


class JointPID(JointFeedbackLaw):
    """Pure joint PID: ``tau = Kp e + Ki int(e) dt + Kd edot``.

    Seed 002 (Modern Robotics ch. 11.4.1), PID control of a joint and its pseudocode; with a
    constant load such as gravity the integral removes the steady-state error if
    ``ki < (b + kd) kp / M`` per joint (third-order Routh-Hurwitz bound, see
    ``robot_control_py.design.pid_ki_upper_bound``).

    Parameters
    ----------
    kp : float or array_like, shape (n,)
        N m/rad.
    ki : float or array_like, shape (n,)
        N m/(rad s).
    kd : float or array_like, shape (n,)
        N m s/rad.
    **options
        See ``JointFeedbackLaw``; ``u_min``/``u_max`` are torque limits, N m.
    """

    def update(self, t, state, reference, wrench=None):
        """Return joint torques, shape (n,), N m."""
        dt, dq = self._step(t, state)
        e = reference.q - state.q
        return self.pid.compute(e, reference.dq - dq, dt, measured_dot=dq)


class PDGravity(JointFeedbackLaw):
    """PD with gravity compensation: ``tau = Kp e + Kd edot + g(q)``.

    Seed 001 (multivariable control), "PD control with gravity compensation",
    ``u = g(q) + Kp e - Kv dq``, Lyapunov-stable for set-points; seed 003, gravity
    compensation gives ``e_ss = 0``. With ``gravity_compensation=False`` it is plain PD and the
    robot settles where ``Kp e = g(q)``, i.e. ``e_ss = Kp^-1 g(q)`` (seed 003).

    Parameters
    ----------
    model : DynamicsModel
        Provides ``gravity(q)``.
    kp : float or array_like, shape (n,)
        N m/rad.
    kd : float or array_like, shape (n,)
        N m s/rad.
    gravity_compensation : bool
        Add ``g(q)`` evaluated at the measured ``q`` (default True).
    **options
        See ``JointFeedbackLaw``; ``u_min``/``u_max`` limit the total torque, N m.
        ``derivative_on='measurement'`` gives the seed's ``-Kv dq`` exactly.
    """

    def __init__(self, model, kp, kd, *, gravity_compensation=True, **options):
        super().__init__(kp, 0.0, kd, **options)
        self.model = _check_model(model)
        self.gravity_compensation = bool(gravity_compensation)

    def update(self, t, state, reference, wrench=None):
        """Return joint torques, shape (n,), N m."""
        dt, dq = self._step(t, state)
        e = reference.q - state.q
        ff = self.model.gravity(state.q) if self.gravity_compensation else None
        return self.pid.compute(e, reference.dq - dq, dt, feedforward=ff, measured_dot=dq)


class Feedforward(ControlLaw):
    """Open-loop inverse dynamics on the desired trajectory.

    ``tau = M(q_d) ddq_d + h(q_d, dq_d)``, ``h = nle + friction``. Seed 002 (Modern Robotics
    ch. 11.4.1.2), feedforward control; seed 003, feedforward (open loop) inverse dynamics.
    No feedback: modelling errors are never corrected.

    Parameters
    ----------
    model : DynamicsModel
        Provides ``mass``, ``nle`` and ``friction``.
    friction : bool
        Include ``model.friction(dq_d)`` (default True).
    """

    def __init__(self, model, *, friction=True):
        self.model = _check_model(model)
        self.friction = bool(friction)

    def reset(self, state):
        """Nothing to reset (no integrator, no filter)."""

    def update(self, t, state, reference, wrench=None):
        """Return joint torques, shape (n,), N m."""
        m = self.model
        tau = m.mass(reference.q) @ reference.ddq + m.nle(reference.q, reference.dq)
        if self.friction:
            tau = tau + m.friction(reference.dq)
        return tau


class ComputedTorque(JointFeedbackLaw):
    """Computed torque (feedback linearisation) with a PID servo.

    ``tau = M(q) (ddq_d + Kp e + Ki int(e) dt + Kd edot) + h(q, dq)``, ``h = nle + friction``,
    giving the decoupled error dynamics ``edd + Kd ed + Kp e + Ki int(e) = 0`` for a perfect
    model. Seed 000 (joint space control, complete expression and error dynamics); seed 002
    (Modern Robotics ch. 11.4.1.3 and 11.4.2), computed torque control. Choose
    ``kp = w^2, kd = 2 w`` for a critically damped error ``e0 (1 + w t) exp(-w t)``; with
    matrices, ``max eig(Ki) < min eig(Kd) * min eig(Kp)`` (seed 000).

    Parameters
    ----------
    model : DynamicsModel
        Provides ``mass``, ``nle`` and ``friction``.
    kp : float or array_like, shape (n,)
        1/s^2.
    kd : float or array_like, shape (n,)
        1/s.
    ki : float or array_like, shape (n,), keyword-only
        1/s^3 (default 0: PD servo, as often chosen in practice, seed 002).
    friction : bool
        Include ``model.friction(dq)`` in ``h`` (default True).
    **options
        See ``JointFeedbackLaw``. Here the servo output is the commanded acceleration
        ``ddq_d + PID``: ``u_min``/``u_max`` (rad/s^2) clamp it, and anti-windup and the
        integrator clamp (rad/s^2) act on it.
    """

    def __init__(self, model, kp, kd, *, ki=0.0, friction=True, **options):
        super().__init__(kp, ki, kd, **options)
        self.model = _check_model(model)
        self.friction = bool(friction)

    def update(self, t, state, reference, wrench=None):
        """Return joint torques, shape (n,), N m."""
        dt, dq = self._step(t, state)
        q = state.q
        a = self.pid.compute(reference.q - q, reference.dq - dq, dt,
                             feedforward=reference.ddq, measured_dot=dq)
        m = self.model
        tau = m.mass(q) @ a + m.nle(q, dq)
        if self.friction:
            tau = tau + m.friction(dq)
        return tau
