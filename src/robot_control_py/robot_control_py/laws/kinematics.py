"""Task-space helpers shared by the task-space, force and impedance laws (pure numpy).

* ``damped_inverse_psd`` / ``damped_pinv``: inverses that stay finite and bounded at
  singular configurations (filtered damped least squares, documented below).
* ``TaskDynamics``: one Pinocchio pass per control cycle that caches ``M``, ``M^-1``,
  ``h``, the end-effector pose, ``J``, ``Jdot dq`` and the operational-space quantities.
Task errors on SO(3) and SE(3) are in ``robot_control_py.spatial``, input checks in
``laws.checks``.

Conventions (see ``laws.base``): spatial vectors are ``[linear; angular]``, world-aligned at
the end-effector point (Pinocchio LOCAL_WORLD_ALIGNED); wrenches are the wrench the end
effector applies to the environment (Modern Robotics' ``F_tip``).
"""

import math

import eigenpy
import numpy as np
import pinocchio as pin

from ..spatial import pose_error, transform_wrench

#: Task kinds: 'position' (m = 3, [x y z]) or 'pose' (m = 6, [x y z rx ry rz]).
TASKS = ('position', 'pose')
TASK_DIM = {'position': 3, 'pose': 6}

#: Default eigenvalue threshold of ``J M^-1 J^T`` (1/kg, or 1/(kg m^2) for rotations):
#: effective task masses above 1/eps = 100 kg are damped.
LAMBDA_EPS = 1e-2
#: Default eigenvalue threshold of ``J J^T`` (m^2 or 1): singular values of J below 0.05 are
#: damped (joint speeds per unit task speed are bounded by 1/sqrt(eps) = 20). The panda's
#: smallest singular value at home is 0.22, the UR5's 0.22.
PINV_EPS = 2.5e-3


# ---------------------------------------------------------------- damped inverses

def filtered_inverse_eigenvalues(sigma, eps):
    """Inverse eigenvalues with damping below ``eps``.

    ``1/s`` for ``s >= eps`` and ``s / eps^2`` below: the damped-least-squares value
    ``s / (s^2 + lambda^2)`` with the adaptive damping ``lambda^2 = eps^2 - s^2``. The map is
    continuous at ``s = eps``, never exceeds ``1/eps`` and tends to 0 at an exact singularity
    (no effort is spent in a direction the robot cannot move in).

    Parameters
    ----------
    sigma : ndarray, shape (k,)
        Eigenvalues (>= 0; tiny negative round-off is treated as 0).
    eps : float
        Threshold (> 0), in the units of ``sigma``.

    Returns
    -------
    ndarray, shape (k,)
    """
    s = np.maximum(np.asarray(sigma, dtype=float), 0.0)
    return np.where(s >= eps, 1.0 / np.maximum(s, eps), s / (eps * eps))


def psd_factor(A, eps):
    """Cholesky factor of ``A`` if every eigenvalue of ``A`` exceeds ``eps``, else None.

    ``A - eps I`` has a Cholesky factorisation exactly when the smallest eigenvalue of the
    symmetric ``A`` is above ``eps``; then ``A`` itself is factorised (Eigen's LLT through
    eigenpy, which ships with Pinocchio: one call each, cheaper than ``numpy.linalg`` on
    these small matrices).

    Parameters
    ----------
    A : ndarray, shape (k, k)
        Symmetric (only its lower triangle is read).
    eps : float
        Eigenvalue threshold (> 0), units of ``A``.

    Returns
    -------
    eigenpy.LLT or None
        ``.solve(b)`` gives ``A^-1 b``.
    """
    if eigenpy.LLT(A - _eye(A.shape[0], eps)).info() != _LLT_OK:
        return None
    # A - eps I > 0 with eps > 0, so A > 0 and this factorisation succeeds.
    return eigenpy.LLT(A)


def filtered_inverse_psd(A, eps):
    """``V diag(filtered_inverse_eigenvalues(s, eps)) V^T`` for ``A = V diag(s) V^T``.

    Equal to ``A^-1`` in every direction with ``s >= eps`` and bounded by ``1/eps``
    (2-norm); ``A`` is symmetrised first.
    """
    s, V = np.linalg.eigh(0.5 * (A + A.T))
    return (V * filtered_inverse_eigenvalues(s, eps)) @ V.T


def damped_inverse_psd(A, eps, out=None):
    """Inverse of a symmetric positive semi-definite matrix, damped near singularity.

    Where every eigenvalue of ``A`` is above ``eps`` (``psd_factor``), the exact inverse
    from the Cholesky factor; otherwise ``filtered_inverse_psd``, which equals the exact
    inverse in every direction with eigenvalue ``>= eps`` and is bounded by ``1/eps``
    (2-norm). The two agree at the threshold, so the result is continuous in ``A``. Used
    for the operational-space inertia ``Lambda = (J M^-1 J^T)^-1`` (seed 001 / seed 003)
    and for ``(J J^T)^-1`` in the pseudo-inverse (seed 000).

    Parameters
    ----------
    A : ndarray, shape (k, k)
        Symmetric positive semi-definite.
    eps : float
        Eigenvalue threshold (> 0), units of ``A``.
    out : ndarray, shape (k, k), optional
        Where to write the result.

    Returns
    -------
    inverse : ndarray, shape (k, k)
        Symmetric.
    damped : bool
        True when the damped (eigen) branch was taken.
    """
    llt = psd_factor(A, eps)
    damped = llt is None
    inv = filtered_inverse_psd(A, eps) if damped else llt.solve(_eye(A.shape[0]))
    if out is None:
        return inv, damped
    out[...] = inv
    return out, damped


_LLT_OK = eigenpy.ComputationInfo.Success
_EYES = {}


def _eye(k, scale=1.0):
    """``scale * I``, shape (k, k), read-only and cached."""
    eye = _EYES.get((k, scale))
    if eye is None:
        if len(_EYES) > 64:
            _EYES.clear()
        eye = _EYES[k, scale] = scale * np.eye(k)
        eye.flags.writeable = False
    return eye


def damped_pinv(J, eps=PINV_EPS):
    """Right pseudo-inverse ``J^+ = J^T (J J^T)^-1`` with damping near singularity.

    Seed 000 (task-space control, ``J^+ = J^T (J J^T)^-1`` for full row rank); near a
    singularity ``(J J^T)^-1`` is replaced by ``damped_inverse_psd(J J^T, eps)``, so the
    singular values of ``J^+`` are ``1/s`` for ``s^2 >= eps`` and ``s/eps`` below (bounded
    by ``1/sqrt(eps)``).

    Parameters
    ----------
    J : ndarray, shape (m, n)
    eps : float
        Threshold on the eigenvalues of ``J J^T`` (units of ``J`` squared).

    Returns
    -------
    ndarray, shape (n, m)
    """
    inv, _ = damped_inverse_psd(J @ J.T, eps)
    return J.T @ inv


# ---------------------------------------------------------------- dynamics cache

class TaskDynamics:
    """Per-cycle cache of the joint- and task-space dynamics of one robot.

    ``update(q, dq)`` runs CRBA (``M``, and the joint Jacobians with the WORLD convention)
    and forward kinematics with ``ddq = 0``, and reads the end-effector frame quantities.
    The rest is computed on first use and kept until the next ``update``: ``h`` and ``g``
    (RNEA), ``M^-1 J^T`` and ``Lambda`` (one Cholesky factorisation of ``M`` and one of
    ``J M^-1 J^T``). A law thus evaluates the model once per control period, and only the
    parts it uses.

    The robot obeys (Modern Robotics 8.1 / seed 000, with ``F_tip`` the wrench applied to the
    environment) ``M(q) ddq + h(q, dq) + b dq + J^T F_tip = tau``, and in task space
    ``xdd = J ddq + Jdot dq``.

    Parameters
    ----------
    robot : robot_control_py.model.Robot
        From ``load_robot`` (a ``mass_scale`` model gives a deliberately wrong controller
        model).
    task : {'position', 'pose'}
        Rows of the end-effector Jacobian used as the task: 3 (linear) or 6 ([linear;
        angular]).
    lambda_eps : float
        Eigenvalue threshold of ``Lambda^-1`` (see ``damped_inverse_psd``).

    Attributes (valid after ``update``)
    -----------------------------------
    q, dq : ndarray, shape (n,)
        The arrays passed to ``update`` (not copied), rad and rad/s.
    M, Minv : ndarray, shape (n, n)
        Joint-space inertia and its inverse, kg m^2.
    h : ndarray, shape (n,)
        ``C(q, dq) dq + g(q)``, N m.
    g : ndarray, shape (n,)
        Gravity torques ``g(q)``, N m.
    friction : ndarray, shape (n,)
        ``b dq`` (URDF viscous damping), N m.
    p : ndarray, shape (3,)
        End-effector position, m (world).
    R : ndarray, shape (3, 3)
        End-effector orientation (world from EE).
    J6 : ndarray, shape (6, n)
        Full EE Jacobian, LOCAL_WORLD_ALIGNED ``[linear; angular]``.
    J : ndarray, shape (m, n)
        Task rows of ``J6``.
    jdot_dq : ndarray, shape (m,)
        ``Jdot dq`` (classical acceleration with ``ddq = 0``), m/s^2 and rad/s^2.
    twist : ndarray, shape (6,)
        ``J6 dq``, m/s and rad/s.
    """

    def __init__(self, robot, task='pose', lambda_eps=LAMBDA_EPS):
        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got '{task}'")
        if not (math.isfinite(lambda_eps) and lambda_eps > 0.0):
            raise ValueError(f'lambda_eps must be positive, got {lambda_eps}')
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.n = robot.n
        self.task = task
        self.m = TASK_DIM[task]
        self.ee = robot.ee_frame_id
        self.flange = robot.flange_frame_id
        self.lambda_eps = float(lambda_eps)
        self.damping = np.asarray(robot.damping, dtype=float).copy()
        n, m = self.n, self.m
        data = self.data
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        # Views of Pinocchio's workspace: refreshed in place by every update.
        self.M = data.M
        oMf = data.oMf[self.ee]
        self.p = oMf.translation
        self.R = oMf.rotation
        self._zero = np.zeros(n)
        self.J6 = np.zeros((6, n))
        self.J = self.J6[:m]
        self.jdot_dq = np.zeros(m)
        self.twist = np.zeros(6)
        self._fresh = False
        self._clear()
        self._damped = False

    def _clear(self):
        self._h = self._g = self._friction = None
        self._M_llt = self._minv = self._minv_jt = self._lam_inv = None
        self._lam_llt = self._lam = self._jbar = None

    def update(self, q, dq):
        """Evaluate the model at ``(q, dq)`` (one Pinocchio pass; call once per cycle).

        ``M``, ``h``, ``g``, ``p`` and ``R`` are views of the Pinocchio workspace and change
        with the next ``update``; ``h``, ``g``, ``M^-1``, ``Lambda`` and ``Jbar`` are
        computed on first use.

        Parameters
        ----------
        q, dq : ndarray, shape (n,)
            Joint positions (rad) and velocities (rad/s).

        Returns
        -------
        TaskDynamics
            ``self``.
        """
        model, data = self.model, self.data
        self.q = q = np.asarray(q, dtype=float)
        self.dq = dq = np.asarray(dq, dtype=float)
        pin.crba(model, data, q, pin.Convention.WORLD)      # M and the joint Jacobians
        pin.forwardKinematics(model, data, q, dq, self._zero)   # v, a (ddq = 0)
        pin.updateFramePlacement(model, data, self.ee)
        J6 = self.J6 = pin.getFrameJacobian(model, data, self.ee, pin.LOCAL_WORLD_ALIGNED)
        acc = pin.getFrameClassicalAcceleration(model, data, self.ee,
                                                pin.LOCAL_WORLD_ALIGNED).vector
        if self.m == 6:
            self.J, self.jdot_dq = J6, acc
        else:
            self.J, self.jdot_dq = J6[:self.m], acc[:self.m]
        # ndarray.dot: cheaper than @ on arrays this small.
        self.twist = J6.dot(dq)
        self._clear()
        self._fresh = True
        return self

    def _need(self):
        if not self._fresh:
            raise RuntimeError('TaskDynamics.update(q, dq) must be called first')

    @property
    def h(self):
        """``C(q, dq) dq + g(q)``, shape (n,), N m (computed on first use)."""
        if self._h is None:
            self._need()
            self._h = pin.nonLinearEffects(self.model, self.data, self.q, self.dq)
        return self._h

    @property
    def friction(self):
        """Viscous joint friction ``b dq``, shape (n,), N m (computed on first use)."""
        if self._friction is None:
            self._need()
            self._friction = self.damping * self.dq
        return self._friction

    @property
    def g(self):
        """Gravity torques ``g(q)``, shape (n,), N m (computed on first use)."""
        if self._g is None:
            self._need()
            self._g = pin.computeGeneralizedGravity(self.model, self.data, self.q)
        return self._g

    @property
    def MinvJt(self):
        """``M^-1 J^T``, shape (n, m), from one Cholesky factorisation of ``M``."""
        if self._minv_jt is None:
            self._need()
            self._M_llt = eigenpy.LLT(self.M)
            self._minv_jt = self._M_llt.solve(self.J.T)
        return self._minv_jt

    @property
    def Minv(self):
        """Inverse joint-space inertia ``M^-1``, shape (n, n) (Cholesky factor of ``M``)."""
        if self._minv is None:
            self.MinvJt
            self._minv = self._M_llt.solve(_eye(self.n))
        return self._minv

    @property
    def JMinv(self):
        """``J M^-1``, shape (m, n)."""
        return self.MinvJt.T

    @property
    def lambda_inv(self):
        """``Lambda^-1 = J M^-1 J^T``, shape (m, m) (seed 001/003 operational space)."""
        if self._lam_inv is None:
            self._lam_inv = self.J.dot(self.MinvJt)
        return self._lam_inv

    def _factor_lambda(self):
        li = self.lambda_inv
        self._lam_llt = psd_factor(li, self.lambda_eps)
        self._damped = self._lam_llt is None
        if self._damped:
            self._lam = filtered_inverse_psd(li, self.lambda_eps)

    @property
    def lambda_damped(self):
        """Whether ``Lambda`` is the filtered inverse this cycle (see ``Lambda``)."""
        if self._lam_llt is None and self._lam is None:
            self._factor_lambda()
        return self._damped

    @property
    def Lambda(self):
        """Operational-space inertia ``Lambda = (J M^-1 J^T)^-1``, shape (m, m), damped.

        Exact where every eigenvalue of ``J M^-1 J^T`` is above ``lambda_eps``; otherwise
        the filtered inverse of ``damped_inverse_psd`` (``lambda_damped`` is then True),
        bounded by ``1/lambda_eps`` kg.
        """
        if self._lam is None:
            if self._lam_llt is None:
                self._factor_lambda()
            if self._lam is None:
                self._lam = self._lam_llt.solve(_eye(self.m))
        return self._lam

    def lambda_solve(self, x):
        """``Lambda x`` for ``x`` of shape (m,) or (m, k), without forming ``Lambda``.

        Solves with the Cholesky factor of ``J M^-1 J^T`` when it is well conditioned (see
        ``Lambda`` for the damped case).
        """
        if self._lam_llt is None and self._lam is None:
            self._factor_lambda()
        if self._lam_llt is not None:
            return self._lam_llt.solve(x)
        return self._lam.dot(x)

    @property
    def Jbar(self):
        """Dynamically consistent generalised inverse ``Jbar = M^-1 J^T Lambda``, shape (n, m)."""
        if self._jbar is None:
            self._jbar = self.MinvJt.dot(self.Lambda)
        return self._jbar

    def inverse_dynamics(self, ddq, tau_extra=None, velocity=True):
        """``M(q) ddq + h(q, dq) (+ tau_extra)`` by RNEA, shape (n,), N m (a new array).

        ``velocity=False`` evaluates it at rest, ``M(q) ddq + g(q)``. Overwrites Pinocchio's
        velocity and acceleration workspace; the quantities cached by ``update``
        (``jdot_dq`` included) are unaffected.
        """
        self._need()
        tau = pin.rnea(self.model, self.data, self.q, self.dq if velocity else self._zero, ddq)
        return tau.copy() if tau_extra is None else tau + tau_extra

    def null_torque(self, tau0, projection='dynamic'):
        """Project a joint torque into the null space of the task.

        ``N^T tau0 = (I - J^T Jbar^T) tau0`` (seed 003, operational-space control), which
        produces no task acceleration (``J M^-1 N^T = 0``) when ``Lambda`` is exact.
        ``projection='kinematic'`` uses ``I - J^T (J^+)^T`` instead (not dynamically
        consistent: it leaks into the task; kept for comparison).

        Parameters
        ----------
        tau0 : ndarray, shape (n,)
            N m.
        projection : {'dynamic', 'kinematic'}

        Returns
        -------
        ndarray, shape (n,)
        """
        if projection == 'dynamic':
            return tau0 - self.J.T.dot(self.Jbar.T.dot(tau0))
        if projection == 'kinematic':
            Jp = damped_pinv(self.J)
            return tau0 - self.J.T @ (Jp.T @ tau0)
        raise ValueError(f"projection must be 'dynamic' or 'kinematic', got '{projection}'")

    def wrench_world(self, sensor_wrench):
        """A sensor-frame wrench in world axes about the EE point, shape (6,), N and N m.

        ``f_w = R_s f_s``, ``m_ee = R_s m_s + (p_s - p_ee) x f_w`` with the sensor (flange)
        pose of this cycle's ``update`` (seed 002, 11.5; the frame of ``J``).

        Parameters
        ----------
        sensor_wrench : ndarray, shape (6,)
            ``[f; m]`` in the sensor frame, moment about the sensor origin.
        """
        self._need()
        pin.updateFramePlacement(self.model, self.data, self.flange)
        s = self.data.oMf[self.flange]
        return transform_wrench(sensor_wrench, s.rotation, s.translation, self.p)

    def task_error(self, p_d, R_d):
        """Task error ``x_d - x`` of shape (m,): position, or position and SO(3) error."""
        if self.m == 3:
            return p_d - self.p
        return pose_error(p_d, R_d, self.p, self.R)

    def task_twist(self):
        """Task velocity ``J dq``, shape (m,)."""
        return self.twist[:self.m]
