#!/usr/bin/env python3
"""Run a scenario: sim, trajectory generator and controllers, then results, plots, recording.

Plain Python, no ros2 launch. By default every node is a separate process (the installed
executables, what ``ros2 run`` starts), with its output in ``<run-dir>/logs/<node>.log``;
``--one-process`` runs them all in this process with one executor. The launcher itself is a
node (``/run_launcher``) that records every topic, activates the controllers, starts the
scenario (``/trajectory_generator/load_scenario``), switches controllers (the tour) and
pushes the arm (``/sim/apply_wrench``) at the scenario's times, and shows progress. At the
end it prints a results table per controller (tracking RMS and max error, overshoot, 2 %
settling time, steady-state error, saturation time, loop rate) and writes, into the run
folder: results.md, results.json, PNG plots, recording.mcap (every topic, ros2 profile,
readable with mcap-ros2-support), the node logs and run.json (settings, commands, PIDs).

Exit status: 0 when the run completed, 1 when something failed (a node died, a service
refused, the sim stalled), 2 for bad arguments, 130 after Ctrl-C, 143 after SIGTERM. Every
process it started is stopped (SIGINT, then SIGTERM and SIGKILL after a timeout).

Examples::

    .venv/bin/python scripts/launch.py --scenario joint_step
    .venv/bin/python scripts/launch.py --scenario tour --lockstep
    .venv/bin/python scripts/launch.py --scenario chalkboard --one-process --duration 5
    .venv/bin/python scripts/launch.py --scenario joint_via_points \\
        --controller joint_pid_controller -p joint_pid_controller:natural_frequency:=30

See docs/launcher.md.
"""

import argparse
from dataclasses import dataclass, field
import datetime
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCES = [os.path.join(ROOT, 'src', p) for p in ('robot_control_py', 'robot_sim_py')]
# The launcher and --from-source children use the source tree (what this checkout holds).
for _p in reversed(SOURCES):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from robot_control_py import names  # noqa: E402
from robot_control_py.ros_env import localhost_only  # noqa: E402

LAUNCHER_NODE = 'run_launcher'
PROGRESS_TOPIC = getattr(names, 'TRAJECTORY_PROGRESS', '/trajectory_generator/progress')
#: Modules of the nodes, for --from-source and --one-process: node -> (module, class names).
NODE_MODULES = {
    names.SIM_NODE: ('robot_sim_py.sim_node', ('SimNode', 'Sim')),
    names.TRAJECTORY: ('robot_control_py.nodes.trajectory_generator',
                       ('TrajectoryGenerator',)),
}
for _c in names.CONTROLLERS:
    NODE_MODULES[_c] = ('robot_control_py.nodes.' + _c,
                        (''.join(w.capitalize() for w in _c.split('_')),
                         ''.join(w.capitalize() for w in _c.split('_')[:-1]) + 'Node'))
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143
#: s (wall clock) for the sim to announce a newly activated controller.
SWITCH_TIMEOUT = 10.0


class LaunchError(RuntimeError):
    """A failure that ends the run with exit status 1 (the message says what and why)."""


class Terminated(BaseException):
    """SIGTERM received."""


# ---------------------------------------------------------------- plan (pure)

@dataclass
class Plan:
    """What a run does, derived from the arguments and the scenario file.

    Attributes
    ----------
    scenario : robot_control_py.trajectory.scenario.Scenario
    robot : str
    controllers : list of str
        Controllers to activate, in order; the first at the start.
    switch_times : list of float
        Scenario time (s) at which each of ``controllers`` is activated (first = 0).
    push : dict or None
        ``{'time', 'duration', 'wrench'}`` (s, s, 6 numbers N / N m, world frame).
    duration : float
        Sim seconds to run from the scenario start.
    nodes : list of str
        Nodes to start (sim, trajectory generator, controllers).
    params : dict
        node -> {parameter: value}.
    """

    scenario: object
    robot: str
    controllers: list
    switch_times: list
    push: object
    duration: float
    nodes: list
    params: dict = field(default_factory=dict)
    scenario_arg: str = ''


def parse_param(text):
    """``node:name:=value`` -> (node, name, value), value parsed as YAML (number, bool, list)."""
    import yaml
    try:
        target, value = text.split(':=', 1)
        node, name = target.rsplit(':', 1)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NODE:NAME:=VALUE (e.g. joint_pid_controller:natural_frequency:=20), "
            f"got {text!r}") from None
    if not node or not name:
        raise argparse.ArgumentTypeError(f'empty node or parameter name in {text!r}')
    return node, name, yaml.safe_load(value)


def parser():
    """The command-line interface."""
    from robot_control_py.model import robot_names
    p = argparse.ArgumentParser(
        prog='launch.py', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='scenarios: joint_step, joint_via_points, cartesian_line, figure_eight, '
               'chalkboard, impedance_push, tour (or a path to a scenario YAML file)')
    p.add_argument('--scenario', default='joint_step',
                   help='name of a shipped scenario or path to a YAML file (default joint_step)')
    p.add_argument('--list', action='store_true', help='list the shipped scenarios and exit')
    p.add_argument('--robot', choices=robot_names(), help="default: the scenario's robot")
    p.add_argument('--controller',
                   help="controller to run (default: the scenario's); a comma-separated list "
                        "is switched through at evenly spaced times, like the tour")
    p.add_argument('--duration', type=float,
                   help="sim seconds to run from the scenario start (default: the scenario's "
                        "duration plus 0.5 s)")
    p.add_argument('--one-process', action='store_true',
                   help='run every node in this process with one executor')
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', action='store_true',
                      help='the sim steps when the active controller answers: deterministic, '
                           'as fast as the loop runs')
    mode.add_argument('--real-time', action='store_true', help='sim paced at real time '
                      '(default)')
    p.add_argument('--executor', choices=('single', 'multi'), default='single',
                   help='rclpy executor of this process (with --one-process: of every node): '
                        'single (default, measured faster here) or multi (MultiThreaded)')
    p.add_argument('--run-dir', help='output folder (default runs/<timestamp>_<scenario>)')
    p.add_argument('--no-plots', action='store_true', help='do not write PNG plots')
    p.add_argument('--no-record', action='store_true', help='do not write recording.mcap')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    p.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID for this run (0-232)')
    p.add_argument('--only-used', action='store_true',
                   help='start only the controllers the run activates (default: all five)')
    p.add_argument('--from-source', action='store_true',
                   help='run the nodes from the source tree (python -m) instead of the '
                        'installed executables')
    p.add_argument('-p', '--param', action='append', type=parse_param, default=[],
                   metavar='NODE:NAME:=VALUE', help='extra node parameter (repeatable)')
    p.add_argument('--startup-timeout', type=float, default=90.0,
                   help='s to wait for every node to come up (default 90)')
    p.add_argument('--stall-timeout', type=float, default=20.0,
                   help='fail when sim time does not advance for this many s (default 20)')
    return p


def scenario_list():
    """Text listing of the shipped scenarios: name, kind, controllers, description."""
    from robot_control_py.trajectory.scenario import list_scenarios, load_scenario
    lines = []
    for path in list_scenarios():
        sc = load_scenario(path)
        lines.append(f'{sc.name:18s} {sc.kind:5s} {sc.robot:6s} {",".join(sc.controller)}\n'
                     f'{"":18s} {sc.description}\n')
    return ''.join(lines)


def make_plan(args):
    """Check the arguments against the scenario and derive the :class:`Plan`.

    Raises
    ------
    LaunchError
        For a scenario that cannot be loaded or does not fit the arguments.
    """
    from robot_control_py.trajectory.scenario import load_scenario
    from robot_control_py.trajectory.validation import TrajectoryError
    try:
        sc = load_scenario(args.scenario)
    except TrajectoryError as err:
        raise LaunchError(str(err)) from None
    robot = args.robot or sc.robot
    if robot != sc.robot:
        raise LaunchError(f'scenario {sc.name} is written for robot {sc.robot}, not {robot} '
                          f'(scenario poses and joint targets are robot-specific)')
    if args.controller:
        ctrls = [c.strip() for c in args.controller.split(',') if c.strip()]
    else:
        ctrls = list(sc.controller) or [names.COMPUTED_TORQUE]
    for c in ctrls:
        if c not in names.CONTROLLERS:
            raise LaunchError(f"unknown controller '{c}'; known: {', '.join(names.CONTROLLERS)}")
    try:
        nominal = sc.trajectory().duration
    except TrajectoryError as err:
        raise LaunchError(str(err)) from None
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise LaunchError(f'--duration must be a positive number of seconds, got '
                          f'{args.duration}')
    duration = args.duration if args.duration is not None else nominal + 0.5
    switch = [k * duration / len(ctrls) for k in range(len(ctrls))]
    env = sc.environment or {}
    push = env.get('push')
    if push is not None:
        push = {'time': float(push.get('time', 0.0)),
                'duration': float(push.get('duration', 0.1)),
                'wrench': [float(x) for x in push.get('wrench', [0.0] * 6)]}
        if len(push['wrench']) != 6:
            raise LaunchError(f'environment.push.wrench must have 6 numbers, got '
                              f'{push["wrench"]}')
    used = [c for c in names.CONTROLLERS if c in ctrls]
    nodes = [names.SIM_NODE, names.TRAJECTORY]
    nodes += used if args.only_used else list(names.CONTROLLERS)
    sim = {'robot': robot, 'lockstep': bool(args.lockstep),
           'surface': str(env.get('surface', 'none'))}
    if 'surface_offset' in env:
        sim['surface_offset'] = float(env['surface_offset'])
    # In lockstep, sim time runs at whatever speed the machine allows and a timer on
    # /clock skips periods: the generator publishes from the /joint_states callback.
    gen = {'robot': robot, 'use_sim_time': True}
    if args.lockstep:
        gen['sync_to_states'] = True
    params = {names.SIM_NODE: sim, names.TRAJECTORY: gen}
    for c in names.CONTROLLERS:
        params[c] = {'robot': robot, 'use_sim_time': True, 'active': False}
    if sc.name == 'tour':       # the pure spring-damper lags a moving reference (~36 mrad)
        params[names.IMPEDANCE]['feedforward'] = True
    for node, name, value in args.param:
        if node not in params:
            raise LaunchError(f"-p {node}:{name}: unknown node '{node}'; nodes: "
                              f"{', '.join(params)}")
        params[node][name] = value
    if args.lockstep:
        # Each controller answers a state only once the generator's set-point for it has
        # arrived, so lockstep stays exact across processes (the generator publishes every
        # 1/rate of sim time; 500 Hz is its default).
        gen.setdefault('rate', 500.0)
        for c in names.CONTROLLERS:
            params[c].setdefault('reference_sync_period', 1.0 / float(gen['rate']))
    return Plan(scenario=sc, robot=robot, controllers=ctrls, switch_times=switch, push=push,
                duration=duration, nodes=nodes, params=params, scenario_arg=args.scenario)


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


def node_package(node):
    return names.SIM_PACKAGE if node == names.SIM_NODE else names.CONTROL_PACKAGE


def node_executable(node):
    return 'sim_node' if node == names.SIM_NODE else node


def installed_executable(node, prefix=sys.prefix):
    """``<prefix>/lib/<pkg>/<exe>`` of a node (what ``ros2 run`` starts)."""
    return os.path.join(prefix, 'lib', node_package(node), node_executable(node))


def installed(node, prefix=sys.prefix):
    return os.access(installed_executable(node, prefix), os.X_OK)


def child_command(node, params, from_source=False, prefix=sys.prefix):
    """Command line of one node: the installed ``lib/<pkg>/<exe>``, or ``python -m``."""
    exe = installed_executable(node, prefix)
    if from_source or not os.access(exe, os.X_OK):
        cmd = [sys.executable, '-m', NODE_MODULES[node][0]]
    else:
        cmd = [exe]
    return cmd + ros_args(params)


def child_env(domain_id=None, from_source=False, base=None):
    """Environment of the launcher and its children: localhost-only discovery, the domain."""
    env = localhost_only(dict(os.environ if base is None else base))
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes + [sys.prefix])
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if from_source:
        env['PYTHONPATH'] = os.pathsep.join(
            SOURCES + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    return env


def default_run_dir(scenario_name, now=None):
    now = now or datetime.datetime.now()
    return os.path.join(ROOT, 'runs', f'{now:%Y%m%d-%H%M%S}_{scenario_name}')


# ---------------------------------------------------------------- child processes

def _die_with_parent():
    """In the child, before exec: SIGINT when the launcher dies (Linux prctl)."""
    try:
        import ctypes
        ctypes.CDLL(None).prctl(1, int(signal.SIGINT))     # PR_SET_PDEATHSIG
    except Exception:
        pass


class Child:
    """One node process, in its own process group, output to a log file."""

    def __init__(self, name, cmd, env, log_path):
        self.name, self.cmd, self.log_path = name, cmd, log_path
        self._log = open(log_path, 'wb')
        self._log.write(('$ ' + ' '.join(shlex.quote(c) for c in cmd) + '\n').encode())
        self._log.flush()
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True,
                                     preexec_fn=_die_with_parent if sys.platform.startswith(
                                         'linux') else None)
        self.pid = self.proc.pid

    def poll(self):
        return self.proc.poll()

    def signal(self, sig):
        if self.proc.poll() is None:
            try:
                os.killpg(self.pid, sig)
            except ProcessLookupError:
                pass

    def close(self):
        self._log.close()

    def tail(self, lines=15):
        try:
            with open(self.log_path, 'rb') as f:
                text = f.read()[-20000:].decode(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])


class Children:
    """The node processes of a run: start, watch, stop."""

    def __init__(self):
        self.children = []
        self.expected_exit = False

    def start(self, name, cmd, env, log_path):
        child = Child(name, cmd, env, log_path)
        self.children.append(child)
        return child

    def dead(self):
        """The first child that has exited (None while all run)."""
        for c in self.children:
            if c.poll() is not None:
                return c
        return None

    def stop(self, timeout=8.0, term_timeout=3.0):
        """SIGINT every child, then SIGTERM, then SIGKILL; return {name: exit code}."""
        self.expected_exit = True
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, term_timeout),
                          (signal.SIGKILL, 2.0)):
            alive = [c for c in self.children if c.poll() is None]
            if not alive:
                break
            for c in alive:
                c.signal(sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(c.poll() is None for c in alive):
                time.sleep(0.02)
        codes = {}
        for c in self.children:
            try:
                codes[c.name] = c.proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                codes[c.name] = None
            c.close()
        return codes


# ---------------------------------------------------------------- ROS side

class Conductor:
    """The launcher's node: recording, service calls, switching, live values.

    Parameters
    ----------
    context : rclpy.context.Context
    log : RunLog
    recording : McapRecording or None
    """

    def __init__(self, context, log, recording):
        from rclpy.node import Node
        from robot_control_py.recording import Recorder
        self.node = Node(LAUNCHER_NODE, context=context)
        self.log = log
        self.recorder = Recorder(self.node, recording, log, discovery_period=0.25)
        self.progress = float('nan')
        self.t_request = float('nan')
        self._clients = {}

    def client(self, srv_type, name):
        if name not in self._clients:
            self._clients[name] = self.node.create_client(srv_type, name)
        return self._clients[name]

    def node_names(self):
        return set(self.node.get_node_names())

    def call(self, srv_type, name, request, timeout=10.0, check=None):
        """Call a service and wait (the executor spins elsewhere); return the response."""
        client = self.client(srv_type, name)
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if check:
                check()
            if time.monotonic() > deadline:
                raise LaunchError(f'service {name} is not available after {timeout:.0f} s')
            time.sleep(0.05)
        future = client.call_async(request)
        while not future.done():
            if check:
                check()
            if time.monotonic() > deadline:
                raise LaunchError(f'service {name} did not answer within {timeout:.0f} s')
            time.sleep(0.01)
        if future.exception() is not None:
            raise LaunchError(f'service {name} failed: {future.exception()}')
        return future.result()

    def set_parameters(self, node, params, timeout=10.0, check=None):
        """Set parameters through ``/<node>/set_parameters`` (what ``ros2 param set`` does)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in params.items()])
        resp = self.call(SetParameters, f'/{node}/set_parameters', req, timeout, check)
        for (k, _), r in zip(params.items(), resp.results):
            if not r.successful:
                raise LaunchError(f'{node} refused {k}: {r.reason}')

    def activate(self, controller, check=None):
        self.set_parameters(controller, {'active': True}, check=check)
        self.log.add_event(f'activate {controller}')

    def load_scenario(self, scenario, check=None, retry_for=10.0):
        """Start the scenario; retry a refusal for ``retry_for`` s (the generator refuses
        until it has received /clock and /joint_states, which may come after discovery)."""
        from robot_interfaces_msgs.srv import LoadScenario
        deadline = time.monotonic() + retry_for
        while True:
            self.t_request = self.log.sim_time
            resp = self.call(LoadScenario, names.SRV_LOAD_SCENARIO,
                             LoadScenario.Request(scenario=scenario), 30.0, check)
            if resp.accepted or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        if not resp.accepted:
            raise LaunchError(f'the trajectory generator refused the scenario: {resp.message}')
        self.log.add_event(f'scenario started ({resp.duration:.3f} s)')
        return resp

    def push_async(self, push):
        """Ask the sim to push the end effector (answer checked later); returns the future."""
        from geometry_msgs.msg import Wrench
        from robot_interfaces_msgs.srv import ApplyWrench
        w = push['wrench']
        wrench = Wrench()
        wrench.force.x, wrench.force.y, wrench.force.z = w[:3]
        wrench.torque.x, wrench.torque.y, wrench.torque.z = w[3:]
        client = self.client(ApplyWrench, names.SRV_APPLY_WRENCH)
        self.log.add_event(f'push {w} for {push["duration"]} s')
        return client.call_async(ApplyWrench.Request(body='', wrench=wrench,
                                                     duration=push['duration']))

    def destroy(self):
        self.recorder.close()
        self.node.destroy_node()


def make_nodes(plan, context):
    """Create the plan's nodes in this process (--one-process), with parameter overrides."""
    import importlib
    from rclpy.parameter import Parameter
    nodes = []
    for name in plan.nodes:
        module, classes = NODE_MODULES[name]
        mod = importlib.import_module(module)
        cls = next((getattr(mod, c) for c in classes if hasattr(mod, c)), None)
        if cls is None:
            raise LaunchError(f'{module} has none of the node classes {classes}')
        overrides = [Parameter(k, value=v) for k, v in plan.params[name].items()]
        nodes.append(cls(context=context, parameter_overrides=overrides))
    return nodes


# ---------------------------------------------------------------- progress

class Progress:
    """One status line: in place on a terminal, else one line per second."""

    def __init__(self, quiet=False, stream=sys.stdout):
        self.quiet = quiet
        self.stream = stream
        self.tty = stream.isatty()
        self._last = 0.0
        self._width = 0

    def show(self, text, force=False):
        if self.quiet:
            return
        now = time.monotonic()
        if not force and now - self._last < (0.2 if self.tty else 1.0):
            return
        self._last = now
        if self.tty:
            import shutil
            text = text[:max(20, shutil.get_terminal_size().columns - 1)]
            self.stream.write('\r' + text.ljust(self._width))
            self._width = len(text)
        else:
            self.stream.write(text + '\n')
        self.stream.flush()

    def say(self, text):
        """A line of its own (always shown)."""
        self.end()
        self.stream.write(text + '\n')
        self.stream.flush()

    def end(self):
        if self.tty and self._width and not self.quiet:
            self.stream.write('\n')
            self.stream.flush()
        self._width = 0


def status_line(plan, t, active, log):
    err = log.latest['error'].get(active, float('nan'))
    rtf = log.latest['rtf']
    return (f'[{plan.scenario.name}] t {max(t, 0.0):6.2f} / {plan.duration:.2f} s  '
            f'{active or "-":28s} |e| {err:9.2e}  RTF {rtf:5.2f}')


# ---------------------------------------------------------------- the run

class Run:
    """One launcher run (see the module docstring)."""

    def __init__(self, args, plan, run_dir, out=sys.stdout):
        self.args, self.plan, self.run_dir = args, plan, run_dir
        self.progress = Progress(args.quiet, out)
        self.children = Children()
        self.nodes = []
        self.failure = None
        self.shutdown_errors = {}
        self.spin_errors = []
        self.pushes = []
        self.from_source = bool(args.from_source)
        self.t_start = None
        self.t_end = None
        self.info = {'argv': sys.argv, 'scenario': plan.scenario.path, 'robot': plan.robot,
                     'controllers': plan.controllers, 'switch_times': plan.switch_times,
                     'duration': plan.duration, 'lockstep': bool(args.lockstep),
                     'one_process': bool(args.one_process), 'params': plan.params,
                     'children': {}}

    def say(self, text):
        self.progress.say(text)

    def write_info(self):
        with open(os.path.join(self.run_dir, 'run.json'), 'w') as f:
            json.dump(self.info, f, indent=2, default=str)

    # -- processes
    def start_children(self, env):
        logs = os.path.join(self.run_dir, 'logs')
        os.makedirs(logs, exist_ok=True)
        for name in self.plan.nodes:
            cmd = child_command(name, self.plan.params[name], self.from_source)
            child = self.children.start(name, cmd, env, os.path.join(logs, name + '.log'))
            self.info['children'][name] = {'pid': child.pid, 'command': cmd}
        self.write_info()
        if not self.args.quiet:
            self.say('started ' + ', '.join(f'{c.name} ({c.pid})'
                                            for c in self.children.children))

    def check(self):
        """Raise LaunchError if a child died or a callback of this process raised."""
        if self.spin_errors:
            raise LaunchError(f'a callback in this process raised (the executor stopped): '
                              f'{self.spin_errors[0]}')
        dead = self.children.dead()
        if dead is not None and not self.children.expected_exit:
            code = dead.poll()
            how = f'signal {-code}' if code < 0 else f'exit code {code}'
            raise LaunchError(f'{dead.name} (pid {dead.pid}) died ({how}); last lines of '
                              f'{os.path.relpath(dead.log_path)}:\n{dead.tail()}')

    # -- phases
    def wait_for_graph(self, conductor):
        """Wait until every node is up, its parameter service answers and states flow."""
        deadline = time.monotonic() + self.args.startup_timeout
        want = set(self.plan.nodes)
        topics = [names.JOINT_STATES] + [f'/{c}/controller_state' for c in self.plan.nodes
                                         if c in names.CONTROLLERS]
        from rcl_interfaces.srv import SetParameters
        while True:
            self.check()
            missing = sorted(want - conductor.node_names())
            if not missing:
                clients = [conductor.client(SetParameters, f'/{n}/set_parameters')
                           for n in self.plan.nodes if n in names.CONTROLLERS]
                missing = [c.srv_name for c in clients if not c.service_is_ready()]
            if not missing:
                missing = [t for t in topics if t not in conductor.recorder.topics]
            if not missing and conductor.recorder.received.get(names.JOINT_STATES, 0) == 0:
                missing = [f'first {names.JOINT_STATES} message']
            if not missing:
                return
            if time.monotonic() > deadline:
                raise LaunchError(f'not up after {self.args.startup_timeout:.0f} s: '
                                  f'{", ".join(missing)}')
            self.progress.show(f'waiting for {", ".join(missing)[:100]}')
            time.sleep(0.1)

    def wait_active(self, log, controller, timeout=None):
        """Wait until the sim announces ``controller`` as the active one."""
        timeout = SWITCH_TIMEOUT if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while log.latest['active'] != controller:
            self.check()
            if time.monotonic() > deadline:
                raise LaunchError(
                    f'the sim did not make {controller} active within {timeout:.0f} s (active: '
                    f"{log.latest['active'] or 'none'}); see the logs in {self.run_dir}/logs")
            time.sleep(0.01)

    def wait_for_clock(self, log, timeout=10.0):
        """Wait until sim time has advanced past its start value (the sim is stepping)."""
        t0, deadline = log.sim_time, time.monotonic() + timeout
        while log.sim_time <= t0 + 0.01:
            self.check()
            if time.monotonic() > deadline:
                raise LaunchError(f'sim time does not advance (stays at {log.sim_time:.3f} s) '
                                  f'after activating {self.plan.controllers[0]}')
            time.sleep(0.01)

    def scenario_loop(self, conductor):
        plan, log = self.plan, conductor.log
        # The controller first: in lockstep the sim (and the generator's clock) only
        # advances while a controller answers; the scenario starts once that clock runs.
        conductor.activate(plan.controllers[0], check=self.check)
        self.wait_active(log, plan.controllers[0])
        self.wait_for_clock(log)
        conductor.load_scenario(plan.scenario.path, check=self.check)
        self.t_start = conductor.t_request      # sim time when the accepted request left
        self.say(f'scenario {plan.scenario.name} ({plan.scenario.kind}): {plan.duration:.2f} s'
                 f', {" -> ".join(plan.controllers)}'
                 f'{", lockstep" if self.args.lockstep else ""}')
        pending = [(plan.switch_times[k], 'switch', c)
                   for k, c in enumerate(plan.controllers) if k > 0]
        if plan.push is not None:
            pending.append((plan.push['time'], 'push', plan.push))
        pending.sort(key=lambda e: e[0])
        futures, expect = [], None
        last_t, last_change = log.sim_time, time.monotonic()
        active = plan.controllers[0]
        while True:
            self.check()
            t = log.sim_time - self.t_start
            while pending and t >= pending[0][0]:
                _, what, arg = pending.pop(0)
                if what == 'switch':
                    conductor.activate(arg, check=self.check)
                    active = arg
                    expect = (arg, time.monotonic() + SWITCH_TIMEOUT)
                else:
                    futures.append(('push', conductor.push_async(arg)))
                    self.pushes.append((log.sim_time, log.sim_time + arg['duration']))
            for item in list(futures):
                what, fut = item
                if fut.done():
                    futures.remove(item)
                    resp = fut.result()
                    if resp is None or not resp.success:
                        raise LaunchError(f'the sim refused the push: '
                                          f'{getattr(resp, "message", "no answer")}')
            if expect is not None:
                if log.latest['active'] == expect[0]:
                    expect = None
                elif time.monotonic() > expect[1]:
                    raise LaunchError(
                        f'the sim did not make {expect[0]} active within {SWITCH_TIMEOUT:.0f} '
                        f"s (active: {log.latest['active'] or 'none'}); see the logs in "
                        f'{self.run_dir}/logs')
            self.progress.show(status_line(plan, t, active, log))
            if t >= plan.duration:
                break
            if log.sim_time > last_t:
                last_t, last_change = log.sim_time, time.monotonic()
            elif time.monotonic() - last_change > self.args.stall_timeout:
                raise LaunchError(f'sim time stalled at {log.sim_time:.3f} s for '
                                  f'{self.args.stall_timeout:.0f} s')
            time.sleep(0.02)
        self.t_end = self.t_start + plan.duration
        self.progress.show(status_line(plan, plan.duration, active, log), force=True)
        self.progress.end()


def make_executor(kind, context):
    """The executor that spins the launcher's node (and every node with --one-process)."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    if kind == 'multi':
        return MultiThreadedExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def _spin(executor, stop, errors):
    """Spin until ``stop`` is set; an exception from a callback is kept in ``errors``."""
    import traceback
    from rclpy.executors import ExternalShutdownException
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except Exception as err:        # a node's callback raised: the run cannot go on
        errors.append(f'{type(err).__name__}: {err}\n{traceback.format_exc(limit=-4)}')


def finish(run, log, recording, kinematics, effort_limit, out=sys.stdout):
    """Results table, results.md/json and plots from the run's log; returns the results."""
    from robot_control_py import results as res
    plan = run.plan
    data = log.data()
    t0 = run.t_start if run.t_start is not None else (data.t[0] if data.t.size else 0.0)
    t1 = run.t_end if run.t_end is not None else (data.t[-1] if data.t.size else t0)
    windows = res.active_windows(data, t0, t1)
    results = res.evaluate(data, plan.scenario.kind, effort_limit, kinematics, t0, t1,
                           windows, run.pushes)
    table = res.format_table(results) if results else (
        'no controller was active long enough to measure anything\n')
    notes = res.notes(results, plan.scenario.kind) if results else []
    mode = ('one process' if run.args.one_process else 'separate processes') + (
        ', lockstep' if run.args.lockstep else ', real time')
    title = (f'{plan.scenario.name} on {plan.robot}, {mode}, {t1 - t0:.2f} s of sim time'
             + ('' if run.failure is None else ' (INCOMPLETE: the run failed)'))
    out.write(f'\n{title}\n{table}' + ''.join(f'  {n}\n' for n in notes))
    with open(os.path.join(run.run_dir, 'results.md'), 'w') as f:
        f.write(f'# Results: {title}\n\n{plan.scenario.description}\n\n')
        f.write(res.format_table(results, markdown=True))
        f.write('\n' + ''.join(f'- {n}\n' for n in notes))
        if run.failure:
            f.write(f'\nFailure: {run.failure}\n')
    counts = {} if recording is None else dict(recording.counts)
    with open(os.path.join(run.run_dir, 'results.json'), 'w') as f:
        f.write(res.to_json(results, scenario=plan.scenario.name, robot=plan.robot,
                            kind=plan.scenario.kind, mode=mode, t_start=t0, t_end=t1,
                            failure=run.failure, events=data.events,
                            active_events=data.active_events, recorded_messages=counts))
    if not run.args.no_plots and data.t.size:
        from robot_control_py import plots
        from robot_control_py.recording import clip
        plots.make_plots(clip(data, t0 - 0.5, t1), run.run_dir, plan.scenario.kind,
                         effort_limit, kinematics, t0, windows)
    return results


def execute(args, plan, run_dir, out=sys.stdout):
    """Run the plan; return the exit status."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    from robot_control_py.recording import McapRecording, RunLog

    os.makedirs(run_dir, exist_ok=True)
    missing = [n for n in plan.nodes if not args.one_process and not installed(n)]
    from_source = args.from_source or bool(missing)
    env = child_env(args.domain_id, from_source)
    os.environ.update({k: env[k] for k in (names.DISCOVERY_ENV, 'AMENT_PREFIX_PATH')})
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    run = Run(args, plan, run_dir, out)
    run.from_source = from_source
    run.write_info()
    if missing and not args.from_source:
        run.say(f'note: {", ".join(missing)} not installed in {sys.prefix}/lib (run '
                f'scripts/setup.sh); running the nodes from the source tree')
    code, interrupted = EXIT_OK, None

    def on_term(signum, frame):
        raise Terminated()

    old_term = signal.signal(signal.SIGTERM, on_term)
    ctx = executor = conductor = recording = None
    stop = threading.Event()
    spinner = None
    log = RunLog()
    try:
        if not args.one_process:
            # Before rclpy.init: no DDS threads in this process while it forks.
            run.start_children(env)
        ctx = Context()
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        recording = None if args.no_record else McapRecording(
            os.path.join(run_dir, 'recording.mcap'))
        if recording is not None:
            recording.add_metadata('run', {'scenario': plan.scenario.name,
                                           'robot': plan.robot,
                                           'controllers': ','.join(plan.controllers),
                                           'lockstep': args.lockstep})
        executor = make_executor(args.executor, ctx)
        conductor = Conductor(ctx, log, recording)
        executor.add_node(conductor.node)
        if args.one_process:
            run.nodes = make_nodes(plan, ctx)
            for n in run.nodes:
                executor.add_node(n)
        spinner = threading.Thread(target=_spin, args=(executor, stop, run.spin_errors),
                                   daemon=True)
        spinner.start()
        run.wait_for_graph(conductor)
        run.scenario_loop(conductor)
    except LaunchError as err:
        run.failure = str(err)
        code = EXIT_FAILED
    except KeyboardInterrupt:
        interrupted, code = 'interrupted (Ctrl-C)', EXIT_SIGINT
    except Terminated:
        interrupted, code = 'terminated (SIGTERM)', EXIT_SIGTERM
    finally:
        signal.signal(signal.SIGTERM, on_term)
        # Shutting down: a second Ctrl-C must not cut the clean-up short.
        old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
        run.progress.end()
        if conductor is not None:
            conductor.recorder.paused = True
        codes = run.children.stop()
        # A node that fails while being stopped is reported but does not fail a completed
        # run: rclpy can raise from a take racing the SIGINT shutdown under load (the
        # same race as ros/joint_state_publisher#117).
        run.shutdown_errors = {name: c for name, c in codes.items() if c not in (0, None)
                               and not (run.failure and name in run.failure)}
        stop.set()
        if spinner is not None:
            spinner.join(timeout=5.0)
        for n in run.nodes:
            try:
                n.destroy_node()
            except Exception:
                pass
        if conductor is not None:
            conductor.destroy()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if ctx is not None:
            rclpy.try_shutdown(context=ctx)
        if recording is not None:
            recording.close()
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
    for name, c in run.shutdown_errors.items():
        run.say(f'warning: {name} exited with {"signal " + str(-c) if c < 0 else "code " + str(c)}'
                f' when asked to stop; see {os.path.join(run_dir, "logs", name + ".log")}')
    if interrupted:
        run.say(f'{interrupted}: every node stopped; partial output in {run_dir}')
    if run.failure:
        run.say(f'FAILED: {run.failure}')
    run.info.update(exit_code=code, failure=run.failure, interrupted=interrupted,
                    t_start=run.t_start, t_end=run.t_end,
                    recorded=None if conductor is None else conductor.recorder.received,
                    exit_codes=codes, shutdown_errors=run.shutdown_errors)
    run.write_info()
    if log.samples:
        try:
            from robot_control_py.model import load_robot
            from robot_control_py.results import Kinematics
            robot = load_robot(plan.robot)
            finish(run, log, recording, Kinematics(robot), robot.effort_limit, out)
        except Exception as err:        # results are a bonus when the run failed
            if code == EXIT_OK:
                raise
            run.say(f'(no results: {type(err).__name__}: {err})')
    out.write(f'run folder: {run_dir}\n')
    out.flush()
    return code


def main(argv=None, out=sys.stdout):
    """Command-line entry point; returns the exit status."""
    args = parser().parse_args(argv)
    if args.list:
        out.write(scenario_list())
        return EXIT_OK
    try:
        plan = make_plan(args)
    except LaunchError as err:
        print(f'launch.py: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    run_dir = args.run_dir or default_run_dir(plan.scenario.name)
    try:
        return execute(args, plan, run_dir, out)
    except KeyboardInterrupt:
        return EXIT_SIGINT


if __name__ == '__main__':
    sys.exit(main())
