"""Base class of the five controller nodes: parameters, I/O, event-driven loop and switching.

A controller node is a thin rclpy wrapper around one pure control law
(``robot_control_py.laws``). ``ControllerNode`` owns everything the five controllers share:

* Parameters (see ``docs/controllers.md``): ``active``, ``robot`` (read-only), ``law``,
  ``command_mode``, ``model_mass_scale``, ``control_rate``, ``state_publish_divider``,
  ``reference_timeout``, ``activation_timeout``. Each has a descriptor with a range or the
  allowed choices; invalid values are refused with the reason (``nodes.params``).
* Inputs: ``names.JOINT_STATES`` (sensor_msgs/JointState, mapped by name into the model joint
  order), ``names.JOINT_REFERENCE`` (trajectory_msgs/JointTrajectory with one point) or
  ``names.TASK_REFERENCE`` (robot_interfaces_msgs/TaskReference), and optionally
  ``names.WRENCH``. Wrong names, sizes and non-finite values are rejected, counted and
  reported with a throttled warning; nothing else changes.
* Outputs: robot_interfaces_msgs/JointCommand on ``names.JOINT_COMMANDS`` (stamped with the
  stamp of the JointState it answers: the sim's lockstep mode waits for exactly that stamp)
  and robot_interfaces_msgs/ControllerState on ``~/controller_state`` (live reference,
  feedback, error, command and the running metrics since the last activation).
* Timing: event-driven. While active, every received JointState gets one command. With
  ``control_rate`` > 0 the law runs at that rate in the sim's time base (state stamps) and
  the last command is re-sent for the states in between (zero-order hold).
* Switching: setting ``active`` true asks the sim (``names.SRV_ACTIVATE``) to apply this
  controller's commands, asynchronously. On success the law is reset from the measured state
  (integrators zeroed) and the set-point is handed over: the latest streamed reference if
  it is fresh (at most ``HANDOVER_AGE`` old), so a switch during a motion continues it; else
  the node holds the measured configuration until a reference arrives, so the first command
  is what the law demands at zero position error (bumpless). When the sim announces another
  controller on ``names.ACTIVE_CONTROLLER`` (or ``names.SIM_STATUS``) the node sets its own
  ``active`` to false and stops commanding.
  A refusal or a missing sim sets ``active`` back to false and logs why.

Subclasses declare their law parameters in ``declare_law_parameters`` (with
``group='law'``) and build the law from the parameter values in ``make_law``; the base calls
``make_law`` at start-up and whenever a law parameter changes (a failure refuses the change
with the reason), and swaps the new law in atomically.
"""

import array
import threading
import time

import numpy as np
import pinocchio as pin
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from robot_control_py import names
from robot_control_py.design import pid_ki_upper_bound
from robot_control_py.laws.base import JointReference, RobotState, TaskReference
from robot_control_py.metrics import RunningMetrics
from robot_control_py.model import Dynamics, load_robot, robot_names
from robot_control_py.nodes.params import ParameterTable
from robot_control_py.ros_env import try_shutdown
from robot_interfaces_msgs.msg import ControllerState, JointCommand, SimStatus
from robot_interfaces_msgs.msg import TaskReference as TaskReferenceMsg
from robot_interfaces_msgs.srv import SwitchController

#: A reference at most this old (s of sim time) at activation is handed over to the new law.
HANDOVER_AGE = 0.05

#: Task-space axis names of ControllerState for task references.
TASK_AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
#: Cycles in the window of the achieved loop rate.
RATE_WINDOW = 200
#: Period of the housekeeping timer (activation time-out, inactive state), s (steady clock).
HOUSEKEEPING_PERIOD = 0.1
#: Inactive nodes publish ~/controller_state every this many housekeeping ticks (2 Hz).
INACTIVE_STATE_TICKS = 5


class ControllerModel:
    """The controller's own robot model: the robot, its dynamics and the design constants.

    Parameters
    ----------
    robot_name : str
        One of ``robot_control_py.model.robot_names()``.
    mass_scale : float
        Scale of every link mass and inertia (the model error the controller is built with).

    Attributes
    ----------
    robot : robot_control_py.model.Robot
    dyn : robot_control_py.model.Dynamics
        The model-based laws use this object (``mass``, ``nle``, ``gravity``, ``friction``).
    n : int
    j_eff : ndarray, shape (n,)
        Effective joint inertia for independent joint design, kg m^2: the diagonal of
        ``M(home)`` plus the rotor inertia (Pinocchio armature) where the URDF has one
        (seed 001, ``J_eff = J_m + d_kk / r^2`` with ``r = 1``).
    b_eff : ndarray, shape (n,)
        Effective joint damping, the URDF viscous friction, N m s/rad (seed 001, ``B_eff``).
    """

    def __init__(self, robot_name, mass_scale=1.0):
        self.robot = load_robot(robot_name, mass_scale=mass_scale)
        self.dyn = Dynamics(self.robot)
        self.n = self.robot.n
        self.mass_scale = float(mass_scale)
        armature = np.array(self.robot.model.armature, dtype=float)
        self.j_eff = np.diag(self.dyn.mass(self.robot.home)).copy() + armature
        self.b_eff = self.robot.damping.copy()


def stamp_seconds(stamp):
    """builtin_interfaces/Time -> float seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def _farray(x):
    """ndarray -> array.array('d'), the fast path of rosidl float64[] fields."""
    return array.array('d', np.ascontiguousarray(x, dtype=float).tobytes())


class ControllerNode(Node):
    """Base of the controller nodes (see the module docstring).

    Parameters
    ----------
    node_name : str
        Default node name (``names.JOINT_PID``, ...); remappable with ``__node:=``.
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).

    Attributes
    ----------
    model : ControllerModel
        The controller's model (rebuilt when ``model_mass_scale`` changes).
    law : robot_control_py.laws.base.ControlLaw
        The law in use.
    joint_names : tuple of str
        Model joint order (the order of every joint vector and of JointCommand.name).
    metrics : robot_control_py.metrics.RunningMetrics
        Tracking metrics since the last activation.
    commanding : bool
        True while the sim applies this controller's commands (activation confirmed).
    rejected : dict
        Rejected inputs by kind ('joint_states', 'reference', 'wrench'), since start-up.
    last_command : ndarray, shape (n,)
        Last published command (N m or rad/s).
    """

    #: Law names the node offers (``law`` parameter choices); the first is the default.
    LAWS = ()
    #: Laws whose output is joint velocity (command_mode velocity); the others give effort.
    VELOCITY_LAWS = ()
    #: 'joint' (JointTrajectory on /joint_reference) or 'task' (TaskReference).
    REFERENCE = 'joint'
    #: Subscribe to /ft_sensor/wrench (force controllers).
    USES_WRENCH = False
    #: Text of the ``law`` parameter description.
    LAW_DESCRIPTION = 'Control law.'

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.RLock()
        self.params = ParameterTable(self)
        self._declare_common_parameters()
        values = self.params.values()
        self.model = ControllerModel(values['robot'], values['model_mass_scale'])
        self.n = self.model.n
        self.joint_names = self.model.robot.joint_names
        self.declare_law_parameters()
        values = self.params.values()
        reason = self._check_mode(values)
        if reason:
            raise ValueError(reason)
        self.law = self.make_law(values, self.model)
        self.params.install(validate=self._validate_parameters,
                            commit=self._commit_parameters)
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self._pending = None            # (model, law) built by the validation, to commit

        self._init_runtime_state()
        self._create_interfaces()
        self._housekeeping = self.create_timer(
            HOUSEKEEPING_PERIOD, self._on_housekeeping,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"ready: robot {values['robot']} ({self.n} joints), law {values['law']}, "
            f"command_mode {values['command_mode']}; "
            f"'ros2 param set {self.get_fully_qualified_name()} active true' takes control")
        if values['active']:
            self._request_activation()

    # -- subclass interface -----------------------------------------------------------------

    def declare_law_parameters(self):
        """Declare the law's own parameters on ``self.params`` with ``group='law'``."""

    def make_law(self, values, model):
        """Build the control law from parameter values.

        Parameters
        ----------
        values : dict
            Every declared parameter, name -> value (double arrays as lists).
        model : ControllerModel
            The controller's model to build model-based laws on.

        Returns
        -------
        robot_control_py.laws.base.ControlLaw

        Raises
        ------
        ValueError
            With the reason; the parameter change is then refused.
        """
        raise NotImplementedError

    def law_mode(self, law_name):
        """Command mode a law produces: ``names.VELOCITY`` or ``names.EFFORT``."""
        return names.VELOCITY if law_name in self.VELOCITY_LAWS else names.EFFORT

    # -- parameters -------------------------------------------------------------------------

    def _declare_common_parameters(self):
        p = self.params
        p.declare_bool(
            'active', False,
            'True hands control to this controller (the sim applies its commands); the '
            'previously active controller stops. Set false by the node when another '
            'controller takes over or the sim refuses.')
        p.declare_string(
            'robot', 'panda', 'Robot model the controller is built for (must match the sim).',
            choices=robot_names(), read_only=True)
        laws = tuple(self.LAWS)
        p.declare_string('law', laws[0], self.LAW_DESCRIPTION, choices=laws, group='law')
        default_mode = self.law_mode(self.get_parameter_or_default('law', laws[0]))
        modes = tuple(sorted({self.law_mode(law) for law in laws}))
        p.declare_string(
            'command_mode', default_mode,
            'What the commands are: joint torques (effort, N m) or joint velocities '
            '(velocity, rad/s). It follows the law: setting law changes it too.',
            choices=modes, group='law')
        p.declare_float(
            'model_mass_scale', 1.0, 0.1, 10.0,
            "Scale of every link mass and inertia in the controller's model (1 = exact); "
            'shows how the model-based laws cope with model error. The sim is unchanged.',
            group='model')
        p.declare_float(
            'control_rate', 0.0, 0.0, 100000.0,
            'Rate of the control law in Hz of sim time; 0 = event mode: one law update per '
            'received joint state. Between updates the last command is re-sent (zero-order '
            'hold), so every state is answered.')
        p.declare_int(
            'state_publish_divider', 1, 1, 100000,
            'Publish ~/controller_state every N control cycles while active (1 = each cycle).')
        p.declare_float(
            'reference_timeout', 0.0, 0.0, 3600.0,
            'A reference older than this (s of sim time) is stale and the node holds the '
            'measured position instead; 0 = references never go stale.')
        p.declare_float(
            'reference_sync_period', 0.0, 0.0, 1.0,
            'Lockstep with a state-synchronous trajectory_generator (sync_to_states): answer '
            'a state only once a reference stamped later than (state stamp - this period) has '
            'arrived, so set-points are never late; the generator\'s 1/rate, s. 0 = off. The '
            'launcher sets it in lockstep.')
        p.declare_float(
            'activation_timeout', 5.0, 0.1, 60.0,
            'How long to wait for the sim to confirm an activation, s (wall clock); after '
            'that active is set back to false.')

    def get_parameter_or_default(self, name, default):
        """Value of a declared parameter, or ``default`` if not declared yet."""
        return self.get_parameter(name).value if self.has_parameter(name) else default

    def _pre_set_parameters(self, params):
        """Let command_mode follow the law: setting ``law`` alone also sets command_mode."""
        names_set = {p.name for p in params}
        out = list(params)
        if 'law' in names_set and 'command_mode' not in names_set:
            law = next(p.value for p in params if p.name == 'law')
            if isinstance(law, str) and law in self.LAWS:
                mode = self.law_mode(law)
                if mode != self.get_parameter('command_mode').value:
                    out.append(Parameter('command_mode', value=mode))
        return out

    def _check_mode(self, values):
        mode = self.law_mode(values['law'])
        if values['command_mode'] != mode:
            return (f"law '{values['law']}' commands {mode}, but command_mode is "
                    f"'{values['command_mode']}'; set law (command_mode follows it)")
        return None

    def _validate_parameters(self, changes, proposed):
        """Cross-parameter check: rebuild the law with the proposed values (atomic swap)."""
        self._pending = None
        groups = {self.params.specs[k].group for k in changes if k in self.params.specs}
        if not groups & {'law', 'model'}:
            return None
        reason = self._check_mode(proposed)
        if reason:
            return reason
        try:
            model = self.model
            if 'model' in groups and proposed['model_mass_scale'] != self.model.mass_scale:
                model = ControllerModel(proposed['robot'], proposed['model_mass_scale'])
            law = self.make_law(proposed, model)
        except ValueError as exc:
            return str(exc)
        self._pending = (model, law)
        return None

    def _commit_parameters(self, changes):
        """After rclpy stored accepted values: swap the law in, act on ``active``."""
        pending, self._pending = self._pending, None
        if pending is not None:
            with self._lock:
                self.model, self.law = pending
                if self.commanding and self._state is not None:
                    self.law.reset(self._state)
                    self._ztime = None
            self.get_logger().info(f"law rebuilt: {self.describe_law()}")
        self._cache_parameters()
        if 'active' in changes:
            if changes['active']:
                if not self.commanding and not self._activation_pending:
                    self._request_activation()
            else:
                self._stop_commanding('active set to false')

    def _cache_parameters(self):
        """Copy the parameters the control cycle reads into attributes (no lookups per cycle)."""
        get = self.get_parameter
        self._command_mode = get('command_mode').value
        self._law_name = get('law').value
        self._control_rate = float(get('control_rate').value)
        self._divider = int(get('state_publish_divider').value)
        self._reference_timeout = float(get('reference_timeout').value)
        self._reference_sync = float(get('reference_sync_period').value)

    def describe_law(self):
        """One line naming the law and its effective gains (for logs)."""
        law = self.law
        text = f'{self.get_parameter("law").value} ({type(law).__name__})'
        pid = getattr(law, 'pid', None)
        if pid is not None:
            text += (f': kp={np.round(pid.kp, 4).tolist()} ki={np.round(pid.ki, 4).tolist()} '
                     f'kd={np.round(pid.kd, 4).tolist()}')
        return text

    # -- interfaces -------------------------------------------------------------------------

    def _init_runtime_state(self):
        n = self.n
        self.commanding = False
        self._activation_pending = False
        self._activation_deadline = None
        self._activation_future = None
        self._service_deadline = None   # waiting for the sim's service to appear
        self._seen_me = {'announce': False, 'status': False}   # the sim named us since
        self._taken_over = None         # another controller announced while ours was pending
        self._deactivate_reason = None
        self._state_msg = None          # last JointState (kept raw while inactive)
        self._state = None              # last converted RobotState
        self._t_state = None            # stamp of the last state (s)
        self._index = None              # JointState order -> model order
        self._index_names = None
        self._reference = None          # reference the law uses
        self._reference_from_topic = False
        self._reference_t = None        # state time at which it arrived
        self._new_reference = None      # latest valid reference from the topic
        self.handover_reference = None  # the reference the first command after activation used
        self._reference_stamp = None    # stamp of the latest valid reference, s
        self._deferred_state = None     # a state waiting for its set-point (reference_sync)
        self._new_reference_t = None
        self._wrench_raw = None
        self._t_prev = None
        self._ztime = None              # next law update time (control_rate > 0)
        self._need_reset = False
        self._stale_warned = False
        self.rejected = {'joint_states': 0, 'reference': 0, 'wrench': 0}
        self.metrics = RunningMetrics(n)
        self._saturated_cycles = 0
        self.cycles = 0
        self._rate_ring = np.zeros(RATE_WINDOW + 1)
        self.loop_rate = 0.0
        self.last_command = np.zeros(n)
        self._ticks = 0
        self._saturated = np.zeros(n, dtype=bool)
        self._cache_parameters()
        lim = self.model.robot
        self._effort_limit = lim.effort_limit.copy()
        self._velocity_limit = lim.velocity_limit.copy()
        self._cmd_msg = JointCommand()
        self._cmd_msg.controller = self.get_name()
        self._cmd_msg.name = list(self.joint_names)
        self._state_out = ControllerState()
        self._state_out.controller = self.get_name()
        self._state_out.joint_names = list(self.joint_names)
        self._state_out.axis_names = (list(TASK_AXES) if self.REFERENCE == 'task'
                                      else list(self.joint_names))

    def _create_interfaces(self):
        # Depth 1: after a stall the node answers the newest state, never a backlog of old
        # ones (a command computed from a stale state is worse than none).
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, 1)
        if self.REFERENCE == 'task':
            self.create_subscription(TaskReferenceMsg, names.TASK_REFERENCE,
                                     self._on_task_reference, 10)
        else:
            self.create_subscription(JointTrajectory, names.JOINT_REFERENCE,
                                     self._on_joint_reference, 10)
        if self.USES_WRENCH:
            from geometry_msgs.msg import WrenchStamped
            self.create_subscription(WrenchStamped, names.WRENCH, self._on_wrench, 10)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, names.ACTIVE_CONTROLLER, self._on_active_controller,
                                 latched)
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_sim_status, 10)
        self._cmd_pub = self.create_publisher(JointCommand, names.JOINT_COMMANDS, 10)
        self._state_pub = self.create_publisher(ControllerState, names.CONTROLLER_STATE, 10)
        self._activate_client = self.create_client(SwitchController, names.SRV_ACTIVATE)

    @property
    def rejected_inputs(self):
        """Total rejected inputs (joint states, references, wrenches) since start-up."""
        return sum(self.rejected.values())

    def _reject(self, kind, why):
        self.rejected[kind] += 1
        self.get_logger().warning(f'rejected {kind} message ({self.rejected[kind]} so far): '
                                  f'{why}', throttle_duration_sec=2.0)

    # -- switching --------------------------------------------------------------------------

    def _request_activation(self):
        """Ask the sim to apply this controller's commands (asynchronous, never blocks).

        If the sim's service is not there yet, the housekeeping timer retries until
        ``activation_timeout`` has passed, then gives up and sets ``active`` back to false.
        """
        timeout = self.get_parameter('activation_timeout').value
        self._activation_pending = True
        self._seen_me = {'announce': False, 'status': False}
        self._taken_over = None
        self._activation_deadline = time.monotonic() + timeout
        if not self._activate_client.service_is_ready():
            self._service_deadline = self._activation_deadline
            self.get_logger().info(f'waiting up to {timeout:g} s for {names.SRV_ACTIVATE}')
            return
        self._send_activation()

    def _send_activation(self):
        self._service_deadline = None
        req = SwitchController.Request()
        req.controller = self.get_name()
        req.mode = self._command_mode
        self._activation_future = self._activate_client.call_async(req)
        self._activation_future.add_done_callback(self._on_activation_response)
        self.get_logger().info(f'asking the sim to activate {req.controller} ({req.mode})')

    def _on_activation_response(self, future):
        if future is not self._activation_future:
            return
        self._activation_pending = False
        self._activation_future = None
        try:
            res = future.result()
        except Exception as exc:  # the service call itself failed
            self._refuse_activation(f'activation call failed: {exc}')
            return
        if res is None or not res.success:
            why = 'no answer' if res is None else res.message
            self._refuse_activation(f'the sim refused the activation: {why}')
            return
        if not self.get_parameter('active').value:
            self.get_logger().warning(
                'the sim activated this controller but active was set to false meanwhile; '
                'not commanding (the sim will hold the robot)')
            return
        taken, self._taken_over = self._taken_over, None
        if taken is not None:
            self.get_logger().info(f"'{taken}' took over before the activation completed")
            self._deactivate_reason = f"'{taken}' is now active"
            return
        with self._lock:
            self.commanding = True
            self._need_reset = True
            self._new_reference = self._handover_candidate()
        prev = res.previous_controller or 'none'
        self.get_logger().info(f'active (previous controller: {prev}); {self.describe_law()}')
        # In lockstep the sim waits for a command for the state it published last: answer it.
        if self._state_msg is not None:
            self._control(self._state_msg)

    def _handover_candidate(self):
        """The latest reference if it is fresh enough to hand over at activation, else None.

        A set-point streamed up to ``HANDOVER_AGE`` (or ``reference_timeout`` when set) before
        the activation is taken over, so a controller switched in during a motion continues
        the motion instead of braking to a hold.
        """
        ref, t_ref, t_now = self._new_reference, self._new_reference_t, self._t_state
        if ref is None or t_ref is None or t_now is None:
            return None
        limit = self._reference_timeout if self._reference_timeout > 0.0 else HANDOVER_AGE
        return ref if 0.0 <= t_now - t_ref <= limit else None

    def _refuse_activation(self, why):
        self._activation_pending = False
        self._activation_future = None
        self._service_deadline = None
        self.get_logger().error(f'{why}; setting active back to false')
        self._deactivate_reason = why

    def _stop_commanding(self, why):
        with self._lock:
            was = self.commanding
            self.commanding = False
            self._activation_pending = False
            self._activation_future = None
            self._service_deadline = None
        if was:
            self.get_logger().info(f'stopped commanding: {why}')

    def _on_active_controller(self, msg):
        self._on_announcement(msg.data, 'announce')

    def _on_sim_status(self, msg):
        self._on_announcement(msg.active_controller, 'status')

    def _on_announcement(self, name, channel):
        """Follow the sim's active controller (``/active_controller`` and ``/sim/status``).

        The sim announces a switch on both, in order, before it answers the request. A name
        other than ours counts as a takeover only after that channel has named us since our
        request: earlier messages may still be in flight from before our switch (and the
        latched topic keeps only the newest sample, so ``/sim/status`` settles the order).
        """
        me = self.get_name()
        if name == me:
            self._seen_me[channel] = True
            return
        if not self._seen_me[channel]:
            return
        if self._activation_pending and not self.commanding:
            self._taken_over = name or 'none'      # decided when the answer arrives
            return
        if self.commanding or self.get_parameter('active').value:
            self._stop_commanding(f"'{name or 'none'}' is now active")
            self._seen_me = {'announce': False, 'status': False}
            self.set_parameters([Parameter('active', value=False)])

    def _on_housekeeping(self):
        if self._deactivate_reason is not None:
            self._deactivate_reason = None
            if self.get_parameter('active').value:
                self.set_parameters([Parameter('active', value=False)])
        if self._service_deadline is not None and self._activate_client.service_is_ready():
            self._send_activation()
        if self._activation_pending and time.monotonic() > self._activation_deadline:
            timeout = self.get_parameter('activation_timeout').value
            if self._service_deadline is not None:
                why = (f'the sim service {names.SRV_ACTIVATE} did not appear within '
                       f'{timeout:g} s (is the sim running, on the same ROS_DOMAIN_ID?)')
            else:
                why = f'the sim did not answer the activation within {timeout:g} s'
            self._refuse_activation(why)
        self._ticks += 1
        if not self.commanding and self._ticks % INACTIVE_STATE_TICKS == 0:
            self._publish_inactive_state()

    # -- inputs -----------------------------------------------------------------------------

    def _joint_index(self, msg_names):
        """Indices that take a JointState's arrays into model order (cached)."""
        if self._index_names is not None and msg_names == self._index_names:
            return self._index
        pos = {name: i for i, name in enumerate(msg_names)}
        if len(pos) != len(msg_names):
            raise ValueError('duplicate joint names')
        missing = [j for j in self.joint_names if j not in pos]
        if missing:
            raise ValueError(f'missing joints {missing} (is the sim running robot '
                             f"'{self.model.robot.name}'?)")
        idx = np.array([pos[j] for j in self.joint_names], dtype=np.intp)
        self._index_names = list(msg_names)
        self._index = None if (len(msg_names) == self.n and
                               np.array_equal(idx, np.arange(self.n))) else idx
        return self._index

    def _convert_state(self, msg):
        """JointState -> RobotState in model order; raises ValueError with the reason."""
        k = len(msg.name)
        if k == 0:
            raise ValueError('joint names are empty')
        if len(msg.position) != k or len(msg.velocity) != k:
            raise ValueError(f'{k} names but {len(msg.position)} positions and '
                             f'{len(msg.velocity)} velocities')
        idx = self._joint_index(msg.name)
        q = np.array(msg.position, dtype=float)
        dq = np.array(msg.velocity, dtype=float)
        tau = np.array(msg.effort, dtype=float) if len(msg.effort) == k else None
        if idx is not None:
            q, dq = q[idx], dq[idx]
            tau = None if tau is None else tau[idx]
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            raise ValueError('non-finite position or velocity')
        return RobotState(stamp_seconds(msg.header.stamp), q, dq, tau)

    def _on_joint_reference(self, msg):
        self._take_reference(msg, self._convert_joint_reference)

    def _take_reference(self, msg, convert):
        """Store ``convert(msg)`` as the next set-point, or count the rejection."""
        try:
            ref = convert(msg)
        except ValueError as exc:
            self._reject('reference', str(exc))
            return
        self._new_reference = ref
        self._new_reference_t = self._t_state
        self._reference_arrived(msg)

    def _convert_joint_reference(self, msg):
        n = self.n
        if len(msg.points) != 1:
            raise ValueError(f'{len(msg.points)} points; send exactly one set-point per '
                             f'message (the trajectory_generator streams trajectories)')
        pt = msg.points[0]
        if len(msg.joint_names) == 0:
            idx = None
        else:
            if sorted(msg.joint_names) != sorted(self.joint_names):
                raise ValueError(f'joint_names {list(msg.joint_names)} are not the joints '
                                 f'{list(self.joint_names)} (or leave them empty for this '
                                 f'order)')
            pos = {name: i for i, name in enumerate(msg.joint_names)}
            idx = np.array([pos[j] for j in self.joint_names], dtype=np.intp)
        out = []
        for label, values, required in (('positions', pt.positions, True),
                                        ('velocities', pt.velocities, False),
                                        ('accelerations', pt.accelerations, False)):
            if len(values) == 0 and not required:
                out.append(np.zeros(n))
                continue
            if len(values) != n:
                raise ValueError(f'{len(values)} {label}, expected {n}'
                                 + ('' if required else ' (or none)'))
            v = np.array(values, dtype=float)
            if not np.isfinite(v).all():
                raise ValueError(f'non-finite {label}')
            out.append(v if idx is None else v[idx])
        return JointReference(*out)

    def _on_task_reference(self, msg):
        self._take_reference(msg, self._convert_task_reference)

    def _convert_task_reference(self, msg):
        frame = msg.header.frame_id
        if frame not in ('', names.WORLD_FRAME):
            raise ValueError(f"frame_id '{frame}' is not supported; use "
                             f"'{names.WORLD_FRAME}' (or empty)")
        p, o = msg.pose.position, msg.pose.orientation
        quat = np.array([o.x, o.y, o.z, o.w])
        tw, ac, wr = msg.twist, msg.accel, msg.wrench
        vec = np.array([p.x, p.y, p.z, *quat,
                        tw.linear.x, tw.linear.y, tw.linear.z,
                        tw.angular.x, tw.angular.y, tw.angular.z,
                        ac.linear.x, ac.linear.y, ac.linear.z,
                        ac.angular.x, ac.angular.y, ac.angular.z,
                        wr.force.x, wr.force.y, wr.force.z,
                        wr.torque.x, wr.torque.y, wr.torque.z])
        if not np.isfinite(vec).all():
            raise ValueError('non-finite pose, twist, accel or wrench')
        norm = np.linalg.norm(quat)
        if not abs(norm - 1.0) < 1e-3:
            raise ValueError(f'orientation quaternion has norm {norm:.6f}, expected 1')
        rot = pin.Quaternion(*(quat[[3, 0, 1, 2]] / norm)).toRotationMatrix()
        return TaskReference(position=vec[0:3], rotation=np.array(rot), twist=vec[7:13],
                             accel=vec[13:19], wrench=vec[19:25],
                             motion_axes=np.array(msg.motion_axes, dtype=bool))

    def _on_wrench(self, msg):
        f, m = msg.wrench.force, msg.wrench.torque
        w = np.array([f.x, f.y, f.z, m.x, m.y, m.z])
        frame = msg.header.frame_id
        if not np.isfinite(w).all():
            self._reject('wrench', 'non-finite wrench')
            return
        if frame not in (names.FT_FRAME, names.WORLD_FRAME, ''):
            self._reject('wrench', f"frame_id '{frame}': expected '{names.FT_FRAME}' or "
                                   f"'{names.WORLD_FRAME}'")
            return
        self._wrench_raw = (w, frame)

    def wrench_world(self, q):
        """Last measured wrench, world-aligned about the EE point, ``[f; m]`` shape (6,).

        ``/ft_sensor/wrench`` in the sensor (flange) frame about the sensor origin is rotated
        into the world and its moment moved to the EE point, ``m_ee = m_s + (p_s - p_ee) x f``
        (the wrench the end effector applies to the environment, seed 002, 11.5). A message
        in the world frame is taken as already about the EE point. None before the first one.
        """
        if self._wrench_raw is None:
            return None
        w, frame = self._wrench_raw
        if frame == names.FT_FRAME:
            model, data = self.model.robot.model, self.model.dyn.data
            pin.framesForwardKinematics(model, data, q)
            sensor = data.oMf[self.model.robot.flange_frame_id]
            ee = data.oMf[self.model.robot.ee_frame_id]
            f = sensor.rotation @ w[:3]
            m = sensor.rotation @ w[3:] + np.cross(sensor.translation - ee.translation, f)
            return np.concatenate([f, m])
        return w.copy()

    # -- the control cycle ------------------------------------------------------------------

    def _on_joint_state(self, msg):
        self._state_msg = msg
        if self.commanding:
            if self._reference_due(msg):
                self._deferred_state = msg      # answered when its set-point arrives
                return
            self._control(msg)
        else:
            self._t_state = stamp_seconds(msg.header.stamp)

    def _reference_due(self, msg):
        """With ``reference_sync_period``: is the set-point for this state still to come?"""
        period = self._reference_sync
        if period <= 0.0 or self._reference_stamp is None:
            return False
        return self._reference_stamp <= stamp_seconds(msg.header.stamp) - period + 1e-6

    def _reference_arrived(self, msg):
        self._reference_stamp = stamp_seconds(msg.header.stamp)
        deferred = self._deferred_state
        if deferred is not None and not self._reference_due(deferred):
            self._deferred_state = None
            if self.commanding and deferred is self._state_msg:
                self._control(deferred)

    def hold_reference(self, state):
        """Reference that holds the measured state (set-point hand-over).

        Joint controllers hold ``q`` at rest; task controllers hold the measured EE pose.
        """
        if self.REFERENCE == 'task':
            pose = self.model.dyn.ee_pose(state.q)
            return TaskReference(position=pose.translation.copy(),
                                 rotation=pose.rotation.copy())
        return JointReference.hold(state.q)

    def _control(self, msg):
        """One cycle: convert, (reset,) update the law, publish command and state."""
        try:
            state = self._convert_state(msg)
        except ValueError as exc:
            self._reject('joint_states', str(exc))
            return
        with self._lock:
            if not self.commanding:
                return
            t = state.t
            self._t_state = t
            self._state = state
            starting = self._need_reset or (self._t_prev is not None and t < self._t_prev)
            if starting:
                if not self._need_reset:
                    self.get_logger().info('sim time went back (reset?): restarting the law '
                                           'from the measured state')
                    self._new_reference = None
                self._start(state)
            new = self._new_reference
            if new is not None:
                self._new_reference = None
                self._reference = new
                self._reference_from_topic = True
                self._reference_t = (t if self._new_reference_t is None
                                     else self._new_reference_t)
                self._stale_warned = False
            if starting:
                # What the first command answers: the streamed set-point or the hold.
                self.handover_reference = self._reference
            self._check_stale(state)
            rate = self._control_rate
            if rate > 0.0 and self._ztime is not None and t < self._ztime - 1e-9:
                u = self.last_command          # zero-order hold between law updates
            else:
                try:
                    u = self._update_law(state)
                except ValueError as exc:
                    self._reject('joint_states', f'the law refused the state: {exc}')
                    return
                if rate > 0.0:
                    period = 1.0 / rate
                    self._ztime = t + period if self._ztime is None else max(
                        self._ztime + period, t + 0.5 * period)
            self._t_prev = t
            self._publish_command(msg, u)
            self._account(msg, state, u)

    def _start(self, state):
        """Bumpless start: reset the law from ``state``; hold the measured position unless a
        fresh streamed set-point is handed over (see ``_handover_candidate``)."""
        self.law.reset(state)
        self._reference = self.hold_reference(state)
        self._reference_from_topic = False
        self._reference_t = state.t
        self._need_reset = False
        self._ztime = None
        self.metrics.reset()
        self._saturated_cycles = 0
        self.cycles = 0
        self._rate_ring[:] = state.t
        self.loop_rate = 0.0

    def _check_stale(self, state):
        timeout = self._reference_timeout
        if (timeout > 0.0 and self._reference_from_topic
                and state.t - self._reference_t > timeout):
            self._reference = self.hold_reference(state)
            self._reference_from_topic = False
            if not self._stale_warned:
                self._stale_warned = True
                self.get_logger().warning(
                    f'reference older than reference_timeout = {timeout:g} s: holding the '
                    f'measured position')

    def _update_law(self, state):
        wrench = self.wrench_world(state.q) if self.USES_WRENCH else None
        u = np.asarray(self.law.update(state.t, state, self._reference, wrench), dtype=float)
        if u.shape != (self.n,) or not np.isfinite(u).all():
            raise ValueError(f'law output {u} is not {self.n} finite numbers')
        return u

    def _publish_command(self, msg, u):
        limit = (self._velocity_limit if self._command_mode == names.VELOCITY
                 else self._effort_limit)
        self._saturated = np.abs(u) >= limit * (1.0 - 1e-12)
        u = np.clip(u, -limit, limit)
        self.last_command = u
        cmd = self._cmd_msg
        cmd.header.stamp = msg.header.stamp
        cmd.mode = self._command_mode
        cmd.data = _farray(u)
        self._cmd_pub.publish(cmd)

    def _account(self, msg, state, u):
        """Update the running metrics and publish ~/controller_state (decimated)."""
        ref, fb, err, err_rate = self.measure(state, self._reference)
        self.metrics.update(err, self._saturated)
        if self._saturated.any():
            self._saturated_cycles += 1
        self.cycles += 1
        ring = self._rate_ring
        k = self.cycles % (RATE_WINDOW + 1)
        span = state.t - ring[k]
        ring[k] = state.t
        if span > 0.0:
            # ring[k] held the time RATE_WINDOW + 1 cycles ago (or of the first cycle)
            self.loop_rate = min(self.cycles - 1, RATE_WINDOW + 1) / span
        if self.cycles % self._divider == 0:
            self._publish_state(msg, ref, fb, err, err_rate, u)

    def measure(self, state, reference):
        """Reference, feedback, error and error rate of ControllerState, each shape (m,).

        Joint references: ``q_d, q, q_d - q, dq_d - dq`` (rad, rad/s). Task references:
        ``[p_d; r_d]``, ``[p; r]``, ``[p_d - p; log(R_d R^T)]`` and ``[v_d - v; w_d - w]``
        with rotation vectors ``r`` (world frame, m and rad; ``[v; w] = J dq``).
        """
        if isinstance(reference, JointReference):
            return reference.q, state.q, reference.q - state.q, reference.dq - state.dq
        pose = self.model.dyn.ee_pose(state.q)
        twist = self.model.dyn.jacobian(state.q) @ state.dq
        ref = np.concatenate([reference.position, pin.log3(reference.rotation)])
        fb = np.concatenate([pose.translation, pin.log3(pose.rotation)])
        err = np.concatenate([reference.position - pose.translation,
                              pin.log3(reference.rotation @ pose.rotation.T)])
        return ref, fb, err, reference.twist - twist

    def _publish_state(self, msg, ref, fb, err, err_rate, u):
        s = self._state_out
        s.header.stamp = msg.header.stamp
        s.law = self._law_name
        s.active = self.commanding
        s.command_mode = self._command_mode
        s.reference = _farray(ref)
        s.feedback = _farray(fb)
        s.error = _farray(err)
        s.error_rate = _farray(err_rate)
        s.command = _farray(u)
        m = self.metrics
        s.error_rms = m.rms_norm
        s.error_max = float(m.max_abs.max())
        s.saturation_fraction = self._saturated_cycles / max(self.cycles, 1)
        s.loop_rate = float(self.loop_rate)
        s.cycles = self.cycles
        s.rejected_inputs = self.rejected_inputs
        self._state_pub.publish(s)

    def _publish_inactive_state(self):
        s = ControllerState()
        s.controller = self.get_name()
        s.law = self.get_parameter('law').value
        s.active = False
        s.command_mode = self.get_parameter('command_mode').value
        s.axis_names = list(self._state_out.axis_names)
        s.joint_names = list(self.joint_names)
        s.header.stamp = self.get_clock().now().to_msg()
        s.cycles = self.cycles
        s.rejected_inputs = self.rejected_inputs
        self._state_pub.publish(s)


class JointControllerNode(ControllerNode):
    """Base of the joint-space controllers: gains, gain design and the servo options.

    Gains (``gain_mode``):

    * ``natural_frequency`` (default): ``kp`` and ``kd`` are derived from
      ``natural_frequency`` ``w`` (rad/s) and ``damping_ratio`` ``zeta``. For model-based
      laws with unit-mass error dynamics (computed torque): ``kp = w^2``,
      ``kd = 2 zeta w`` (seed 000, seed 002 11.4). For laws acting on the physical joint
      (PID, PD, PD + gravity): ``kp = w^2 J_eff``, ``kd = 2 zeta w J_eff - B_eff``
      (seed 001, independent joint control) with ``J_eff`` the diagonal of ``M(home)`` of the
      controller's model and ``B_eff`` the URDF damping. For velocity PI: ``ki = w^2``,
      ``kp = 2 zeta w`` (seed 002 11.3). ``ki`` is always taken from the parameter.
    * ``explicit``: ``kp``, ``ki``, ``kd`` as given (one value for all joints or one each).

    A ``ki`` at or above the third-order Routh-Hurwitz bound ``(b + kd) kp / m``
    (``robot_control_py.design.pid_ki_upper_bound``; seed 002 11.4.1) is refused while
    ``check_stability`` is true, and only warned about otherwise.
    """

    #: Defaults of the explicit gains (torque units).
    DEFAULT_GAINS = (100.0, 0.0, 10.0)
    DEFAULT_NATURAL_FREQUENCY = 20.0

    def declare_law_parameters(self):
        """Declare the gains and the servo options (group 'law')."""
        p, n = self.params, self.n
        kp0, ki0, kd0 = self.DEFAULT_GAINS
        p.declare_string(
            'gain_mode', 'natural_frequency',
            'natural_frequency: derive kp, kd from natural_frequency and damping_ratio '
            '(computed torque: kp = w^2, kd = 2 zeta w; PID/PD on the joint: kp = w^2 J_eff, '
            'kd = 2 zeta w J_eff - B_eff; velocity PI: ki = w^2, kp = 2 zeta w; ki is always '
            'the ki parameter); explicit: use kp, ki, kd as given.',
            choices=('natural_frequency', 'explicit'), group='law')
        p.declare_float_array(
            'kp', [kp0], 0.0, 1e7,
            'Proportional gain per joint (explicit gain_mode): N m/rad for PID/PD laws, '
            '1/s^2 for computed torque, 1/s for velocity PI.', lengths=(1, n), group='law')
        p.declare_float_array(
            'ki', [ki0], 0.0, 1e8,
            'Integral gain per joint, used in both gain modes: N m/(rad s) for PID, 1/s^3 '
            'for computed torque, 1/s^2 for velocity PI (explicit mode; natural_frequency '
            'mode derives it for velocity PI). 0 = no integral action.',
            lengths=(1, n), group='law')
        p.declare_float_array(
            'kd', [kd0], 0.0, 1e6,
            'Derivative gain per joint (explicit gain_mode): N m s/rad for PID/PD laws, 1/s '
            'for computed torque; unused by velocity PI.', lengths=(1, n), group='law')
        p.declare_float(
            'natural_frequency', self.DEFAULT_NATURAL_FREQUENCY, 0.1, 1000.0,
            'Closed-loop natural frequency w of the error dynamics, rad/s '
            '(natural_frequency gain_mode). Keep w well below pi times the state rate.',
            group='law')
        p.declare_float(
            'damping_ratio', 1.0, 0.01, 20.0,
            'Damping ratio zeta of the error dynamics (1 = critical; natural_frequency '
            'gain_mode).', group='law')
        p.declare_bool(
            'check_stability', True,
            'Refuse a ki at or above the Routh-Hurwitz bound (b + kd) kp / m (seed 002); '
            'false only warns (to watch the divergence).', group='law')
        p.declare_string(
            'antiwindup', 'conditional_integration',
            'Integrator anti-windup under saturation (control_toolbox names): none, '
            'conditional_integration (freeze while saturated and pushing further), '
            'back_calculation (bleed off the excess with tracking_time_constant).',
            choices=('none', 'conditional_integration', 'back_calculation'), group='law')
        p.declare_float(
            'tracking_time_constant', 0.0, 0.0, 100.0,
            'Back-calculation tracking time constant T_t, s; 0 = default sqrt(kd/ki) (or '
            'kp/ki without kd).', group='law')
        p.declare_float_array(
            'i_clamp', [0.0], 0.0, 1e6,
            'Limit on the magnitude of the integral term per joint, in the output unit of the '
            'servo (N m; rad/s^2 for computed torque; rad/s for velocity PI); 0 = no clamp.',
            lengths=(1, n), group='law')
        p.declare_string(
            'derivative_on', 'error',
            'What the derivative term acts on: error (kd (dq_d - dq)) or measurement '
            '(-kd dq: no kick on set-point steps, no velocity feed-forward through kd).',
            choices=('error', 'measurement'), group='law')
        p.declare_string(
            'velocity_source', 'measured',
            'Joint velocity from the sim (measured) or from differenced positions '
            '(difference, low-pass filtered with velocity_cutoff_hz; seed 002 11.1).',
            choices=('measured', 'difference'), group='law')
        p.declare_float(
            'velocity_cutoff_hz', 0.0, 0.0, 100000.0,
            'Low-pass cut-off of the differenced velocity, Hz; 0 = no filter.', group='law')

    # -- gain design ------------------------------------------------------------------------

    def _vector(self, values, name):
        v = np.asarray(values[name], dtype=float)
        return np.full(self.n, v[0]) if v.size == 1 else v.copy()

    def gains(self, values, model, kind):
        """Effective per-joint gains ``(kp, ki, kd)``, each shape (n,).

        Parameters
        ----------
        values : dict
            Parameter values.
        model : ControllerModel
        kind : {'acceleration', 'torque', 'velocity'}
            Unit-mass error dynamics, physical joint (``J_eff``, ``B_eff``) or velocity PI.

        Raises
        ------
        ValueError
            If the design gives a negative kd (URDF damping above ``2 zeta w J_eff``).
        """
        kp, ki, kd = (self._vector(values, k) for k in ('kp', 'ki', 'kd'))
        if values['gain_mode'] == 'explicit':
            return kp, ki, kd
        w, zeta = float(values['natural_frequency']), float(values['damping_ratio'])
        if kind == 'acceleration':
            return np.full(self.n, w * w), ki, np.full(self.n, 2.0 * zeta * w)
        if kind == 'velocity':
            return np.full(self.n, 2.0 * zeta * w), np.full(self.n, w * w), np.zeros(self.n)
        kp = w * w * model.j_eff
        kd = 2.0 * zeta * w * model.j_eff - model.b_eff
        bad = np.flatnonzero(kd < 0.0)
        if bad.size:
            j = bad[0]
            raise ValueError(
                f'{self.joint_names[j]}: its damping B_eff = {model.b_eff[j]:g} N m s/rad '
                f'exceeds 2 zeta w J_eff = {2 * zeta * w * model.j_eff[j]:g}; raise '
                f'natural_frequency or damping_ratio')
        return kp, ki, kd

    def check_ki(self, values, kp, ki, kd, m, b):
        """Apply the Routh-Hurwitz bound ``ki < (b + kd) kp / m`` (seed 002 11.4.1).

        Raises
        ------
        ValueError
            If a joint violates it and ``check_stability`` is true (else a warning is logged).
        """
        if not (ki > 0).any():
            return
        bound = np.asarray(pid_ki_upper_bound(kp, kd, m, b), dtype=float)
        bad = np.flatnonzero(ki >= bound)
        if not bad.size:
            return
        j = bad[0]
        text = (f'ki = {ki[j]:g} on {self.joint_names[j]} is not below the stability bound '
                f'(b + kd) kp / m = {bound[j]:g} (seed 002, third-order Routh-Hurwitz)')
        if values['check_stability']:
            raise ValueError(text + '; lower ki, or set check_stability false to try it')
        self.get_logger().warning(text + ': the closed loop will diverge')

    def servo_options(self, values, u_limit=None, integral=True):
        """Keyword options of ``JointFeedbackLaw`` from the parameters.

        Parameters
        ----------
        values : dict
        u_limit : ndarray, shape (n,), optional
            Symmetric output saturation of the servo (e.g. the effort limits).
        integral : bool
            Include the anti-windup and integrator-clamp options.
        """
        opts = {'n': self.n, 'velocity': values['velocity_source'],
                'derivative_on': values['derivative_on']}
        if values['velocity_source'] == 'difference' and values['velocity_cutoff_hz'] > 0:
            opts['velocity_cutoff_hz'] = values['velocity_cutoff_hz']
        if u_limit is not None:
            opts['u_min'], opts['u_max'] = -u_limit, u_limit
        if integral:
            opts['antiwindup'] = values['antiwindup']
            clamp = self._vector(values, 'i_clamp')
            if (clamp > 0).any():
                clamp = np.where(clamp > 0, clamp, np.inf)
                opts['i_min'], opts['i_max'] = -clamp, clamp
            if values['tracking_time_constant'] > 0:
                opts['tracking_time_constant'] = values['tracking_time_constant']
        return opts


def run(node_class, args=None):
    """Jazzy main(): init, spin one node, exit 0 on Ctrl-C or external shutdown.

    Returns
    -------
    int
        0 on a normal exit, 1 when the node could not start (the reason is printed).
    """
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = node_class()
        except (ValueError, ParameterException) as exc:
            print(f'[{node_class.__name__}] cannot start: {exc}', flush=True)
            return 1
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGINT shuts the context down under a spinning executor; rclpy then sometimes
        # raises RCLError ('context is not valid') instead: a normal exit, not a crash.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return 0
