"""A test harness for rclpy integration tests against this suite (docs/testing.md).

``SimRig`` puts the sim (lockstep by default), any of the controllers and the trajectory
generator on one in-process executor, with a private rclpy ``Context``, a private
``ROS_DOMAIN_ID`` (unless the user set one) and localhost-only discovery, plus a probe node
that records what the system publishes. Its helpers activate a controller, run the sim for
a time or until a condition (in sim time), send references and goals (topics, services and
the FollowJointTrajectory action) and read states and controller metrics::

    from robot_control_py import names
    from robot_control_py.testing import SimRig

    with SimRig(controllers=[names.COMPUTED_TORQUE], generator=True) as rig:
        rig.run_for(0.1)
        goal = rig.follow_joint_trajectory([(1.0, q_target)])
        assert goal.succeeded, goal.error_string

The pytest side: ``pytest_plugins = ['robot_control_py.testing']`` in the top-level
``conftest.py`` (or ``from robot_control_py.testing import sim_rig, sim_rig_factory``) gives
the fixtures ``sim_rig`` (arguments from a ``@pytest.mark.sim_rig(...)`` marker) and
``sim_rig_factory`` (build rigs inside the test; all are closed afterwards).

In lockstep the sim steps only when the active controller has answered the current state,
so sim time stands still until a controller is active: ``SimRig`` activates the first
controller it is given (``active=``). ``run_for`` and ``run_until`` raise ``RigError`` when
sim time stops moving for ``stall_timeout`` s of wall time.
"""

import os
import random
import time

import numpy as np

from robot_control_py import names
from robot_control_py.registry import node as registry_node
from robot_control_py.ros_env import apply_localhost_only

#: Highest ROS_DOMAIN_ID picked for a private domain (Fast DDS: 0-232 are safe on Linux).
_DOMAIN_RANGE = (1, 101)


class RigError(AssertionError):
    """The rig could not do what it was asked (a stalled sim, a refused activation...)."""


def private_domain_id():
    """``ROS_DOMAIN_ID`` when the user set it, else a random one (1-101) for this rig."""
    value = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if value:
        return int(value)
    return random.SystemRandom().randint(*_DOMAIN_RANGE)


def _seconds(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


def _duration(msg, seconds):
    """Write ``seconds`` into a builtin_interfaces/Duration (or Time) in place."""
    sec, ns = divmod(int(round(float(seconds) * 1e9)), 10 ** 9)
    msg.sec, msg.nanosec = sec, ns
    return msg


def joint_reference_msg(q, dq=None, ddq=None, joint_names=()):
    """trajectory_msgs/JointTrajectory with one point, what controllers take on
    ``/joint_reference`` (rad, rad/s, rad/s^2; empty ``joint_names``: model order)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    pt = JointTrajectoryPoint(positions=[float(v) for v in q])
    if dq is not None:
        pt.velocities = [float(v) for v in dq]
    if ddq is not None:
        pt.accelerations = [float(v) for v in ddq]
    return JointTrajectory(joint_names=list(joint_names), points=[pt])


def task_reference_msg(position, quaternion=(1.0, 0.0, 0.0, 0.0), wrench=(0.0,) * 6,
                       motion_axes=(True,) * 6, frame_id=names.WORLD_FRAME):
    """robot_interfaces_msgs/TaskReference at rest: EE ``position`` (m, world),
    ``quaternion`` ``[x, y, z, w]`` (default: the panda's tool pointing down), desired
    ``wrench`` ``[f; m]`` (N, N m) and ``motion_axes``."""
    from robot_interfaces_msgs.msg import TaskReference
    msg = TaskReference()
    msg.header.frame_id = frame_id
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in wrench)
    msg.motion_axes = [bool(a) for a in motion_axes]
    return msg


def joint_trajectory_msg(points, joint_names):
    """trajectory_msgs/JointTrajectory of via points.

    Parameters
    ----------
    points : sequence of tuple
        ``(time_from_start, positions[, velocities[, accelerations]])`` per point: s, rad,
        rad/s, rad/s^2, columns in ``joint_names`` order.
    joint_names : sequence of str
    """
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=list(joint_names))
    for t, q, *rest in points:
        pt = JointTrajectoryPoint(positions=[float(v) for v in q])
        if rest and rest[0] is not None:
            pt.velocities = [float(v) for v in rest[0]]
        if len(rest) > 1 and rest[1] is not None:
            pt.accelerations = [float(v) for v in rest[1]]
        _duration(pt.time_from_start, t)
        msg.points.append(pt)
    return msg


def joint_tolerances(joint_names, position=0.0, velocity=0.0, acceleration=0.0):
    """control_msgs/JointTolerance entries, one per joint (rad, rad/s, rad/s^2; 0 = the
    server's default, -1 = not checked); scalars or one value per joint."""
    from control_msgs.msg import JointTolerance
    n = len(joint_names)
    cols = [np.broadcast_to(np.asarray(v, dtype=float), (n,))
            for v in (position, velocity, acceleration)]
    return [JointTolerance(name=name, position=float(cols[0][j]), velocity=float(cols[1][j]),
                           acceleration=float(cols[2][j]))
            for j, name in enumerate(joint_names)]


class TrajectoryGoal:
    """A FollowJointTrajectory goal sent by a ``SimRig``: its feedback, status and result.

    Attributes
    ----------
    feedback : list
        control_msgs FollowJointTrajectory.Feedback messages, in arrival order.
    handle : rclpy ClientGoalHandle or None
        None until the server answered the request.
    status : int or None
        action_msgs/GoalStatus status once the result is in (4 SUCCEEDED, 5 CANCELED,
        6 ABORTED).
    result : FollowJointTrajectory.Result or None
    """

    SUCCEEDED, CANCELED, ABORTED = 4, 5, 6

    def __init__(self, rig):
        self.rig = rig
        self.feedback = []
        self.handle = None
        self.status = None
        self.result = None
        self._send_future = None
        self._result_future = None

    def _on_feedback(self, msg):
        self.feedback.append(msg.feedback)

    def _poll(self):
        """Take in the server's answer and the result when they have come."""
        if self.handle is None and self._send_future.done():
            self.handle = self._send_future.result()
            if self.handle.accepted:
                self._result_future = self.handle.get_result_async()
        if self.result is None and self._result_future is not None \
                and self._result_future.done():
            res = self._result_future.result()
            self.status, self.result = res.status, res.result
        return self.handle is not None

    @property
    def accepted(self):
        """True once the server accepted the goal (this server accepts every goal)."""
        return self.handle is not None and self.handle.accepted

    def done(self):
        """The result is in (or the goal was rejected)."""
        self._poll()
        return self.result is not None or (self.handle is not None and not self.handle.accepted)

    @property
    def error_code(self):
        """The result's error_code (FollowJointTrajectory.Result constants), None before."""
        return None if self.result is None else self.result.error_code

    @property
    def error_string(self):
        return None if self.result is None else self.result.error_string

    @property
    def succeeded(self):
        """SUCCEEDED with error_code SUCCESSFUL."""
        return self.status == self.SUCCEEDED and self.error_code == 0

    def wait(self, timeout=None):
        """Spin until the result is in; ``timeout`` in s of sim time (default: the rig's
        ``goal_timeout``). Returns self; raises RigError when it does not come."""
        timeout = self.rig.goal_timeout if timeout is None else timeout
        if not self.rig.run_until(self.done, timeout):
            raise RigError(f'no FollowJointTrajectory result within {timeout:g} s of sim time')
        return self

    def cancel(self):
        """Ask the server to cancel; spin until it answered. Returns the CancelGoal response."""
        if not self.rig.spin_until(self._poll):
            raise RigError('the goal was never answered')
        future = self.handle.cancel_goal_async()
        if not self.rig.spin_until(future.done):
            raise RigError('no answer to the cancel request')
        return future.result()


class SimRig:
    """The sim, controllers and generator on one in-process executor; see the module doc.

    Parameters
    ----------
    controllers : sequence of str
        Controller node names (``names.CONTROLLERS``) to start, default parameters unless
        given in ``params``.
    generator : bool
        Start the trajectory generator: ``use_sim_time`` true and, with a lockstep sim,
        ``sync_to_states`` true (and every controller's ``reference_sync_period`` = 1/rate,
        as ``scripts/launch.py --lockstep`` does).
    lockstep : bool
        The sim steps only when the active controller answered the current state
        (deterministic; default). False: the sim runs in real time.
    active : bool or str
        True: activate the first controller at start-up; a name: that one; False: none.
    params : dict, optional
        Node name -> parameters (a dict name -> value, or a list of rclpy ``Parameter``)
        for the sim (``names.SIM_NODE``), any controller and the generator
        (``names.TRAJECTORY``); they override the rig's defaults.
    cli_args : dict, optional
        Node name -> command-line arguments (``['--ros-args', '-r', 'a:=b']``).
    executor : {'events', 'single', 'loop'}
        rclpy's EventsExecutor (default, the least overhead per lockstep period),
        SingleThreadedExecutor, or ``executor.LoopExecutor`` (what the node executables
        spin on).
    domain_id : int, optional
        Default: ``ROS_DOMAIN_ID`` if set, else a random private one.
    stall_timeout : float
        Wall-clock s without a new state after which ``run_for`` / ``run_until`` give up.

    Attributes
    ----------
    sim, generator : rclpy nodes (generator None when not started)
    controllers : dict
        Name -> controller node.
    probe : rclpy node
        Publishes references, calls services, sends goals and records:
    states, wrenches, commands, joint_references, status : list
        Every /joint_states, /ft_sensor/wrench, /<controller>/commands, /joint_reference and
        /sim/status message, in arrival order.
    controller_states : dict
        Controller name -> its ~/controller_state messages.
    announced : list of str
        Every /active_controller announcement.
    """

    #: Wall-clock bound of one ``spin_until``, s.
    SPIN_TIMEOUT = 30.0

    def __init__(self, controllers=(), generator=False, lockstep=True, active=True,
                 params=None, cli_args=None, executor='events', domain_id=None,
                 stall_timeout=30.0, goal_timeout=30.0):
        import rclpy
        from rclpy.context import Context
        self.lockstep = bool(lockstep)
        self.stall_timeout = float(stall_timeout)
        self.goal_timeout = float(goal_timeout)
        self.domain_id = private_domain_id() if domain_id is None else int(domain_id)
        self.nodes = []
        self.controllers = {}
        self.generator = None
        self.context = Context()
        self._closed = False
        apply_localhost_only()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        try:
            self._build(list(controllers), generator, dict(params or {}), dict(cli_args or {}),
                        executor)
            first = list(controllers)[0] if controllers else None
            target = first if active is True else (active or None)
            self.spin_until(lambda: self.states, what='the first /joint_states')
            if target:
                self.activate(target)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ set-up

    @staticmethod
    def _parameters(values):
        from rclpy.parameter import Parameter
        if isinstance(values, dict):
            return [Parameter(k, value=v) for k, v in values.items()]
        return list(values)

    def _make(self, name, defaults, params, cli_args):
        merged = {p.name: p for p in self._parameters(defaults)}
        merged.update({p.name: p for p in self._parameters(params.get(name, ()))})
        kwargs = {'context': self.context, 'parameter_overrides': list(merged.values())}
        if name in cli_args:
            kwargs['cli_args'] = list(cli_args[name])
        node = registry_node(name).load()(**kwargs)
        self.nodes.append(node)
        return node

    def _build(self, controllers, generator, params, cli_args, executor):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.experimental import EventsExecutor
        from robot_control_py.executor import LoopExecutor
        unknown = [c for c in controllers if c not in names.CONTROLLERS]
        if unknown:
            raise ValueError(f"unknown controller(s) {', '.join(unknown)}; controllers: "
                             f"{', '.join(names.CONTROLLERS)}")
        kinds = {'events': EventsExecutor, 'single': SingleThreadedExecutor,
                 'loop': LoopExecutor}
        if executor not in kinds:
            raise ValueError(f"executor '{executor}': one of {', '.join(kinds)}")
        self.ex = kinds[executor](context=self.context)
        self.sim = self._make(names.SIM_NODE, {'lockstep': self.lockstep}, params, cli_args)
        sync_period = 0.0
        if generator:
            defaults = {'use_sim_time': True, 'sync_to_states': self.lockstep}
            self.generator = self._make(names.TRAJECTORY, defaults, params, cli_args)
            if self.generator.get_parameter('sync_to_states').value:
                sync_period = 1.0 / self.generator.get_parameter('rate').value
        for name in controllers:
            defaults = {'reference_sync_period': sync_period} if sync_period else {}
            self.controllers[name] = self._make(name, defaults, params, cli_args)
        self.probe = rclpy.create_node('sim_rig_probe', context=self.context)
        self.nodes.append(self.probe)
        self._record(controllers)
        for node in self.nodes:
            self.ex.add_node(node)

    def _record(self, controllers):
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory
        from robot_interfaces_msgs.msg import ControllerState, JointCommand, SimStatus
        from robot_interfaces_msgs.msg import TaskReference
        p = self.probe
        self.states, self.wrenches, self.commands = [], [], []
        self.joint_references, self.status, self.announced = [], [], []
        self.controller_states = self._controller_states = {name: [] for name in controllers}
        p.create_subscription(JointState, names.JOINT_STATES, self.states.append, 100)
        p.create_subscription(WrenchStamped, names.WRENCH, self.wrenches.append, 100)
        for name in controllers:            # each controller commands on its own topic
            p.create_subscription(JointCommand, names.command_topic(name), self.commands.append,
                                  100)
        p.create_subscription(JointTrajectory, names.JOINT_REFERENCE,
                              self.joint_references.append, 100)
        p.create_subscription(SimStatus, names.SIM_STATUS, self.status.append, 100)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        p.create_subscription(String, names.ACTIVE_CONTROLLER,
                              lambda m: self.announced.append(m.data), latched)
        for name, store in self._controller_states.items():
            p.create_subscription(ControllerState, f'/{name}/controller_state', store.append,
                                  100)
        self._publishers = {
            JointTrajectory: p.create_publisher(JointTrajectory, names.JOINT_REFERENCE, 10),
            TaskReference: p.create_publisher(TaskReference, names.TASK_REFERENCE, 10)}
        self._clients = {}
        self._action_client = None

    # ------------------------------------------------------------ life cycle

    def close(self):
        """Destroy every node, the executor and the context (idempotent)."""
        import rclpy
        if self._closed:
            return
        self._closed = True
        if getattr(self, '_action_client', None) is not None:
            self._action_client.destroy()       # its handle keeps the probe alive
            self._action_client = None
        ex = getattr(self, 'ex', None)
        for node in reversed(self.nodes):
            if ex is not None:
                ex.remove_node(node)
            node.destroy_node()
        if ex is not None:
            ex.shutdown()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def create_node(self, name, **kwargs):
        """An rclpy node of your own on the rig's context and executor (closed with it)."""
        import rclpy
        return self.add_node(rclpy.create_node(name, context=self.context, **kwargs))

    def add_node(self, node):
        """Spin ``node`` (made with ``context=rig.context``) with the rig; closed with it."""
        self.nodes.append(node)
        self.ex.add_node(node)
        return node

    # ------------------------------------------------------------ time

    def spin_until(self, predicate, timeout=None, what=None):
        """Spin until ``predicate()`` is true; ``timeout`` in wall-clock s.

        Returns whether it became true; with ``what``, raises RigError naming it instead.
        """
        deadline = time.monotonic() + (self.SPIN_TIMEOUT if timeout is None else timeout)
        while not predicate():
            if time.monotonic() > deadline:
                if what:
                    raise RigError(f'timed out waiting for {what}')
                return False
            self.ex.spin_once(timeout_sec=0.01)
        return True

    def sim_time(self):
        """Stamp of the latest /joint_states, s of sim time (0 before the first)."""
        return _seconds(self.states[-1].header.stamp) if self.states else 0.0

    def run_until(self, predicate, timeout=10.0):
        """Spin until ``predicate()`` is true or ``timeout`` s of sim time have passed.

        Returns whether it became true. Raises RigError when sim time stops moving for
        ``stall_timeout`` wall-clock s (a lockstep sim with no active controller, say).
        """
        t_end = self.sim_time() + timeout
        last_t, last_change = self.sim_time(), time.monotonic()
        while not predicate():
            t = self.sim_time()
            if t >= t_end - 1e-9:
                return bool(predicate())
            if t != last_t:
                last_t, last_change = t, time.monotonic()
            elif time.monotonic() - last_change > self.stall_timeout:
                raise RigError(self._stall_message(t))
            self.ex.spin_once(timeout_sec=0.01)
        return True

    def run_until_time(self, t):
        """Spin until the sim clock (as published) has reached ``t`` s."""
        self.run_until(lambda: self.sim_time() >= t - 0.5e-3, timeout=max(t - self.sim_time(),
                                                                          0.0) + 1.0)
        if self.sim_time() < t - 0.5e-3:
            raise RigError(self._stall_message(self.sim_time()))

    def run_for(self, seconds):
        """Spin until the sim clock has advanced by ``seconds``."""
        self.spin_until(lambda: self.states, what='the first /joint_states')
        self.run_until_time(self.sim_time() + seconds)

    def _stall_message(self, t):
        active = self.announced[-1] if self.announced else ''
        why = (' (lockstep: no active controller answers the states)'
               if self.lockstep and not active else '')
        return (f'the sim stopped at t = {t:.4f} s for {self.stall_timeout:g} s of wall time; '
                f"active controller '{active}'{why}")

    # ------------------------------------------------------------ controllers

    def activate(self, name):
        """``ros2 param set /<name> active true``, then wait until the sim applies it.

        Waits until the node commands, the sim announces it on /active_controller and every
        other controller of the rig has stopped.
        """
        from rclpy.parameter import Parameter
        node = self.controllers[name]
        res = node.set_parameters([Parameter('active', value=True)])[0]
        if not res.successful:
            raise RigError(f'{name} refused active:=true: {res.reason}')
        others = [c for n, c in self.controllers.items() if n != name]
        self.spin_until(lambda: node.commanding and self.announced
                        and self.announced[-1] == name and not any(
                            o.commanding or o.get_parameter('active').value for o in others),
                        what=f'the activation of {name}')
        return node

    def set_parameters(self, node_name, **values):
        """Set parameters of one of the rig's nodes, as ``ros2 param set`` does.

        Returns the list of rcl_interfaces SetParametersResult (each ``successful`` or with
        its ``reason``).
        """
        from rclpy.parameter import Parameter
        node = next(n for n in self.nodes if n.get_name() == node_name)
        return node.set_parameters([Parameter(k, value=v) for k, v in values.items()])

    def controller_state(self, name):
        """The latest ~/controller_state of ``name`` (its metrics), or None."""
        msgs = self._controller_states.get(name)
        return msgs[-1] if msgs else None

    # ------------------------------------------------------------ reading the state

    @property
    def q(self):
        """Latest measured joint positions, rad, sim joint order (= model order)."""
        return np.array(self.states[-1].position)

    @property
    def dq(self):
        """Latest measured joint velocities, rad/s."""
        return np.array(self.states[-1].velocity)

    @property
    def effort(self):
        """Latest applied joint torques, N m."""
        return np.array(self.states[-1].effort)

    @property
    def joint_names(self):
        """The sim's joint names, in its order (from its /joint_states)."""
        return list(self.states[-1].name)

    def clear(self):
        """Forget what was recorded so far, but the latest state (long tests)."""
        del self.states[:-1]
        for store in (self.wrenches, self.commands, self.joint_references, self.status,
                      *self._controller_states.values()):
            store.clear()

    # ------------------------------------------------------------ references and goals

    def publish(self, msg):
        """Publish a reference: JointTrajectory on /joint_reference, TaskReference on
        /task_reference (build them with ``joint_reference_msg`` / ``task_reference_msg``)."""
        self._publishers[type(msg)].publish(msg)

    def send_joint_reference(self, q, dq=None, ddq=None, joint_names=()):
        """Publish one /joint_reference set-point (rad, rad/s, rad/s^2)."""
        self.publish(joint_reference_msg(q, dq, ddq, joint_names))

    def send_task_reference(self, position, **kwargs):
        """Publish one /task_reference set-point (see ``task_reference_msg``)."""
        self.publish(task_reference_msg(position, **kwargs))

    def call(self, srv_type, service, request, timeout=None):
        """Call ``service`` and spin until the answer; return the response."""
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.probe.create_client(srv_type, service)
        self.spin_until(client.service_is_ready, timeout, what=f'the service {service}')
        future = client.call_async(request)
        self.spin_until(future.done, timeout, what=f'the answer of {service}')
        return future.result()

    def joint_goal(self, points, profile='', joint_names=None):
        """``/trajectory_generator/joint_goal`` with via points ``(t, q[, dq])`` (s, rad,
        rad/s; model order unless ``joint_names``); returns the response."""
        from robot_interfaces_msgs.srv import JointGoal
        req = JointGoal.Request(profile=profile)
        req.trajectory = joint_trajectory_msg(points, joint_names or self.joint_names)
        return self.call(JointGoal, names.SRV_JOINT_GOAL, req)

    def pose_goal(self, position, quaternion=(0.0, 0.0, 0.0, 0.0), duration=2.0, profile='',
                  wrench=None, motion_axes=None):
        """``/trajectory_generator/pose_goal``: EE to ``position`` (m, world) with
        ``quaternion`` ``[x, y, z, w]`` (all zeros: keep the orientation); returns the
        response."""
        from robot_interfaces_msgs.srv import PoseGoal
        req = PoseGoal.Request(duration=float(duration), profile=profile)
        p, o = req.pose.position, req.pose.orientation
        p.x, p.y, p.z = (float(v) for v in position)
        o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
        if wrench is not None:
            f, m = req.wrench.force, req.wrench.torque
            f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in wrench)
        if motion_axes is not None:
            req.motion_axes = [bool(a) for a in motion_axes]
        return self.call(PoseGoal, names.SRV_POSE_GOAL, req)

    def load_scenario(self, scenario):
        """``/trajectory_generator/load_scenario``; returns the response."""
        from robot_interfaces_msgs.srv import LoadScenario
        return self.call(LoadScenario, names.SRV_LOAD_SCENARIO,
                         LoadScenario.Request(scenario=scenario))

    def push(self, wrench, duration):
        """``/sim/apply_wrench``: ``wrench`` [f; m] (N, N m; world axes at the EE point) for
        ``duration`` s of sim time (0 clears it); returns the response."""
        from robot_interfaces_msgs.srv import ApplyWrench
        req = ApplyWrench.Request(duration=float(duration))
        f, m = req.wrench.force, req.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in wrench)
        return self.call(ApplyWrench, names.SRV_APPLY_WRENCH, req)

    def send_trajectory_goal(self, points=None, joint_names=None, goal=None,
                             path_tolerance=(), goal_tolerance=(), goal_time_tolerance=0.0,
                             stamp=None):
        """Send a FollowJointTrajectory goal to ``names.FOLLOW_JOINT_TRAJECTORY``; no wait.

        Parameters
        ----------
        points : sequence of tuple, optional
            ``(time_from_start, positions[, velocities[, accelerations]])``.
        joint_names : sequence of str, optional
            Column order of ``points`` (default: the sim's order).
        goal : FollowJointTrajectory.Goal, optional
            A complete goal instead of the other arguments.
        path_tolerance, goal_tolerance : sequence of control_msgs/JointTolerance
            See ``joint_tolerances``.
        goal_time_tolerance : float
            s.
        stamp : float, optional
            ``trajectory.header.stamp`` in s (default 0: start now).

        Returns
        -------
        TrajectoryGoal
            Spin (``run_until(goal.done)``, ``goal.wait()``) for its feedback and result.
        """
        from rclpy.action import ActionClient
        from control_msgs.action import FollowJointTrajectory
        if self._action_client is None:
            self._action_client = ActionClient(self.probe, FollowJointTrajectory,
                                               names.FOLLOW_JOINT_TRAJECTORY)
        client = self._action_client
        self.spin_until(client.server_is_ready, what=names.FOLLOW_JOINT_TRAJECTORY)
        if goal is None:
            goal = FollowJointTrajectory.Goal()
            goal.trajectory = joint_trajectory_msg(points, joint_names or self.joint_names)
            goal.path_tolerance = list(path_tolerance)
            goal.goal_tolerance = list(goal_tolerance)
            _duration(goal.goal_time_tolerance, goal_time_tolerance)
            if stamp is not None:
                _duration(goal.trajectory.header.stamp, stamp)
        handle = TrajectoryGoal(self)
        handle._send_future = client.send_goal_async(goal, feedback_callback=handle._on_feedback)
        self.spin_until(handle._poll, what='the answer to the FollowJointTrajectory goal')
        return handle

    def follow_joint_trajectory(self, points=None, timeout=None, **kwargs):
        """``send_trajectory_goal`` and wait for the result (``timeout`` s of sim time)."""
        return self.send_trajectory_goal(points, **kwargs).wait(timeout)


# ---------------------------------------------------------------- pytest fixtures

try:
    import pytest
except ImportError:         # the harness itself does not need pytest
    pytest = None

if pytest is not None:
    def pytest_configure(config):
        """Register the ``sim_rig`` marker (when loaded with ``pytest_plugins``)."""
        config.addinivalue_line('markers', 'sim_rig(**kwargs): SimRig arguments for the '
                                'sim_rig fixture (robot_control_py.testing)')

    @pytest.fixture
    def sim_rig_factory():
        """``make(**kwargs) -> SimRig``; every rig made is closed after the test."""
        rigs = []

        def make(**kwargs):
            rig = SimRig(**kwargs)
            rigs.append(rig)
            return rig
        try:
            yield make
        finally:
            for rig in reversed(rigs):
                rig.close()

    @pytest.fixture
    def sim_rig(request, sim_rig_factory):
        """A ``SimRig`` built from the test's ``@pytest.mark.sim_rig(...)`` arguments."""
        marker = request.node.get_closest_marker('sim_rig')
        return sim_rig_factory(**(dict(marker.kwargs) if marker else {}))
