"""Command line and scenario file -> :class:`Plan`: what a run starts, sets and schedules.

Pure: nothing here starts a process or imports rclpy.
"""

import argparse
from dataclasses import dataclass, field
import datetime
import math
import os

from robot_control_py import names
from robot_control_py.trajectory.scenario import check_environment

PROG = 'launch.py'
#: Exit statuses: completed (or stopped by SIGINT / SIGTERM), failed, bad arguments.
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
DESCRIPTION = ('Run a scenario: sim, trajectory generator and controllers, then results, '
               'plots, recording.')
#: Lockstep: the sim publishes /clock every this many periods (the sim's clock_divider).
LOCKSTEP_CLOCK_DIVIDER = 50
SCENARIOS = ('joint_step, joint_via_points, cartesian_line, figure_eight, chalkboard, '
             'impedance_push, tour')


class LaunchError(RuntimeError):
    """A failure that ends the run with exit status 1 (the message says what and why)."""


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


class LaunchParser(argparse.ArgumentParser):
    """argparse with one line on a bad command line (no usage block)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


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
    try:
        return node, name, yaml.safe_load(value)
    except yaml.YAMLError as err:
        why = getattr(err, 'problem', None) or str(err).splitlines()[0]
        raise argparse.ArgumentTypeError(f'{text!r}: the value is not YAML ({why})') from None


def parser():
    """The command-line interface."""
    p = LaunchParser(
        prog=PROG, description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f'scenarios: {SCENARIOS} (or a path to a scenario YAML file)')
    _scenario_flags(p)
    _mode_flags(p)
    _output_flags(p)
    _node_flags(p)
    return p


def _scenario_flags(p):
    from robot_control_py.model import robot_names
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


def _mode_flags(p):
    p.add_argument('--one-process', action='store_true',
                   help='run every node in this process with one executor')
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', action='store_true',
                      help='the sim steps when the active controller answers: deterministic, '
                           'as fast as the loop runs')
    mode.add_argument('--real-time', action='store_true', help='sim paced at real time '
                      '(default)')
    p.add_argument('--executor', choices=('events', 'single', 'multi'), default='events',
                   help="with --one-process, the executor of the run's nodes: events "
                        "(default: rclpy's EventsExecutor, the least overhead per message), "
                        'single (LoopExecutor, a SingleThreadedExecutor that keeps its wait '
                        'set, every node with the launcher\'s own) or multi (MultiThreaded); '
                        'the launcher\'s own node (the recorder) is on a LoopExecutor unless '
                        'multi')


def _output_flags(p):
    p.add_argument('--run-dir', help='output folder (default runs/<timestamp>_<scenario>)')
    p.add_argument('--no-plots', action='store_true', help='do not write PNG plots')
    p.add_argument('--no-record', action='store_true', help='do not write recording.mcap')
    p.add_argument('--quiet', action='store_true', help='no progress line')


def _node_flags(p):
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
    ctrls = _controllers(args.controller, sc)
    duration = _duration(args.duration, sc)
    env = sc.environment or {}
    push = _push(env.get('push'))
    used = [c for c in names.CONTROLLERS if c in ctrls]
    nodes = [names.SIM_NODE, names.TRAJECTORY]
    nodes += used if args.only_used else list(names.CONTROLLERS)
    return Plan(scenario=sc, robot=robot, controllers=ctrls,
                switch_times=[k * duration / len(ctrls) for k in range(len(ctrls))],
                push=push, duration=duration, nodes=nodes,
                params=_params(args, sc.name, robot, env), scenario_arg=args.scenario)


def _controllers(arg, sc):
    """The controllers to activate: ``--controller`` (comma-separated) or the scenario's."""
    if arg:
        ctrls = [c.strip() for c in arg.split(',') if c.strip()]
    else:
        ctrls = list(sc.controller) or [names.COMPUTED_TORQUE]
    for c in ctrls:
        if c not in names.CONTROLLERS:
            raise LaunchError(f"unknown controller '{c}'; known: {', '.join(names.CONTROLLERS)}")
    return ctrls


def _duration(arg, sc):
    """Sim seconds of the run: ``--duration``, else the scenario's plus 0.5 s."""
    from robot_control_py.trajectory.validation import TrajectoryError
    try:
        nominal = sc.trajectory().duration
    except TrajectoryError as err:
        raise LaunchError(str(err)) from None
    if arg is not None and not (arg > 0 and math.isfinite(arg)):
        raise LaunchError(f'--duration must be a positive number of seconds, got {arg}')
    return arg if arg is not None else nominal + 0.5


def _push(push):
    """The scenario's ``environment.push`` with its defaults, or None."""
    if push is None:
        return None
    try:
        push = {'time': float(push.get('time', 0.0)),
                'duration': float(push.get('duration', 0.1)),
                'wrench': [float(x) for x in push.get('wrench', [0.0] * 6)]}
    except (AttributeError, TypeError, ValueError) as err:
        raise LaunchError(f'environment.push must map time, duration (s) and wrench (6 '
                          f'numbers) to numbers: {err}') from None
    if len(push['wrench']) != 6:
        raise LaunchError(f'environment.push.wrench must have 6 numbers, got {push["wrench"]}')
    return push


def _params(args, scenario_name, robot, env):
    """node -> {parameter: value}: the run's settings, then the ``-p`` overrides."""
    sim = {'robot': robot, 'lockstep': bool(args.lockstep)}
    try:
        contact = check_environment(env)
    except ValueError as err:
        raise LaunchError(f'environment: {err}') from None
    sim['surface'] = str(contact['surface'])
    for key in ('surface_offset', 'surface_friction', 'surface_normal'):
        if key in env:
            value = contact[key]
            sim[key] = [float(v) for v in value] if key == 'surface_normal' else float(value)
    # In lockstep, sim time runs at whatever speed the machine allows and a timer on
    # /clock skips periods: the generator publishes from the /joint_states callback.
    gen = {'robot': robot, 'use_sim_time': True}
    if args.lockstep:
        gen['sync_to_states'] = True
    params = {names.SIM_NODE: sim, names.TRAJECTORY: gen}
    for c in names.CONTROLLERS:
        params[c] = {'robot': robot, 'use_sim_time': True, 'active': False}
    if 'surface_normal' in sim:     # the hybrid law's natural constraint (MR 11.6)
        params[names.HYBRID_FORCE]['surface_normal'] = list(sim['surface_normal'])
    if scenario_name == 'tour':     # the pure spring-damper lags a moving reference (~36 mrad)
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
        # Nothing in lockstep is timed by /clock (the states carry the time), and each node
        # with use_sim_time takes every /clock message (seven readers): 20 Hz of sim time.
        sim.setdefault('clock_divider', LOCKSTEP_CLOCK_DIVIDER)
    return params


def default_run_dir(scenario_name, runs_dir, now=None):
    """``<runs_dir>/<YYYYmmdd-HHMMSS>_<scenario>``."""
    now = now or datetime.datetime.now()
    return os.path.join(runs_dir, f'{now:%Y%m%d-%H%M%S}_{scenario_name}')
