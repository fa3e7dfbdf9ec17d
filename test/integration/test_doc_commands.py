"""Every ``ros2`` command line of the README and docs/ parses as the ros2 CLI parses it.

No nodes run here: each line is split as a POSIX shell splits it (``shlex``), then

* ``ros2 run PKG EXE --ros-args -p name:=value``: the executable is one of the registry's,
  every ``name`` is a parameter of that node, and ``value`` (YAML, as rcl reads it) has the
  parameter's type and satisfies its spec;
* ``ros2 param set NODE NAME VALUE``: ``VALUE`` goes through rclpy's
  ``get_parameter_value`` (what ``ros2 param set`` calls), then the same checks; a
  read-only parameter is not set at run time;
* ``ros2 service call`` / ``ros2 topic pub`` / ``ros2 action send_goal``: the type imports
  and the YAML fills its request, message or goal the way rosidl_runtime_py's
  ``set_message_fields`` does;
* ``ros2 topic echo|hz`` and ``ros2 param get|describe``: the topic, node and parameter
  exist in names.py and the specs.

The trajectory generator runs on sim time next to the sim: every ``ros2 run`` line of it
sets ``use_sim_time:=true``.
"""

import glob
import os
import re

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import get_parameter_value, parameter_value_to_python

from robot_control_py import names, registry
from cli_lines import command_lines, fill, import_type

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOCS = [os.path.join(ROOT, 'README.md')] + sorted(glob.glob(os.path.join(ROOT, 'docs', '*.md')))
#: A YAML value of ``-p name:=value`` -> the parameter type rcl gives it.
#: Packages of a full Jazzy install the docs mention (not built here): not checked.
EXTERNAL_PACKAGES = ('tf2_ros', 'rqt_robot_monitor', 'foxglove_bridge', 'rviz2')
_YAML_TYPES = ((bool, ParameterType.PARAMETER_BOOL), (int, ParameterType.PARAMETER_INTEGER),
               (float, ParameterType.PARAMETER_DOUBLE), (str, ParameterType.PARAMETER_STRING))


COMMANDS = [(os.path.relpath(path, ROOT), n, argv) for path in DOCS
            for n, argv in command_lines(open(path).read())]


def _specs(node_name):
    entry = registry.node(node_name.lstrip('/'))
    return {s.name: s for s in entry.load().parameter_specs()}


def _check_value(node_name, name, ptype, value, where):
    specs = _specs(node_name)
    if name == 'use_sim_time':
        assert ptype == ParameterType.PARAMETER_BOOL, where
        return None
    assert name in specs, f'{where}: {node_name} has no parameter {name}'
    spec = specs[name]
    assert ptype == spec.type, (f'{where}: {name} is a {spec.type_name}, the command gives '
                                f'type {ptype}')
    reason = spec.check(value)
    assert reason is None, f'{where}: {reason}'
    return spec


def _ros_args(argv):
    """``-p name:=value`` pairs after ``--ros-args``."""
    if '--ros-args' not in argv:
        return []
    rest = argv[argv.index('--ros-args') + 1:]
    return [rest[k + 1].split(':=', 1) for k, a in enumerate(rest) if a == '-p']


def _type_of(yaml_value):
    if isinstance(yaml_value, list):
        if all(isinstance(v, float) for v in yaml_value) and yaml_value:
            return ParameterType.PARAMETER_DOUBLE_ARRAY
        if all(isinstance(v, str) for v in yaml_value) and yaml_value:
            return ParameterType.PARAMETER_STRING_ARRAY
        return None
    for kind, ptype in _YAML_TYPES:
        if isinstance(yaml_value, kind):
            return ptype
    return None


def test_the_docs_have_commands():
    files = {f for f, _, _ in COMMANDS}
    assert 'README.md' in files and 'docs/sim.md' in files
    assert len(COMMANDS) > 40


@pytest.mark.parametrize('where_, argv', [(f'{f}:{n}', a) for f, n, a in COMMANDS],
                         ids=[f'{f}:{n}' for f, n, _ in COMMANDS])
def test_command_parses(where_, argv):
    where = f'{where_}: {" ".join(argv)}'
    verb = argv[1:3]
    if verb[0] == 'run':
        pkg, exe = argv[2], argv[3]
        if pkg in EXTERNAL_PACKAGES:
            return
        entries = [e for e in registry.NODES if (e.package, e.executable) == (pkg, exe)]
        assert entries, f'{where}: no executable {pkg} {exe}'
        params = dict(_ros_args(argv))
        for name, text in params.items():
            value = yaml.safe_load(text)
            _check_value(entries[0].name, name, _type_of(value), value, where)
        if exe == names.TRAJECTORY:
            assert params.get('use_sim_time') == 'true', (
                f'{where}: next to the sim the generator runs on sim time '
                '(-p use_sim_time:=true)')
    elif verb == ['param', 'set']:
        node, name, text = argv[3], argv[4], argv[5]
        if '<' in node:
            return                      # a placeholder (/<controller>)
        pv = get_parameter_value(string_value=text)          # raises as ros2 param set does
        spec = _check_value(node, name, pv.type, parameter_value_to_python(pv), where)
        assert spec is None or not spec.read_only, f'{where}: {name} is read-only'
    elif verb in (['param', 'get'], ['param', 'describe']):
        if '<' not in argv[3]:
            assert argv[4] in _specs(argv[3]), where
    elif verb in (['service', 'call'], ['topic', 'pub'], ['action', 'send_goal']):
        rest = [a for a in argv[3:] if not a.startswith('-')]
        if verb == ['topic', 'pub']:
            rest = [a for k, a in enumerate(argv[3:]) if not a.startswith('-')
                    and not (k > 0 and argv[3 + k - 1] == '-r')]
        _, type_name, *text = rest
        cls = import_type(type_name)
        target = (cls.Request() if verb[0] == 'service' else
                  cls.Goal() if verb[0] == 'action' else cls())
        if text:
            fill(target, yaml.safe_load(text[0]), where)
    elif verb[0] == 'topic':
        topic = argv[3]
        known = {getattr(names, k) for k in dir(names) if k.isupper()
                 and isinstance(getattr(names, k), str) and getattr(names, k).startswith('/')}
        own = re.fullmatch(r'/(\w+)/(controller_state|commands)', topic)
        assert topic in known or (own and own.group(1) in names.CONTROLLERS), where
