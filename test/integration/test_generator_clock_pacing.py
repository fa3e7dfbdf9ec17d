"""sync_to_states paced by /clock: the generator leaves /joint_states while nothing needs it.

A lockstep sim publishes /clock every ``clock_divider`` periods with a state's stamp. Here the
test plays that sim: 1 kHz states, /clock every 20 ms on a state, set-points at 500 Hz. The
checks: the generator drops its /joint_states subscription; it publishes every set-point of
the 2 ms grid exactly once, up to two clock periods and one set-point period ahead, each the
trajectory sampled at its stamp; a goal starts after what is already published; a new active
controller gets the window again; a pose goal stays on the clock; a joint goal after it is
refused until the states, subscribed again, take over without publishing a stamp twice.
"""

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock

from robot_interfaces_msgs.msg import SimStatus

from robot_control_py import names
from robot_control_py.laws.base import JointReference
from robot_control_py.trajectory.scenario import Planner, joint_goal

from conftest import spin_until
from test_trajectory_generator import _ns, _send_stamped, _trajectory, HOME, Rig

pytestmark = pytest.mark.ros

MS = 1_000_000
S0 = 100 * 10 ** 9              # sim time of the first state, ns
CLOCK_EVERY = 20 * MS
STEP = 2 * MS                   # 500 Hz set-points
LEAD = 2 * CLOCK_EVERY + STEP


def _clock(rig, ns):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = ns // 10 ** 9, ns % 10 ** 9
    rig.clock.publish(msg)
    assert spin_until(rig.ex, lambda: rig.gen._clock_ns == ns, timeout=5.0, step=0.001)
    rig.flush()


def _stamps(msgs):
    return [_ns(m.header.stamp) for m in msgs]


def _grid(first, last):
    return list(range(first, last + 1, STEP))


def test_the_clock_paces_the_same_grid_and_the_states_take_over_without_repeats(executor):
    rig = Rig(executor, drive_clock=False, sync_to_states=True, rate=500.0, yield_after=-1.0)
    status = rig.node.create_publisher(SimStatus, names.SIM_STATUS, 10)
    _send_stamped(rig, S0, HOME, True)
    target = HOME + [0.2, -0.1, 0.0, 0.1, 0.0, 0.1, 0.2]
    assert rig.joint_goal(_trajectory([(0.3, target)])).accepted
    planned = Planner('joint').replace(joint_goal([0.3], [target], method='quintic'),
                                       S0 * 1e-9, JointReference.hold(HOME))
    # States at 1 kHz, /clock with the states of 0 and 20 ms: from the second clock on
    # the clock paces.
    _clock(rig, S0)
    for k in range(1, 21):
        _send_stamped(rig, S0 + k * MS, HOME + 1e-6 * k, False)
    assert not rig.gen.clock_paced
    _clock(rig, S0 + CLOCK_EVERY)
    assert rig.gen.clock_paced
    assert spin_until(executor, lambda: rig.states.get_subscription_count() == 0)
    end = S0 + CLOCK_EVERY + LEAD
    assert _stamps(rig.joint) == _grid(S0, end)      # each stamp once, none missing
    assert _stamps(rig.task) == _grid(S0, end)
    samples = rig.joint_since(S0 * 1e-9 + 1e-6)
    for t, q, dq, _ in samples:
        ref = planned.reference(t)
        np.testing.assert_allclose(q, ref.q, atol=1e-12)
        np.testing.assert_allclose(dq, ref.dq, atol=1e-12)
    # The next clock: the window moves on by one clock period.
    _clock(rig, S0 + 2 * CLOCK_EVERY)
    end = S0 + 2 * CLOCK_EVERY + LEAD
    assert _stamps(rig.joint) == _grid(S0, end)
    # A goal now starts after the set-points already out.
    second = HOME + [0.05, 0.0, 0.05, 0.0, 0.05, 0.0, 0.05]
    assert rig.joint_goal(_trajectory([(0.5, second)])).accepted
    t0 = (end + STEP) * 1e-9
    follow = Planner('joint').replace(joint_goal([0.5], [second], method='quintic'), t0,
                                      planned.reference(t0))
    _clock(rig, S0 + 3 * CLOCK_EVERY)
    new_end = S0 + 3 * CLOCK_EVERY + LEAD
    assert _stamps(rig.joint) == _grid(S0, new_end)
    for t, q, dq, _ in rig.joint_since(t0):
        np.testing.assert_allclose(q, follow.reference(t).q, atol=1e-12)
    for t, q, _, _ in rig.joint_since(S0 * 1e-9):
        if t < t0 - 1e-9:
            np.testing.assert_allclose(q, planned.reference(t).q, atol=1e-12)
    # The sim switches the active controller: the window goes out again (from one set-point
    # before the clock) for the new one, which subscribes only then.
    status.publish(SimStatus(activation=1))
    assert spin_until(executor, lambda: rig.gen._activation == 1)
    count, task_count = len(rig.joint), len(rig.task)
    status.publish(SimStatus(activation=2))
    assert spin_until(executor, lambda: len(rig.joint) > count)
    rig.flush()
    window = _grid(S0 + 3 * CLOCK_EVERY - STEP, new_end)
    assert _stamps(rig.joint[count:]) == window
    assert _stamps(rig.task[task_count:]) == window
    del rig.joint[count:], rig.task[task_count:]
    # A pose goal from the set-point needs no measured state: it stays on the clock, its
    # set-points on the same grid from the next stamp on.
    p = rig.task[-1].pose.position
    o = rig.task[-1].pose.orientation
    assert rig.pose_goal([p.x, p.y, p.z - 0.01], [o.x, o.y, o.z, o.w], 1.5).accepted
    pose_t0 = new_end + STEP
    _clock(rig, S0 + 4 * CLOCK_EVERY)
    assert rig.gen.clock_paced and rig.states.get_subscription_count() == 0
    pose_end = S0 + 4 * CLOCK_EVERY + LEAD
    assert _stamps(rig.task) == _grid(S0, pose_end)
    traj, origin = rig.gen._planners['task'].trajectory, rig.gen._origin_ns
    assert traj.t0 == pytest.approx((pose_t0 - origin) * 1e-9, abs=1e-12)
    pose_msgs = rig.task_since(pose_t0 * 1e-9)
    assert _stamps(pose_msgs) == _grid(pose_t0, pose_end)
    for m in pose_msgs:                 # the pose trajectory sampled at each stamp
        ref = traj.reference((_ns(m.header.stamp) - origin) * 1e-9)
        got = m.pose.position
        np.testing.assert_allclose([got.x, got.y, got.z], ref.position, atol=1e-12)
    # A joint goal after it would start from the measured state, which the clock pacing no
    # longer takes: it is refused ("send the goal again"), the generator subscribes and the
    # first state hands the pacing back; the states publish no stamp twice, and a /clock
    # does not take the pacing over again until a goal is committed.
    refused = rig.joint_goal(_trajectory([(0.5, HOME)]))
    assert not refused.accepted and 'send the goal again' in refused.message
    assert spin_until(executor, lambda: rig.states.get_subscription_count() > 0)
    seen = len(rig.task)
    for k, ns in enumerate(range(S0 + 4 * CLOCK_EVERY + MS, pose_end + 4 * MS + 1, MS)):
        _send_stamped(rig, ns, HOME - 1e-6 * k, False)
    assert not rig.gen.clock_paced
    # Nothing until the state of the last stamp the clock published, then one set-point
    # ahead at each due state.
    assert _stamps(rig.task[seen:]) == [pose_end + STEP + k * STEP for k in range(3)]
    _clock(rig, pose_end + 4 * MS)
    assert not rig.gen.clock_paced
    stamps = _stamps(rig.task)
    assert len(stamps) == len(set(stamps)) and stamps == sorted(stamps)
    # Sent again, it starts from the latest measured state (not the one of the clock's
    # start, 1e-4 rad away).
    assert rig.joint_goal(_trajectory([(0.5, HOME + 0.1)])).accepted
    start = rig.gen.measured[0].copy()
    _send_stamped(rig, pose_end + 5 * MS, start, False)
    _send_stamped(rig, pose_end + 6 * MS, start, False)
    first = rig.joint_since((pose_end + 4 * MS) * 1e-9)[0]
    np.testing.assert_allclose(first[1], start, atol=2e-6)


def test_a_clock_off_the_sims_period_ends_the_clock_pacing(executor):
    """A /clock that jumps (a careless or hostile publisher) publishes nothing ahead: the
    generator goes back to the states, from the last stamp it published."""
    rig = Rig(executor, drive_clock=False, sync_to_states=True, rate=500.0, yield_after=-1.0)
    _send_stamped(rig, S0, HOME, True)
    _clock(rig, S0)
    for k in range(1, 21):
        _send_stamped(rig, S0 + k * MS, HOME + 1e-6 * k, False)
    _clock(rig, S0 + CLOCK_EVERY)
    assert rig.gen.clock_paced
    end = S0 + CLOCK_EVERY + LEAD
    assert _stamps(rig.joint) == _grid(S0, end)
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = (S0 + 10 ** 9) // 10 ** 9, 0     # 1 s ahead
    rig.clock.publish(msg)
    assert spin_until(executor, lambda: not rig.gen.clock_paced)
    rig.flush()
    assert _stamps(rig.joint) == _grid(S0, end)      # nothing more ahead
    assert spin_until(executor, lambda: rig.states.get_subscription_count() > 0)
    # The states take over from the last stamp published.
    for k, ns in enumerate(range(S0 + 21 * MS, end + 2 * MS + 1, MS)):
        _send_stamped(rig, ns, HOME - 1e-6 * k, False)
    assert _stamps(rig.joint) == _grid(S0, end + 2 * STEP)
