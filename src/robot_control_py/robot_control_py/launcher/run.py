"""One launcher run: start the nodes, run the phases, stop everything, report; ``main``.

Exit status: 0 when the run completed or was stopped by SIGINT (Ctrl-C) or SIGTERM, 1 when
something failed (a node died, a service refused, the sim stalled), 2 for bad arguments.
Every process it started is stopped (SIGINT, then SIGTERM and SIGKILL after a timeout).
SIGINT and SIGTERM are handled also when the launcher was started with them ignored (a
shell starts a background job, ``launch.py ... &``, with SIGINT ignored).
"""

import contextlib

import json
import os
import signal
import sys

from robot_control_py import names, registry
from robot_control_py.launcher import phases
from robot_control_py.launcher.commands import child_command, child_env
from robot_control_py.launcher.conductor import RosSide
from robot_control_py.launcher.plan import default_run_dir, EXIT_FAILED, EXIT_OK, \
    EXIT_USAGE, LaunchError, make_plan, parser, PROG, scenario_list
from robot_control_py.launcher.progress import Progress
from robot_control_py.launcher.results import report
from robot_control_py.launcher.supervisor import ChildDied, Children


class Terminated(BaseException):
    """SIGTERM received."""


def _raise_terminated(signum, frame):
    raise Terminated()


@contextlib.contextmanager
def stop_signals():
    """SIGINT raises KeyboardInterrupt and SIGTERM :class:`Terminated` inside the block.

    Installed explicitly, whatever this process inherited: a shell starts a background job
    with SIGINT ignored, and Python then installs no handler of its own. The handlers of
    before are restored afterwards.
    """
    old = {sig: signal.signal(sig, handler) for sig, handler in (
        (signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, _raise_terminated))}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _shielded():
    """SIGINT and SIGTERM ignored inside the block: a second one must not cut a stop short."""
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


class Run:
    """One launcher run: its plan, children, progress line and what it found out.

    Parameters
    ----------
    args : argparse.Namespace
    plan : Plan
    run_dir : str
    out : file
    """

    def __init__(self, args, plan, run_dir, out=sys.stdout):
        self.args, self.plan, self.run_dir = args, plan, run_dir
        self.progress = Progress(args.quiet, out)
        self.children = Children(os.path.join(run_dir, 'logs'))
        self.failure = None
        self.shutdown_errors = {}
        self.spin_errors = []
        self.pushes = []
        self.from_source = bool(args.from_source)
        self.t_start = None
        self.t_end = None
        self.unrecorded = []
        self.taps = tap_files(plan, run_dir)
        self.tap_sequence, self.tap_problems = {}, []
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

    def start_children(self, env):
        """Start every node of the plan as a process (logs in ``<run_dir>/logs``)."""
        os.makedirs(self.children.log_dir, exist_ok=True)
        for name in self.plan.nodes:
            cmd = child_command(name, self.plan.params[name], self.from_source)
            child = self.children.start(name, cmd, env)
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
        try:
            self.children.check_alive()
        except ChildDied as err:
            raise LaunchError(str(err)) from None

    def stop(self, ros, log=None):
        """Stop the children and this process's ROS side, then merge the nodes' tap files
        into the recording and ``log``; return {child: exit code}."""
        self.progress.end()
        codes = self.children.stop()
        # The recording goes on until the nodes have stopped and what their last messages
        # left in the recorder's queues is written: a run's end is recorded too.
        ros.drain_recording()
        # A node that fails while being stopped is reported but does not fail a completed
        # run: rclpy can raise from a take racing the SIGINT shutdown under load (the
        # same race as ros/joint_state_publisher#117).
        self.shutdown_errors = {name: c for name, c in codes.items() if c not in (0, None)
                                and not (self.failure and name in self.failure)}
        if ros.context is not None:
            self.merge_taps(ros.recording, log)
        ros.close()
        return codes

    def merge_taps(self, recording, log):
        """The loop topics the nodes wrote to their tap files, into ``recording`` and
        ``log``; the files are deleted when nothing was amiss."""
        from robot_control_py.recording import merge_taps
        paths = list(self.taps.values())
        self.tap_sequence, self.tap_problems = merge_taps(paths, recording, log)
        if not self.tap_problems:
            for path in paths:
                os.remove(path)


def tap_files(plan, run_dir):
    """node -> its tap file (``record_file``, robot_control_py.tap): every node of the plan
    writes what it publishes on the loop topics to ``<run_dir>/taps/<node>.mcap``, unless
    ``-p`` gave it another file or '' (then the recorder takes its topics over DDS)."""
    out = {}
    for name in plan.nodes:
        path = plan.params[name].setdefault(names.RECORD_FILE_PARAM,
                                            os.path.join(run_dir, 'taps', f'{name}.mcap'))
        if path:
            out[name] = str(path)
            os.makedirs(os.path.dirname(os.path.abspath(out[name])), exist_ok=True)
    return out


def _environment(args, plan):
    """Children's environment (also set in this process); whether they run from source."""
    missing = [n for n in plan.nodes
               if not args.one_process and not registry.node(n).is_installed()]
    from_source = args.from_source or bool(missing)
    env = child_env(args.domain_id, from_source)
    os.environ.update({k: env[k] for k in (names.DISCOVERY_ENV, 'AMENT_PREFIX_PATH')})
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    return env, from_source, missing


def _run_phases(run, ros, env, log):
    """Start the nodes and run the scenario; return (exit status, interruption or None)."""
    try:
        if not run.args.one_process:
            # Before rclpy.init: no DDS threads in this process while it forks.
            run.start_children(env)
        ros.open(run.args, run.plan, run.run_dir, log)
        phases.wait_for_graph(run, ros.conductor)
        phases.run_scenario(run, ros.conductor)
    except LaunchError as err:
        run.failure = str(err)
        return EXIT_FAILED, None
    except KeyboardInterrupt:
        return EXIT_OK, 'interrupted (Ctrl-C)'
    except Terminated:
        return EXIT_OK, 'terminated (SIGTERM)'
    return EXIT_OK, None


def _say_outcome(run, interrupted):
    for name, c in run.shutdown_errors.items():
        run.say(f'warning: {name} exited with {"signal " + str(-c) if c < 0 else "code " + str(c)}'
                f' when asked to stop; see {os.path.join(run.run_dir, "logs", name + ".log")}')
    if interrupted:
        run.say(f'{interrupted}: every node stopped; partial output in {run.run_dir}')
    if run.failure:
        run.say(f'FAILED: {run.failure}')


def execute(args, plan, run_dir, out=sys.stdout):
    """Run the plan; return the exit status (SIGINT / SIGTERM: see :func:`stop_signals`)."""
    from robot_control_py.recording import RunLog
    os.makedirs(run_dir, exist_ok=True)
    env, from_source, missing = _environment(args, plan)
    run = Run(args, plan, run_dir, out)
    run.from_source = from_source
    run.write_info()
    if missing and not args.from_source:
        run.say(f'note: {", ".join(missing)} not installed in {sys.prefix}/lib (run '
                f'scripts/setup.sh); running the nodes from the source tree')
    log, ros, codes = RunLog(), RosSide(run.spin_errors), {}
    try:
        code, interrupted = _run_phases(run, ros, env, log)
    finally:
        with _shielded():
            codes = run.stop(ros, log)
    _say_outcome(run, interrupted)
    run.info.update(exit_code=code, failure=run.failure, interrupted=interrupted,
                    t_start=run.t_start, t_end=run.t_end,
                    recorded=None if ros.conductor is None else ros.conductor.recorder.received,
                    sequence=None if ros.conductor is None else {
                        t: {'first': q.first, 'last': q.last, 'count': q.count,
                            'backwards': q.backwards}
                        for t, q in {**ros.conductor.recorder.sequence,
                                     **run.tap_sequence}.items()},
                    tap_problems=run.tap_problems,
                    exit_codes=codes, shutdown_errors=run.shutdown_errors)
    run.write_info()
    if log.samples:
        report(run, log, ros.recording, code == EXIT_OK and not interrupted, out)
    out.write(f'run folder: {run_dir}\n')
    out.flush()
    return code


def main(argv=None, out=sys.stdout, runs_dir=None):
    """Command-line entry point; returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).
    out : file
        Progress and results.
    runs_dir : str, optional
        Folder of the default run folders (default ``./runs``).
    """
    with stop_signals():
        try:
            return _main(argv, out, runs_dir)
        except (KeyboardInterrupt, Terminated):
            return EXIT_OK          # before the run started, or while it reported


def _main(argv, out, runs_dir):
    args = parser().parse_args(argv)
    if args.list:
        out.write(scenario_list())
        return EXIT_OK
    try:
        plan = make_plan(args)
    except LaunchError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    run_dir = args.run_dir or default_run_dir(plan.scenario.name,
                                              runs_dir or os.path.join(os.getcwd(), 'runs'))
    return execute(args, plan, run_dir, out)
