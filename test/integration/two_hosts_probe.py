"""The observer of test_two_hosts.py: runs inside the sim's namespace, writes JSON.

The test process stays in the host's namespace, which sees none of the namespaces' DDS
traffic, so this script does the ROS side there: it waits for the sim and both controllers
(their parameter services, across the link), activates the first controller with
``active: true`` (what ``ros2 param set /<c> active true`` does), records a window of
/sim/status and the veth's packet counters, activates the second controller, and writes
what it saw to ``--out``:

* ``status``: every /sim/status (its timing fields);
* ``window``: the sim's steps, the veth counters and the first controller's commands seen
  over the measured window;
* ``switch``: the activation counters, the first controller's ``active`` afterwards, and
  every /joint_states, command of either controller, /joint_reference and second
  controller's ~/controller_state from half a second before the second activation on.

Messages are taken raw (serialised) and decoded at the end, so the probe keeps up at 1 kHz.
"""

import argparse
import json
import struct
import sys
import time

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from robot_control_py import names
from robot_control_py.ros_env import apply_localhost_only
from robot_interfaces_msgs.msg import ControllerState, JointCommand, SimStatus


def stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def cdr_stamp(data):
    """header.stamp of a serialised message that starts with a std_msgs/Header, s."""
    sec, nsec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec + 1e-9 * nsec


def counters(dev):
    out = {}
    for key in ('rx_packets', 'tx_packets'):
        with open(f'/sys/class/net/{dev}/statistics/{key}') as f:
            out[key] = int(f.read())
    return out


class Probe:
    def __init__(self, first, second):
        self.node = rclpy.create_node('two_hosts_probe')
        self.first, self.second = first, second
        qos = QoSProfile(depth=1000)
        self.status = []
        self.raw = {'states': [], 'first': [], 'second': [], 'reference': [], 'cstate': []}
        self.node.create_subscription(SimStatus, names.SIM_STATUS,
                                      lambda m: self.status.append((time.time(), m)), qos)
        for key, msg_type, topic in (
                ('states', JointState, names.JOINT_STATES),
                ('first', JointCommand, names.command_topic(first)),
                ('second', JointCommand, names.command_topic(second)),
                ('reference', JointTrajectory, names.JOINT_REFERENCE),
                ('cstate', ControllerState, f'/{second}/controller_state')):
            self.node.create_subscription(msg_type, topic, self.raw[key].append, qos,
                                          raw=True)
        self.set_cli = {c: self.node.create_client(SetParameters, f'/{c}/set_parameters')
                        for c in (first, second)}
        self.get_cli = {c: self.node.create_client(GetParameters, f'/{c}/get_parameters')
                        for c in (first, second)}
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.node)

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            self.ex.spin_once(timeout_sec=0.01)
        raise RuntimeError(f'timed out after {timeout:g} s waiting for {what}')

    def call(self, client, request, timeout=20.0):
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f'{client.srv_name}')
        return future.result()

    def set_active(self, controller):
        req = SetParameters.Request(parameters=[
            Parameter('active', value=True).to_parameter_msg()])
        result = self.call(self.set_cli[controller], req).results[0]
        if not result.successful:
            raise RuntimeError(f'{controller} refused active: {result.reason}')

    def get_active(self, controller):
        res = self.call(self.get_cli[controller], GetParameters.Request(names=['active']))
        return bool(res.values[0].bool_value)

    def last(self):
        return self.status[-1][1] if self.status else None

    def active_is(self, controller):
        return lambda: self.last() is not None and self.last().active_controller == controller


def status_dict(wall, m):
    return {'wall': wall, 'sim_time': m.sim_time, 'steps': m.steps,
            'active_controller': m.active_controller, 'activation': m.activation,
            'holding': m.holding, 'target_rate': m.target_rate,
            'achieved_rate': m.achieved_rate, 'real_time_factor': m.real_time_factor,
            'commands_in_time': m.commands_in_time, 'latency_p50': m.latency_p50,
            'latency_p99': m.latency_p99, 'latency_max': m.latency_max,
            'rejected_commands': m.rejected_commands, 'overruns': m.overruns,
            'message': m.message}


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument('--first', default=names.JOINT_PID)
    p.add_argument('--second', default=names.COMPUTED_TORQUE)
    p.add_argument('--veth', required=True, help="this namespace's veth end")
    p.add_argument('--window', type=float, default=5.0, help='measured window, s')
    p.add_argument('--out', required=True)
    args = p.parse_args(argv)
    apply_localhost_only()            # keeps the SUBNET its namespace's environment sets
    rclpy.init()
    probe = Probe(args.first, args.second)
    out = {}
    try:
        probe.spin_until(lambda: probe.last() is not None, 90.0, '/sim/status')
        for c in (args.first, args.second):
            for cli in (probe.set_cli[c], probe.get_cli[c]):
                probe.spin_until(cli.service_is_ready, 90.0, cli.srv_name)
        probe.spin_until(lambda: probe.raw['reference'], 90.0, '/joint_reference')
        activation0 = probe.last().activation
        probe.set_active(args.first)
        probe.spin_until(probe.active_is(args.first), 30.0,
                         f'/sim/status to name {args.first}')
        activation1 = probe.last().activation
        probe.spin_for(1.0)                                        # warm-up
        n_first, s0, c0 = len(probe.raw['first']), probe.last().steps, counters(args.veth)
        t0 = time.time()
        probe.spin_for(args.window)
        n_first1, s1, c1 = len(probe.raw['first']), probe.last().steps, counters(args.veth)
        out['window'] = {'seconds': time.time() - t0, 'steps': [s0, s1],
                         'veth_before': c0, 'veth_after': c1,
                         'first_commands': n_first1 - n_first}
        # The second activation; keep the messages from half a second before it on.
        probe.spin_for(0.5)
        marks = {k: max(0, len(v) - 600) for k, v in probe.raw.items()}
        t_switch = time.time()
        probe.set_active(args.second)
        probe.spin_until(probe.active_is(args.second), 30.0,
                         f'/sim/status to name {args.second}')
        activation2 = probe.last().activation
        # A reader on a loaded machine lags: wait until its /joint_states reach 50 ms past
        # the new controller's first cycle (so the hand-over's states are all in).
        first_cycle = []

        def caught_up():
            raw = probe.raw['cstate']
            while probe.cstate_seen < len(raw):
                m = deserialize_message(raw[probe.cstate_seen], ControllerState)
                probe.cstate_seen += 1
                if m.active and m.cycles == 1:
                    first_cycle.append(stamp(m))
            states = probe.raw['states']
            return bool(first_cycle and states) and cdr_stamp(states[-1]) > first_cycle[0] + 0.05

        probe.cstate_seen = marks['cstate']
        probe.spin_until(caught_up, 60.0, f"/joint_states past {args.second}'s first cycle")
        probe.spin_for(0.2)
        first_active = probe.get_active(args.first)
        decoded = {}
        types = {'states': JointState, 'first': JointCommand, 'second': JointCommand,
                 'reference': JointTrajectory, 'cstate': ControllerState}
        for key, raw in probe.raw.items():
            decoded[key] = [deserialize_message(b, types[key]) for b in raw[marks[key]:]]
        out['switch'] = {
            'wall': t_switch, 'activations': [activation0, activation1, activation2],
            'first_active_after': first_active,
            'states': [{'t': stamp(m), 'q': list(m.position), 'dq': list(m.velocity),
                        'tau': list(m.effort)} for m in decoded['states']],
            'first': [{'t': stamp(m), 'data': list(m.data)} for m in decoded['first']],
            'second': [{'t': stamp(m), 'data': list(m.data)} for m in decoded['second']],
            'reference': [{'t': stamp(m), 'q': list(m.points[0].positions),
                           'dq': list(m.points[0].velocities),
                           'ddq': list(m.points[0].accelerations)}
                          for m in decoded['reference'] if m.points],
            'controller_state': [{'t': stamp(m), 'active': m.active, 'cycles': m.cycles,
                                  'reference': list(m.reference), 'feedback': list(m.feedback),
                                  'error_rate': list(m.error_rate), 'command': list(m.command)}
                                 for m in decoded['cstate'] if m.active and m.cycles <= 5]}
    except Exception as exc:                               # noqa: B902 - reported in JSON
        out['error'] = f'{type(exc).__name__}: {exc}'
    finally:
        out['status'] = [status_dict(w, m) for w, m in probe.status]
        with open(args.out, 'w') as f:
            json.dump(out, f)
        probe.node.destroy_node()
        rclpy.try_shutdown()
    return 1 if 'error' in out else 0


if __name__ == '__main__':
    sys.exit(main())
