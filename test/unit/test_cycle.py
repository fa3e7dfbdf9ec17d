"""The control cycle without ROS: hand-over, holds, stale references, zero-order hold,
wrench fallback, output checks and measurement (robot_control_py.cycle)."""

import numpy as np
import pinocchio as pin
import pytest

from robot_control_py.cycle import (AHEAD_SPAN, ControlCycle, HANDOVER_AGE, RATE_WINDOW,
                                    ReferenceSync)
from robot_control_py.laws.base import (ControlLaw, JointReference, RobotState, SensorWrench,
                                        TaskReference)
from robot_control_py.laws.force import HybridMotionForce
from robot_control_py.laws.impedance import CartesianImpedance
from robot_control_py.laws.joint_space import PDGravity
from robot_control_py.laws.task_space import OperationalSpace
from robot_control_py.metrics import RunningMetrics
from robot_control_py.model import Dynamics, load_robot
from robot_control_py.spatial import so3_error, transform_wrench

DT = 1e-3


@pytest.fixture(scope='module')
def panda():
    return load_robot('panda')


@pytest.fixture(scope='module')
def dyn(panda):
    return Dynamics(panda)


def state(panda, t, q=None, dq=None):
    q = panda.home if q is None else q
    return RobotState(t, np.array(q, dtype=float),
                      np.zeros(panda.n) if dq is None else np.array(dq, dtype=float))


def pd(dyn, kp=100.0, kd=10.0):
    return PDGravity(dyn, kp, kd, gravity_compensation=True)


class Constant(ControlLaw):
    """Returns a fixed output and counts its updates."""

    def __init__(self, u, output='effort'):
        self.u, self.output, self.calls, self.resets = np.asarray(u, float), output, 0, 0

    def reset(self, state):
        self.resets += 1

    def update(self, t, state, reference, wrench=None):
        self.calls += 1
        return self.u * (1.0 + self.calls * 1e-3)


def test_activation_holds_the_measured_state_bumplessly(panda, dyn):
    """No reference waiting: the first command is the law at zero error, g(q)."""
    cyc = ControlCycle(pd(dyn), panda)
    q = panda.home + 0.05
    cyc.activate()
    out = cyc.step(state(panda, 1.0, q))
    np.testing.assert_allclose(out.command, dyn.gravity(q), atol=1e-12)
    np.testing.assert_array_equal(cyc.handover_reference.q, q)
    np.testing.assert_array_equal(out.error, np.zeros(panda.n))
    assert cyc.cycles == 1


def test_a_fresh_reference_is_handed_over_and_an_old_one_is_not(panda, dyn):
    q_d = panda.home + 0.1
    for age, handed in ((HANDOVER_AGE - 1e-3, True), (HANDOVER_AGE + 1e-3, False)):
        cyc = ControlCycle(pd(dyn), panda)
        cyc.observe(2.0)
        cyc.offer(JointReference.hold(q_d))
        cyc.observe(2.0 + age)
        cyc.activate()
        out = cyc.step(state(panda, 2.0 + age))
        expected = q_d if handed else panda.home
        np.testing.assert_allclose(cyc.handover_reference.q, expected)
        np.testing.assert_allclose(out.reference, expected)


def test_a_stale_reference_is_replaced_by_a_hold_of_the_measured_position(panda, dyn):
    cyc = ControlCycle(pd(dyn), panda, reference_timeout=0.1)
    cyc.activate()
    cyc.step(state(panda, 0.0))
    q_d = panda.home + 0.2
    cyc.offer(JointReference.hold(q_d))
    np.testing.assert_allclose(cyc.step(state(panda, 0.05)).reference, q_d)
    q = panda.home + 0.01
    out = cyc.step(state(panda, 0.2, q))           # 0.2 s after it arrived at t = 0
    np.testing.assert_allclose(out.reference, q)
    np.testing.assert_allclose(out.command, dyn.gravity(q), atol=1e-12)


def test_zero_order_hold_runs_the_law_at_control_rate(panda):
    law = Constant(np.ones(panda.n))
    cyc = ControlCycle(law, panda, control_rate=100.0)
    cyc.activate()
    outs = [cyc.step(state(panda, k * DT)) for k in range(100)]
    assert law.calls == 10                          # 100 Hz of 1 kHz states for 0.1 s
    held = [o.held for o in outs]
    assert held.count(False) == 10 and not held[0] and all(held[1:10])
    np.testing.assert_array_equal(outs[5].command, outs[0].command)
    assert not np.array_equal(outs[10].command, outs[0].command)


def test_time_going_back_restarts_the_law_from_the_measured_state(panda, dyn):
    law = Constant(np.zeros(panda.n))
    cyc = ControlCycle(law, panda)
    cyc.activate()
    cyc.offer(JointReference.hold(panda.home + 0.3))
    for k in range(5):
        cyc.step(state(panda, 1.0 + k * DT))
    assert law.resets == 1
    cyc.step(state(panda, 0.5, panda.home + 0.02))       # a sim reset
    assert law.resets == 2 and cyc.cycles == 1
    np.testing.assert_allclose(cyc.reference.q, panda.home + 0.02)


@pytest.mark.parametrize('bad', [np.full(7, np.nan), np.ones(6), np.array([np.inf] * 7)])
def test_a_law_output_that_is_not_n_finite_numbers_is_refused(panda, bad):
    cyc = ControlCycle(Constant(bad), panda)
    cyc.activate()
    with pytest.raises(ValueError, match='finite numbers'):
        cyc.step(state(panda, 0.0))


def test_outputs_are_clipped_at_the_limits_and_flagged(panda):
    limit = panda.effort_limit
    u = 2.0 * limit * np.array([1, -1, 0.1, 1, 0, 0, -0.1])
    cyc = ControlCycle(Constant(u / 1.001), panda)
    cyc.activate()
    out = cyc.step(state(panda, 0.0))
    np.testing.assert_allclose(out.command, np.clip(out.law_output, -limit, limit))
    np.testing.assert_array_equal(out.saturated, np.abs(out.law_output) >= limit)
    assert cyc.stats().saturation_fraction == 1.0
    vel = ControlCycle(Constant(np.full(7, 100.0), output='velocity'), panda)
    vel.activate()
    np.testing.assert_allclose(vel.step(state(panda, 0.0)).command, panda.velocity_limit)


def test_loop_rate_and_metrics_in_state_time(panda, dyn):
    cyc = ControlCycle(pd(dyn), panda)
    cyc.activate()
    cyc.offer(JointReference.hold(panda.home + 0.01))
    for k in range(RATE_WINDOW + 50):
        out = cyc.step(state(panda, k * 2e-3))
    st = cyc.stats()
    assert st.loop_rate == pytest.approx(500.0, rel=1e-9)
    assert st.cycles == RATE_WINDOW + 50
    assert st.error_max == pytest.approx(0.01, rel=1e-9)
    assert st.error_rms == pytest.approx(np.linalg.norm(out.error), rel=1e-9)


def test_references_are_routed_by_the_law_kind(panda):
    law = OperationalSpace(panda)
    cyc = ControlCycle(law, panda)
    posture = JointReference.hold(panda.home + 0.1)
    assert cyc.offer(posture) == 'posture'
    assert cyc.offer(TaskReference(position=np.zeros(3))) == 'reference'
    joint = ControlCycle(Constant(np.zeros(7)), panda)
    assert joint.offer(TaskReference(position=np.zeros(3))) == 'ignored'
    assert joint.offer(posture) == 'reference'
    # The posture reaches the law at the first cycle after the hand-over.
    cyc.activate()
    cyc.step(state(panda, 0.0))
    cyc.offer(posture)
    cyc.step(state(panda, DT))
    np.testing.assert_array_equal(law.posture.q, posture.q)
    assert cyc.posture is posture


def test_a_reference_stamped_ahead_waits_for_the_state_of_its_stamp(panda, dyn):
    """Lockstep: the generator publishes each set-point one period (2 ms) ahead; the cycle
    uses it from the state of its stamp on, never one state early."""
    cyc = ControlCycle(pd(dyn), panda)
    cyc.ahead = 3 * 2e-3
    cyc.activate()
    cyc.step(state(panda, 0.0))
    refs = {k: JointReference.hold(panda.home + 0.01 * k) for k in range(1, 5)}
    cyc.offer(refs[1], 0.0)                         # the set-point of t = 0, already due
    cyc.offer(refs[2], 2e-3)                        # published at t = 0 for t = 2 ms
    used = [cyc.step(state(panda, 1e-3)).reference]
    cyc.offer(refs[3], 4e-3 + 1e-9)                 # stamps a few ns off the state grid
    used += [cyc.step(state(panda, t)).reference for t in (2e-3, 3e-3, 4e-3)]
    for got, k in zip(used, (1, 2, 2, 3)):
        np.testing.assert_allclose(got, refs[k].q)
    # Further ahead than ``ahead`` (another clock): taken at once, as without it.
    cyc.offer(refs[4], 1.0)
    np.testing.assert_allclose(cyc.step(state(panda, 5e-3)).reference, refs[4].q)
    # Without ``ahead`` a reference stamped later is the next cycle's.
    plain = ControlCycle(pd(dyn), panda)
    plain.activate()
    plain.step(state(panda, 0.0))
    plain.offer(refs[2], 2e-3)
    np.testing.assert_allclose(plain.step(state(panda, 1e-3)).reference, refs[2].q)


def test_a_set_point_published_again_changes_nothing(panda, dyn):
    """Lockstep: the generator paced by /clock publishes its window ahead again when a new
    controller becomes active; the active one keeps what it has (no step back in time)."""
    cyc = ControlCycle(pd(dyn), panda)
    cyc.ahead = AHEAD_SPAN
    cyc.activate()
    cyc.step(state(panda, 0.0))
    refs = {k: JointReference.hold(panda.home + 0.01 * k) for k in range(1, 60)}
    for k in range(1, 51):                          # a 0.1 s burst ahead, 2 ms apart
        assert cyc.offer(refs[k], 2e-3 * k) == 'reference'
    used = [cyc.step(state(panda, 1e-3 * j)).reference for j in range(1, 8)]
    for k in range(2, 51):                          # published again from 4 ms on
        assert cyc.offer(JointReference.hold(panda.home - 1.0), 2e-3 * k) == (
            'reference' if k == 50 else 'old')
    used += [cyc.step(state(panda, 1e-3 * j)).reference for j in range(8, 12)]
    for got, j in zip(used, range(1, 12)):
        np.testing.assert_allclose(got, refs[j // 2].q if j >= 2 else panda.home)
    # The same stamp again (the newest) is taken, and waits for its state as before.
    np.testing.assert_allclose(cyc.step(state(panda, 0.1)).reference, panda.home - 1.0)
    # After a reset every stamp counts again.
    cyc.forget_references()
    assert cyc.offer(refs[3], 6e-3) == 'reference'
    # A reference stamped far ahead (a careless publisher) is taken at once and blocks no
    # later set-point; one stamped ahead but not yet due waits.
    far = JointReference.hold(panda.home + 0.3)
    assert cyc.offer(far, 1e6) == 'reference'
    assert cyc.offer(refs[5], 0.2) == 'reference'
    np.testing.assert_allclose(cyc.step(state(panda, 0.199)).reference, far.q)
    np.testing.assert_allclose(cyc.step(state(panda, 0.2)).reference, refs[5].q)
    # Without ``ahead`` (real time) nothing is dropped.
    plain = ControlCycle(pd(dyn), panda)
    plain.offer(refs[5], 0.5)
    assert plain.offer(refs[4], 0.4) == 'reference'


def test_before_any_state_set_points_ahead_wait_for_the_first_state(panda, dyn):
    """A controller activated in lockstep may get the generator's window ahead (up to 0.1 s)
    before its first state: the first state decides which set-point and posture hold."""
    law = OperationalSpace(panda)
    cyc = ControlCycle(law, panda)
    cyc.ahead = AHEAD_SPAN
    postures = {k: JointReference.hold(panda.home + 0.01 * k) for k in range(10)}
    for k in range(10):                             # stamps 0.100 .. 0.118 s
        assert cyc.offer(postures[k], 0.1 + 2e-3 * k) == 'posture'
    assert cyc.pending_posture is None              # none taken before a state
    cyc.observe(0.104)
    np.testing.assert_allclose(cyc.pending_posture.q, postures[2].q)
    cyc.activate()
    cyc.step(state(panda, 0.105))                   # the hand-over holds its configuration
    cyc.step(state(panda, 0.106))                   # then the posture of 0.106 s, not later
    np.testing.assert_allclose(law.posture.q, postures[3].q)


def test_references_waiting_for_their_state_are_dropped_by_a_reset_or_once_old(panda, dyn):
    cyc = ControlCycle(pd(dyn), panda)
    cyc.ahead = 6e-3
    cyc.activate()
    cyc.step(state(panda, 0.0))
    early = JointReference.hold(panda.home + 0.1)
    cyc.offer(early, 2e-3)
    cyc.forget_references()                         # a sim reset
    np.testing.assert_allclose(cyc.step(state(panda, 2e-3)).reference, panda.home)
    cyc.offer(early, 4e-3)
    q = panda.home + 0.02
    out = cyc.step(state(panda, 1e-3, q))           # time went back: restart, drop it
    out = cyc.step(state(panda, 4e-3, q))
    np.testing.assert_allclose(out.reference, q)
    # One that waited past ``ahead`` (the node stopped taking states meanwhile) is old.
    cyc.offer(early, 6e-3)
    cyc.observe(1.0)
    assert cyc.pending_reference is None
    # A task set-point waiting while the law becomes a joint law is not taken.
    task = ControlCycle(OperationalSpace(panda), panda)
    task.ahead = 6e-3
    task.observe(0.0)
    assert task.offer(TaskReference(position=np.zeros(3)), 2e-3) == 'reference'
    task.set_law(pd(dyn))
    task.observe(2e-3)
    assert task.pending_reference is None


def test_task_measurement_reads_the_laws_own_kinematics(panda, dyn):
    rng = np.random.default_rng(3)
    law = OperationalSpace(panda)
    cyc = ControlCycle(law, panda)
    q, dq = panda.home + rng.normal(size=7) * 0.1, rng.normal(size=7) * 0.2
    pose = dyn.ee_pose(panda.home)
    ref = TaskReference(pose.translation + 0.02, pose.rotation, twist=np.full(6, 0.1))
    cyc.activate()
    cyc.offer(ref)
    out = cyc.step(state(panda, 0.0, q, dq))
    p = dyn.ee_pose(q)
    np.testing.assert_allclose(out.error[:3], ref.position - p.translation, atol=1e-12)
    np.testing.assert_allclose(out.error[3:], so3_error(ref.rotation, p.rotation), atol=1e-12)
    np.testing.assert_allclose(out.error_rate, ref.twist - dyn.jacobian(q) @ dq, atol=1e-12)


def test_the_sensor_wrench_reaches_the_law_in_world_axes_at_the_ee(panda, dyn):
    """SensorWrench (flange frame) and the world-aligned vector give the same torque."""
    q = panda.home + 0.1
    pose = dyn.ee_pose(q)
    ref = TaskReference(pose.translation, pose.rotation, wrench=np.array([0, 0, -5.0, 0, 0, 0]),
                        motion_axes=np.array([1, 1, 0, 1, 1, 1], bool))
    w_s = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    data = panda.model.createData()
    pin.framesForwardKinematics(panda.model, data, q)
    s, e = data.oMf[panda.flange_frame_id], data.oMf[panda.ee_frame_id]
    w_world = transform_wrench(w_s, s.rotation, s.translation, e.translation)
    taus = []
    for w in (SensorWrench(w_s), w_world):
        law = HybridMotionForce(panda)
        law.reset(state(panda, 0.0, q))
        taus.append(law.update(0.0, state(panda, 0.0, q), ref, w))
    np.testing.assert_allclose(taus[0], taus[1], atol=1e-9)


def test_without_the_wrench_the_cycle_holds_the_pose_and_resumes(panda, dyn):
    """Missing: a quiet hold for wrench_timeout, then a counted hold with the fallback law; a
    fresh wrench restarts the law; a stale one holds again."""
    fallback = []

    def make_fallback():
        fallback.append(HybridMotionForce(panda))
        return fallback[-1]

    law = HybridMotionForce(panda)
    cyc = ControlCycle(law, panda, wrench_timeout=0.01, fallback=make_fallback)
    pose = dyn.ee_pose(panda.home)
    cyc.offer(TaskReference(pose.translation + 0.05, pose.rotation))
    cyc.activate()
    for k in range(10):                              # within wrench_timeout: quiet
        cyc.step(state(panda, k * DT))
    assert not cyc.holding_without_wrench and cyc.wrench_holds == 0 and len(fallback) == 1
    out = cyc.step(state(panda, 0.02))
    assert cyc.holding_without_wrench and cyc.wrench_holds == 1
    # The hold answers the measured pose (not the reference 5 cm away): only gravity.
    np.testing.assert_allclose(out.command, dyn.gravity(panda.home), atol=1e-9)
    cyc.set_wrench(np.zeros(6), 0.021)
    cyc.step(state(panda, 0.021))
    assert not cyc.holding_without_wrench
    cyc.step(state(panda, 0.04))                     # the wrench is 19 ms old now
    assert cyc.holding_without_wrench and cyc.wrench_holds == 2


def test_restarts_after_wrench_holds_keep_the_hand_over_posture(panda):
    """Issue 15's drift at rest: every restart of a wrench law (after a wrench hold, a gain
    change) used to hold the configuration of that moment in the null space, so the posture
    ratcheted along with whatever had moved the arm. It stays the hand-over's."""
    fallbacks = []

    def make_fallback():
        fallbacks.append(OperationalSpace(panda))
        return fallbacks[-1]

    law = CartesianImpedance(panda, stiffness=500.0)
    cyc = ControlCycle(law, panda, wrench_timeout=0.01, fallback=make_fallback)
    cyc.activate()
    cyc.set_wrench(np.zeros(6), 0.0)
    cyc.step(state(panda, 0.0))
    q1 = panda.home + np.array([0.05, -0.03, 0.04, 0.02, -0.05, 0.03, 0.06])
    cyc.step(state(panda, 0.03, q1))                 # the wrench is 30 ms old: a hold at q1
    assert cyc.holding_without_wrench
    pull = fallbacks[0].posture_kp * (panda.home - q1)
    np.testing.assert_allclose(fallbacks[0].posture_acceleration(), pull, atol=1e-9)
    cyc.set_wrench(np.zeros(6), 0.031)
    cyc.step(state(panda, 0.031, q1))                # fresh: the law restarts at q1
    assert not cyc.holding_without_wrench and cyc.wrench_holds == 1
    np.testing.assert_allclose(law.posture_acceleration(), law.posture_kp * (panda.home - q1),
                               atol=1e-9)
    stiffer = CartesianImpedance(panda, stiffness=800.0)
    cyc.set_law(stiffer, restart=True)               # a gain change restarts it too
    stiffer.update(0.031, state(panda, 0.031, q1), cyc.reference, np.zeros(6))
    np.testing.assert_allclose(stiffer.posture_acceleration(),
                               stiffer.posture_kp * (panda.home - q1), atol=1e-9)


def test_a_new_law_keeps_the_posture_and_restarts_when_commanding(panda):
    cyc = ControlCycle(OperationalSpace(panda), panda)
    cyc.activate()
    cyc.step(state(panda, 0.0))
    posture = JointReference.hold(panda.home + 0.1)
    cyc.offer(posture)
    cyc.step(state(panda, DT))
    new = OperationalSpace(panda, natural_frequency=30.0)
    cyc.set_law(new, restart=True)
    assert new.posture is not None and np.array_equal(new.posture.q, posture.q)
    assert cyc.law is new


def test_running_metrics_restart_when_the_error_changes_size():
    m = RunningMetrics()
    m.update(np.ones(7))
    m.update(np.ones(7))
    m.update(np.full(6, 2.0))
    assert m.count == 1 and m.n == 6 and m.rms_norm == pytest.approx(np.sqrt(24.0))


# -- lockstep input sync (ReferenceSync) -----------------------------------------------------

P = 0.002       # the generator's period (500 Hz) against 1 kHz states


def test_sync_before_the_generator_said_anything_waits_only_after_a_reference():
    sync = ReferenceSync(P)
    assert not sync.hold_back('s0', 0.0)             # no reference ever: answered at once
    assert sync.arrived(0.0) is None
    assert not sync.hold_back('s1', 0.001)           # the set-point of 0 still covers 1 ms
    assert sync.hold_back('s2', 0.002)               # 2 ms: its set-point is due
    assert sync.arrived(0.0) is None                 # a repeat: too old for the 2 ms state
    assert sync.arrived(0.002) == 's2' and sync.waiting is None


def test_sync_waits_for_the_first_set_point_of_a_stream_and_not_after_its_end():
    sync = ReferenceSync(P)
    assert sync.stream(0.010) is None                # streaming from 10 ms on
    assert not sync.hold_back('s9', 0.009)           # before the stream: nothing to wait for
    assert sync.hold_back('s10', 0.010)              # the stream's first set-point is due
    assert sync.arrived(0.010) == 's10'
    assert not sync.hold_back('s11', 0.011)
    assert sync.hold_back('s12', 0.012)
    assert sync.arrived(0.012) == 's12'
    # The generator yielded after its set-point of 12 ms; before it says so, 14 ms waits ...
    assert sync.hold_back('s14', 0.014) is True
    assert sync.stream(0.010, 0.012) == 's14'        # ... and is released when it does
    assert not sync.hold_back('s16', 0.016)          # idle: never waits
    # A new stream from 20 ms: its states wait again, the old stamps count for nothing.
    sync.stream(0.020)
    assert sync.hold_back('s20', 0.020) and sync.arrived(0.020) == 's20'


def test_after_a_reset_the_set_points_of_the_next_ahead_span_are_ignored_and_not_waited_for():
    """The generator may have published set-points up to 0.2 s ahead for the old state
    (paced by /clock); after a reset those stamped in the AHEAD_SPAN after it are ignored
    (the controller holds the reset state), and its states answer without waiting."""
    sync = ReferenceSync(P)
    sync.stream(0.0)
    sync.arrived(0.900)
    sync.forget(reset=0.901)
    assert sync.blackout == (0.901, 0.901 + AHEAD_SPAN)
    assert sync.ignores(0.901) and sync.ignores(1.0) and not sync.ignores(0.901 + AHEAD_SPAN)
    assert not sync.ignores(0.9)                     # (before the reset: old anyway)
    assert not sync.hold_back('s', 0.901) and not sync.hold_back('s', 1.15)
    assert sync.hold_back('s', 0.901 + AHEAD_SPAN)   # from there on the stream counts again
    assert sync.arrived(0.901 + AHEAD_SPAN) == 's'
    # Without a period (real time) a reset ignores nothing.
    plain = ReferenceSync(0.0)
    plain.forget(reset=1.0)
    assert plain.blackout is None and not plain.ignores(1.1)


def test_sync_without_a_period_never_waits_for_references():
    sync = ReferenceSync(0.0)
    sync.stream(0.0)
    sync.arrived(0.0)
    assert not sync.hold_back('s', 1.0)


def test_sync_waits_for_the_wrench_of_the_state_and_forget_drops_every_stamp():
    sync = ReferenceSync(0.0)
    sync.wrench = True
    assert sync.hold_back('s0', 0.0)                 # no wrench yet
    assert sync.wrench_arrived(0.0) == 's0'
    assert sync.hold_back('s1', 0.001)               # the wrench of 0 is not the state's
    assert sync.wrench_arrived(0.001) == 's1'
    sync.wrench_arrived(0.002)                       # the wrench came first
    assert not sync.hold_back('s2', 0.002)
    sync.forget()
    assert sync.latest is None and sync.latest_wrench is None and sync.waiting is None
    assert sync.hold_back('s3', 0.003)


def test_a_deferred_measurement_is_the_same_and_comes_with_finish(panda, dyn):
    """A node sends the command first (step(defer=True)) and measures after (finish): the
    same command, the same numbers, and the metrics count the cycle only then."""
    ref = JointReference.hold(panda.home + 0.01)
    now, later = ControlCycle(pd(dyn), panda), ControlCycle(pd(dyn), panda)
    for cyc in (now, later):
        cyc.activate()
        cyc.step(state(panda, 0.0))
        cyc.offer(ref)
    a = now.step(state(panda, DT, panda.home + 0.002))
    b = later.step(state(panda, DT, panda.home + 0.002), defer=True)
    np.testing.assert_array_equal(a.command, b.command)
    assert b.error.size == 0 and later.cycles == now.cycles - 1
    later.finish()
    np.testing.assert_array_equal(a.error, b.error)
    np.testing.assert_array_equal(a.reference, b.reference)
    assert later.cycles == now.cycles and later.stats() == now.stats()
    later.finish()                                  # nothing left: no second count
    assert later.cycles == now.cycles
    # A step left unfinished is measured by the next step, before that one changes anything.
    c = later.step(state(panda, 2 * DT, panda.home), defer=True)
    later.step(state(panda, 3 * DT, panda.home))
    np.testing.assert_allclose(c.error, ref.q - panda.home)
