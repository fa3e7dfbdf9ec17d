"""Pure tests of the contact pieces of the laws (numpy + Pinocchio, no sim).

``ContactTransitions`` (laws/contact.py) is driven with measured states and wrenches written
by hand, so each phase change and each set-point it hands the inner law can be computed: the
approach set-point moves along the push direction at the approach speed, the force ramps are
quintic from the threshold to the reference, the hand-back clamps the set-point at the
measured position. The hybrid law's friction compensation and ``set_constraint`` are checked
against their formulas.
"""

import math

import numpy as np
import pytest

from robot_control_py.laws.base import RobotState, TaskReference
from robot_control_py.laws.contact import (APPROACH, CONTACT, ContactTransitions, FREE, MISSED,
                                           RELEASE, smoothstep)
from robot_control_py.laws.force import (constraint_from_axes, ForceControl,
                                         FRICTION_GATE_SPEED, HybridMotionForce)
from robot_control_py.laws.impedance import CartesianImpedance, CartesianSpringDamper
from robot_control_py.laws.task_space import OperationalSpace
from robot_control_py.model import Dynamics, load_robot

ROBOT = load_robot('panda')
DYN = Dynamics(ROBOT)
HOME = DYN.ee_pose(ROBOT.home)
P0 = HOME.translation.copy()
AXES = np.array([True, True, False, True, True, True])
PRESS = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
ZERO = np.zeros(6)


def _state(t, q=None):
    return RobotState(t, ROBOT.home.copy() if q is None else q, np.zeros(ROBOT.n))


def _ref(position=None, wrench=PRESS, axes=AXES):
    return TaskReference(position=P0.copy() if position is None else position,
                         rotation=HOME.rotation, wrench=np.array(wrench, dtype=float),
                         motion_axes=np.array(axes, dtype=bool))


def _press(z_force):
    w = np.zeros(6)
    w[2] = -z_force
    return w


def _hybrid(**kw):
    return ContactTransitions(HybridMotionForce(ROBOT, natural_frequency=20.0), **kw)


def test_smoothstep_is_the_quintic_ramp():
    assert smoothstep(-1.0) == 0.0 and smoothstep(0.0) == 0.0
    assert smoothstep(0.5) == pytest.approx(0.5)
    assert smoothstep(1.0) == 1.0 and smoothstep(2.0) == 1.0
    assert smoothstep(0.25) == pytest.approx(10 * 0.25 ** 3 - 15 * 0.25 ** 4 + 6 * 0.25 ** 5)
    h = 1e-6
    assert (smoothstep(h) - smoothstep(0.0)) / h < 1e-9             # zero slope at the ends
    assert (smoothstep(1.0) - smoothstep(1.0 - h)) / h < 1e-9


def test_the_approach_moves_the_set_point_along_the_force_at_the_approach_speed():
    """A reference asking for -10 N along z: the hybrid law is motion-controlled on every
    axis and its z set-point goes down from where the EE is at 5 mm/s, the velocity
    set-point -5 mm/s; the reference's own z (1 cm inside the table) is not used."""
    law = _hybrid(approach_speed=0.005)
    law.reset(_state(0.0))
    law.update(0.0, _state(0.0), _ref(P0 - [0, 0, 0.01]), ZERO)
    assert law.phase == APPROACH
    np.testing.assert_allclose(law.direction, [0, 0, -1])
    law.update(0.2, _state(0.2), _ref(P0 - [0, 0, 0.01]), ZERO)
    r = law.reference
    assert r.motion_axes.all()
    assert r.position[2] == pytest.approx(P0[2] - 0.005 * 0.2, abs=1e-12)
    np.testing.assert_allclose(r.position[:2], P0[:2], atol=1e-12)
    assert r.twist[2] == pytest.approx(-0.005)
    np.testing.assert_allclose(r.wrench, 0.0)


def test_touchdown_ramps_the_force_from_the_threshold_to_the_set_force():
    """At a measured 3 N (> the 2 N threshold) the axis goes to force control and the force
    set-point ramps quintically from 2 N (the threshold, not the impact force) to 10 N over
    force_ramp_in; then the reference itself is passed on."""
    law = _hybrid(contact_threshold=2.0, force_ramp_in=0.4)
    law.reset(_state(0.0))
    law.update(0.0, _state(0.0), _ref(), ZERO)
    law.update(0.1, _state(0.1), _ref(), _press(1.9))
    assert law.phase == APPROACH                       # 1.9 N is below the threshold
    law.update(0.2, _state(0.2), _ref(), _press(3.0))
    assert law.phase == CONTACT
    np.testing.assert_allclose(law.force_set, [0, 0, -2.0, 0, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(law.reference.motion_axes, AXES)
    law.update(0.3, _state(0.3), _ref(), _press(5.0))
    expected = -2.0 + smoothstep(0.25) * (-10.0 + 2.0)
    assert law.force_set[2] == pytest.approx(expected)
    law.update(0.7, _state(0.7), _ref(), _press(10.0))
    assert law.force_set[2] == pytest.approx(-10.0)
    assert law.reference.wrench[2] == pytest.approx(-10.0)
    assert [p for _, p in law.transitions] == [APPROACH, CONTACT]


def test_lift_off_ramps_the_force_out_then_hands_back_at_the_measured_position():
    """When the reference hands z back to motion control the force ramps out (z still
    force-controlled) over force_ramp_out; then z is motion-controlled with its set-point
    at the measured position, never deeper along the push direction while the reference is
    below it, and the reference again once it has left."""
    law = _hybrid(force_ramp_in=0.0, force_ramp_out=0.5)
    law.reset(_state(0.0))
    law.update(0.0, _state(0.0), _ref(), ZERO)
    law.update(0.1, _state(0.1), _ref(), _press(10.0))
    assert law.phase == CONTACT
    motion = _ref(P0 - [0, 0, 0.01], wrench=ZERO, axes=[True] * 6)
    law.update(0.2, _state(0.2), motion, _press(10.0))
    assert law.phase == RELEASE
    np.testing.assert_array_equal(law.reference.motion_axes, AXES)
    law.update(0.45, _state(0.45), motion, _press(5.0))
    assert law.force_set[2] == pytest.approx(-10.0 * (1.0 - smoothstep(0.5)))
    law.update(0.71, _state(0.71), motion, _press(0.1))
    assert law.phase == FREE
    r = law.reference
    assert r.motion_axes.all()
    assert r.position[2] == pytest.approx(P0[2], abs=1e-12)          # measured, not 1 cm in
    assert r.twist[2] == 0.0
    above = _ref(P0 + [0, 0, 0.02], wrench=ZERO, axes=[True] * 6)
    law.update(0.8, _state(0.8), above, ZERO)
    assert law.reference is above


def test_a_missed_approach_stops_and_holds_and_a_lost_contact_approaches_again():
    q_low = ROBOT.home + np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    drop = P0[2] - DYN.ee_pose(q_low).translation[2]
    assert drop > 0.005
    law = _hybrid(max_approach_distance=0.5 * drop, contact_loss_time=0.05)
    law.reset(_state(0.0))
    law.update(0.0, _state(0.0), _ref(), ZERO)
    law.update(0.1, _state(0.1, q_low), _ref(), ZERO)
    assert law.phase == MISSED
    law.update(0.2, _state(0.2, q_low), _ref(), ZERO)
    assert law.reference.position[2] == pytest.approx(P0[2] - 0.5 * drop)
    assert law.reference.twist[2] == 0.0
    # contact after all, ramped in; then the force vanishes for 50 ms
    law.update(0.3, _state(0.3), _ref(), _press(10.0))
    assert law.phase == CONTACT
    law.update(1.0, _state(1.0), _ref(), _press(10.0))
    law.update(1.01, _state(1.01), _ref(), ZERO)
    law.update(1.05, _state(1.05), _ref(), ZERO)
    assert law.phase == CONTACT
    law.update(1.07, _state(1.07), _ref(), ZERO)
    assert law.phase == APPROACH


def test_force_control_approaches_by_the_damped_drift_without_force_feedback():
    """ForceControl cannot move: it approaches with F = K_damp_z v_a along the push direction
    (20 N s/m x 5 mm/s = 0.1 N), and reads that as the measured wrench (no force error, no
    integral wind-up) until the contact."""
    inner = ForceControl(ROBOT, k_fp=0.3, k_fi=10.0)
    law = ContactTransitions(inner, approach_speed=0.005)
    law.reset(_state(0.0))
    tau = law.update(0.0, _state(0.0), _ref(), ZERO)
    np.testing.assert_allclose(law.force_set, [0, 0, -0.1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(inner.force_error, 0.0, atol=1e-12)
    expected = ForceControl(ROBOT, k_fp=0.3, k_fi=10.0)
    expected.reset(_state(0.0))
    ref = _ref(wrench=[0, 0, -0.1, 0, 0, 0])
    np.testing.assert_allclose(tau, expected.update(0.0, _state(0.0), ref, ref.wrench),
                               atol=1e-12)


@pytest.mark.parametrize('make', [lambda r: CartesianImpedance(r, 800.0),
                                  lambda r: CartesianSpringDamper(r, 800.0)],
                         ids=['impedance', 'spring-damper'])
def test_an_impedance_law_presses_by_its_set_point(make):
    """In contact the set-point goes F / K deeper than the contact point along the push
    direction: 10 N / 800 N/m = 12.5 mm once ramped in; the law's wrench stays zero."""
    law = ContactTransitions(make(ROBOT), force_ramp_in=0.0)
    law.reset(_state(0.0))
    law.update(0.0, _state(0.0), _ref(), ZERO)
    law.update(0.1, _state(0.1), _ref(), _press(3.0))
    assert law.phase == CONTACT
    law.update(0.2, _state(0.2), _ref(), _press(10.0))
    assert law.reference.position[2] == pytest.approx(P0[2] - 10.0 / 800.0)
    np.testing.assert_allclose(law.reference.wrench, 0.0)


def test_a_surface_normal_gives_the_push_direction_and_the_constraint_in_contact():
    """A tilted surface: the hybrid law's fixed constraint [n^T 0] is off out of contact
    (motion control everywhere), on in contact; the push direction is -n whatever the force
    axes of the reference."""
    n = np.array([-0.34202014, 0.0, 0.93969262])
    inner = HybridMotionForce(ROBOT, natural_frequency=20.0, constraint=n)
    law = ContactTransitions(inner)
    assert inner.constraint is None
    law.reset(_state(0.0))
    law.update(0.0, _state(0.0), _ref(wrench=np.r_[-8.0 * n, 0, 0, 0]), ZERO)
    np.testing.assert_allclose(law.direction, -n, atol=1e-8)
    assert inner.constraint is None
    w = np.r_[-3.0 * n, 0, 0, 0]
    law.update(0.1, _state(0.1), _ref(wrench=np.r_[-8.0 * n, 0, 0, 0]), w)
    assert law.phase == CONTACT
    np.testing.assert_allclose(inner.constraint, [np.r_[n, 0, 0, 0]], atol=1e-8)


def test_bad_arguments_are_refused():
    with pytest.raises(TypeError, match='wraps'):
        ContactTransitions(OperationalSpace(ROBOT))
    for key in ('approach_speed', 'contact_threshold', 'max_approach_distance',
                'contact_loss_time'):
        with pytest.raises(ValueError, match=key):
            _hybrid(**{key: 0.0})
    with pytest.raises(ValueError, match='force_ramp_in'):
        _hybrid(force_ramp_in=-1.0)
    with pytest.raises(ValueError, match='one surface'):
        ContactTransitions(HybridMotionForce(ROBOT, constraint=constraint_from_axes(
            [False, False, True, True, True, True])))
    law = _hybrid()
    law.reset(_state(0.0))
    with pytest.raises(ValueError, match='wrench'):
        law.update(0.0, _state(0.0), _ref(), None)


# -- the hybrid law's friction compensation -------------------------------------------------

def test_friction_compensation_feeds_the_measured_friction_along_the_commanded_motion():
    """F_c = g [|f_t| v_t / |v_t|; m_t] (unfiltered here): |f_t| = 5 N of measured friction
    fed along the commanded +x, the measured moment as it is; bounded by
    friction_compensation * f_n; halved at half the gate speed; none at rest; and it adds
    exactly J^T F_c to the torque."""
    S = constraint_from_axes(AXES).T @ constraint_from_axes(AXES)
    F_tip = np.array([3.0, -4.0, -10.0, 0.01, 0.02, 0.03])
    V = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    law = HybridMotionForce(ROBOT, friction_time_constant=0.0)
    np.testing.assert_allclose(law.friction_wrench(1e-3, F_tip, S, V),
                               [5.0, 0, 0, 0.01, 0.02, 0.03], atol=1e-12)
    low = HybridMotionForce(ROBOT, friction_time_constant=0.0, friction_compensation=0.3)
    np.testing.assert_allclose(low.friction_wrench(1e-3, F_tip, S, V)[:3], [3.0, 0, 0])
    slow = V * 0.5 * FRICTION_GATE_SPEED / 0.05
    np.testing.assert_allclose(law.friction_wrench(1e-3, F_tip, S, slow),
                               0.5 * np.array([5.0, 0, 0, 0.01, 0.02, 0.03]), atol=1e-12)
    assert law.friction_wrench(1e-3, F_tip, S, np.zeros(6)) is None
    assert law.friction_wrench(1e-3, F_tip, np.zeros((6, 6)), V) is None
    # filtered: one step of the first-order filter from rest
    filt = HybridMotionForce(ROBOT, friction_time_constant=0.01)
    alpha = 1.0 - math.exp(-1e-3 / 0.01)
    np.testing.assert_allclose(filt.friction_wrench(1e-3, F_tip, S, V),
                               alpha * np.array([5.0, 0, 0, 0.01, 0.02, 0.03]), atol=1e-12)
    # in the law: the torque differs from MR's by J^T F_c exactly
    state = RobotState(0.0, ROBOT.home, np.zeros(ROBOT.n))
    ref = TaskReference(position=P0, rotation=HOME.rotation, twist=V, wrench=PRESS,
                        motion_axes=AXES)
    with_fc = HybridMotionForce(ROBOT, friction_time_constant=0.0)
    without = HybridMotionForce(ROBOT, friction_compensation=0.0)
    for law_ in (with_fc, without):
        law_.reset(state)
    diff = with_fc.update(0.0, state, ref, F_tip) - without.update(0.0, state, ref, F_tip)
    J = DYN.jacobian(ROBOT.home)
    np.testing.assert_allclose(diff, J.T @ np.array([5.0, 0, 0, 0.01, 0.02, 0.03]),
                               atol=1e-9)


def test_set_constraint_switches_between_a_normal_and_the_motion_axes():
    law = HybridMotionForce(ROBOT, natural_frequency=20.0)
    state = RobotState(0.0, ROBOT.home, np.zeros(ROBOT.n))
    law.reset(state)
    ref = TaskReference(position=P0, rotation=HOME.rotation, wrench=PRESS, motion_axes=AXES)
    law.update(0.0, state, ref, _press(10.0))
    np.testing.assert_allclose(law.A, constraint_from_axes(AXES))
    n = np.array([0.0, 0.6, 0.8])
    law.set_constraint(n)
    law.update(0.001, state, ref, _press(10.0))
    np.testing.assert_allclose(law.A, [np.r_[n, 0, 0, 0]])
    law.set_constraint(None)
    law.update(0.002, state, ref, _press(10.0))
    np.testing.assert_allclose(law.A, constraint_from_axes(AXES))      # not the stale normal
    with pytest.raises(ValueError, match='independent'):
        law.set_constraint([[0, 0, 1, 0, 0, 0]] * 2)
    assert law.constraint is None                                       # unchanged on error
