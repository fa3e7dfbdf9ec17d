"""`ros2 param dump` / `ros2 param load`, gains the gain mode ignores, the scenario parameter.

Through the real parameter services, with rclpy's ``AsyncParameterClient``: ``dump`` does
what ``ros2 param dump`` does (list_parameters, get_parameters, the YAML it writes) and
``load`` what ``ros2 param load`` does (``load_parameter_file``: one set_parameters call
with every parameter of the file). The nodes run on one in-process executor
(``robot_control_py.testing.SimRig``, lockstep).
"""

import numpy as np
import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from robot_control_py import names
from robot_control_py.model import load_robot
from robot_control_py.testing import SimRig
from robot_interfaces_msgs.srv import LoadScenario

pytestmark = pytest.mark.ros

HOME = load_robot('panda').home.copy()


class Cli:
    """``ros2 param`` verbs against the rig's nodes, through their parameter services."""

    def __init__(self, rig):
        self.rig = rig
        self.node = rig.create_node('param_cli')
        self.clients = {}

    def client(self, node_name):
        if node_name not in self.clients:
            c = AsyncParameterClient(self.node, node_name)
            assert c.wait_for_services(timeout_sec=10.0), node_name
            self.clients[node_name] = c
        return self.clients[node_name]

    def _wait(self, future):
        assert self.rig.spin_until(future.done, timeout=30.0), 'no answer'
        return future.result()

    def dump(self, node_name):
        """The YAML text ``ros2 param dump /node`` prints."""
        c = self.client(node_name)
        names_ = sorted(self._wait(c.list_parameters()).result.names)
        values = self._wait(c.get_parameters(names_)).values
        params = {}
        for name, value in zip(names_, values):
            params[name] = parameter_value_to_python(value)
        return yaml.dump({node_name: {'ros__parameters': params}}, default_flow_style=False)

    def load(self, node_name, text, tmp_path):
        """``ros2 param load /node file``: name -> SetParametersResult."""
        path = tmp_path / f'{node_name.strip("/")}.yaml'
        path.write_text(text)
        c = self.client(node_name)
        response = self._wait(c.load_parameter_file(str(path)))
        loaded = list(yaml.safe_load(text)[node_name]['ros__parameters'])
        return dict(zip(loaded, response.results))

    def set(self, node_name, name, value):
        """``ros2 param set /node name value`` (value already typed)."""
        c = self.client(node_name)
        return self._wait(c.set_parameters([Parameter(name, value=value)])).results[0]

    def get(self, node_name, name):
        c = self.client(node_name)
        return parameter_value_to_python(self._wait(c.get_parameters([name])).values[0])

    def describe(self, node_name, name):
        return self._wait(self.client(node_name).describe_parameters([name])).descriptors[0]


def _failures(results):
    return {k: r.reason for k, r in results.items() if not r.successful}


@pytest.fixture
def rig():
    with SimRig(controllers=[names.JOINT_PID, names.COMPUTED_TORQUE], generator=True,
                params={names.TRAJECTORY: {'scenario': 'joint_step'}}) as r:
        r.run_for(0.05)
        yield r


def test_a_dump_loads_back_as_a_no_op_on_every_node(rig, tmp_path):
    cli = Cli(rig)
    pid = rig.controllers[names.JOINT_PID]
    gen = rig.generator
    traj = gen._planners['joint'].trajectory
    for node_name in ('/' + names.SIM_NODE, '/' + names.JOINT_PID, '/' + names.TRAJECTORY):
        text = cli.dump(node_name)
        params = yaml.safe_load(text)[node_name]['ros__parameters']
        # The sim's empty arrays used to be uninitialised: get_parameters then answered
        # nothing at all and the dump was empty.
        assert len(params) > 10, text
        rebuilds = pid.law_rebuilds
        results = cli.load(node_name, text, tmp_path)
        assert not _failures(results), _failures(results)
        assert pid.law_rebuilds == rebuilds
    assert yaml.safe_load(cli.dump('/sim'))['/sim']['ros__parameters']['initial_positions'] \
        == []
    # The scenario was not started again, nobody else took control.
    assert gen._planners['joint'].trajectory is traj
    assert gen.get_parameter('scenario').value == 'joint_step'
    rig.run_for(0.02)
    assert pid.commanding and rig.announced[-1] == names.JOINT_PID


def test_empty_arrays_of_a_file_are_double_arrays(rig, tmp_path):
    cli = Cli(rig)
    text = yaml.dump({'/sim': {'ros__parameters': {'initial_positions': [],
                                                   'joint_velocity_limits': []}}})
    assert 'initial_positions: []' in text          # what a dump writes; rclpy reads bools
    results = cli.load('/sim', text, tmp_path)
    assert not _failures(results), _failures(results)
    assert rig.sim.get_parameter('initial_positions').type_ == Parameter.Type.DOUBLE_ARRAY


def test_read_only_parameters_refuse_a_change_and_say_how(rig, tmp_path):
    cli = Cli(rig)
    assert cli.describe('/sim', 'robot').read_only
    assert cli.describe('/sim', 'initial_positions').read_only
    assert cli.describe('/sim', 'initial_positions').type == \
        ParameterType.PARAMETER_DOUBLE_ARRAY
    r = cli.set('/sim', 'robot', 'ur5')
    assert not r.successful and 'read-only' in r.reason and '-p robot:=' in r.reason
    assert cli.set('/sim', 'robot', 'panda').successful          # unchanged: a no-op
    results = cli.load('/sim', yaml.dump({'/sim': {'ros__parameters': {
        'timestep': 0.002, 'max_push_force': 50.0}}}), tmp_path)
    assert not results['timestep'].successful and 'read-only' in results['timestep'].reason
    assert results['max_push_force'].successful
    assert rig.sim.get_parameter('max_push_force').value == 50.0
    assert rig.sim.get_parameter('timestep').value == 0.001


def test_a_dump_with_active_true_does_not_take_control(rig, tmp_path):
    cli = Cli(rig)
    text = cli.dump('/' + names.JOINT_PID)
    assert yaml.safe_load(text)['/' + names.JOINT_PID]['ros__parameters']['active'] is True
    rig.activate(names.COMPUTED_TORQUE)
    results = cli.load('/' + names.JOINT_PID, text, tmp_path)
    assert set(_failures(results)) == {'active'}
    assert 'command' in results['active'].reason
    assert 'ros2 param set /joint_pid_controller active' in results['active'].reason
    sim_dump = cli.dump('/sim').replace(names.COMPUTED_TORQUE, names.JOINT_PID)
    results = cli.load('/sim', sim_dump, tmp_path)
    assert set(_failures(results)) == {'active_controller'}
    rig.run_for(0.05)
    assert rig.controllers[names.COMPUTED_TORQUE].commanding
    assert not rig.controllers[names.JOINT_PID].get_parameter('active').value
    assert rig.announced[-1] == names.COMPUTED_TORQUE
    # On its own (ros2 param set) active is taken.
    assert cli.set('/' + names.JOINT_PID, 'active', True).successful
    rig.spin_until(lambda: rig.controllers[names.JOINT_PID].commanding, what='activation')


def test_a_loaded_file_rebuilds_the_law_once(rig, tmp_path):
    cli = Cli(rig)
    pid = rig.controllers[names.JOINT_PID]
    before = pid.law_rebuilds
    gains = {'gain_mode': 'explicit', 'kp': [300.0], 'kd': [3.0], 'ki': [0.0],
             'derivative_on': 'measurement', 'velocity_cutoff_hz': 50.0}
    results = cli.load('/' + names.JOINT_PID,
                       yaml.dump({'/' + names.JOINT_PID: {'ros__parameters': gains}}),
                       tmp_path)
    assert not _failures(results), _failures(results)
    assert pid.law_rebuilds == before + 1
    np.testing.assert_array_equal(pid.law.pid.kp, np.full(7, 300.0))
    # One bad value: every parameter gets its own result, as rclpy gives them.
    results = cli.load('/' + names.JOINT_PID, yaml.dump({'/' + names.JOINT_PID: {
        'ros__parameters': {'kp': [200.0], 'kd': [-1.0]}}}), tmp_path)
    assert results['kp'].successful and not results['kd'].successful
    np.testing.assert_array_equal(pid.law.pid.kp, np.full(7, 200.0))


def test_a_gain_the_gain_mode_ignores_is_stored_and_the_result_says_so(rig):
    cli = Cli(rig)
    pid = rig.controllers[names.JOINT_PID]
    kp_in_use = pid.law.pid.kp.copy()
    r = cli.set('/' + names.JOINT_PID, 'kp', [400.0])
    assert r.successful
    assert 'kp is stored but not used' in r.reason and 'natural_frequency' in r.reason
    assert 'gain_mode explicit' in r.reason
    # The gains in use are named: kp = w^2 J_eff (not 400).
    assert f'kp=[{round(float(kp_in_use[0]), 4)}' in r.reason, r.reason
    np.testing.assert_array_equal(pid.law.pid.kp, kp_in_use)
    assert cli.get('/' + names.JOINT_PID, 'kp') == [400.0]
    assert 'has no effect' in cli.describe('/' + names.JOINT_PID, 'kp').description
    r = cli.set('/' + names.JOINT_PID, 'gain_mode', 'explicit')
    assert r.successful and not r.reason
    np.testing.assert_array_equal(pid.law.pid.kp, np.full(7, 400.0))
    r = cli.set('/' + names.JOINT_PID, 'natural_frequency', 25.0)
    assert r.successful and 'natural_frequency is stored but not used' in r.reason
    r = cli.set('/' + names.COMPUTED_TORQUE, 'kd', [30.0])
    assert r.successful and 'kd is stored but not used' in r.reason


def test_the_scenario_parameter_follows_what_runs(rig):
    cli = Cli(rig)
    gen = rig.generator
    res = rig.call(LoadScenario, names.SRV_LOAD_SCENARIO, LoadScenario.Request(
        scenario='joint_via_points'))
    assert res.accepted, res.message
    assert cli.get('/' + names.TRAJECTORY, 'scenario') == 'joint_via_points'
    traj = gen._planners['joint'].trajectory
    # Setting the value it has does not start it again.
    assert cli.set('/' + names.TRAJECTORY, 'scenario', 'joint_via_points').successful
    assert gen._planners['joint'].trajectory is traj
    # Another goal replaces the scenario: the parameter says none runs.
    ok, text, _ = gen._joint_goal(_goal(HOME), '')
    assert ok, text
    assert cli.get('/' + names.TRAJECTORY, 'scenario') == ''
    assert cli.set('/' + names.TRAJECTORY, 'scenario', 'joint_step').successful
    assert gen._goal == 'scenario joint_step'


def _goal(q, t=0.5):
    from robot_control_py.testing import joint_trajectory_msg
    return joint_trajectory_msg([(t, q)], load_robot('panda').joint_names)
