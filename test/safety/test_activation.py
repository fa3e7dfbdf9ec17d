"""Issue 13.5-13.6: one sim per domain, one controller in charge.

After any sequence (simultaneous requests, a direct /sim/activate_controller call, a sim
restart, a sim command_mode change) exactly one controller reports active and it is the one
the sim applies, or none does and the sim holds.
"""

import subprocess
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter

from robot_control_py import names, registry
from robot_control_py.ros_env import localhost_only
from robot_interfaces_msgs.srv import SwitchController

pytestmark = pytest.mark.ros

#: How long the controllers may take to agree, s (wall clock; the sim's status heartbeat is
#: 0.2 s, the design bound; this is generous for a loaded 2-core VM).
SETTLE = 5.0


def active_ones(rig):
    return sorted(n for n, c in rig.controllers.items()
                  if c.commanding or c.get_parameter('active').value)


def consistent(rig):
    """Exactly one controller active and commanding, and it is the sim's."""
    on = active_ones(rig)
    return (len(on) == 1 and rig.controllers[on[0]].commanding
            and rig.sim._active == on[0]) or (not on and rig.sim._active == '')


def settle(rig):
    t0 = time.monotonic()
    assert rig.spin_until(lambda: consistent(rig) and not any(
        c.switching.pending for c in rig.controllers.values()), timeout=SETTLE), (
        active_ones(rig), rig.sim._active)
    return time.monotonic() - t0


def test_a_hundred_simultaneous_activations_end_with_one_controller(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID, names.COMPUTED_TORQUE,
                                       names.IMPEDANCE])
    rng = np.random.default_rng(6)
    worst = 0.0
    for k in range(100):
        a, b = rng.choice(list(rig.controllers), size=2, replace=False)
        for name in (a, b):                          # both asked before either is answered
            rig.controllers[name].set_parameters([Parameter('active', value=True)])
        worst = max(worst, settle(rig))
        winner = active_ones(rig)[0]
        assert winner in (a, b)
        rig.run_for(0.005)
        assert rig.commands[-1].controller == winner
    print(f'100 races: settled within {worst:.3f} s of wall time at worst')


def test_a_direct_activation_call_is_taken_up_by_the_controller(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID, names.COMPUTED_TORQUE])
    ct = rig.controllers[names.COMPUTED_TORQUE]
    res = rig.call(SwitchController, names.SRV_ACTIVATE,
                   SwitchController.Request(controller=names.COMPUTED_TORQUE))
    assert res.success
    settle(rig)
    assert ct.commanding and ct.get_parameter('active').value
    steps = rig.sim.core.steps
    rig.run_for(0.05)                                 # not held: the arm is controlled
    assert rig.sim.core.steps > steps and not rig.status[-1].holding


def test_lost_status_samples_heal_at_the_next_heartbeat(sim_rig_factory):
    """Lost samples: the active controller misses every /sim/status message (the switch
    announcement included) while another one takes over. Meanwhile the sim applies only the
    new one (it listens to its command topic alone); once samples arrive again, the old one
    stands down at the next status heartbeat (0.2 s)."""
    rig = sim_rig_factory(controllers=[names.JOINT_PID, names.COMPUTED_TORQUE])
    pid, ct = rig.controllers[names.JOINT_PID], rig.controllers[names.COMPUTED_TORQUE]
    settle(rig)
    assert pid.commanding
    lost = [True]
    heard = pid.switching.on_status
    pid.switching.on_status = lambda msg: None if lost[0] else heard(msg)
    ct.set_parameters([Parameter('active', value=True)])
    assert rig.spin_until(lambda: ct.commanding and rig.sim._active == names.COMPUTED_TORQUE,
                          timeout=SETTLE)
    rig.run_for(0.05)
    assert pid.commanding                                 # it missed the news
    assert rig.sim._command_sub.topic_name == names.command_topic(names.COMPUTED_TORQUE)
    applied = [c for c in rig.commands[-20:] if c.controller == names.COMPUTED_TORQUE]
    assert applied and rig.commands[-1].controller in (names.COMPUTED_TORQUE, names.JOINT_PID)
    lost[0] = False
    took = settle(rig)
    assert active_ones(rig) == [names.COMPUTED_TORQUE] and not pid.commanding
    print(f'healed {took:.3f} s of wall time after the samples came back')


def test_the_sim_refuses_other_joints_and_a_mode_change_deactivates(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID])
    res = rig.call(SwitchController, names.SRV_ACTIVATE, SwitchController.Request(
        controller='ur5_controller', joint_names=['shoulder_pan_joint'] * 6))
    assert not res.success and 'not the joints of this sim' in res.message
    assert rig.sim._active == names.JOINT_PID
    r = rig.sim.set_parameters([Parameter('command_mode', value=names.VELOCITY)])[0]
    assert r.successful
    settle(rig)
    assert rig.sim._active == '' and not active_ones(rig)


def test_a_restarted_sim_leaves_no_controller_believing_it_is_active(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID])
    pid = rig.controllers[names.JOINT_PID]
    old = rig.sim
    rig.ex.remove_node(old)
    rig.nodes.remove(old)
    old.destroy_node()
    new = registry.node(names.SIM_NODE).load()(
        context=rig.context, parameter_overrides=[Parameter('lockstep', value=True)])
    rig.sim = rig.add_node(new)
    assert rig.spin_until(lambda: not pid.commanding and not pid.get_parameter('active').value,
                          timeout=SETTLE)
    # and it can take control of the new sim
    rig.activate(names.JOINT_PID)
    assert new._active == names.JOINT_PID


def test_no_activation_while_two_nodes_publish_joint_states(sim_rig_factory):
    from sensor_msgs.msg import JointState
    rig = sim_rig_factory(controllers=[names.JOINT_PID], active=False)
    fake = rig.probe.create_publisher(JointState, names.JOINT_STATES, 10)
    pid = rig.controllers[names.JOINT_PID]
    assert rig.spin_until(lambda: pid.count_publishers(names.JOINT_STATES) == 2)
    pid.set_parameters([Parameter('active', value=True)])
    assert rig.spin_until(lambda: not pid.get_parameter('active').value, timeout=SETTLE)
    assert not pid.commanding and rig.sim._active == ''
    assert 'publishers on /joint_states' in pid.switching.last_refusal
    rig.probe.destroy_publisher(fake)


def test_a_second_sim_executable_refuses_to_start(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID])
    exe = registry.node(names.SIM_NODE).installed_path()
    env = localhost_only()
    env['ROS_DOMAIN_ID'] = str(rig.domain_id)
    proc = subprocess.Popen([exe], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 30.0
    try:
        while proc.poll() is None and time.monotonic() < deadline:    # the rig spins
            rig.ex.spin_once(timeout_sec=0.05)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, (out, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and 'another sim runs' in lines[0] and '/sim' in lines[0], err
    assert 'Traceback' not in err + out
