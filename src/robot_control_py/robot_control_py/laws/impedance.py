"""Impedance control laws: Cartesian (with and without inertia shaping) and joint (pure numpy).

Sign convention (``laws.base``): the measured wrench ``F_tip`` is the wrench the end effector
applies to the environment; an environment pushing on the robot with ``F_ext`` gives
``F_tip = -F_ext``. The error is ``e = x_d - x`` (``[p_d - p; log(R_d R^T)]``, world frame).
Every law makes the end effector behave, in steady state, like a spring ``K e = F_tip``, i.e.
a push ``F_ext`` deflects it by ``x - x_d = K^-1 F_ext``.

* ``CartesianImpedance`` (seed 003, impedance control with a force sensor at the EE):
  target ``M_d e'' + D e' + K e = F_tip``, realised by
  ``a = xdd_d + M_d^-1 (D e' + K e - F_tip)`` and
  ``tau = J^T (Lambda (a - Jdot dq) + F_tip) + h + b dq + N^T M a_0``.
  (Seed 003 writes the target with ``F_ext`` = force applied *by* the robot, our ``F_tip``;
  its expression for ``y`` carries ``+ M_d^-1 F_ext``, which does not give its own target
  equation; the sign here is derived from the target.)
* ``CartesianSpringDamper``, the common variant without inertia shaping and without force
  feedback: ``tau = J^T (K e + D e') + h + b dq + N^T M a_0``.
* ``JointImpedance``: ``tau = K (q_d - q) + D (dq_d - dq) + h + b dq``; steady state
  ``K (q - q_d) = J^T F_ext``.

Damping: explicit per-axis ``damping`` arrays, or from ``damping_ratio`` zeta per axis:
``D_i = 2 zeta sqrt(K_i M_d,i)`` (inertia shaping, exact for the diagonal target inertia),
``D_i = 2 zeta sqrt(K_i Lambda_ii(q))`` (spring-damper; the common diagonal approximation of
``2 zeta sqrt(K Lambda)``, recomputed every cycle) and ``D_i = 2 zeta sqrt(K_i M_ii(q))``
(joint).
"""

import numpy as np

from .base import JointReference
from .checks import check_wrench, gain_vector, require_finite, shaped
from .task_space import TaskLaw


class _CartesianBase(TaskLaw):
    def __init__(self, robot, stiffness, damping=None, *, damping_ratio=1.0, task='pose',
                 **options):
        super().__init__(robot, task, **options)
        self.stiffness = gain_vector(stiffness, self.m, 'stiffness')
        self.damping_ratio = gain_vector(damping_ratio, self.m, 'damping_ratio')
        self.damping = None if damping is None else gain_vector(damping, self.m, 'damping')

    def _errors(self, ref):
        p_d, R_d, twist, _, _, _ = ref
        d = self.dyn
        e = d.task_error(p_d, R_d)
        self.error = e
        return e, twist[:self.m] - d.task_twist()


class CartesianImpedance(_CartesianBase):
    """Cartesian impedance with inertia shaping using the measured wrench (seed 003).

    Target impedance ``M_d e'' + D e' + K e = F_tip`` (``e = x_d - x``, per axis, diagonal
    ``M_d, D, K``); control ``a = xdd_d + M_d^-1 (D e' + K e - F_tip)``,
    ``tau = J^T (Lambda (a - Jdot dq) + F_tip) + h + b dq + N^T M a_0``. With an exact model
    ``xdd = a`` (the ``J^T F_tip`` term cancels the contact wrench in the dynamics
    ``M ddq + h + b dq + J^T F_tip = tau``). Choosing ``M_d = Lambda`` would cancel the force
    feedback; a smaller ``M_d`` makes the end effector feel lighter.

    Parameters
    ----------
    robot : Robot or TaskDynamics
    stiffness : float or array_like, shape (m,)
        ``K``, N/m (and N m/rad for 'pose').
    damping : float or array_like, shape (m,), optional
        ``D``, N s/m (N m s/rad); default ``2 zeta sqrt(K M_d)``.
    inertia : float or array_like, shape (m,), optional
        ``M_d``, kg (kg m^2); default: the apparent mass along each axis at ``reset``,
        ``1 / (J M^-1 J^T)_ii`` (at most ``1 / lambda_eps``), frozen. It stays finite at a
        singularity, where ``diag(Lambda)`` does not.
    damping_ratio : float or array_like, shape (m,)
        zeta of the default damping.
    task : {'position', 'pose'}
    **options
        See ``TaskLaw`` (posture, ``friction``, ``lambda_eps``).

    Notes
    -----
    ``update`` needs the measured wrench (raises ValueError without it).
    """

    uses_wrench = True

    def __init__(self, robot, stiffness, damping=None, *, inertia=None, **options):
        super().__init__(robot, stiffness, damping, **options)
        self._inertia_given = inertia is not None
        self.inertia = (gain_vector(inertia, self.m, 'inertia', allow_zero=False)
                        if inertia is not None else None)

    def reset(self, state):
        """See ``TaskLaw.reset``; also freezes the default ``M_d`` at ``state.q``."""
        super().reset(state)
        if not self._inertia_given:
            d = self.dyn.update(np.asarray(state.q, dtype=float), np.zeros(self.n))
            # Apparent mass along each axis, 1 / (J M^-1 J^T)_ii: finite at singularities.
            self.inertia = 1.0 / np.maximum(np.diag(d.lambda_inv), d.lambda_eps)

    def _check_wrench(self, wrench):
        return check_wrench(wrench, required=True)

    def damping_matrix(self):
        """Per-axis damping ``D``, shape (m,): explicit, or ``2 zeta sqrt(K M_d)``."""
        if self.damping is not None:
            return self.damping
        return 2.0 * self.damping_ratio * np.sqrt(self.stiffness * self.inertia)

    def _compute(self, dt, ref, wrench):
        F_tip = wrench[:self.m]
        e, ed = self._errors(ref)
        a = ref.accel[:self.m] + (self.damping_matrix() * ed + self.stiffness * e - F_tip) \
            / self.inertia
        return self.operational_torque(a, F_tip)


class CartesianSpringDamper(_CartesianBase):
    """Cartesian impedance without inertia shaping (a spring and a damper at the EE).

    ``tau = J^T (K e + D e') + h + b dq + N^T M a_0``.

    The common variant (e.g. franka_ros' Cartesian impedance example): a spring and a damper
    at the end effector, the robot's own task inertia ``Lambda(q)``, no force sensor. In
    steady state ``J^T (K e - F_tip) = 0``, i.e. ``K e = F_tip`` for a full-rank J, whatever
    the null-space posture does. ``feedforward=True`` adds ``J^T Lambda (xdd_d - Jdot dq)`` for
    tracking a moving reference.

    Parameters
    ----------
    robot : Robot or TaskDynamics
    stiffness : float or array_like, shape (m,)
        ``K``, N/m (N m/rad).
    damping : float or array_like, shape (m,), optional
        ``D``, N s/m (N m s/rad); default ``2 zeta sqrt(K_i Lambda_ii(q))`` each cycle.
    damping_ratio : float or array_like, shape (m,)
    feedforward : bool
        Add the task inertia feedforward (default False).
    task : {'position', 'pose'}
    **options
        See ``TaskLaw``.
    """

    def __init__(self, robot, stiffness, damping=None, *, feedforward=False, **options):
        super().__init__(robot, stiffness, damping, **options)
        self.feedforward = bool(feedforward)

    def damping_matrix(self):
        """Per-axis damping ``D``, shape (m,): explicit, or ``2 zeta sqrt(K_i Lambda_ii)``."""
        if self.damping is not None:
            return self.damping
        lam = np.maximum(np.diag(self.dyn.Lambda), 0.0)
        return 2.0 * self.damping_ratio * np.sqrt(self.stiffness * lam)

    def _compute(self, dt, ref, wrench):
        e, ed = self._errors(ref)
        F = self.stiffness * e + self.damping_matrix() * ed
        return self.operational_torque(ref.accel[:self.m] if self.feedforward else None, F)


class JointImpedance(TaskLaw):
    """Joint impedance: ``tau = K (q_d - q) + D (dq_d - dq) + h + b dq (+ M ddq_d)``.

    A spring-damper per joint around a ``JointReference`` with exact compensation of gravity,
    Coriolis and friction (seed 003, PD with gravity compensation, extended by the Coriolis
    term). Under an external EE wrench ``F_ext`` (``= -F_tip``) it settles at
    ``K (q - q_d) = J(q)^T F_ext``.

    Parameters
    ----------
    robot : Robot or TaskDynamics
    stiffness : float or array_like, shape (n,)
        N m/rad.
    damping : float or array_like, shape (n,), optional
        N m s/rad; default ``2 zeta sqrt(K_i M_ii(q))`` each cycle.
    damping_ratio : float or array_like, shape (n,)
    feedforward : bool
        Add ``M ddq_d`` (default False).
    **options
        See ``TaskLaw`` (``friction``).
    """

    reference_kind = 'joint'

    def __init__(self, robot, stiffness, damping=None, *, damping_ratio=1.0,
                 feedforward=False, **options):
        super().__init__(robot, **options)
        n = self.n
        self.stiffness = gain_vector(stiffness, n, 'stiffness')
        self.damping_ratio = gain_vector(damping_ratio, n, 'damping_ratio')
        self.damping = None if damping is None else gain_vector(damping, n, 'damping')
        self.feedforward = bool(feedforward)
        self.error = np.zeros(n)

    def _check_reference(self, reference, state):
        if not isinstance(reference, JointReference):
            raise ValueError('JointImpedance needs a JointReference')
        shape = (self.n,)
        ref = JointReference(shaped(reference.q, shape, 'reference.q'),
                             shaped(reference.dq, shape, 'reference.dq'),
                             shaped(reference.ddq, shape, 'reference.ddq'))
        require_finite((*state, ref.q, ref.dq, ref.ddq),
                       ('state.q', 'state.dq', 'reference.q', 'reference.dq', 'reference.ddq'))
        return ref

    def damping_matrix(self):
        """Per-joint damping, shape (n,): explicit, or ``2 zeta sqrt(K_i M_ii)``."""
        if self.damping is not None:
            return self.damping
        return 2.0 * self.damping_ratio * np.sqrt(self.stiffness * np.diag(self.dyn.M))

    def _compute(self, dt, ref, wrench):
        d = self.dyn
        e = ref.q - d.q
        self.error = e
        tau = self.stiffness * e + self.damping_matrix() * (ref.dq - d.dq) + self.bias()
        if self.feedforward:
            tau = tau + d.M @ ref.ddq
        return tau
