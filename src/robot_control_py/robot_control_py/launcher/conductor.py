"""This process's ROS side: the ``/run_launcher`` node and the executor that spins it.

The :class:`Conductor` records every topic, sets parameters, calls services and holds the
live values the progress line shows; :class:`RosSide` owns the context, the executor, the
spin thread and, with ``--one-process``, every node of the run. rclpy is imported inside
the functions, so the rest of the launcher loads without it.
"""

import os
import threading
import time

from robot_control_py import names, registry
from robot_control_py.launcher.plan import LaunchError
from robot_control_py.ros_env import apply_localhost_only

LAUNCHER_NODE = 'run_launcher'


def wait_until(done, deadline, failure, check=None, period=0.01):
    """Wait until ``done()``, calling ``check()`` each time; past ``deadline``
    (``time.monotonic()``) raise LaunchError(``failure()``)."""
    while not done():
        if check:
            check()
        if time.monotonic() > deadline:
            raise LaunchError(failure())
        time.sleep(period)


class Conductor:
    """The launcher's node: recording, service calls, switching, live values.

    Parameters
    ----------
    context : rclpy.context.Context
    log : RunLog
    recording : McapRecording or None
    errors : list, optional
        Where the recorder's thread puts an exception (as text).
    exclude : collection of str
        Topics not to record (the nodes' taps hold them).
    """

    def __init__(self, context, log, recording, errors=None, exclude=()):
        from rclpy.node import Node
        from robot_control_py.recording import RecorderThread
        self.node = Node(LAUNCHER_NODE, context=context)
        self.log = log
        # The recorder has a node and a thread of its own (issue 15).
        self.recording_thread = RecorderThread(context, recording, log, errors=errors,
                                               discovery_period=0.25, exclude=exclude)
        self.recorder = self.recording_thread.recorder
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
        wait_until(client.service_is_ready, deadline,
                   lambda: f'service {name} is not available after {timeout:.0f} s', check, 0.05)
        future = client.call_async(request)
        wait_until(future.done, deadline,
                   lambda: f'service {name} did not answer within {timeout:.0f} s', check)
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
        self.recording_thread.close()
        self.node.destroy_node()


def make_nodes(plan, context):
    """Create the plan's nodes in this process (--one-process), with parameter overrides."""
    from rclpy.parameter import Parameter
    nodes = []
    for name in plan.nodes:
        cls = registry.node(name).load()
        overrides = [Parameter(k, value=v) for k, v in plan.params[name].items()]
        nodes.append(cls(context=context, parameter_overrides=overrides))
    return nodes


def make_executor(kind, context):
    """An executor: 'events' (rclpy's EventsExecutor), 'multi' or 'single' (LoopExecutor)."""
    from rclpy.executors import MultiThreadedExecutor
    from robot_control_py.executor import LoopExecutor
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'multi':
        return MultiThreadedExecutor(context=context)
    return LoopExecutor(context=context)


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


class RosSide:
    """Context, recording, executor, conductor, in-process nodes and the spin thread.

    Parameters
    ----------
    errors : list
        Where the spin thread puts an exception raised by a callback (as text).
    """

    def __init__(self, errors):
        self.errors = errors
        self.context = self.executor = self.conductor = self.recording = None
        self.node_executor = None       # --one-process --executor events: the run's nodes
        self.nodes = []
        self._stop = threading.Event()
        self._spinners = []

    def open(self, args, plan, run_dir, log):
        """Initialise rclpy, create the nodes and start spinning them in a thread."""
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        from robot_control_py.recording import use_reader_profile
        self.context = Context()
        apply_localhost_only()
        # Deep DDS readers for the recorder (and, with --one-process, every node here).
        use_reader_profile(os.path.join(run_dir, 'logs'))
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        if not args.no_record:
            self.recording = _open_recording(os.path.join(run_dir, 'recording.mcap'), plan,
                                             args.lockstep)
        # The recorder's raw callbacks with message info fail on the EventsExecutor (rclpy
        # 7.1: 'null argument to internal routine'): the launcher's node keeps its own.
        self.executor = make_executor('multi' if args.executor == 'multi' else 'single',
                                      self.context)
        # What the nodes write to their taps (run.tap_files) is not taken over DDS: each
        # reader of a loop topic costs the loop about 30 % (issue 15).
        tapped = [n for n in plan.nodes if plan.params[n].get(names.RECORD_FILE_PARAM)]
        self.conductor = Conductor(self.context, log, self.recording, self.errors,
                                   exclude=names.tapped_topics(tapped))
        self.executor.add_node(self.conductor.node)
        executors = [self.executor]
        if args.one_process:
            self.nodes = make_nodes(plan, self.context)
            if args.executor == 'events':
                self.node_executor = make_executor('events', self.context)
                executors.append(self.node_executor)
            for n in self.nodes:
                executors[-1].add_node(n)
        for ex in executors:
            self._spinners.append(threading.Thread(target=_spin, args=(ex, self._stop,
                                                                       self.errors),
                                                   daemon=True))
            self._spinners[-1].start()

    def pause_recording(self):
        if self.conductor is not None:
            self.conductor.recorder.paused = True

    def drain_recording(self, quiet=0.3, timeout=10.0):
        """Let the recorder write the backlog its subscriptions hold once the nodes have
        stopped (in-process ones are destroyed here), then stop it; see
        :meth:`RecorderThread.drain`."""
        self._stop_nodes()
        if self.conductor is not None:
            self.conductor.recording_thread.drain(quiet, timeout)
        self.pause_recording()

    def _stop_nodes(self):
        """Stop spinning and destroy the in-process nodes (once)."""
        self._stop.set()
        for spinner in self._spinners:
            spinner.join(timeout=5.0)
        for n in self.nodes:
            try:
                n.destroy_node()
            except Exception:                              # noqa: B902 - teardown
                pass
        self.nodes = []

    def close(self):
        """Stop spinning, destroy every node, shut rclpy down, close the recording."""
        import rclpy
        self._stop_nodes()
        if self.conductor is not None:
            self.conductor.destroy()
        for ex in (self.node_executor, self.executor):
            if ex is not None:
                ex.shutdown(timeout_sec=1.0)
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)
        if self.recording is not None:
            self.recording.close()


def _open_recording(path, plan, lockstep):
    from robot_control_py.recording import McapRecording
    recording = McapRecording(path)
    recording.add_metadata('run', {'scenario': plan.scenario.name, 'robot': plan.robot,
                                   'controllers': ','.join(plan.controllers),
                                   'lockstep': lockstep})
    return recording
