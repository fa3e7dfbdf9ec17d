"""The direct loop (a law driving SimCore, no ROS) against theory and against the ROS path.

The loop samples the state, runs the law and applies its output over one period (zero-order
hold). For computed torque with an exact model the sampled error obeys the recursion
``v+ = v - dt (kp e + kd v)``, ``e+ = e + dt v+`` (MuJoCo's semi-implicit Euler), within
``w dt |e0|`` of the continuous ``e0 (1 + w t) exp(-w t)`` (seed 000 error dynamics; seed
002, 11.2.2.2 critically damped response); see test_joint_closed_loop.py for the derivation.
"""

import numpy as np
import pytest

from robot_control_py import design, metrics
from robot_control_py.laws.base import JointReference, TaskReference
from robot_control_py.laws.joint_space import ComputedTorque, JointPID, PDGravity
from robot_control_py.laws.velocity import VelocityLaw
from robot_control_py.model import Dynamics
from robot_sim_py.direct_loop import (DIVERGED, needs_wrench, run, STOPPED_BY_CALLBACK,
                                      sweep)
from robot_sim_py.sim_core import SimCore

from conftest import spin_until

pytestmark = pytest.mark.sim

DT = 1e-3
E0 = np.array([0.1, -0.1, 0.1, 0.1, -0.1, 0.1, 0.1])


@pytest.fixture(scope='module')
def panda():
    sim = SimCore('panda', timestep=DT)
    return sim, Dynamics(sim.robot)


def discrete_error(kp, kd, steps, e0=1.0):
    """The sampled computed-torque error: ZOH acceleration, semi-implicit Euler."""
    out = np.empty(steps + 1)
    e, v = e0, 0.0
    for k in range(steps + 1):
        out[k] = e
        v = v - DT * (kp * e + kd * v)
        e = e + DT * v
    return out


def test_computed_torque_step_decays_as_the_critically_damped_error(panda):
    sim, dyn = panda
    w, home = 20.0, sim.robot.home
    res = run(sim, ComputedTorque(dyn, w * w, 2 * w), JointReference.hold(home), 1.0,
              q0=home - E0)
    assert res.stopped == '' and res.steps == 1000
    t, e = res.t, res.error()
    np.testing.assert_allclose(t, np.arange(1001) * DT, rtol=0, atol=1e-12)
    np.testing.assert_allclose(e[0], E0, rtol=0, atol=1e-15)
    analytic = np.outer((1 + w * t) * np.exp(-w * t), E0)
    dev = np.abs(e - analytic).max(axis=0)
    assert np.all(dev <= w * DT * np.abs(E0)), dev           # first-order sampling bound
    # ... and closer still to the sampled recursion (MuJoCo's implicit joint damping aside)
    disc = np.outer(discrete_error(w * w, 2 * w, 1000), E0)
    assert np.abs(e - disc).max() < 0.1 * w * DT * np.abs(E0).max()
    # the 2 % settling time of the designed dynamics, 5.83 / w (seed 002)
    ts = metrics.settling_time(t, e, e_ss=0.0)
    assert np.all(np.abs(ts / design.settling_time_second_order_exact(w, 1.0) - 1) < 0.05)


def test_recorded_arrays_have_the_documented_shapes_and_timing(panda):
    sim, dyn = panda
    home = sim.robot.home
    ref = JointReference.hold(home)
    res = run(sim, PDGravity(dyn, 200.0, 20.0), ref, 0.05, q0=home - E0, substeps=2)
    n, steps = sim.n, 25                                      # 0.05 s / (2 x 1 ms)
    assert res.steps == steps
    assert res.t.shape == (steps + 1,) and res.q.shape == res.dq.shape == (steps + 1, n)
    assert res.command.shape == res.tau.shape == (steps, n)
    assert res.reference.shape == (steps + 1, n) and res.reference_kind == 'joint'
    np.testing.assert_allclose(np.diff(res.t), 2 * DT, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(res.q[0], home - E0)
    np.testing.assert_array_equal(res.dq[0], 0.0)
    np.testing.assert_array_equal(res.reference, np.broadcast_to(home, (steps + 1, n)))
    np.testing.assert_array_equal(res.q[-1], res.final_state.q)
    # the command of period k is the law's output at sample k: recompute one
    law = PDGravity(dyn, 200.0, 20.0)
    k = 7
    from robot_control_py.laws.base import RobotState
    s = RobotState(res.t[k], res.q[k], res.dq[k])
    law.reset(s)
    np.testing.assert_array_equal(law.update(res.t[k], s, ref), res.command[k])
    assert res.wrench is None                                 # a joint law: not measured
    assert res.cycles_per_s > 0 and res.law_seconds > 0 and res.sim_seconds > 0


def test_recorded_tau_is_the_saturated_command(panda):
    sim = SimCore('panda', timestep=DT, safety=False)     # the plant alone (no brake)
    home = sim.robot.home
    limit = sim.robot.effort_limit
    law = JointPID(5000.0, 0.0, 50.0)                         # kp e0 = 500 N m > 87 N m
    res = run(sim, law, JointReference.hold(home), 0.2, q0=home - E0)
    clipped = np.abs(res.command) > limit
    assert clipped.sum() > 20                                 # saturated for a while ...
    assert (~clipped).sum() > 20                              # ... and not always
    np.testing.assert_array_equal(res.tau, np.clip(res.command, -limit, limit))


def test_runs_are_deterministic(panda):
    sim, dyn = panda
    home = sim.robot.home

    def ref(t):                                               # a moving reference
        return JointReference(home + 0.1 * np.sin(5 * t), np.full(7, 0.5 * np.cos(5 * t)),
                              np.full(7, -2.5 * np.sin(5 * t)))

    runs = [run(sim, ComputedTorque(dyn, 400.0, 40.0, ki=100.0), ref, 0.3, q0=home - E0)
            for _ in range(2)]
    for name in ('t', 'q', 'dq', 'reference', 'command', 'tau'):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))
    assert np.abs(runs[0].q[-1] - runs[0].q[0]).max() > 0.05  # it did move
    # the reference was evaluated at every sample time
    np.testing.assert_allclose(runs[0].reference[:, 0], home[0] + 0.1 * np.sin(5 * runs[0].t))


def test_on_step_pushes_and_ends_the_run_and_the_wrench_is_recorded(panda):
    sim, dyn = panda
    home = sim.robot.home
    push = np.array([0.0, 0.0, -15.0, 0.0, 0.0, 0.0])

    def on_step(k, state, command):
        if k == 10:
            sim.apply_wrench(push, 1.0)
        return k == 49

    res = run(sim, PDGravity(dyn, 300.0, 30.0), JointReference.hold(home), 1.0, on_step=on_step,
              q0=home, wrench=True)
    assert res.stopped == STOPPED_BY_CALLBACK and res.steps == 50
    assert res.t.shape == (51,) and res.command.shape == (50, 7)
    # free space: nothing before the push; after it the sensor reads F_tip = -F_ext
    np.testing.assert_allclose(res.wrench[:11], 0.0, atol=1e-9)
    np.testing.assert_allclose(res.wrench[12:, :3], np.broadcast_to(-push[:3], (39, 3)),
                               atol=1e-9)
    # (the push acts at the EE point of the step before: a moment of |f| x ~10 um)
    np.testing.assert_allclose(res.wrench[12:, 3:], 0.0, atol=1e-3)
    sim.apply_wrench(np.zeros(6), 0.0)


def test_a_push_applied_before_a_run_from_q0_goes_on_for_its_duration(panda):
    """run(q0=...) resets the sim's clock to 0; a push applied before keeps acting for the
    rest of its duration (it used to be dropped silently)."""
    sim, dyn = panda
    home = sim.robot.home
    push = np.array([0.0, 0.0, -15.0, 0.0, 0.0, 0.0])
    sim.reset(home, time=5.0)
    sim.apply_wrench(push, 0.02)                        # until t = 5.02
    sim.step(np.zeros(7))                               # 1 ms of it used
    res = run(sim, PDGravity(dyn, 300.0, 30.0), JointReference.hold(home), 0.03, q0=home,
              wrench=True)
    assert sim.pushing is False
    # the sensor reads F_tip = -F_ext for the 19 ms left, then nothing
    np.testing.assert_allclose(res.wrench[1:19, :3], np.broadcast_to(-push[:3], (18, 3)),
                               atol=1e-9)
    np.testing.assert_allclose(res.wrench[21:], 0.0, atol=1e-9)


def test_wrench_is_measured_for_the_laws_that_use_it(panda):
    from robot_control_py.laws.force import ForceControl
    from robot_control_py.laws.impedance import CartesianSpringDamper
    sim, _ = panda
    assert not needs_wrench(PDGravity(Dynamics(sim.robot), 1.0, 1.0))
    assert needs_wrench(ForceControl(sim.robot))
    assert not needs_wrench(CartesianSpringDamper(sim.robot, 500.0))
    res = run(sim, ForceControl(sim.robot), TaskReference(np.zeros(3)), 0.01, q0=sim.robot.home)
    assert res.wrench.shape == (11, 6) and res.reference_kind == 'task'


def test_task_reference_recording_and_task_error(panda):
    from robot_control_py.laws.task_space import OperationalSpace
    sim, _ = panda
    home = sim.robot.home
    pose = sim.dyn.ee_pose(home)
    target = TaskReference(pose.translation + [0.02, 0.0, -0.01], pose.rotation.copy())
    w = 15.0
    res = run(sim, OperationalSpace(sim.robot, natural_frequency=w), target, 0.6, q0=home)
    assert res.reference.shape == (601, 6) and res.reference_rotation.shape == (601, 3, 3)
    e = res.task_error(sim.robot)
    np.testing.assert_allclose(e[0], [0.02, 0.0, -0.01, 0, 0, 0], atol=1e-12)
    # designed error dynamics e'' + 2 w e' + w^2 e = 0 per axis (exact model)
    analytic = np.outer((1 + w * res.t) * np.exp(-w * res.t), e[0])
    assert np.abs(e - analytic).max() < w * DT * 0.02
    with pytest.raises(ValueError, match='task_error'):
        res.error()


def test_velocity_laws_need_a_velocity_sim_and_bad_arguments_change_nothing(panda):
    sim, dyn = panda
    home = sim.robot.home
    sim.reset(home - E0)
    before, steps = sim.state(), sim.steps
    law = VelocityLaw(20.0, 0.0, n=7)
    ref = JointReference.hold(home)
    for kwargs, match in ((dict(law=law, duration=0.1), 'velocity'),
                          (dict(law=PDGravity(dyn, 1.0, 1.0), duration=0.0), 'duration'),
                          (dict(law=PDGravity(dyn, 1.0, 1.0), duration=1e-4), 'period'),
                          (dict(law=PDGravity(dyn, 1.0, 1.0), duration=0.1, substeps=0),
                           'substeps')):
        with pytest.raises(ValueError, match=match):
            run(sim, reference=ref, **kwargs)
    assert sim.steps == steps and sim.state().t == before.t
    np.testing.assert_array_equal(sim.state().q, before.q)
    # in velocity mode the P law gives the first-order error e0 exp(-kp t) (seed 002, 11.3)
    vsim = SimCore('panda', timestep=DT, command_mode='velocity', velocity_bandwidth=200.0)
    res = run(vsim, law, ref, 0.3, q0=home - E0)
    e = res.error()
    decay = e[-1] / E0
    assert np.all(np.abs(decay - np.exp(-20.0 * 0.3)) < 0.01), decay


def test_divergence_stops_the_run_and_keeps_the_good_samples():
    sim = SimCore('double_pendulum', timestep=DT)

    class Kick(JointPID):
        def update(self, t, state, reference, wrench=None):
            if state.t > 0.0095:
                sim.data.qvel[:] = 1e12                       # a state MuJoCo rejects
            return np.zeros(2)

    res = run(sim, Kick(1.0), JointReference.hold(sim.robot.home), 0.1, q0=sim.robot.home)
    assert res.stopped == DIVERGED and 'diverged' in res.message
    assert res.steps == 10 and res.t.shape == (11,) and np.all(np.isfinite(res.q))


def test_sweep_settling_time_scales_as_one_over_w(panda):
    sim, dyn = panda
    home = sim.robot.home
    ws = [8.0, 12.0, 20.0]

    def settling(res):
        return metrics.settling_time(res.t, res.error(), e_ss=0.0).max()

    points = sweep(sim, lambda w: ComputedTorque(dyn, w * w, 2 * w), ws,
                   JointReference.hold(home), 1.0, q0=home - E0, metric=settling)
    assert [p.params for p in points] == ws
    for p in points:                                          # 5.83 / w (seed 002)
        assert p.value == pytest.approx(design.settling_time_second_order_exact(p.params, 1.0),
                                        rel=0.05)
        np.testing.assert_array_equal(p.result.q[0], home - E0)


@pytest.mark.ros
def test_same_trajectory_as_sim_node_and_controller_in_lockstep(executor):
    """The direct loop is the ROS loop without ROS: bit-identical states."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from robot_control_py import names
    from robot_control_py.nodes.computed_torque_controller import ComputedTorqueController
    from robot_sim_py.sim_node import SimNode

    ctx = executor.context
    probe = SimCore('panda')
    home = probe.robot.home
    q0 = home - E0
    sim = SimNode(context=ctx, start=False, parameter_overrides=[
        Parameter('lockstep', value=True),
        Parameter('initial_positions', value=[float(v) for v in q0])])
    ctrl = ComputedTorqueController(context=ctx, parameter_overrides=[
        Parameter('natural_frequency', value=20.0)])
    obs = rclpy.create_node('direct_loop_observer', context=ctx)
    for node in (sim, ctrl, obs):
        executor.add_node(node)
    states = {}
    obs.create_subscription(JointState, names.JOINT_STATES, lambda m: states.setdefault(
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, np.array(m.position)),
        QoSProfile(depth=1000))
    ref_pub = obs.create_publisher(JointTrajectory, names.JOINT_REFERENCE, 10)
    ctrl.set_parameters([Parameter('active', value=True)])
    assert spin_until(executor, lambda: ctrl.commanding, timeout=10.0)
    msg = JointTrajectory()
    msg.points = [JointTrajectoryPoint(positions=[float(v) for v in home])]
    assert spin_until(executor, lambda: ref_pub.get_subscription_count() > 0)
    ref_pub.publish(msg)
    # the reference must be there before the first state (private, but it makes it exact)
    assert spin_until(executor, lambda: ctrl.cycle.pending_reference is not None)
    sim.start()
    steps = 150
    assert spin_until(executor, lambda: len(states) > steps, timeout=30.0), len(states)
    sim.stop()

    law = ctrl.make_law(ctrl.params.values(), ctrl.model)      # the node's own law
    res = run(probe, law, JointReference.hold(home), steps * DT, q0=q0)
    ros = np.array([states[k * 1_000_000] for k in range(steps + 1)])
    np.testing.assert_array_equal(ros, res.q)
    assert np.abs(res.q[-1] - q0).max() > 0.05               # the arm moved
