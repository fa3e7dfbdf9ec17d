"""Issue 13.1 (and 14.3): the sim's protective stop.

Hostile commands (full torque on any joint, random torques, a push into a table) never take
a joint more than 0.02 rad out of its range or above 1.05x its speed limit, nor the EE above
its speed limit; the stop latches, says why, applies no command until /sim/recover at rest
or /sim/reset; the active controller sees it and starts again from the measured state; a
controller that trips it twice within stop_repeat_window is deactivated.
"""

import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile
from std_srvs.srv import Trigger

from robot_control_py import names
from robot_interfaces_msgs.msg import JointCommand
from robot_interfaces_msgs.srv import ResetSim
from robot_sim_py.safety import CONTACT, EE_SPEED, POSITION, VELOCITY
from robot_sim_py.sim_core import SimCore

POS_TOL, SPEED_TOL = 0.02, 1.05


def run_hostile(sim, command, seconds=2.0):
    """Step ``sim`` with ``command(k, state)``; return the worst excursions seen."""
    r = sim.robot
    worst_out, worst_ratio, worst_ee = 0.0, 0.0, 0.0
    for k in range(int(seconds / sim.period)):
        sim.step(command(k, sim.state()))
        s = sim.state()
        worst_out = max(worst_out, float(np.max(np.maximum(r.lower - s.q, s.q - r.upper))))
        worst_ratio = max(worst_ratio, float(np.max(np.abs(s.dq) / r.velocity_limit)))
        worst_ee = max(worst_ee, sim.safety.ee_speed(s.q, s.dq))
    return worst_out, worst_ratio, worst_ee


@pytest.mark.sim
@pytest.mark.parametrize('robot', ['panda', 'ur5'])
@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_full_torque_on_any_joint_stays_within_range_and_speed(robot, sign):
    for j in range(SimCore(robot).n):
        sim = SimCore(robot)
        tau = np.zeros(sim.n)
        tau[j] = sign * sim.robot.effort_limit[j]
        out, ratio, ee = run_hostile(sim, lambda k, s: sim.dyn.gravity(s.q) + tau)
        assert sim.stop is not None, (robot, j)
        assert out <= POS_TOL and ratio <= SPEED_TOL, (robot, j, out, ratio)
        assert ee <= SPEED_TOL * sim.safety.limits.max_ee_speed
        assert sim.stop.kind in (POSITION, VELOCITY, EE_SPEED)
        text = sim.stop.text()
        assert 'protective stop' in text and ('rad' in text or 'm/s' in text)


@pytest.mark.sim
def test_random_full_range_torques_never_break_the_limits():
    rng = np.random.default_rng(13)
    for _ in range(8):
        sim = SimCore('panda')
        lim = sim.robot.effort_limit
        taus = rng.uniform(-lim, lim, size=(2000, sim.n))
        out, ratio, ee = run_hostile(sim, lambda k, s: taus[k])
        assert out <= POS_TOL and ratio <= SPEED_TOL and ee <= SPEED_TOL * 1.7


@pytest.mark.sim
def test_the_stop_latches_brakes_and_recovers_only_at_rest():
    sim = SimCore('panda')
    tau = sim.dyn.gravity(sim.robot.home)
    tau[0] += sim.robot.effort_limit[0]
    for _ in range(300):
        sim.step(sim.dyn.gravity(sim.state().q) + (tau - sim.dyn.gravity(sim.robot.home)))
        if sim.stop is not None:
            break
    assert sim.stop is not None and sim.stop.kind == VELOCITY and sim.stop.name == 'panda_joint1'
    assert sim.stop.predicted                       # refused before it happened
    with pytest.raises(ValueError, match='still braking'):
        sim.recover()
    # latched: any command is ignored, the brake stops the arm where it is
    for _ in range(500):
        sim.step(np.full(sim.n, 50.0))
    assert sim.safety.at_rest(sim.state().dq)
    assert np.abs(sim.state().tau - sim.dyn.gravity(sim.state().q)).max() < 1.0
    assert 'panda_joint1' in sim.recover() and sim.stop is None
    q = sim.state().q
    sim.step(sim.dyn.gravity(q))                    # commands apply again
    assert sim.stop is None and np.abs(sim.state().tau - sim.dyn.gravity(q)).max() < 1e-6


@pytest.mark.sim
def test_the_ee_speed_limit_stops_the_arm():
    sim = SimCore('panda', safety={'max_ee_speed': 0.3})
    home = sim.robot.home
    hold = np.array([0.0, 1, 1, 1, 1, 1, 1])

    def sweep(k, s):                                # joint 1 swings the held arm round
        tau = sim.dyn.gravity(s.q) + hold * (400.0 * (home - s.q) - 40.0 * s.dq)
        tau[0] += 20.0
        return tau
    out, ratio, ee = run_hostile(sim, sweep, 1.0)
    assert sim.stop is not None and sim.stop.kind == EE_SPEED
    assert ee <= SPEED_TOL * 0.3 and ratio < 1.0


@pytest.mark.sim
def test_a_contact_force_above_max_contact_force_stops_the_arm():
    probe = SimCore('panda')
    z = probe.ee_position()[2] - probe.robot.spec.contact_radius
    sim = SimCore('panda', surface='table', surface_offset=z, safety={'max_contact_force': 60.0})
    forces = []
    for k in range(3000):
        s = sim.state()
        push = np.array([0.0, 0.0, -min(0.2 * k, 200.0), 0.0, 0.0, 0.0])   # a slow ramp down
        sim.step(sim.dyn.gravity(s.q) + sim.dyn.jacobian(s.q).T @ push - 5.0 * s.dq)
        forces.append(sim.peak_contact_force())
        if sim.stop is not None:
            break
    assert sim.stop is not None and sim.stop.kind == CONTACT, sim.stop
    assert 60.0 < forces[-1] < 1.2 * 60.0
    for _ in range(300):                            # the brake lets go of the table
        sim.step(None)
    assert sim.peak_contact_force() < 60.0


@pytest.mark.sim
def test_limits_can_only_be_narrowed():
    r = SimCore('panda', safety=False).robot
    for bad, why in ((dict(velocity=r.velocity_limit * 2.0), 'velocity limit'),
                     (dict(upper=r.upper + 0.1), 'narrowed'),
                     (dict(max_ee_speed=-1.0), 'max_ee_speed')):
        with pytest.raises(ValueError, match=why):
            SimCore('panda', safety=bad)


# ---------------------------------------------------------------- through the nodes

def _hand_rig(sim_rig_factory, **sim_params):
    """A lockstep sim commanded by hand (active_controller '*') from the rig's probe."""
    rig = sim_rig_factory(params={names.SIM_NODE: {'active_controller': '*', **sim_params}},
                          active=False)
    pub = rig.probe.create_publisher(JointCommand, names.JOINT_COMMANDS, QoSProfile(depth=10))
    assert rig.spin_until(lambda: pub.get_subscription_count() > 0)
    return rig, pub


def _answer(rig, pub, policy, seconds, wall=60.0):
    """Answer every state with ``policy(q, dq)`` for ``seconds`` of sim time."""
    t_end = rig.sim_time() + seconds
    deadline = time.monotonic() + wall
    done = set()
    while rig.sim_time() < t_end - 1e-9 and time.monotonic() < deadline:
        s = rig.states[-1]
        key = (s.header.stamp.sec, s.header.stamp.nanosec)
        if key not in done:
            done.add(key)
            cmd = JointCommand(controller='by_hand', mode=names.EFFORT,
                               data=[float(v) for v in policy(np.array(s.position),
                                                              np.array(s.velocity))])
            cmd.header.stamp = s.header.stamp
            pub.publish(cmd)
        rig.ex.spin_once(timeout_sec=0.01)


@pytest.mark.ros
def test_through_the_node_the_stop_is_reported_and_recovered(sim_rig_factory):
    rig, pub = _hand_rig(sim_rig_factory)
    dyn = rig.sim.core.dyn
    kick = np.zeros(7)
    kick[3] = 87.0
    _answer(rig, pub, lambda q, dq: dyn.gravity(q) + kick, 1.0)
    st = rig.status[-1]
    assert st.protective_stop and st.protective_stops == 1
    assert 'panda_joint' in st.stop_reason and 'rad' in st.stop_reason
    assert "active controller '*'" in st.stop_reason and '/sim/recover' in st.stop_reason
    r = rig.sim.core.robot
    worst = max(np.max(np.abs(np.array(s.velocity)) / r.velocity_limit) for s in rig.states)
    assert worst <= SPEED_TOL
    # at rest after the brake: /sim/recover clears it, commands apply again
    _answer(rig, pub, lambda q, dq: dyn.gravity(q), 1.0)
    res = rig.call(Trigger, names.SRV_RECOVER, Trigger.Request())
    assert res.success and 'panda_joint' in res.message
    assert rig.spin_until(lambda: not rig.status[-1].protective_stop)
    _answer(rig, pub, lambda q, dq: dyn.gravity(q) + 0.02, 0.01)
    prev, last = rig.states[-2], rig.states[-1]      # effort: applied over the last period
    np.testing.assert_allclose(last.effort, dyn.gravity(np.array(prev.position)) + 0.02,
                               atol=1e-9)


@pytest.mark.ros
def test_a_controller_sees_the_stop_restarts_bumplessly_and_a_repeat_offender_is_deactivated(
        sim_rig_factory):
    slow = [0.3] * 7                                # narrowed speed limits, rad/s
    rig = sim_rig_factory(controllers=[names.COMPUTED_TORQUE],
                          params={names.SIM_NODE: {'joint_velocity_limits': slow}})
    ct = rig.controllers[names.COMPUTED_TORQUE]
    home = rig.q
    rig.send_joint_reference(home + 0.2)            # a step the narrowed limits cannot take
    assert rig.run_until(lambda: rig.status[-1].protective_stop, timeout=2.0)
    assert rig.run_until(lambda: rig.controller_state(names.COMPUTED_TORQUE).protective_stop,
                         timeout=1.0)
    assert max(np.abs(np.array(s.velocity)).max() for s in rig.states) <= SPEED_TOL * 0.3
    rig.run_for(1.0)                                # the brake brings it to rest
    activation = ct.switching.activation
    assert rig.call(Trigger, names.SRV_RECOVER, Trigger.Request()).success
    # The controller activates again, from the measured state: it holds there.
    assert rig.run_until(lambda: ct.commanding and ct.switching.activation > activation + 1,
                         timeout=2.0)
    rig.run_for(0.05)
    q_restart = np.array(ct.cycle.handover_reference.q)
    assert np.abs(q_restart - (home + 0.2)).max() > 0.1  # not the old set-point ...
    assert np.abs(rig.q - q_restart).max() < 1e-3      # ... the measured position
    assert not rig.status[-1].protective_stop
    # The same step again: a second stop within stop_repeat_window deactivates it.
    rig.send_joint_reference(q_restart + 0.2)
    assert rig.run_until(lambda: rig.status[-1].protective_stop, timeout=2.0)
    assert 'deactivated' in rig.status[-1].stop_reason
    assert rig.spin_until(lambda: not ct.get_parameter('active').value, timeout=5.0)
    assert rig.sim._active == ''


@pytest.mark.ros
def test_divergence_is_a_protective_stop_that_only_reset_clears(sim_rig_factory):
    rig, pub = _hand_rig(sim_rig_factory)
    with rig.sim.lock:
        rig.sim.core.data.qvel[:] = 1e12             # a state MuJoCo rejects
    _answer(rig, pub, lambda q, dq: np.zeros(7), 0.002, wall=2.0)
    assert rig.spin_until(lambda: rig.status[-1].diverged and rig.status[-1].protective_stop)
    assert 'diverged' in rig.status[-1].stop_reason
    res = rig.call(Trigger, names.SRV_RECOVER, Trigger.Request())
    assert not res.success and '/sim/reset' in res.message
    res = rig.call(ResetSim, names.SRV_RESET, ResetSim.Request(configuration='home'))
    assert res.success
    assert rig.spin_until(lambda: not rig.status[-1].protective_stop)
