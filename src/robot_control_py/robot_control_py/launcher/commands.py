"""How each node is started: its command line and the environment of every child (pure)."""

import importlib.util
import json
import os
import sys

from robot_control_py import names, registry
from robot_control_py.ros_env import localhost_only


def ros_args(params):
    """``--ros-args -p name:=value ...`` for a parameter dict (values as YAML literals)."""
    out = ['--ros-args']
    for k, v in params.items():
        out += ['-p', f'{k}:={yaml_literal(v)}']
    return out


def yaml_literal(value):
    """A value written the way ``-p name:=value`` parses it back (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(yaml_literal(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value) if (not value or any(c in value for c in ' :[]{},#"\'')
                                     or value in ('true', 'false', 'null')) else value
    return str(value)


def child_command(node, params, from_source=False, prefix=sys.prefix):
    """Command line of one node: the installed ``lib/<pkg>/<exe>``, or ``python -m``."""
    entry = registry.node(node)
    if from_source or not entry.is_installed(prefix):
        cmd = [sys.executable, '-m', entry.module]
    else:
        cmd = [entry.installed_path(prefix)]
    return cmd + ros_args(params)


def source_paths():
    """The folders that hold the robot_control_py and robot_sim_py packages imported here."""
    out = []
    for pkg in (names.CONTROL_PACKAGE, names.SIM_PACKAGE):
        spec = importlib.util.find_spec(pkg)
        if spec is not None and spec.submodule_search_locations:
            out.append(os.path.dirname(os.path.abspath(spec.submodule_search_locations[0])))
    return out


def child_env(domain_id=None, from_source=False, base=None):
    """Environment of the launcher and its children: localhost-only discovery, the domain."""
    env = localhost_only(dict(os.environ if base is None else base))
    # The launcher's deep-reader profile (recording.use_reader_profile) is its own.
    if env.get('FASTRTPS_DEFAULT_PROFILES_FILE', '').endswith('recorder_fastdds.xml'):
        del env['FASTRTPS_DEFAULT_PROFILES_FILE']
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes + [sys.prefix])
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if from_source:
        env['PYTHONPATH'] = os.pathsep.join(
            source_paths() + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    return env
