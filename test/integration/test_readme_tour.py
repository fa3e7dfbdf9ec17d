"""The README's tour, exactly as written: every ``ros2 run`` line, then every command.

The ``ros2 run PKG EXE ARGS`` lines start ``.venv/lib/PKG/EXE ARGS`` (what ``ros2 run``
execs: the ament layout is checked in test_packaging), each a process of its own. The
commands "from another shell" are done the way the ros2 CLI does them, with rclpy (the CLI
is not on PyPI): ``param set`` through the node's set_parameters service with the value
parsed by ``rclpy.parameter.get_parameter_value``, ``topic echo`` / ``hz`` with a
subscription of the type and durability the publishers have, ``service call`` with the
request filled from the YAML as rosidl_runtime_py fills it. Every command must succeed, and

* the generator's set-points are stamped in sim time (the /joint_states stamps);
* ``kp "[400.0]"`` under gain_mode natural_frequency is stored and the answer says it is not
  used;
* after ``load_scenario`` the generator's ``scenario`` parameter names the scenario;
* after ``/sim/reset`` the generator holds the reset state (home).
"""

import os
import re
import time

import numpy as np
import pytest
import rclpy
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import get_parameter_value, Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from robot_control_py import names, registry
from robot_control_py.launcher.supervisor import Children
from robot_control_py.model import load_robot
from robot_control_py.ros_env import localhost_only
from cli_lines import command_lines, fill, import_type
from conftest import stamp, VENV

pytestmark = pytest.mark.ros

README = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), 'README.md')
HOME = load_robot('panda').home.copy()
#: Wall-clock bounds, s (7 Python processes start on a shared 2-core machine).
START_TIMEOUT = 180.0
WAIT = 60.0


def tour():
    """The tour's commands, in order: the section from its title to 'Switching:'."""
    text = open(README).read()
    start = text.index('## A tour with `ros2 run`')
    return [argv for _, argv in command_lines(text[start:text.index('\nSwitching:', start)])]


class Shell:
    """The other shell: ros2 CLI verbs done with an rclpy node."""

    def __init__(self, context, children):
        self.node = rclpy.create_node('readme_tour_shell', context=context)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.node)
        self.children = children
        self.states, self.references = [], []
        self.node.create_subscription(JointState, names.JOINT_STATES,
                                      lambda m: self.states.append(stamp(m)), 10)
        self.node.create_subscription(JointTrajectory, names.JOINT_REFERENCE,
                                      self.references.append, 10)
        self.announced = []
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(String, names.ACTIVE_CONTROLLER,
                                      lambda m: self.announced.append(m.data), latched)

    def spin_until(self, predicate, what, timeout=WAIT):
        deadline = time.monotonic() + timeout
        while not predicate():
            self.children.check_alive()
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.ex.spin_once(timeout_sec=0.05)

    def wait_for(self, future, what):
        self.spin_until(future.done, what)
        return future.result()

    def run(self, argv):
        verb = tuple(argv[1:3])
        return getattr(self, '_' + '_'.join(verb))(argv)

    def _param_set(self, argv):
        node, name, text = argv[3:6]
        client = AsyncParameterClient(self.node, node)
        self.spin_until(lambda: client.services_are_ready(), f'{node} parameter services')
        p = Parameter.from_parameter_msg(ParameterMsg(name=name,
                                                      value=get_parameter_value(text)))
        result = self.wait_for(client.set_parameters([p]), ' '.join(argv)).results[0]
        assert result.successful, f'{" ".join(argv)}: {result.reason}'
        return result

    def _param_get(self, node, name):
        client = AsyncParameterClient(self.node, node)
        self.spin_until(lambda: client.services_are_ready(), f'{node} parameter services')
        res = self.wait_for(client.get_parameters([name]), f'{node} {name}')
        return parameter_value_to_python(res.values[0])

    def _subscription(self, topic, store):
        found = {}

        def typed():
            found.update(dict(self.node.get_topic_names_and_types()))
            return topic in found
        self.spin_until(typed, f'{topic} in the graph')
        cls = import_type(found[topic][0])
        pubs = self.node.get_publishers_info_by_topic(topic)
        latched = pubs and all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                               for p in pubs)
        qos = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                         else DurabilityPolicy.VOLATILE)
        return self.node.create_subscription(cls, topic, store.append, qos)

    def _topic_echo(self, argv):
        got = []
        sub = self._subscription(argv[3], got)
        self.spin_until(lambda: got, f'a message on {argv[3]}')
        self.node.destroy_subscription(sub)
        msg = got[0]
        if '--field' in argv:
            for part in argv[argv.index('--field') + 1].split('.'):
                msg = getattr(msg, part)
        return msg

    def _topic_hz(self, argv):
        got = []
        sub = self._subscription(argv[3], got)
        self.spin_until(lambda: len(got) >= 20, f'20 messages on {argv[3]}')
        self.node.destroy_subscription(sub)
        return len(got)

    def _service_call(self, argv):
        service, type_name = argv[3:5]
        text = argv[5] if len(argv) > 5 else '{}'
        cls = import_type(type_name)
        request = cls.Request()
        fill(request, yaml.safe_load(text))
        client = self.node.create_client(cls, service)
        self.spin_until(client.service_is_ready, service)
        response = self.wait_for(client.call_async(request), ' '.join(argv))
        ok = getattr(response, 'success', getattr(response, 'accepted', None))
        assert ok, f'{" ".join(argv)}: {response}'
        return response

    def settle(self, seconds):
        """Spin for ``seconds``: let the messages in flight land."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.05)

    def close(self):
        self.ex.remove_node(self.node)
        self.node.destroy_node()
        self.ex.shutdown()


def test_the_readme_tour_works_as_written(tmp_path, ros_context):
    commands = tour()
    runs = [a for a in commands if a[1] == 'run']
    others = [a for a in commands if a[1] != 'run']
    assert len(runs) == 7 and len(others) >= 10
    children = Children(str(tmp_path))
    shell = None
    try:
        for argv in runs:
            exe = os.path.join(VENV, 'lib', argv[2], argv[3])
            children.start(argv[3], [exe] + argv[4:], localhost_only())
        shell = Shell(ros_context, children)
        expected = {e.name for e in registry.NODES}
        shell.spin_until(lambda: expected <= set(shell.node.get_node_names()),
                         f'the nodes {sorted(expected)}', START_TIMEOUT)
        reset_at = None
        for argv in others:
            result = shell.run(argv)
            line = ' '.join(argv)
            if line.startswith('ros2 param set /joint_pid_controller kp'):
                assert 'stored but not used' in result.reason, result.reason
            if '/load_scenario' in line:
                scenario = yaml.safe_load(argv[5])['scenario']
                assert shell._param_get('/' + names.TRAJECTORY, 'scenario') == scenario
            if line.startswith('ros2 topic echo /active_controller'):
                # echo goes on printing: the activation is announced after the set returned.
                shell.spin_until(lambda: shell.announced[-1:] == [names.COMPUTED_TORQUE],
                                 'the activation of the computed torque controller')
            if '/sim/reset' in line:
                reset_at = float(re.search(r't = ([0-9.]+) s', result.message).group(1))
        assert reset_at is not None
        # The generator holds the reset state once the sim is reset.
        # (It learns of the reset from /sim/status: a few set-points of the old goal may be
        # stamped after it.)

        # The generator holds the first state it takes stamped at or after the reset; on a
        # loaded machine that is a few periods later, after the controller moved the arm a
        # little (a run with 1e-9 rad here timed out under two busy loops).
        def at_home(m):
            return np.allclose(m.points[0].positions, HOME, rtol=0.0, atol=1e-6)
        shell.spin_until(lambda: any(stamp(m) >= reset_at and at_home(m)
                                     for m in shell.references), 'the reset state held', WAIT)
        first = next(i for i, m in enumerate(shell.references)
                     if stamp(m) >= reset_at and at_home(m))
        # The hold stays at home: the old goal does not come back (the generator streams it
        # for yield_after, then goes quiet, so there may be no more set-points).
        shell.settle(1.0)
        assert all(at_home(m) for m in shell.references[first:])
        # Every set-point is stamped in sim time.
        refs = np.array([stamp(m) for m in shell.references])
        assert refs.max() <= max(shell.states) + 1.0, (refs.max(), max(shell.states))
    finally:
        if shell is not None:
            shell.close()
        codes = children.stop(timeout=30.0)      # 7 Python processes on 2 loaded cores
    bad = {name: code for name, code in codes.items() if code != 0}
    assert not bad, f'exit codes {bad}; their logs in {tmp_path}:\n' + '\n'.join(
        open(os.path.join(tmp_path, f'{name}.log'), errors='replace').read()[-1500:]
        for name in bad)
