"""Switching live through all five controllers during a moving trajectory (issue 6).

One process, one EventsExecutor (``robot_control_py.testing.SimRig``): the sim (lockstep:
it steps when the active controller has answered the current /joint_states stamp, so the run
is deterministic), the trajectory generator in sim time (a joint via-point motion;
``publish_task_reference_for_joint_goals`` true, so the task-space controllers follow the
forward kinematics of the same joint set-point and take the joint set-point as their
null-space posture), the five controllers with their default parameters and a probe that
records everything. Control is handed over with ``SimRig.activate``:
``node.set_parameters([Parameter('active', value=True)])``, what
``ros2 param set /<controller> active true`` does.

The hybrid controller moves in free space here: the generator's task reference for a joint
goal has every axis motion-controlled (``motion_axes`` all true) and a zero wrench, so the
hybrid law has no force axis (A empty, P = I) and is plain operational-space motion control;
the measured wrench (zero in free space) is there, as the law requires.
"""


import numpy as np
import pytest
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robot_control_py import names
from robot_control_py.laws.base import RobotState
from robot_control_py.model import load_robot
from robot_control_py.testing import SimRig
from conftest import stamp

pytestmark = pytest.mark.ros

DT = 1e-3
ROBOT = load_robot('panda')
HOME = ROBOT.home.copy()
LIMIT = ROBOT.effort_limit
#: The five controllers, joint_pid first.
CLASSES = names.CONTROLLERS
#: Via points of the motion (time from the goal, offset from home), rad: every joint moves
#: all the time (peak speeds about 0.5 rad/s).
VIA = [(0.8, [0.25, 0.15, 0.2, 0.25, 0.2, -0.2, 0.3]),
       (1.6, [-0.1, 0.3, -0.1, 0.1, -0.2, 0.1, -0.2]),
       (2.4, [0.0] * 7)]
#: Switches (time from the goal, controller to activate); joint_pid starts in control.
SWITCHES = [(0.3, names.COMPUTED_TORQUE), (0.7, names.TASK_SPACE),
            (1.1, names.HYBRID_FORCE), (1.5, names.IMPEDANCE), (1.9, names.JOINT_PID)]
#: Non-default parameters: the impedance controller tracks a moving reference with the task
#: acceleration feedforward (its default is a pure spring-damper around the reference).
PARAMS = {names.IMPEDANCE: [Parameter('feedforward', value=True)]}
#: Tracking bound of the model-based laws (exact model), rad per joint: what is left is the
#: sampled loop (the torque of state k acts over the next 1 ms) and, for the task-space laws,
#: the null-space posture servo; about 1 mrad here, bounded by 3 mrad.
MODEL_BOUND = 3e-3


class Rig(SimRig):
    """Sim + generator + the five controllers + a probe on one EventsExecutor (the harness,
    robot_control_py.testing); the generator runs its timer on /clock (no sync_to_states)."""

    def __init__(self):
        super().__init__(controllers=CLASSES, generator=True, active=False, params={
            names.TRAJECTORY: [Parameter('use_sim_time', value=True),
                               Parameter('sync_to_states', value=False),
                               Parameter('publish_task_reference_for_joint_goals',
                                         value=True)],
            **PARAMS})
        self.gen = self.generator
        self.references = self.joint_references
        self.goal_pub = self.probe.create_publisher(JointTrajectory, names.JOINT_GOAL_TOPIC, 10)

    def send_goal(self):
        msg = JointTrajectory(joint_names=list(ROBOT.joint_names))
        for t, offset in VIA:
            pt = JointTrajectoryPoint(positions=[float(v) for v in HOME + np.array(offset)])
            pt.time_from_start.sec = int(t)
            pt.time_from_start.nanosec = int(round((t - int(t)) * 1e9))
            msg.points.append(pt)
        self.goal_pub.publish(msg)


@pytest.fixture
def rig():
    r = Rig()
    try:
        yield r
    finally:
        r.close()


def fresh_demand(node, state_msg, wrench=None):
    """What the node's own law demands at its first cycle after an activation at
    ``state_msg``: a fresh copy of the law (the node's parameters), reset there, answering the
    handed-over set-point (the generator's latest streamed reference, which the node records
    as ``handover_reference``), with the measured wrench if it uses one."""
    state = RobotState(stamp(state_msg), np.array(state_msg.position),
                       np.array(state_msg.velocity), np.array(state_msg.effort))
    law = node.make_law(node.params.values(), node.model)
    law.reset(state)
    if getattr(node, 'USES_WRENCH', False):
        wrench = np.zeros(6) if wrench is None else wrench
    assert node.handover_reference is not None
    return np.asarray(law.update(state.t, state, node.handover_reference, wrench))


def test_switching_through_all_five_controllers_during_a_motion(rig):
    """joint_pid -> computed_torque -> task_space -> hybrid_force -> impedance -> joint_pid,
    one switch every 0.4 s of a 2.4 s via-point motion. After each switch:

    (a) only the new controller's commands are applied: the sim names it (its active
        controller, /active_controller, /sim/status), the old one's ``active`` went false
        and it stops commanding (at most the two states after the switch are still answered
        before the announcement reaches it; the sim ignores those), and every /joint_states
        effort after the switch is the new controller's command for the previous state
        (clipped);
    (b) bumpless: the first torque applied by the new controller is, to 1e-8 N m, what its
        own law demands at the switch state x_s, i.e. a fresh copy of the law (the node's
        parameters) reset at x_s and holding x_s (``fresh_demand``). So the effort jump is
        bounded by what the new law demands, |tau_after - tau_before| <=
        |tau_new(x_s) - tau_before| + 1e-8 N m per joint, with nothing added by the
        hand-over (no stale integrator, no old set-point). The base holds the measured
        position at rest until the generator's next set-point (1-2 ms), so on a moving arm
        that first demand includes braking, -Kd times the velocity (30-56 N m here for one
        period; the test prints the jumps and the torque change 10 ms later, 1-6 N m);
    (c) tracking continues: the joint error against the streamed set-point never exceeds
        its value at the switch plus twice the controller's bound (the braking hand-over
        disturbs the motion for a few ms), and over the last 100 ms before
        the next switch it is below that bound: ``MODEL_BOUND`` (3 mrad) for the model-based
        laws (the task-space ones follow the set-point through their null-space posture),
        and for PD + gravity 1.5 times its quasi-static lag kp^-1 (M ddq_d + C dq_d + b dq_d)
        (derivative on the error: no ramp error) plus ``MODEL_BOUND``.
    """
    r = rig
    assert r.spin_until(lambda: r.states and r.gen.measured is not None)
    r.activate(names.JOINT_PID)
    r.run_until_time(r.sim_time() + 0.05)
    assert r.spin_until(lambda: r.gen.count_subscribers(names.JOINT_GOAL_TOPIC) > 0
                        and r.goal_pub.get_subscription_count() > 0)
    n_ref = len(r.references)
    r.send_goal()
    # The goal starts on the generator's next tick: its first moving set-point.
    assert r.spin_until(lambda: any(np.abs(np.array(m.points[0].velocities)).max() > 0
                                    for m in r.references[n_ref:]))
    t_goal = stamp(next(m for m in r.references[n_ref:]
                        if np.abs(np.array(m.points[0].velocities)).max() > 0))
    switches = []            # (name, previous, first applied command)
    previous = names.JOINT_PID
    for t_rel, name in SWITCHES:
        r.run_until_time(t_goal + t_rel)
        n_cmd = len(r.commands)
        r.activate(name)
        switches.append((name, previous, n_cmd))
        old = r.controllers[previous]
        assert old.get_parameter('active').value is False and not old.commanding
        assert r.sim._active == name
        assert r.spin_until(lambda: r.status and r.status[-1].active_controller == name)
        previous = name
    r.run_until_time(t_goal + 2.3)

    by_stamp = {round(stamp(s) / DT): s for s in r.states}
    ref_t = np.array([stamp(m) for m in r.references])
    ref_q = np.array([m.points[0].positions for m in r.references])
    ref_dq = np.array([m.points[0].velocities for m in r.references])
    ref_ddq = np.array([m.points[0].accelerations for m in r.references])

    def joint_error(k):
        """|q_d(t_k) - q_k| per joint; the 500 Hz set-point extrapolated to t_k."""
        s = by_stamp[k]
        j = np.searchsorted(ref_t, stamp(s) + 1e-9) - 1
        q_d = ref_q[j] + ref_dq[j] * (stamp(s) - ref_t[j])
        return np.abs(q_d - np.array(s.position))

    pid = r.controllers[names.JOINT_PID]
    dyn, kp = pid.model.dyn, pid.law.pid.kp
    # PD + gravity (derivative on the error) has no ramp error; quasi-statically it lags by
    # kp^-1 (M ddq_d + C dq_d + b dq_d) (seed 001, J_eff-scaled gains kp = w^2 J_eff).
    pd_lag = np.array([np.abs((dyn.mass(q) @ a + dyn.nle(q, v) - dyn.gravity(q)
                               + dyn.friction(v)) / kp)
                       for q, v, a in zip(ref_q, ref_dq, ref_ddq)])
    report = []
    for i, (name, old_name, n_cmd) in enumerate(switches):
        new_cmds = [c for c in r.commands[n_cmd:] if c.controller == name]
        # the first command the sim applied: the next state's effort is that command
        first = next(c for c in new_cmds if round(stamp(c) / DT) + 1 in by_stamp and np.allclose(
            by_stamp[round(stamp(c) / DT) + 1].effort, np.clip(c.data, -LIMIT, LIMIT),
            atol=1e-9))
        k_s = round(stamp(first) / DT)
        x_s = by_stamp[k_s]
        t_next = t_goal + (SWITCHES[i + 1][0] if i + 1 < len(SWITCHES) else 2.3)
        k_next = round(t_next / DT)
        # (a) the old controller stopped: it may still answer a state or two before the
        # sim's announcement reaches it (the sim ignores those), nothing later
        late = [round(stamp(c) / DT) - k_s for c in r.commands if c.controller == old_name
                and k_s <= round(stamp(c) / DT) < k_next]
        assert max(late, default=0) <= 2, (old_name, late)
        # every state up to the next switch was stepped with the new controller's command
        cmds = {round(stamp(c) / DT): c for c in new_cmds}
        ks = range(k_s, k_next - 1)
        for k in ks:
            np.testing.assert_allclose(by_stamp[k + 1].effort,
                                       np.clip(cmds[k].data, -LIMIT, LIMIT), atol=1e-9,
                                       err_msg=f'{name} at step {k}')
        # (b) its first command is its law's own demand at x_s, from a fresh reset
        first_state = [m for m in r.controller_states[name] if m.active
                       and round(stamp(m) / DT) == k_s]
        assert first_state and first_state[0].cycles == 1      # the node's first cycle
        demand = fresh_demand(r.controllers[name], x_s)
        np.testing.assert_allclose(first.data, demand, atol=1e-8, err_msg=name)
        tau_before = np.array(x_s.effort)                     # applied over the last period
        tau_after = np.array(by_stamp[k_s + 1].effort)
        jump = np.abs(tau_after - tau_before)
        assert np.all(jump <= np.abs(np.clip(demand, -LIMIT, LIMIT) - tau_before) + 1e-8)
        after_10ms = np.abs(np.array(by_stamp[k_s + 11].effort) - tau_before).max()
        # (c) tracking continues
        errors = np.array([joint_error(k) for k in range(k_s, k_next)])
        if name == names.JOINT_PID:
            j0, j1 = np.searchsorted(ref_t, [stamp(x_s), t_next])
            bound = 1.5 * pd_lag[j0:j1].max(axis=0) + MODEL_BOUND
        else:
            bound = np.full(len(HOME), MODEL_BOUND)
        assert np.all(errors.max(axis=0) <= errors[0] + 2.0 * bound), (name, errors.max(axis=0))
        tail = errors[-100:].max(axis=0)
        assert np.all(tail <= bound), (name, tail, bound)
        report.append(f'{old_name} -> {name}: jump {jump.max():.1f} N m, after 10 ms '
                      f'{after_10ms:.1f} N m; joint error at the switch '
                      f'{errors[0].max() * 1e3:.1f} mrad, max {errors.max() * 1e3:.1f}, last '
                      f'100 ms {tail.max() * 1e3:.2f} (bound {bound.max() * 1e3:.1f})')
    assert r.sim.rejected_commands == 0
    print('\n'.join(report))
