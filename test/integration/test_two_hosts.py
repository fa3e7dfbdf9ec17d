"""Two hosts over DDS (issue 16 item 5): the sim on one, the controllers and generator on
the other, joined by a network link.

Two network namespaces stand for the two machines (``robot_control_py.launcher.netns``):
``a`` runs the sim (real time, 1 kHz) and the observer (``two_hosts_probe.py``), ``b`` runs
joint_pid_controller, computed_torque_controller and the trajectory generator (sim time);
a veth pair with the project's own addresses (10.213.0.1/24 and 10.213.0.2/24) joins them,
and nothing else is in either namespace. Every process runs the installed executables with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and UDPv4-only Fast DDS (its shared-memory
transport would otherwise carry the samples around the link: /dev/shm is not namespaced).
The namespaces (and with them the veth pair) are deleted after the test, also on failure.

Skipped, with the reason, where namespaces cannot be made (not root, no ``ip``, ``ip netns
add`` refused). No timing is asserted: the rate, commands in time and latency the sim
reports are printed (the machine is shared); what is asserted is that the loop closes
across the link and that the switch behaves as on one host.
"""

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from robot_control_py import names, registry
from robot_control_py.launcher import netns
from robot_control_py.launcher.supervisor import Children
from robot_control_py.laws.base import JointReference, RobotState

pytestmark = pytest.mark.ros

HERE = os.path.dirname(os.path.abspath(__file__))
PROBE = os.path.join(HERE, 'two_hosts_probe.py')
DT = 1e-3
FIRST, SECOND = names.JOINT_PID, names.COMPUTED_TORQUE
#: The measured window at 1 kHz, s (wall time).
WINDOW = 4.0
#: Whole run: start-up of four processes on a loaded machine, the window, the switch.
DEADLINE = 300.0
#: The arm rests at home (nothing moves it): largest deviation of q (rad) and dq (rad/s)
#: allowed around the switch.
REST = 1e-6
#: Effort step bound at the switch, N m: at rest at the set-point both laws command g(q);
#: a deviation REST adds at most (kp + kd) REST = (622 + 62) REST for PD + gravity and
#: ||M||_inf (kp + kd) REST = 2.35 (400 + 40) REST for computed torque (default gains).
JUMP_BOUND = (684.0 + 1034.0) * REST


def _domain():
    """The namespaces are networks of their own, so any domain is private there; keep the
    session's when Fast DDS accepts it (0-232: its ports are 7400 + 250 * domain + ...)."""
    d = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    return d if 0 <= d <= 232 else d % 233


@pytest.fixture
def two_hosts():
    """Namespaces ``rcpy<pid>a`` / ``rcpy<pid>b`` and their veth pair, deleted afterwards."""
    reason = netns.unavailable()
    if reason is not None:
        pytest.skip(f'network namespaces cannot be created here: {reason}')
    netns.TwoHosts.remove_stale()              # left by a run that was killed, if any
    hosts = netns.TwoHosts(tag=os.getpid())
    hosts.open()
    try:
        yield hosts
    finally:
        hosts.close()
        assert not {hosts.a, hosts.b} & hosts.existing()


def _exe(node):
    entry = registry.node(node)
    if not entry.is_installed():
        pytest.fail(f'{entry.installed_path()} is not installed: run scripts/setup.sh')
    return entry.installed_path()


def _run(hosts, log_dir):
    """Start the four processes in their namespaces, wait for the probe, stop them all;
    return the probe's JSON."""
    env = netns.ros_env(os.environ, _domain())
    out = os.path.join(log_dir, 'probe.json')
    children = Children(log_dir)
    try:
        children.start('sim', hosts.command(hosts.a, [
            _exe(names.SIM_NODE), '--ros-args', '-p', 'timestep:=0.001',
            '-p', 'state_rate:=1000.0']), env)
        for c in (FIRST, SECOND):
            children.start(c, hosts.command(hosts.b, [
                _exe(c), '--ros-args', '-p', 'activation_timeout:=60.0']), env)
        children.start(names.TRAJECTORY, hosts.command(hosts.b, [
            _exe(names.TRAJECTORY), '--ros-args', '-p', 'use_sim_time:=true']), env)
        probe = children.start('probe', hosts.command(hosts.a, [
            sys.executable, PROBE, '--veth', hosts.veth[hosts.a], '--window', str(WINDOW),
            '--first', FIRST, '--second', SECOND, '--out', out]), env)
        deadline = time.monotonic() + DEADLINE
        while probe.poll() is None:
            dead = [c for c in children.children if c is not probe and c.poll() is not None]
            if dead:
                pytest.fail(dead[0].death())
            if time.monotonic() > deadline:
                pytest.fail(f'the probe did not finish within {DEADLINE:g} s:\n{probe.tail()}')
            time.sleep(0.1)
    finally:
        children.stop()
    if not os.path.exists(out):
        pytest.fail(f'the probe wrote nothing:\n{probe.tail()}')
    with open(out) as f:
        result = json.load(f)
    if 'error' in result:
        logs = '\n'.join(f'--- {c.name}\n{c.tail(8)}' for c in children.children)
        pytest.fail(f'probe: {result["error"]}\n{logs}')
    return result


@pytest.fixture
def twin(ros_context):
    """A computed_torque_controller with default parameters in this process (never spun):
    its ``make_law`` builds the law the remote one runs."""
    cls = registry.node(SECOND).load()
    node = cls(node_name='two_hosts_twin', context=ros_context)
    try:
        yield node
    finally:
        node.destroy_node()


def test_sim_and_controllers_on_two_hosts(two_hosts, twin, tmp_path):
    """The loop closes at 1 kHz across the link, and a switch across it is bumpless.

    (a) the link carries the loop: the sim's target rate is 1 kHz, it names joint_pid
        after its activation (a parameter set from the sim's side, the activation service
        called back across the link); over the window the veth end of the sim's namespace
        received at least one datagram per joint_pid command the probe saw there, and sent
        at least as many (each command answers its own state, which had to cross), and
        the sim's status windows report answered states (finite latency, a non-zero
        fraction of commands in time);
    (b) the switch: after ``active: true`` on computed_torque_controller the sim names it,
        its activation counter went up by exactly one at each activation, joint_pid's
        ``active`` went false, and the sim rejected no command;
    (c) bumpless, as on one host: computed_torque's first control cycle (its
        ~/controller_state with ``cycles`` 1) commands exactly (1e-8 N m) what a fresh
        copy of its law (default parameters, built by ``twin``) demands at the measured
        state it answers, reset there, for the set-point it reports (the generator's hold
        of home, or the measured position); and since the arm rests at home (within
        ``REST``) under both laws, the applied effort changes by less than ``JUMP_BOUND``
        at the switch.
    """
    hosts = two_hosts
    result = _run(hosts, str(tmp_path))
    status, window, sw = result['status'], result['window'], result['switch']

    # (a) the loop across the link
    assert all(s['target_rate'] == 1000.0 for s in status)
    t_w0 = sw['wall'] - 0.5 - window['seconds']
    in_window = [s for s in status if t_w0 <= s['wall'] <= sw['wall'] - 0.5
                 and s['active_controller'] == FIRST]
    assert in_window, 'no /sim/status in the window'
    timed = [s for s in in_window if math.isfinite(s['latency_p50'])]
    assert timed and max(s['commands_in_time'] for s in timed) > 0.0, in_window[-1]
    n_cmd = window['first_commands']
    assert n_cmd > 0
    rx = window['veth_after']['rx_packets'] - window['veth_before']['rx_packets']
    tx = window['veth_after']['tx_packets'] - window['veth_before']['tx_packets']
    assert rx >= n_cmd and tx >= n_cmd, (rx, tx, n_cmd)
    steps = window['steps'][1] - window['steps'][0]
    rates = [s['achieved_rate'] for s in in_window if s['achieved_rate'] > 0]
    print(f'\ntwo hosts, {window["seconds"]:.1f} s window: sim {steps / window["seconds"]:.0f} '
          f'steps/s, /sim/status achieved_rate median {np.median(rates):.0f} Hz, commands in '
          f'time median {np.median([s["commands_in_time"] for s in timed]):.2f}, latency '
          f'p50 {1e3 * np.median([s["latency_p50"] for s in timed]):.2f} ms p99 '
          f'{1e3 * np.median([s["latency_p99"] for s in timed]):.2f} ms; veth {tx} '
          f'datagrams out, {rx} in, {n_cmd} joint_pid commands seen')

    # (b) the switch
    a0, a1, a2 = sw['activations']
    assert (a1, a2) == (a0 + 1, a0 + 2)
    assert status[-1]['active_controller'] == SECOND
    assert sw['first_active_after'] is False
    assert status[-1]['rejected_commands'] == 0

    # (c) bumpless
    states = {round(s['t'] / DT): s for s in sw['states']}
    first_cycle = [m for m in sw['controller_state'] if m['cycles'] == 1]
    assert first_cycle, 'no first cycle of the new controller seen'
    cs = first_cycle[0]
    k_s = round(cs['t'] / DT)
    n = len(cs['feedback'])
    matches = [r for r in sw['reference'] if np.array_equal(r['q'], cs['reference'])]
    if matches:                                          # the generator's set-point
        ref = JointReference(np.array(matches[-1]['q']), np.array(matches[-1]['dq']),
                             np.array(matches[-1]['ddq']))
    else:                                                # a hold of the measured position
        np.testing.assert_array_equal(cs['reference'], cs['feedback'])
        ref = JointReference.hold(np.array(cs['feedback']))
    # The state it answered: the sim's /joint_states when the probe has it (a 1 kHz reader
    # on a loaded machine can miss some), else as the controller reports it (feedback = q,
    # error_rate = dq_d - dq: velocity_source measured).
    q, dq = np.array(cs['feedback']), ref.dq - np.array(cs['error_rate'])
    if k_s in states:
        np.testing.assert_array_equal(states[k_s]['q'], q)
        np.testing.assert_allclose(states[k_s]['dq'], dq, rtol=0, atol=1e-15)
        q, dq = np.array(states[k_s]['q']), np.array(states[k_s]['dq'])
    state = RobotState(cs['t'], q, dq, np.zeros(n))
    law = twin.make_law(twin.params.values(), twin.model)
    law.reset(state)
    demand = np.asarray(law.update(state.t, state, ref, None))
    np.testing.assert_allclose(cs['command'], demand, atol=1e-8)
    assert demand.shape == (n,)
    # The effort applied just before and just after the hand-over: the first state whose
    # effort is a (clipped) computed_torque command, and the state before it.
    limit = twin.model.robot.effort_limit
    new = [np.clip(c['data'], -limit, limit) for c in sw['second']]
    ks = sorted(states)
    after = next((k for k in ks if k > k_s and any(
        np.allclose(states[k]['tau'], c, atol=1e-9) for c in new)), None)
    assert after is not None, 'no state after the switch shows a computed_torque command'
    before = max(k for k in ks if k < after)
    home = np.array(twin.model.robot.home)
    for s in (states[before], states[after], {'q': q, 'dq': dq}):
        assert np.abs(np.array(s['q']) - home).max() <= REST
        assert np.abs(s['dq']).max() <= REST
    jump = np.abs(np.array(states[after]['tau']) - np.array(states[before]['tau']))
    print(f'switch {FIRST} -> {SECOND} across the link: effort step {jump.max():.2e} N m '
          f'(states {before} -> {after}; first cycle at {k_s}, its state from '
          f'{"/joint_states" if k_s in states else "its ~/controller_state"})')
    assert np.all(jump < JUMP_BOUND), jump


def _ip_lines(*args):
    return subprocess.run(['ip', *args], capture_output=True, text=True,
                          check=True).stdout.splitlines()


def test_namespaces_hold_only_their_link(two_hosts):
    """Each namespace has loopback (up) and its veth end with the project's address, no
    default route (nothing reaches the host's interfaces or another machine), a multicast
    route on the link only; the host has neither veth end. Closing deletes both
    namespaces, also when the ``with`` block raises."""
    hosts = two_hosts
    for ns, other in ((hosts.a, hosts.b), (hosts.b, hosts.a)):
        links = {line.split(':')[1].strip().split('@')[0]: line
                 for line in _ip_lines('-n', ns, '-o', 'link')}
        assert set(links) == {'lo', hosts.veth[ns]}
        assert all('UP' in line.split('<')[1].split('>')[0] for line in links.values())
        addrs = {line.split()[1]: line.split()[3] for line in
                 _ip_lines('-n', ns, '-o', '-4', 'addr')}
        assert addrs == {'lo': '127.0.0.1/8', hosts.veth[ns]: f'{hosts.address[ns]}/24'}
        routes = _ip_lines('-n', ns, 'route')
        assert not [r for r in routes if r.startswith('default')]
        assert sorted(r.split()[0] for r in routes) == ['10.213.0.0/24', '224.0.0.0/4']
        assert all(f'dev {hosts.veth[ns]}' in r for r in routes)
    host_links = ' '.join(_ip_lines('-o', 'link'))
    assert hosts.veth[hosts.a] not in host_links and hosts.veth[hosts.b] not in host_links
    extra = netns.TwoHosts(tag=f'{os.getpid() % 100000}x')
    with pytest.raises(RuntimeError, match='inside'):
        with extra:
            assert {extra.a, extra.b} <= extra.existing()
            raise RuntimeError('inside')
    assert not {extra.a, extra.b} & extra.existing()
    extra.close()                                         # idempotent
