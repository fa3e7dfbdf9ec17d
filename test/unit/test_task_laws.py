"""Pure tests of the task-space, force, hybrid and impedance laws (numpy + Pinocchio, no sim).

The closed-loop behaviour is checked in MuJoCo (test/sim); here each law's algebra is checked
against the theory it cites: SO(3) error properties, the damped inverses, the hybrid
projection of Modern Robotics 11.6, and, through Pinocchio's forward dynamics of the same
(exact) model, the task acceleration that each law produces.
"""

import numpy as np
import pinocchio as pin
import pytest

from robot_control_py.laws.base import JointReference, RobotState, TaskReference
from robot_control_py.laws.force import (constraint_from_axes, constraint_from_normal,
                                         ForceControl, HybridMotionForce, projection_matrix)
from robot_control_py.laws.impedance import (CartesianImpedance, CartesianSpringDamper,
                                             JointImpedance)
from robot_control_py.laws.kinematics import (damped_inverse_psd, damped_pinv,
                                              filtered_inverse_eigenvalues, psd_factor,
                                              TaskDynamics)
from robot_control_py.spatial import pose_error, so3_error
from robot_control_py.laws.task_space import (OperationalSpace, pd_gains,
                                              TaskSpaceInverseDynamics)
from robot_control_py.model import Dynamics, load_robot


@pytest.fixture(scope='module')
def panda():
    return load_robot('panda')


@pytest.fixture(scope='module')
def ur5():
    return load_robot('ur5')


def _random_rotation(rng, max_angle=np.pi):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return pin.exp3(axis * rng.uniform(0.0, max_angle))


def _random_state(robot, rng, speed=0.5):
    """A random state near home, away from singularities (sigma_min(J) > half home's)."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    dyn = Dynamics(robot)
    sigma_min = 0.5 * np.linalg.svd(dyn.jacobian(robot.home), compute_uv=False)[-1]
    for _ in range(1000):
        q = robot.home + 0.3 * rng.uniform(lo - robot.home, hi - robot.home)
        if np.linalg.svd(dyn.jacobian(q), compute_uv=False)[-1] > sigma_min:
            return RobotState(0.0, q, rng.uniform(-speed, speed, robot.n))
    raise AssertionError('no regular configuration found')


def _task_acceleration(robot, q, dq, tau, wrench=None):
    """EE acceleration [a; alpha] (classical, world-aligned) from the exact forward dynamics.

    ``M ddq + h + b dq + J^T F_tip = tau`` (F_tip: wrench applied to the environment).
    """
    dyn = Dynamics(robot)
    J = dyn.jacobian(q)
    if wrench is not None:
        tau = tau - J.T @ wrench
    ddq = dyn.forward_dynamics(q, dq, tau)
    return J @ ddq + dyn.jdot_dq(q, dq), ddq


def _offset_reference(dyn_model, q, rng, dp=0.03, angle=0.1, **kw):
    pose = dyn_model.ee_pose(q)
    return TaskReference(position=pose.translation + rng.uniform(-dp, dp, 3),
                         rotation=_random_rotation(rng, angle) @ pose.rotation,
                         twist=rng.uniform(-0.1, 0.1, 6), accel=rng.uniform(-0.5, 0.5, 6),
                         **kw)


# ---------------------------------------------------------------- SO(3) / SE(3) errors

def test_so3_error_is_the_world_rotation_vector_from_current_to_desired():
    rng = np.random.default_rng(1)
    for _ in range(50):
        R = _random_rotation(rng)
        w = rng.normal(size=3)
        w *= rng.uniform(0.0, 3.0) / np.linalg.norm(w)
        R_d = pin.exp3(w) @ R                       # desired = world rotation w applied to R
        e = so3_error(R_d, R)
        np.testing.assert_allclose(e, w, atol=1e-9)
        np.testing.assert_allclose(pin.exp3(e) @ R, R_d, atol=1e-12)
        # Antisymmetric, and its norm is the geodesic angle between the two.
        np.testing.assert_allclose(so3_error(R, R_d), -e, atol=1e-9)
        cos = np.clip((np.trace(R_d @ R.T) - 1.0) / 2.0, -1.0, 1.0)
        assert np.linalg.norm(e) == pytest.approx(np.arccos(cos), abs=1e-9)


def test_so3_error_takes_the_short_way_round_unlike_euler_angle_differences():
    # Yaw 170 deg -> -170 deg: Euler differences say -340 deg; the error on SO(3) is +20 deg.
    R = pin.exp3(np.array([0.0, 0.0, np.radians(170.0)]))
    R_d = pin.exp3(np.array([0.0, 0.0, np.radians(-170.0)]))
    np.testing.assert_allclose(so3_error(R_d, R), [0.0, 0.0, np.radians(20.0)], atol=1e-12)
    assert np.abs(so3_error(R, R)).max() < 1e-15


def test_pose_error_stacks_position_and_rotation_error():
    rng = np.random.default_rng(2)
    R, R_d = _random_rotation(rng), _random_rotation(rng)
    p, p_d = rng.normal(size=3), rng.normal(size=3)
    e = pose_error(p_d, R_d, p, R)
    np.testing.assert_allclose(e[:3], p_d - p)
    np.testing.assert_allclose(e[3:], so3_error(R_d, R))


# ---------------------------------------------------------------- damped inverses

def test_damped_inverse_is_exact_when_well_conditioned():
    rng = np.random.default_rng(3)
    B = rng.normal(size=(6, 6))
    A = B @ B.T + np.eye(6)
    inv, damped = damped_inverse_psd(A, 1e-2)
    assert not damped
    np.testing.assert_allclose(inv @ A, np.eye(6), atol=1e-10)


def test_damped_inverse_is_bounded_at_a_singular_matrix_and_exact_elsewhere():
    rng = np.random.default_rng(4)
    V = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    eps = 1e-2
    s = np.array([0.0, 1e-9, 3e-3, 0.5, 2.0, 40.0])      # rank-deficient, two small ones
    A = (V * s) @ V.T
    inv, damped = damped_inverse_psd(A, eps)
    assert damped and np.all(np.isfinite(inv))
    assert np.linalg.norm(inv, 2) <= 1.0 / eps * (1 + 1e-9)
    # Directions with s >= eps are inverted exactly; the filtered ones get s / eps^2.
    for i in range(6):
        expected = 1.0 / s[i] if s[i] >= eps else s[i] / eps ** 2
        assert V[:, i] @ inv @ V[:, i] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(inv, inv.T, atol=1e-12)


def test_damped_branch_is_taken_exactly_below_the_eigenvalue_threshold():
    rng = np.random.default_rng(41)
    V = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    eps = 1e-2
    for factor, damped in ((1 + 1e-6, False), (1 - 1e-6, True)):
        s = np.array([eps * factor, 0.1, 0.5, 1.0, 2.0, 40.0])
        A = (V * s) @ V.T
        inv, was_damped = damped_inverse_psd(A, eps)
        assert was_damped == damped
        expected = (V * np.where(s >= eps, 1.0 / s, s / eps ** 2)) @ V.T
        np.testing.assert_allclose(inv, expected, rtol=1e-6, atol=1e-9)
    # The exact branch is the inverse, the damped one stays continuous at the threshold.
    assert psd_factor(np.diag([2.0, 3.0]), 1.0) is not None
    assert psd_factor(np.diag([2.0, 1.0]), 1.0) is None
    assert psd_factor(np.diag([2.0, -1.0]), 1.0) is None


def test_filtered_inverse_is_continuous_at_the_threshold_and_peaks_at_one_over_eps():
    eps = 0.1
    below, above = filtered_inverse_eigenvalues([eps * (1 - 1e-9), eps * (1 + 1e-9)], eps)
    assert below == pytest.approx(above, rel=1e-8) == pytest.approx(1.0 / eps)
    s = np.linspace(0.0, 1.0, 1001)
    f = filtered_inverse_eigenvalues(s, eps)
    assert f.max() == pytest.approx(1.0 / eps) and f[0] == 0.0
    # Damped-least-squares form s / (s^2 + lambda^2) with lambda^2 = eps^2 - s^2 below eps.
    low = s < eps
    np.testing.assert_allclose(f[low], s[low] / (s[low] ** 2 + (eps ** 2 - s[low] ** 2)))


def test_damped_pinv_is_a_right_inverse_away_from_and_bounded_at_singularity(ur5):
    dyn = Dynamics(ur5)
    J = dyn.jacobian(ur5.home)
    eps = 2.5e-3
    np.testing.assert_allclose(J @ damped_pinv(J, eps), np.eye(6), atol=1e-9)
    # Elbow straight (q3 = 0) and wrist singular (q5 = 0): rank(J) < 6.
    q = np.array([0.0, -1.571, 0.0, -1.571, 0.0, 0.0])
    Js = dyn.jacobian(q)
    assert np.linalg.svd(Js, compute_uv=False)[-1] < 1e-6
    Jp = damped_pinv(Js, eps)
    assert np.all(np.isfinite(Jp))
    assert np.linalg.norm(Jp, 2) <= 1.0 / np.sqrt(eps) * (1 + 1e-9)
    # A plain pseudo-inverse would have a norm of 1/sigma_min.
    assert np.linalg.norm(np.linalg.pinv(Js), 2) > 1e4


# ---------------------------------------------------------------- dynamics cache

@pytest.mark.parametrize('name', ['panda', 'ur5', 'double_pendulum'])
def test_task_dynamics_agrees_with_the_model(name):
    robot = load_robot(name)
    dyn = Dynamics(robot)
    td = TaskDynamics(robot)
    rng = np.random.default_rng(5)
    for _ in range(10):
        st = _random_state(robot, rng, speed=1.0)
        td.update(st.q, st.dq)
        np.testing.assert_allclose(td.M, dyn.mass(st.q), atol=1e-12)
        np.testing.assert_allclose(td.Minv @ td.M, np.eye(robot.n), atol=1e-8)
        np.testing.assert_allclose(td.h, dyn.nle(st.q, st.dq), atol=1e-10)
        np.testing.assert_allclose(td.g, dyn.gravity(st.q), atol=1e-10)
        np.testing.assert_allclose(td.J6, dyn.jacobian(st.q), atol=1e-12)
        np.testing.assert_allclose(td.jdot_dq, dyn.jdot_dq(st.q, st.dq), atol=1e-10)
        pose = dyn.ee_pose(st.q)
        np.testing.assert_allclose(td.p, pose.translation, atol=1e-12)
        np.testing.assert_allclose(td.R, pose.rotation, atol=1e-12)


def test_lambda_and_dynamically_consistent_projection(panda):
    td = TaskDynamics(panda)
    rng = np.random.default_rng(6)
    st = _random_state(panda, rng)
    td.update(st.q, st.dq)
    J, Minv = td.J, td.Minv
    np.testing.assert_allclose(td.Lambda, np.linalg.inv(J @ Minv @ J.T), rtol=1e-9)
    assert not td.lambda_damped
    np.testing.assert_allclose(J @ td.Jbar, np.eye(6), atol=1e-9)
    # N^T = I - J^T Jbar^T: no task acceleration from any null-space torque.
    for _ in range(5):
        tau0 = rng.normal(size=7) * 10.0
        assert np.abs(J @ Minv @ td.null_torque(tau0)).max() < 1e-9
    # The kinematic projection I - J^T (J^+)^T does leak into the task.
    leak = J @ Minv @ td.null_torque(np.full(7, 10.0), projection='kinematic')
    assert np.abs(leak).max() > 1e-3


def test_lambda_solve_rnea_torque_and_caches(panda, ur5):
    rng = np.random.default_rng(42)
    td = TaskDynamics(panda)
    st = _random_state(panda, rng)
    td.update(st.q, st.dq)
    x = rng.normal(size=6)
    np.testing.assert_allclose(td.lambda_solve(x), td.Lambda @ x, rtol=1e-9)
    np.testing.assert_allclose(td.MinvJt, td.Minv @ td.J.T, atol=1e-9)
    jdq = td.jdot_dq.copy()
    ddq = rng.normal(size=7)
    tau = td.inverse_dynamics(ddq, td.friction)
    np.testing.assert_allclose(tau, td.M @ ddq + td.h + td.friction, atol=1e-9)
    np.testing.assert_array_equal(td.jdot_dq, jdq)     # RNEA leaves the cache alone
    # At a singular configuration the damped branch serves lambda_solve as well.
    tu = TaskDynamics(ur5)
    tu.update(np.array([0.0, -1.571, 0.0, -1.571, 0.0, 0.0]), np.zeros(6))
    y = tu.lambda_solve(x)
    assert tu.lambda_damped and np.all(np.isfinite(y))
    np.testing.assert_allclose(y, tu.Lambda @ x, rtol=1e-12)
    assert np.linalg.norm(y) <= np.linalg.norm(x) / tu.lambda_eps * (1 + 1e-9)


@pytest.mark.parametrize('task', ['pose', 'position'])
@pytest.mark.parametrize('projection', ['dynamic', 'kinematic'])
def test_operational_torque_is_the_seed_003_formula(panda, task, projection):
    rng = np.random.default_rng(44)
    st = _random_state(panda, rng)
    law = OperationalSpace(panda, task=task, projection=projection)
    law.reset(st)
    law.posture = st.q + rng.normal(size=7) * 0.1
    d = law.dyn.update(st.q, st.dq)
    m = law.m
    a, w = rng.normal(size=m), rng.normal(size=m) * 5.0
    J, M, lam = d.J, d.M, d.Lambda
    if projection == 'dynamic':
        null = np.eye(7) - J.T @ (np.linalg.inv(M) @ J.T @ lam).T
    else:
        null = np.eye(7) - J.T @ np.linalg.pinv(J).T
    posture = null @ (M @ law.posture_acceleration())
    bias = d.h + d.friction
    for a_in, w_in, F in ((a, w, lam @ (a - d.jdot_dq) + w), (None, w, w),
                          (a, None, lam @ (a - d.jdot_dq))):
        np.testing.assert_allclose(law.operational_torque(a_in, w_in),
                                   J.T @ F + bias + posture, atol=1e-7)


def test_gain_and_posture_changes_reach_the_cached_products(panda):
    rng = np.random.default_rng(43)
    st = _random_state(panda, rng)
    pose = Dynamics(panda).ee_pose(st.q)
    ref = TaskReference(pose.translation + [0.01, 0.0, -0.02], pose.rotation)
    law = OperationalSpace(panda)
    law.reset(st)
    tau0 = law.update(0.0, st, ref)
    with pytest.raises(ValueError):
        law.kp[0] = 1.0                   # read-only: the law caches products of its gains
    law.kp = 4.0 * law.kp
    fresh = OperationalSpace(panda, kp=law.kp, kd=law.kd)
    fresh.reset(st)
    np.testing.assert_allclose(law.update(0.0, st, ref), fresh.update(0.0, st, ref),
                               atol=1e-9)
    assert np.abs(law.command - tau0).max() > 1e-3
    # A new posture or posture gain changes the null-space torque at once.
    law.posture = st.q + 0.1
    fresh.posture = st.q + 0.1
    np.testing.assert_allclose(law.update(0.0, st, ref), fresh.update(0.0, st, ref),
                               atol=1e-9)
    law.posture_kp = 2.0 * law.posture_kp
    fresh = OperationalSpace(panda, kp=law.kp, kd=law.kd, posture_kp=law.posture_kp,
                             posture_kd=law.posture_kd)
    fresh.reset(st)
    fresh.posture = st.q + 0.1
    np.testing.assert_allclose(law.update(0.0, st, ref), fresh.update(0.0, st, ref),
                               atol=1e-9)


# ---------------------------------------------------------------- hybrid projection

@pytest.mark.parametrize('k', [1, 2, 3])
def test_projection_properties(k):
    rng = np.random.default_rng(10 + k)
    B = rng.normal(size=(6, 6))
    lam_inv = B @ B.T + 0.1 * np.eye(6)
    A = rng.normal(size=(k, 6))
    P = projection_matrix(A, lam_inv)
    eye = np.eye(6)
    np.testing.assert_allclose(P @ P, P, atol=1e-10)                  # a projection
    np.testing.assert_allclose(P @ A.T, 0.0, atol=1e-10)              # kills constraint wrenches
    np.testing.assert_allclose(A @ lam_inv @ P, 0.0, atol=1e-10)      # no accel. against A
    np.testing.assert_allclose((eye - P) @ A.T, A.T, atol=1e-10)
    np.testing.assert_allclose(P @ np.linalg.inv(lam_inv), (P @ np.linalg.inv(lam_inv)).T,
                               atol=1e-9)                              # P Lambda symmetric
    assert np.linalg.matrix_rank(P, tol=1e-8) == 6 - k


def test_projection_splits_motion_and_force_as_mr_11_6():
    """MR 11.6: with F = P Lambda a + (I - P) F_f against a rigid constraint A V = 0, the
    contact wrench is A^T lambda = (I - P) F_f and the acceleration is the tangent part of a."""
    rng = np.random.default_rng(20)
    B = rng.normal(size=(6, 6))
    lam_inv = B @ B.T + 0.1 * np.eye(6)
    lam = np.linalg.inv(lam_inv)
    A = constraint_from_normal([0.0, 0.0, 1.0])
    P = projection_matrix(A, lam_inv)
    a = rng.normal(size=6)
    a[2] = 0.0                                    # a motion that respects the constraint
    F_f = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    F = P @ lam @ a + (np.eye(6) - P) @ F_f
    # Constrained dynamics Lambda Vdot + A^T lambda = F, A Vdot = 0 (MR 8.7, eta = 0).
    mult = np.linalg.solve(A @ lam_inv @ A.T, A @ lam_inv @ F)
    Vdot = lam_inv @ (F - A.T @ mult)
    np.testing.assert_allclose(A @ Vdot, 0.0, atol=1e-10)
    np.testing.assert_allclose(A.T @ mult, F_f, atol=1e-10)          # pushes with F_f
    np.testing.assert_allclose(Vdot, a, atol=1e-10)                  # moves as asked


def test_constraints_from_axes_and_normal():
    A = constraint_from_axes([True, True, False, True, True, False])
    np.testing.assert_array_equal(A, np.eye(6)[[2, 5]])
    assert constraint_from_axes(np.ones(6, bool)).shape == (0, 6)
    np.testing.assert_allclose(projection_matrix(np.zeros((0, 6)), np.eye(6)), np.eye(6))
    np.testing.assert_allclose(constraint_from_normal([0, 0, 2.0], 'position'), [[0, 0, 1.0]])
    with pytest.raises(ValueError, match='non-zero'):
        constraint_from_normal([0.0, 0.0, 0.0])


# ---------------------------------------------------------------- laws vs. forward dynamics

def test_pd_gains_from_natural_frequency():
    kp, kd = pd_gains(3, natural_frequency=[10.0, 20.0, 5.0], damping_ratio=0.5)
    np.testing.assert_allclose(kp, [100.0, 400.0, 25.0])
    np.testing.assert_allclose(kd, [10.0, 20.0, 5.0])
    kp, kd = pd_gains(6, kp=400.0)                   # kd = 2 zeta sqrt(kp), zeta = 1
    np.testing.assert_allclose(kd, np.full(6, 40.0))


@pytest.mark.parametrize('cls', [OperationalSpace, TaskSpaceInverseDynamics])
@pytest.mark.parametrize('task', ['pose', 'position'])
@pytest.mark.parametrize('name', ['panda', 'ur5'])
def test_motion_laws_produce_the_servo_acceleration(cls, task, name):
    """Seed 000: with an exact model xdd = a_x = xdd_d + Kd (xd_d - xd) + Kp x_e."""
    robot = load_robot(name)
    dyn = Dynamics(robot)
    m = 3 if task == 'position' else 6
    kp = np.linspace(50.0, 200.0, m)
    kd = np.linspace(10.0, 30.0, m)
    law = cls(robot, kp, kd, task=task)
    rng = np.random.default_rng(30)
    for _ in range(5):
        st = _random_state(robot, rng)
        ref = _offset_reference(dyn, st.q, rng)
        law.reset(st)
        tau = law.update(0.0, st, ref)
        xdd, _ = _task_acceleration(robot, st.q, st.dq, tau)
        pose = dyn.ee_pose(st.q)
        e = pose_error(ref.position, ref.rotation, pose.translation, pose.rotation)[:m]
        v = (dyn.jacobian(st.q) @ st.dq)[:m]
        expected = ref.accel[:m] + kd * (ref.twist[:m] - v) + kp * e
        np.testing.assert_allclose(xdd[:m], expected, atol=1e-8 * max(1, abs(expected).max()))
        np.testing.assert_allclose(law.error, e, atol=1e-12)


@pytest.mark.parametrize('cls', [OperationalSpace, TaskSpaceInverseDynamics])
def test_null_space_posture_changes_joint_motion_not_the_task(panda, cls):
    dyn = Dynamics(panda)
    law = cls(panda, natural_frequency=10.0)
    rng = np.random.default_rng(31)
    st = _random_state(panda, rng)
    ref = _offset_reference(dyn, st.q, rng)
    law.reset(st)
    xdd_hold, ddq_hold = _task_acceleration(panda, st.q, st.dq, law.update(0.0, st, ref))
    law.posture = st.q + 0.5
    xdd_moved, ddq_moved = _task_acceleration(panda, st.q, st.dq, law.update(0.0, st, ref))
    np.testing.assert_allclose(xdd_moved, xdd_hold, atol=1e-8)
    assert np.abs(ddq_moved - ddq_hold).max() > 0.1


def test_hybrid_law_pushes_with_the_set_force_on_a_rigid_constraint(panda):
    """MR 11.61 against a rigid table (A = [0 0 1 0 0 0]): the constraint multiplier equals
    the desired normal force and the tangential acceleration is the servo's."""
    dyn = Dynamics(panda)
    rng = np.random.default_rng(40)
    axes = np.array([True, True, False, True, True, True])
    law = HybridMotionForce(panda, kp=100.0, kd=20.0, constraint=None, k_fp=0.0, k_fi=0.0)
    st = _random_state(panda, rng, speed=0.3)
    ref = _offset_reference(dyn, st.q, rng, wrench=np.array([0, 0, -12.0, 0, 0, 0]),
                            motion_axes=axes)
    law.reset(st)
    tau = law.update(0.0, st, ref, np.zeros(6))
    # Joint-space constrained dynamics: M ddq + h + b dq + J^T A^T lam = tau, A (J ddq +
    # Jdot dq) = 0.
    J = dyn.jacobian(st.q)
    A = constraint_from_axes(axes)
    Minv = np.linalg.inv(dyn.mass(st.q))
    free = J @ dyn.forward_dynamics(st.q, st.dq, tau) + dyn.jdot_dq(st.q, st.dq)
    mult = np.linalg.solve(A @ J @ Minv @ J.T @ A.T, A @ free)
    xdd = free - J @ Minv @ J.T @ A.T @ mult
    # Zero force error and zero normal velocity: F_tip = (I - P) F_f = F_d along z.
    vz = (J @ st.dq)[2]
    assert mult[0] == pytest.approx(-12.0 - law.k_damp[2] * vz, rel=1e-9)
    pose = dyn.ee_pose(st.q)
    e = pose_error(ref.position, ref.rotation, pose.translation, pose.rotation)
    a = ref.accel + law.kd * (ref.twist - J @ st.dq) + law.kp * e
    a_motion = np.where(axes, a, 0.0)          # the servo acts in the motion directions only
    lam_inv = J @ Minv @ J.T
    expected = lam_inv @ law.P @ np.linalg.inv(lam_inv) @ a_motion     # MR 11.61
    np.testing.assert_allclose(xdd, expected, atol=1e-8)
    # ... which is the servo itself: no error along z leaks into the motion axes.
    np.testing.assert_allclose(xdd, a_motion, atol=1e-8)
    assert abs(a[2]) > 1e-3                    # there was a z error to leak
    assert xdd[2] == pytest.approx(0.0, abs=1e-9)


def test_hybrid_integrators_only_act_in_their_own_directions(panda):
    """A motion error along the force axis and a measured wrench along a motion axis
    (friction, say) must wind up neither integrator."""
    dyn = Dynamics(panda)
    law = HybridMotionForce(panda, ki=5.0, k_fi=10.0)
    st = RobotState(0.0, panda.home, np.zeros(7))
    pose = dyn.ee_pose(panda.home)
    ref = TaskReference(position=pose.translation + [0.0, 0.0, 0.02], rotation=pose.rotation,
                        wrench=np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]),
                        motion_axes=np.array([1, 1, 0, 1, 1, 1], bool))
    measured = np.array([3.0, -2.0, -10.0, 0.1, 0.0, 0.0])    # tangential load, F_z = F_d
    law.reset(st)
    for k in range(10):
        law.update(0.01 * k, st, ref, measured)
    np.testing.assert_allclose(law.e_int, 0.0, atol=1e-15)
    np.testing.assert_allclose(law.f_int, 0.0, atol=1e-15)
    measured[2] = -8.0                                         # now a normal-force error
    law.update(0.1, st, ref, measured)
    np.testing.assert_allclose(law.f_int, [0, 0, -2.0 * 0.01, 0, 0, 0], atol=1e-15)


@pytest.mark.parametrize('lambda_eps', [1e-2, 0.5])
def test_hybrid_torque_is_mr_11_61_with_the_exact_or_the_filtered_lambda(panda, lambda_eps):
    """The law's one-RNEA evaluation against MR 11.61 written out:
    ``J^T (P Lambda a + (I - P) F_f - Lambda Jdot dq) + h + b dq + N^T M a_0``. With
    lambda_eps = 0.5 (above the smallest eigenvalue of J M^-1 J^T, about 0.09) Lambda is
    the filtered inverse, for which P Lambda a differs from Lambda a. (MR's law: without the
    friction compensation, which test_contact_laws checks.)"""
    dyn = Dynamics(panda)
    rng = np.random.default_rng(41)
    axes = np.array([True, True, False, True, True, True])
    law = HybridMotionForce(panda, kp=100.0, kd=20.0, k_fp=0.5, lambda_eps=lambda_eps,
                            friction_compensation=0.0)
    st = _random_state(panda, rng, speed=0.3)
    F_d = np.array([0.0, 0.0, -12.0, 0.0, 0.0, 0.0])
    ref = _offset_reference(dyn, st.q, rng, wrench=F_d, motion_axes=axes)
    F_tip = np.array([0.3, -0.2, -9.0, 0.01, 0.0, 0.02])
    law.reset(st)
    tau = law.update(0.0, st, ref, F_tip)
    td = law.dyn
    assert td.lambda_damped == (lambda_eps > 0.1)
    J, M, Li = td.J, td.M, td.J @ np.linalg.solve(td.M, td.J.T)
    lam = np.linalg.inv(Li) if lambda_eps < 0.1 else damped_inverse_psd(Li, lambda_eps)[0]
    A = constraint_from_axes(axes)
    S, eye = A.T @ A, np.eye(6)
    P = projection_matrix(A, Li)
    np.testing.assert_allclose(law.P, P, atol=1e-12)
    V = J @ st.dq
    pose = dyn.ee_pose(st.q)
    e = pose_error(ref.position, ref.rotation, pose.translation, pose.rotation)
    a = (eye - S) @ (ref.accel + law.kd * (ref.twist - V) + law.kp * e)
    F_f = S @ (F_d + law.k_fp * (F_d - F_tip) - law.k_damp * V)
    F = P @ lam @ a + (eye - P) @ F_f - lam @ td.jdot_dq
    a0 = -law.posture_kd * st.dq                 # holding the posture measured at reset
    Jbar = np.linalg.solve(M, J.T) @ lam
    posture = M @ a0 - J.T @ (Jbar.T @ (M @ a0))  # N^T M a_0
    expected = J.T @ F + dyn.nle(st.q, st.dq) + panda.damping * st.dq + posture
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-8)
    if lambda_eps > 0.1:
        assert np.abs(P @ lam @ a - lam @ a).max() > 1e-3    # the branch matters here


def test_force_control_is_gravity_plus_jacobian_transpose_force(panda):
    """MR 11.5: tau = g + J^T (F_d + K_fp F_e + K_fi int F_e - K_damp V)."""
    dyn = Dynamics(panda)
    rng = np.random.default_rng(50)
    st = _random_state(panda, rng)
    F_d = np.array([1.0, -2.0, -10.0, 0.1, 0.0, -0.2])
    F_tip = np.array([0.5, -1.0, -8.0, 0.0, 0.1, 0.0])
    law = ForceControl(panda, k_fp=0.5, k_fi=10.0, k_damp=15.0, posture=False, friction=False)
    ref = TaskReference(position=np.zeros(3), wrench=F_d)
    law.reset(st)
    law.update(0.0, st, ref, F_tip)
    tau = law.update(0.01, st, ref, F_tip)          # integral = 2 cycles... of which dt 0, 0.01
    J = dyn.jacobian(st.q)
    F = F_d + 0.5 * (F_d - F_tip) + 10.0 * 0.01 * (F_d - F_tip) - 15.0 * (J @ st.dq)
    np.testing.assert_allclose(tau, dyn.gravity(st.q) + J.T @ F, atol=1e-9)


def test_cartesian_impedance_realises_the_target_impedance(panda):
    """Seed 003: xdd = xdd_d + M_d^-1 (D e' + K e - F_tip) with the contact wrench acting."""
    dyn = Dynamics(panda)
    rng = np.random.default_rng(60)
    K = np.array([300.0, 400.0, 500.0, 20.0, 30.0, 40.0])
    Md = np.array([2.0, 3.0, 4.0, 0.05, 0.06, 0.07])
    law = CartesianImpedance(panda, K, inertia=Md, damping_ratio=0.7)
    np.testing.assert_allclose(law.damping_matrix(), 2 * 0.7 * np.sqrt(K * Md))
    for _ in range(3):
        st = _random_state(panda, rng)
        ref = _offset_reference(dyn, st.q, rng)
        F_tip = rng.normal(size=6) * [5, 5, 5, 0.5, 0.5, 0.5]
        law.reset(st)
        tau = law.update(0.0, st, ref, F_tip)
        xdd, _ = _task_acceleration(panda, st.q, st.dq, tau, wrench=F_tip)
        pose = dyn.ee_pose(st.q)
        e = pose_error(ref.position, ref.rotation, pose.translation, pose.rotation)
        ed = ref.twist - dyn.jacobian(st.q) @ st.dq
        expected = ref.accel + (law.damping_matrix() * ed + K * e - F_tip) / Md
        np.testing.assert_allclose(xdd, expected, atol=1e-8 * abs(expected).max())


def test_default_impedance_inertia_is_the_apparent_mass_and_stays_finite(ur5):
    law = CartesianImpedance(ur5, 500.0)
    q = np.array([0.0, -1.571, 0.0, -1.571, 0.0, 0.0])             # singular
    law.reset(RobotState(0.0, q, np.zeros(6)))
    td = TaskDynamics(ur5).update(q, np.zeros(6))
    apparent = 1.0 / np.diag(td.lambda_inv)
    assert apparent.max() > 1e5                                     # immobile directions
    np.testing.assert_allclose(law.inertia, np.minimum(apparent, 1.0 / td.lambda_eps),
                               rtol=1e-12)
    assert np.all(np.isfinite(law.inertia))


def test_spring_damper_statics_and_diagonal_damping(panda):
    """tau = J^T (K e + D e') + h + b dq: at rest with K e = F_tip the EE does not accelerate."""
    dyn = Dynamics(panda)
    K = np.array([400.0, 500.0, 600.0, 30.0, 40.0, 50.0])
    law = CartesianSpringDamper(panda, K, damping_ratio=0.8)
    rng = np.random.default_rng(70)
    st = _random_state(panda, rng, speed=0.0)
    e = np.array([0.01, -0.02, 0.015, 0.05, -0.02, 0.03])
    pose = dyn.ee_pose(st.q)
    ref = TaskReference(position=pose.translation + e[:3],
                        rotation=pin.exp3(e[3:]) @ pose.rotation)
    law.reset(st)
    tau = law.update(0.0, st, ref)
    xdd, _ = _task_acceleration(panda, st.q, st.dq, tau, wrench=K * e)
    np.testing.assert_allclose(xdd, 0.0, atol=1e-9)
    lam = np.linalg.inv(dyn.jacobian(st.q) @ np.linalg.inv(dyn.mass(st.q))
                        @ dyn.jacobian(st.q).T)
    np.testing.assert_allclose(law.damping_matrix(), 2 * 0.8 * np.sqrt(K * np.diag(lam)),
                               rtol=1e-9)


def test_joint_impedance_law(panda):
    dyn = Dynamics(panda)
    rng = np.random.default_rng(80)
    st = _random_state(panda, rng)
    K = np.linspace(100.0, 400.0, 7)
    law = JointImpedance(panda, K, damping_ratio=0.5, feedforward=True)
    ref = JointReference(st.q + 0.1, rng.normal(size=7), rng.normal(size=7))
    law.reset(st)
    tau = law.update(0.0, st, ref)
    M = dyn.mass(st.q)
    D = 2 * 0.5 * np.sqrt(K * np.diag(M))
    expected = (K * 0.1 + D * (ref.dq - st.dq) + dyn.nle(st.q, st.dq) + dyn.friction(st.dq)
                + M @ ref.ddq)
    np.testing.assert_allclose(tau, expected, atol=1e-9)


def test_holding_the_measured_pose_commands_only_the_bias(panda):
    """Bumpless start: reset at the measured state, reference = measured pose at rest."""
    dyn = Dynamics(panda)
    rng = np.random.default_rng(90)
    st = _random_state(panda, rng, speed=0.0)
    pose = dyn.ee_pose(st.q)
    ref = TaskReference(position=pose.translation, rotation=pose.rotation)
    g = dyn.gravity(st.q)
    for law in (OperationalSpace(panda), TaskSpaceInverseDynamics(panda),
                CartesianSpringDamper(panda, 500.0), CartesianImpedance(panda, 500.0),
                HybridMotionForce(panda)):
        law.reset(st)
        np.testing.assert_allclose(law.update(0.0, st, ref, np.zeros(6)), g, atol=1e-9)


# ---------------------------------------------------------------- singularities

SINGULAR_UR5 = np.array([0.0, -1.571, 0.0, -1.571, 0.0, 0.0])


def _all_laws(robot, task_only=False):
    laws = [TaskSpaceInverseDynamics(robot), TaskSpaceInverseDynamics(robot, task='position'),
            OperationalSpace(robot), OperationalSpace(robot, task='position'),
            ForceControl(robot, k_fp=0.3, k_fi=5.0), HybridMotionForce(robot, k_fp=0.3),
            CartesianImpedance(robot, [500.0] * 3 + [30.0] * 3),
            CartesianImpedance(robot, 500.0, task='position'),
            CartesianSpringDamper(robot, [500.0] * 3 + [30.0] * 3)]
    return laws


def test_every_law_is_finite_and_bounded_at_an_exact_singularity(ur5):
    """UR5 with the elbow straight and the wrist singular: J loses two ranks. Every law's
    torque stays finite and of the order of the effort limits, while the undamped operational
    space law (lambda_eps -> 0) asks for far more."""
    rng = np.random.default_rng(100)
    dyn = Dynamics(ur5)
    pose = dyn.ee_pose(SINGULAR_UR5)
    for law in _all_laws(ur5):
        for _ in range(5):
            st = RobotState(0.0, SINGULAR_UR5 + rng.normal(scale=1e-7, size=6),
                            rng.uniform(-0.2, 0.2, 6))
            ref = TaskReference(position=pose.translation + rng.uniform(-0.05, 0.05, 3),
                                rotation=_random_rotation(rng, 0.2) @ pose.rotation,
                                wrench=np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]),
                                motion_axes=np.array([1, 1, 0, 1, 1, 1], bool))
            law.reset(st)
            tau = law.update(0.0, st, ref, np.zeros(6))
            assert np.all(np.isfinite(tau)), type(law).__name__
            assert np.all(np.abs(tau) <= 3.0 * ur5.effort_limit), (type(law).__name__, tau)
    undamped = OperationalSpace(ur5, lambda_eps=1e-14)
    st = RobotState(0.0, SINGULAR_UR5 + 1e-7, np.zeros(6))
    undamped.reset(st)
    ref = TaskReference(position=pose.translation + 0.03, rotation=pose.rotation)
    assert np.abs(undamped.update(0.0, st, ref)).max() > 100.0 * ur5.effort_limit.max()


def test_position_task_on_a_two_joint_arm_is_handled():
    """The double pendulum (n = 2) cannot follow a 3-D position task: Lambda^-1 has rank 2."""
    robot = load_robot('double_pendulum')
    st = RobotState(0.0, robot.home, np.zeros(2))
    pose = Dynamics(robot).ee_pose(robot.home)
    ref = TaskReference(position=pose.translation + [0.05, 0.01, 0.01])
    for law in (OperationalSpace(robot, task='position'),
                TaskSpaceInverseDynamics(robot, task='position'),
                CartesianImpedance(robot, 100.0, task='position')):
        law.reset(st)
        tau = law.update(0.0, st, ref, np.zeros(6))
        assert tau.shape == (2,) and np.all(np.isfinite(tau))
        assert law.dyn.lambda_damped or isinstance(law, TaskSpaceInverseDynamics)


# ---------------------------------------------------------------- bad input

def test_bad_input_is_refused_counted_and_changes_nothing(panda):
    dyn = Dynamics(panda)
    law = HybridMotionForce(panda, k_fi=10.0, ki=1.0)
    st = RobotState(0.0, panda.home, np.zeros(7))
    pose = dyn.ee_pose(panda.home)
    good = TaskReference(position=pose.translation + 0.01, rotation=pose.rotation,
                         wrench=np.array([0, 0, -5.0, 0, 0, 0]),
                         motion_axes=np.array([1, 1, 0, 1, 1, 1], bool))
    law.reset(st)
    law.update(0.0, st, good, np.zeros(6))
    tau = law.update(0.01, st, good, np.zeros(6))
    before = (law.f_int.copy(), law.e_int.copy(), law._t_prev, law.command.copy())
    bad_cases = [
        (0.02, RobotState(0.02, panda.home[:6], np.zeros(7)), good, np.zeros(6), 'state.q'),
        (0.02, RobotState(0.02, panda.home, np.full(7, np.nan)), good, np.zeros(6), 'state.dq'),
        (0.02, st, TaskReference(position=[0.0, np.inf, 0.0]), np.zeros(6), 'position'),
        (0.02, st, TaskReference(position=np.zeros(3), rotation=2 * np.eye(3)), np.zeros(6),
         'not a rotation'),
        (0.02, st, TaskReference(position=np.zeros(3), twist=np.zeros(5)), np.zeros(6),
         'twist'),
        (0.02, st, good, np.zeros(3), 'wrench'),
        (0.02, st, good, None, 'wrench'),
        (float('nan'), st, good, np.zeros(6), 'finite'),
        (0.005, st, good, np.zeros(6), 'backwards'),
    ]
    for i, (t, state, ref, wrench, match) in enumerate(bad_cases):
        with pytest.raises(ValueError, match=match):
            law.update(t, state, ref, wrench)
        assert law.rejected == i + 1
    after = (law.f_int, law.e_int, law._t_prev, law.command)
    for b, a in zip(before, after):
        np.testing.assert_array_equal(b, a)
    # The next good cycle continues as if nothing happened.
    np.testing.assert_allclose(law.update(0.01, st, good, np.zeros(6)), tau, atol=1e-9)


@pytest.mark.parametrize('make, match', [
    (lambda r: OperationalSpace(r, kp=-1.0), 'kp'),
    (lambda r: OperationalSpace(r, kd=[1.0, 2.0]), 'kd'),
    (lambda r: OperationalSpace(r, natural_frequency=0.0), 'natural_frequency'),
    (lambda r: OperationalSpace(r, task='orientation'), 'task'),
    (lambda r: OperationalSpace(r, projection='other'), 'projection'),
    (lambda r: TaskSpaceInverseDynamics(r, pinv_eps=0.0), 'pinv_eps'),
    (lambda r: ForceControl(r, k_fi=np.nan), 'k_fi'),
    (lambda r: ForceControl(r, gravity='none'), 'gravity'),
    (lambda r: HybridMotionForce(r, constraint=np.zeros((1, 5))), 'constraint'),
    (lambda r: HybridMotionForce(r, constraint=[[0, 0, 1, 0, 0, 0]] * 2), 'independent'),
    (lambda r: CartesianImpedance(r, 100.0, inertia=0.0), 'inertia'),
    (lambda r: CartesianSpringDamper(r, [1.0] * 5), 'stiffness'),
    (lambda r: JointImpedance(r, 100.0, damping=-1.0), 'damping'),
])
def test_invalid_parameters_are_refused_with_the_reason(panda, make, match):
    with pytest.raises(ValueError, match=match):
        make(panda)


def test_posture_is_validated(panda):
    law = OperationalSpace(panda)
    with pytest.raises(ValueError, match='posture.q'):
        law.posture = np.zeros(6)
    law.posture = JointReference.hold(panda.home)
    np.testing.assert_array_equal(law.posture.q, panda.home)
    law.posture = None
    assert law.posture is None


def test_joint_impedance_needs_a_joint_reference(panda):
    law = JointImpedance(panda, 100.0)
    st = RobotState(0.0, panda.home, np.zeros(7))
    with pytest.raises(ValueError, match='JointReference'):
        law.update(0.0, st, TaskReference(position=np.zeros(3)))
    assert law.rejected == 1
