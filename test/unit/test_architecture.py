"""The layers of docs/architecture.md: no module imports from a layer above its own, and
rclpy and the message packages appear only from the ROS boundary up."""

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONTROL = os.path.join(ROOT, 'src', 'robot_control_py', 'robot_control_py')
SIM = os.path.join(ROOT, 'src', 'robot_sim_py', 'robot_sim_py')

#: Module (dotted, prefix match) -> layer, as in docs/architecture.md.
LAYERS = {
    'robot_control_py.names': 0, 'robot_control_py.spatial': 0, 'robot_control_py.numeric': 0,
    'robot_control_py.model': 1, 'robot_control_py.design': 1, 'robot_control_py.metrics': 1,
    'robot_control_py.description': 1, 'robot_control_py.health': 1,
    'robot_control_py.laws': 2,
    'robot_control_py.trajectory': 3,
    'robot_control_py.controller_model': 3, 'robot_sim_py.sim_core': 3, 'robot_sim_py.safety': 3,
    'robot_control_py.cycle': 4, 'robot_sim_py.direct_loop': 4,
    'robot_control_py.conversions': 5, 'robot_control_py.params': 5,
    'robot_control_py.registry': 5, 'robot_control_py.ros_env': 5,
    'robot_control_py.diagnostics': 5, 'robot_control_py.base_node': 5,
    'robot_control_py.executor': 5, 'robot_control_py.serialized': 5,
    'robot_control_py.tap': 5,
    'robot_control_py.nodes': 6, 'robot_sim_py.sim_node': 6, 'robot_control_py.recording': 6,
    'robot_control_py.results': 6, 'robot_control_py.plots': 6, 'robot_control_py.quality': 6,
    'robot_sim_py.tf_publisher': 6,
    'robot_control_py.launcher': 7, 'robot_control_py.testing': 7,
}
ROS_BOUNDARY = 5
ROS_PACKAGES = ('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'geometry_msgs',
                'trajectory_msgs', 'rosgraph_msgs', 'std_srvs', 'builtin_interfaces',
                'robot_interfaces_msgs', 'control_msgs', 'tf2_msgs', 'diagnostic_msgs')


def layer_of(module):
    best = None
    for prefix, layer in LAYERS.items():
        if module == prefix or module.startswith(prefix + '.'):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, layer)
    return None if best is None else best[1]


def modules():
    for pkg, top in (('robot_control_py', CONTROL), ('robot_sim_py', SIM)):
        for folder, _, files in os.walk(top):
            for f in files:
                if f.endswith('.py'):
                    rel = os.path.relpath(os.path.join(folder, f), os.path.dirname(top))
                    name = rel[:-3].replace(os.sep, '.').removesuffix('.__init__')
                    yield name, os.path.join(folder, f)


def imports(path, module):
    tree = ast.parse(open(path).read())
    package = module if path.endswith('__init__.py') else module.rsplit('.', 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parts = package.split('.')
                base = '.'.join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            yield base
            for a in node.names:            # 'from robot_control_py import names'
                yield f'{base}.{a.name}'


ALL = sorted(modules())


def test_every_module_has_a_layer():
    missing = [m for m, _ in ALL if layer_of(m) is None
               and m not in ('robot_control_py', 'robot_sim_py')]
    assert not missing, f'give these a layer in docs/architecture.md and here: {missing}'


@pytest.mark.parametrize('module, path', ALL, ids=[m for m, _ in ALL])
def test_imports_go_down_and_ros_stays_above_the_boundary(module, path):
    mine = layer_of(module)
    if mine is None:
        return
    for name in imports(path, module):
        root = name.split('.')[0]
        if root in ROS_PACKAGES:
            assert mine >= ROS_BOUNDARY, f'{module} (layer {mine}) imports {name}'
        theirs = layer_of(name)
        if theirs is not None:
            assert theirs <= mine, f'{module} (layer {mine}) imports {name} (layer {theirs})'


#: Issue 12's measures of a node layer that is easy to live in.
NODE_FILE_LINES = 500
NODE_FUNCTION_LINES = 50
LAUNCH_SCRIPT_LINES = 100


def test_node_modules_and_their_functions_stay_small():
    too_long = []
    folder = os.path.join(CONTROL, 'nodes')
    paths = [os.path.join(folder, f) for f in sorted(os.listdir(folder)) if f.endswith('.py')]
    for path in paths:
        text = open(path).read()
        name = os.path.relpath(path, ROOT)
        if text.count('\n') > NODE_FILE_LINES:
            too_long.append(f'{name}: {text.count(chr(10))} lines')
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > NODE_FUNCTION_LINES:
                    too_long.append(f'{name}: {node.name} has {length} lines')
    launch = open(os.path.join(ROOT, 'scripts', 'launch.py')).read()
    if launch.count('\n') >= LAUNCH_SCRIPT_LINES:
        too_long.append(f'scripts/launch.py: {launch.count(chr(10))} lines')
    assert not too_long, too_long
