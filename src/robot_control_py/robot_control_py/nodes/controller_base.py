"""Base class of the five controller nodes: a thin rclpy shell around a ``ControlCycle``.

Collaborators: the parameters (``params.ParameterTable`` from ``controller_specs`` and the
subclass's ``law_specs``), the control cycle (``cycle.ControlCycle``, ROS-free), the switching
protocol (``switching.ActivationClient``), the conversions (``conversions``, ``serialized``).
Inputs: ``/joint_states``, ``/joint_reference`` or ``/task_reference``, optionally
``/ft_sensor/wrench``, subscribed only while the node activates or commands
(``loop_inputs``); bad messages are rejected and counted, nothing else changes. While the
sim applies this node's commands, ``_control`` runs the cycle once per joint state and
publishes a JointCommand on ``~/commands`` stamped with the state it answers, and a
ControllerState on ``~/controller_state``.

Subclasses give ``LAWS`` (and ``VELOCITY_LAWS``), ``REFERENCE``, ``USES_WRENCH``,
``law_specs(n)`` and ``make_law(values, model)`` (wrench laws also ``make_fallback_law``).
A change of a 'law' or 'model' parameter rebuilds the law in the validation (a failure refuses
the change with the reason) and swaps it in.
"""

import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter

from robot_control_py import conversions, health, names, serialized
from robot_control_py.base_node import LoopNode
from robot_control_py.conversions import JointIndex, stamp_seconds
from robot_control_py.controller_model import ControllerModel
from robot_control_py.cycle import AHEAD_SPAN, ControlCycle, ReferenceSync
from robot_control_py.diagnostics import DiagnosticsPublisher
from robot_control_py.nodes import controller_specs
from robot_control_py.nodes.controller_specs import describe_law, rate_bounded
from robot_control_py.nodes.loop_inputs import LoopInputs
from robot_control_py.nodes.switching import ActivationClient
from robot_control_py.params import ParameterTable, with_default
from robot_control_py.tap import wanted
from robot_interfaces_msgs.msg import ControllerState, JointCommand, SimStatus
from robot_interfaces_msgs.srv import SwitchController

#: Period of the housekeeping timer (activation time-out, inactive state), s (steady clock).
HOUSEKEEPING_PERIOD = 0.1
#: Inactive nodes publish ~/controller_state every this many housekeeping ticks (2 Hz).
INACTIVE_STATE_TICKS = 5


class ControllerNode(LoopNode):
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
    cycle : robot_control_py.cycle.ControlCycle
        The control rules and the law in use (``law``).
    switching : robot_control_py.nodes.switching.ActivationClient
    joint_names : tuple of str
        Model joint order (the order of every joint vector and of JointCommand.name).
    rejected : dict
        Rejected inputs by kind ('joint_states', 'reference', 'wrench'), since start-up.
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

    # -- parameter specs --------------------------------------------------------------------

    @classmethod
    def common_specs(cls):
        """Specs of the parameters every controller has (``controller_specs``)."""
        return controller_specs.common_specs(cls.LAWS, cls.law_mode, cls.LAW_DESCRIPTION)

    @classmethod
    def law_specs(cls, n):
        """Specs of the law's own parameters for a robot with ``n`` joints."""
        return ()

    @classmethod
    def parameter_specs(cls, n=7, state_rate=1000.0):
        """Every parameter of the node (the parameter reference; ``n``: the panda's 7)."""
        return tuple(cls.common_specs()) + rate_bounded(cls.law_specs(n), state_rate)

    @classmethod
    def law_mode(cls, law_name):
        """Command mode a law produces: ``names.VELOCITY`` or ``names.EFFORT``."""
        return names.VELOCITY if law_name in cls.VELOCITY_LAWS else names.EFFORT

    # -- subclass interface -----------------------------------------------------------------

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

    def make_fallback_law(self, values, model):
        """Motion-only task law that holds a pose while the measured wrench is missing."""
        raise NotImplementedError

    def delay_tolerance(self, values, model):
        """JointCommand.max_age, s: the command age the gains tolerate (0: the sim's limit)."""
        return 0.0

    def ignored_parameters(self, values):
        """Parameters the configuration in ``values`` does not use: name -> why (a phrase
        saying what to set instead). A change of one is stored, taking effect when the
        configuration uses it (like control_toolbox's mode-dependent gains); the set result
        and a warning say so, with the gains in use."""
        return {}

    # -- start-up ---------------------------------------------------------------------------

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.RLock()
        values = self._declare_parameters()
        self.law_rebuilds = 0           # laws built by accepted parameter changes
        self.params.install(validate=self._validate_parameters,
                            commit=self._commit_parameters, notes=self._parameter_notes)
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self._pending = None            # (model, law) built by the validation, to commit
        self.index = JointIndex(self.joint_names, values['robot'])
        self.states = serialized.JointStateReader(self.index)   # /joint_states bytes
        self.joint_references = serialized.JointTrajectoryReader(self.index)  # references
        self.cycle = ControlCycle(
            self.make_law(values, self.model), self.model.robot, fallback=self._fallback,
            log=self._log_event, wrench_timeout=values.get('wrench_timeout', 0.05))
        self.rejected = {'joint_states': 0, 'reference': 0, 'wrench': 0}
        self.last_rejection = ''
        self._state_msg = None          # last /joint_states message, as bytes
        self.sync = ReferenceSync()     # reference_sync_period
        self._resets = conversions.SimResets()
        self._reset_time = 0.0          # references stamped before this (a sim reset) are old
        self._ticks = 0
        self._answered = 0              # states answered since start-up (diagnostics)
        self._cycle_times = health.CycleTimes()
        self._sim_paused = self._sim_lockstep = False
        self._messages()
        self._cache_parameters()
        self._create_interfaces()
        self.switching = ActivationClient(
            self, self._activate_client, self._cmd_pub.topic_name, self.joint_names,
            self._on_commanding, self._set_active)
        self.switching.state_rate = values['state_rate']
        self._diagnostics = DiagnosticsPublisher(
            self, values['diagnostics_rate'], self.health,
            lambda now, before: health.controller_checks(now, before, self.get_name(),
                                                         self.model.robot.name))
        self._housekeeping = self.create_timer(
            HOUSEKEEPING_PERIOD, self._on_housekeeping,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"ready: robot {values['robot']} ({self.n} joints), law {values['law']}, "
            f"command_mode {values['command_mode']}; "
            f"'ros2 param set {self.get_fully_qualified_name()} active true' takes control")
        if values['active']:
            self._request_activation()

    def _declare_parameters(self):
        """Declare the common specs, load the model, declare the law specs; return values."""
        self.params = ParameterTable(self)
        specs = {s.name: s for s in self.common_specs()}
        first = self.params.declare([specs.pop(k) for k in ('active', 'robot', 'law')])
        # The command mode follows the law given at start-up.
        specs['command_mode'] = with_default(specs['command_mode'],
                                             self.law_mode(first['law']))
        values = self.params.declare(list(specs.values()))
        self.model = ControllerModel(first['robot'], values['model_mass_scale'])
        self.n = self.model.n
        self.joint_names = self.model.robot.joint_names
        self.period = 1.0 / values['state_rate']
        self.params.declare(rate_bounded(self.law_specs(self.n), values['state_rate']))
        values = self.params.values()
        reason = controller_specs.mode_problem(self.law_mode, values)
        if reason:
            raise ValueError(reason)
        return values

    def _messages(self):
        """Preallocated outgoing messages (the cycle only fills in numbers)."""
        self._cmd_msg = JointCommand()
        self._cmd_msg.controller = self.get_name()
        self._cmd_msg.name = list(self.joint_names)
        self._state_out = ControllerState()
        self._state_out.controller = self.get_name()
        self._state_out.joint_names = list(self.joint_names)
        self._set_axis_names()
        self._cmd_bytes = serialized.CommandBytes(self._cmd_msg)
        self._state_bytes = serialized.ControllerStateBytes(self._state_out, self._fill_status)

    def _create_interfaces(self):
        self.inputs = LoopInputs(self)  # states, references, wrench: while activating/commanding
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_sim_status, 10)
        loop = dict(qos_profile=names.LOOP_HISTORY, tap=True)   # a reader may be seconds late
        self._cmd_pub = self.create_publisher(JointCommand, names.CONTROLLER_COMMANDS, **loop)
        self._state_pub = self.create_publisher(ControllerState, names.CONTROLLER_STATE, **loop)
        self._activate_client = self.create_client(SwitchController, names.SRV_ACTIVATE)

    @property
    def law(self):
        """The control law in use."""
        return self.cycle.law

    @property
    def commanding(self):
        """True while the sim applies this controller's commands (activation confirmed)."""
        return self.switching.commanding

    @property
    def handover_reference(self):
        """The reference the first command after the last activation answered."""
        return self.cycle.handover_reference

    @property
    def rejected_inputs(self):
        """Total rejected inputs (joint states, references, wrenches) since start-up."""
        return sum(self.rejected.values())

    def _reject(self, kind, why):
        """Count a rejected input; a new reason is logged at once, a repeated one throttled."""
        self.rejected[kind] += 1
        text = f'rejected {kind} message ({self.rejected[kind]} so far): {why}'
        if why != self.last_rejection:
            self.get_logger().warning(text)
        else:
            self.get_logger().warning(text, throttle_duration_sec=2.0)
        self.last_rejection = why

    def _log_event(self, level, text):
        # One call site per severity: rclpy refuses a call site that changes severity.
        if level == 'warning':
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _fallback(self):
        return self.make_fallback_law(self.params.values(), self.model)

    def _set_axis_names(self):
        joint = self.cycle.law.reference_kind == 'joint'
        self._state_out.axis_names = list(self.joint_names) if joint else list(names.TASK_AXES)

    # -- parameters -------------------------------------------------------------------------

    def _pre_set_parameters(self, params):
        """Let command_mode follow the law: setting ``law`` alone also sets command_mode."""
        return controller_specs.follow_law(params, self.LAWS, self.law_mode,
                                           self.get_parameter('command_mode').value)

    def _validate_parameters(self, changes, proposed):
        """Cross-parameter check: rebuild the law with the proposed values (atomic swap)."""
        self._pending = None
        groups = {self.params.specs[k].group for k in changes if k in self.params.specs}
        if not groups & {'law', 'model'}:
            return None
        reason = controller_specs.mode_problem(self.law_mode, proposed)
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

    def _parameter_notes(self, changes, proposed):
        """What an accepted change does not do (``ignored_parameters``), '' if nothing."""
        law = self._pending[1] if self._pending is not None else self.law
        return controller_specs.ignored_note(changes, self.ignored_parameters(proposed),
                                             describe_law(proposed['law'], law))

    def _commit_parameters(self, changes):
        """After rclpy stored accepted values: swap the law in, act on ``active``."""
        pending, self._pending = self._pending, None
        if pending is not None:
            self.law_rebuilds += 1
            with self._lock:
                self.model = pending[0]
                self.cycle.set_law(pending[1], self.model.robot, restart=self.commanding)
                self._set_axis_names()
            self.get_logger().info(f'law rebuilt: {self.describe_law()}')
        self._cache_parameters()
        if 'diagnostics_rate' in changes:
            self._diagnostics.set_rate(changes['diagnostics_rate'])
        if 'active' in changes:
            if changes['active']:
                if not (self.commanding or self.switching.pending or self.inputs.waiting):
                    self._request_activation()
            else:
                self.inputs.waiting = False
                self.switching.release()
                self.switching.stop('active set to false')

    def _cache_parameters(self):
        """Copy the parameters the control cycle reads into attributes (no lookups per cycle)."""
        get = self.params.value
        self._command_mode = get('command_mode')
        self._law_name = get('law')
        self._divider = int(get('state_publish_divider'))
        self._cmd_msg.max_age = float(self.delay_tolerance(self.params.values(), self.model))
        self.limits = conversions.ReferenceLimits.from_robot(
            self.model.robot, get('max_reference_acceleration'), get('max_reference_speed'))
        self.sync.period = float(get('reference_sync_period'))
        self.cycle.ahead = AHEAD_SPAN if self.sync.period > 0.0 else 0.0
        self.cycle.control_rate = float(get('control_rate'))
        self.cycle.reference_timeout = float(get('reference_timeout'))
        if 'wrench_timeout' in self.params.specs:
            self.cycle.wrench_timeout = float(get('wrench_timeout'))

    def describe_law(self):
        """One line naming the law and its effective gains (for logs)."""
        return describe_law(self.get_parameter('law').value, self.law)

    def check_sampled(self, kp, kd, ki=0.0, inertia=1.0, labels=None, what='the gains'):
        """Raise ValueError if the gains make the loop sampled at ``state_rate`` unstable."""
        controller_specs.check_sampled(kp, kd, self.period, ki, inertia,
                                       labels or self.joint_names, what)

    # -- switching --------------------------------------------------------------------------

    def _request_activation(self):
        self.inputs.activate()          # asks the sim (_ask_sim) once a state came

    def _ask_sim(self):
        self.switching.request(self._command_mode,
                               self.get_parameter('activation_timeout').value)

    def _on_commanding(self):
        """The sim applies our commands from now on: hand over, answer the latest state."""
        with self._lock:
            self.cycle.activate()
            self._cmd_msg.token = self.switching.token
        self.sync.wrench = self._sim_lockstep and self.inputs.wrench_in_step()
        self.get_logger().info(self.describe_law())
        # In lockstep the sim waits for a command for the state it published last: answer it.
        if self._state_msg is not None:
            self.inputs.answer(self._state_msg)

    def _set_active(self, value):
        self.set_parameters([Parameter('active', value=bool(value))])

    def _on_sim_status(self, msg):
        self._sim_paused, self._sim_lockstep = msg.paused, msg.lockstep
        reset = self._resets.update(msg)
        if reset is not None:
            # /sim/reset: the set-points streamed before it belong to the old state. The sim
            # asks the active controller to activate again; it then holds the reset state.
            self._reset_time = reset
            with self._lock:
                self.cycle.forget_references()
            self.sync.forget(reset)
            self.get_logger().info(
                f'the sim was reset at t = {self._reset_time:.3f} s: references stamped '
                'before it are dropped (in lockstep also those of the next '
                f'{AHEAD_SPAN:g} s); the hand-over holds the reset state')
        self.switching.on_status(msg)

    def _on_housekeeping(self):
        self.inputs.tick()
        self.switching.tick()
        self._ticks += 1
        if not self.commanding and self._ticks % INACTIVE_STATE_TICKS == 0:
            self._publish_inactive_state()

    # -- inputs -----------------------------------------------------------------------------

    def _on_joint_state(self, data, t):     # bytes stamped t (s), from LoopInputs
        self._state_msg = data
        self.inputs.state_arrived()
        if self.commanding:
            self.inputs.answer(data, t)
        else:
            self.cycle.observe(t)

    def _on_joint_reference(self, data):    # bytes: serialized.JointTrajectoryReader
        what = 'posture (/joint_reference): ' if self.law.reference_kind == 'task' else ''
        self._take_reference(self.joint_references, data, what)

    def _on_task_reference(self, msg):
        self._take_reference(conversions.task_reference, msg)

    def _take_reference(self, convert, data, what=''):
        """Store ``convert(data, limits)`` as the next set-point or posture, or count the
        rejection (which changes nothing)."""
        try:
            ref = convert(data, self.limits)
        except ValueError as exc:
            self._reject('reference', what + str(exc))
            return
        stamp = (self.joint_references.stamp(data) if convert is self.joint_references
                 else stamp_seconds(data.header.stamp))
        if 0.0 < stamp < self._reset_time - 1e-9 or self.sync.ignores(stamp):
            return                      # streamed before a sim reset: old, not an error
        if self.cycle.t_state is None and not self.cycle.ahead:
            self.cycle.observe(stamp)   # before any state: its stamp dates it (hand-over age)
        if self.cycle.offer(ref, stamp) == 'reference':
            self.inputs.released(self.sync.arrived(stamp))

    def _on_wrench(self, msg):
        t = stamp_seconds(msg.header.stamp)
        try:
            self.cycle.set_wrench(conversions.measured_wrench(msg), t)
        except ValueError as exc:
            self._reject('wrench', str(exc))
        self.inputs.released(self.sync.wrench_arrived(t))     # a bad one: the cycle holds

    # -- the control cycle ------------------------------------------------------------------

    def _control(self, data):
        """One cycle: read the state (bytes), run the cycle, publish command and state."""
        t0 = time.perf_counter()
        try:
            state = self.states(data)
        except ValueError as exc:
            self._reject('joint_states', str(exc))
            return
        with self._lock:
            if not self.commanding:
                return
            try:
                out = self.cycle.step(state, defer=True)   # the command first
            except ValueError as exc:
                self._reject('joint_states', f'the law refused the state: {exc}')
                return
            ns = self.states.stamp_ns(data)
            self._cmd_pub.publish(self._cmd_bytes(ns, self._command_mode, out.command))
            self.cycle.finish()         # the measurement while the sim steps
            self._answered += 1
            self._cycle_times.add(time.perf_counter() - t0)
            if self.cycle.cycles % self._divider == 0 and wanted(self._state_pub):
                self._publish_state(ns, out)

    def _publish_state(self, stamp_ns, out):
        status = (self._law_name, self.commanding, self._command_mode, self.rejected_inputs,
                  self.last_rejection, self.switching.sim_stopped, self._state_out.axis_names)
        self._state_pub.publish(self._state_bytes(stamp_ns, out, self.cycle.stats(), status))

    def _fill_status(self, s):
        s.law = self._law_name
        s.active = self.commanding
        s.command_mode = self._command_mode
        s.rejected_inputs = self.rejected_inputs
        s.last_rejection = self.last_rejection
        s.protective_stop = self.switching.sim_stopped
        return s

    def health(self):
        """The counters /diagnostics judges (``health.ControllerSnapshot``)."""
        cycle = self.cycle
        holding = ('the measured wrench is missing or stale'
                   if cycle.holding_without_wrench else '')
        return health.ControllerSnapshot(
            wall=time.monotonic(), active=bool(self.get_parameter('active').value),
            commanding=self.commanding, law=self._law_name, command_mode=self._command_mode,
            answered=self._answered, loop_rate=float(cycle.loop_rate),
            nominal_rate=float(self.switching.sim_rate or 1.0 / self.period),
            sim_paused=self._sim_paused, sim_stopped=self.switching.sim_stopped,
            sim_lockstep=self._sim_lockstep,
            compute=self._cycle_times.take(), rejected=self.rejected_inputs,
            holds=cycle.wrench_holds + cycle.stale_holds, holding=holding,
            last_rejection=self.last_rejection, last_refusal=self.switching.last_refusal)

    def _publish_inactive_state(self):
        s = ControllerState(controller=self.get_name(), joint_names=list(self.joint_names),
                            axis_names=list(self._state_out.axis_names),
                            cycles=self.cycle.cycles)
        s.header.stamp = self.get_clock().now().to_msg()
        self._state_pub.publish(self._fill_status(s))
