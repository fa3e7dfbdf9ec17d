"""The launcher's plan from arguments and scenario files (no processes, no rclpy)."""

import importlib.util
import os
import sys

import pytest
import yaml

from robot_control_py import names
from robot_control_py.launcher.commands import child_command, child_env, ros_args
from robot_control_py.launcher.plan import LaunchError, make_plan, parser

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def load(name):
    spec = importlib.util.spec_from_file_location(
        name, os.path.join(ROOT, 'scripts', name + '.py'))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def plan(*argv):
    return make_plan(parser().parse_args(list(argv)))


def test_tour_switches_evenly_through_the_five_controllers():
    p = plan('--scenario', 'tour', '--duration', '20')
    assert p.controllers == list(names.CONTROLLERS)
    assert p.switch_times == pytest.approx([0.0, 4.0, 8.0, 12.0, 16.0])
    assert p.duration == 20.0
    assert set(p.nodes) == {'sim', 'trajectory_generator', *names.CONTROLLERS}


def test_default_duration_is_the_scenario_plus_a_tail():
    p = plan('--scenario', 'joint_step')
    assert p.duration == pytest.approx(9.0 + 0.5)      # 1 + 4 + 4 s of segments
    assert p.controllers == ['joint_pid_controller'] and p.push is None


def test_environment_goes_to_the_sim_and_the_push_to_the_schedule():
    p = plan('--scenario', 'chalkboard', '--lockstep', '--only-used')
    assert p.params['sim'] == {'robot': 'panda', 'lockstep': True, 'surface': 'table',
                               'surface_offset': 0.30, 'surface_friction': 0.3,
                               'clock_divider': 50}       # nothing in lockstep runs on /clock
    w = plan('--scenario', 'tilted_plane')
    assert w.params['sim']['surface'] == 'plane'
    assert w.params['sim']['surface_normal'] == pytest.approx(
        [-0.34202014, 0.0, 0.93969262], abs=1e-6)
    assert w.params['hybrid_force_controller']['surface_normal'] == \
        w.params['sim']['surface_normal']
    assert p.nodes == ['sim', 'trajectory_generator', 'hybrid_force_controller']
    q = plan('--scenario', 'impedance_push')
    assert q.push == {'time': 3.0, 'duration': 0.2, 'wrench': [0.0, 20.0, 0.0, 0.0, 0.0, 0.0]}
    for c in names.CONTROLLERS:
        assert q.params[c]['active'] is False and q.params[c]['use_sim_time'] is True


def test_controller_override_and_extra_parameters():
    p = plan('--scenario', 'joint_via_points', '--controller',
             'joint_pid_controller, computed_torque_controller', '-p',
             'joint_pid_controller:kp:=[100, 200.5]', '-p', 'sim:timestep:=0.0005')
    assert p.controllers == ['joint_pid_controller', 'computed_torque_controller']
    assert p.switch_times[1] == pytest.approx(p.duration / 2)
    assert p.params['joint_pid_controller']['kp'] == [100, 200.5]
    assert p.params['sim']['timestep'] == 0.0005


@pytest.mark.parametrize('argv, why', [
    (['--controller', 'no_such_controller'], 'unknown controller'),
    (['--robot', 'ur5'], 'written for robot panda'),
    (['--duration', '-1'], 'positive'),
    (['--scenario', 'no_such_scenario'], 'cannot read scenario'),
    (['-p', 'nobody:x:=1'], "unknown node 'nobody'"),
])
def test_bad_arguments_are_refused_with_the_reason(argv, why):
    with pytest.raises(LaunchError, match=why):
        plan(*argv)


def test_bad_parameter_syntax_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        parser().parse_args(['-p', 'no_separator'])
    assert exc.value.code == 2 and 'NODE:NAME:=VALUE' in capsys.readouterr().err


@pytest.mark.parametrize('argv, why', [
    (['-p', 'sim:kp:=[1,'], "argument -p/--param: 'sim:kp:=[1,': the value is not YAML "
                            "(expected the node content, but found '<stream end>')"),
    (['--duration', 'abc'], "argument --duration: invalid float value: 'abc'"),
    (['--no-such-flag'], 'unrecognized arguments: --no-such-flag'),
])
def test_a_bad_command_line_is_one_line_without_a_traceback(argv, why, capsys):
    with pytest.raises(SystemExit) as exc:
        parser().parse_args(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert err == f'launch.py: error: {why} (see launch.py --help)\n'      # one line


def test_ros_args_round_trip_through_yaml():
    params = {'robot': 'panda', 'lockstep': True, 'surface_offset': 0.3, 'kp': [1.0, 2.5],
              'name': 'a b', 'empty': '', 'count': 3, 'word': 'true'}
    args = ros_args(params)
    assert args[0] == '--ros-args' and args[1::2] == ['-p'] * len(params)
    back = {}
    for item in args[2::2]:
        k, v = item.split(':=', 1)
        back[k] = yaml.safe_load(v)
    assert back == params


def test_children_run_the_installed_executables_or_the_source_tree(tmp_path):
    lib = tmp_path / 'lib' / 'robot_sim_py'
    lib.mkdir(parents=True)
    exe = lib / 'sim_node'
    exe.write_text('#!/bin/sh\n')
    exe.chmod(0o755)
    cmd = child_command('sim', {'robot': 'panda'}, prefix=str(tmp_path))
    assert cmd[:2] == [str(exe), '--ros-args']
    cmd = child_command('trajectory_generator', {}, prefix=str(tmp_path))
    assert cmd[1:3] == ['-m', 'robot_control_py.nodes.trajectory_generator']


def test_child_environment_is_localhost_only_unless_the_user_chose():
    env = child_env(domain_id=42, base={'PATH': '/bin'})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert sys.prefix in env['AMENT_PREFIX_PATH'].split(os.pathsep)
    mine = child_env(base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert mine['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'


def test_demo_defaults_yield_to_the_users_arguments():
    demo = load('demo')
    assert demo.demo_args([]) == ['--scenario', 'joint_step', '--controller',
                                  'computed_torque_controller', '--lockstep']
    assert demo.demo_args(['--scenario', 'tour']) == ['--lockstep', '--scenario', 'tour']
    assert demo.demo_args(['--controller=joint_pid_controller', '--real-time']) == [
        '--scenario', 'joint_step', '--controller=joint_pid_controller', '--real-time']
    parser().parse_args(demo.demo_args(['--real-time']))     # no flag conflict
