"""The node registry: every entry points at a real class, main and ros2-run wrapper."""

import ast
import os
import subprocess
import sys

import pytest

from robot_control_py import names, registry

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SRC = os.path.join(ROOT, 'src')


def _module_file(entry):
    return os.path.join(SRC, entry.module.split('.')[0], *entry.module.split('.')) + '.py'


def test_seven_nodes_with_the_names_of_names_py():
    assert [e.name for e in registry.NODES] == [names.SIM_NODE, *names.CONTROLLERS,
                                                names.TRAJECTORY]
    sim = registry.node(names.SIM_NODE)
    assert (sim.package, sim.executable, sim.node_class) == (
        'robot_sim_py', 'sim_node', 'robot_sim_py.sim_node:SimNode')
    pid = registry.node(names.JOINT_PID)
    assert pid.node_class == 'robot_control_py.nodes.joint_pid_controller:JointPidController'
    assert pid.entry_point == 'robot_control_py.nodes.joint_pid_controller:main'
    assert pid.console_script == ('joint_pid_controller = '
                                  'robot_control_py.nodes.joint_pid_controller:main')
    assert pid.installed_path('/p') == '/p/lib/robot_control_py/joint_pid_controller'
    with pytest.raises(KeyError, match="unknown node 'nobody'"):
        registry.node('nobody')


@pytest.mark.parametrize('entry', registry.NODES, ids=lambda e: e.name)
def test_each_entry_names_a_class_and_a_main_of_its_module(entry):
    with open(_module_file(entry)) as f:
        tree = ast.parse(f.read())
    classes = {n.name for n in tree.body if isinstance(n, ast.ClassDef)}
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert entry.class_name in classes and 'main' in functions


@pytest.mark.parametrize('package', [names.SIM_PACKAGE, names.CONTROL_PACKAGE])
def test_the_ros2_run_wrappers_are_exactly_the_registered_executables(package):
    wrappers = sorted(os.listdir(os.path.join(SRC, package, 'lib_wrappers')))
    assert wrappers == sorted(e.executable for e in registry.package_nodes(package))


def test_importing_the_registry_loads_neither_rclpy_nor_numpy():
    code = ('import sys, robot_control_py.registry; '
            'print(sorted(m for m in ("rclpy", "numpy") if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, env={**os.environ, 'PYTHONPATH': os.path.join(
                             SRC, 'robot_control_py')}, check=True).stdout
    assert out.strip() == '[]'
