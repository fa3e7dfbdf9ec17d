"""The ``sim`` node: SimCore (MuJoCo) behind a ROS 2 driver interface.

Thin rclpy wrapper around ``robot_sim_py.sim_core.SimCore``: subscription callbacks only
check and store the latest command; one dedicated thread runs the control periods (one
period = ``1 / state_rate`` s = ``substeps`` MuJoCo steps = one /joint_states message).

Real-time mode paces the periods with absolute deadlines (``next = start + k period``; rcl
timers accumulate delay). After a stall it runs the missed periods back to back, so sim time
keeps up with wall time; more than ``max_catch_up`` s behind, it resynchronises and counts an
overrun. Lockstep mode (``lockstep:=true``) has no wall-clock pacing:
after publishing state k it waits for a command from the active controller whose
``header.stamp`` equals state k's stamp, then steps. The topics, services, parameters and
conventions are documented in ``docs/sim.md``.
"""

from array import array
import collections
import math
import threading
import time

import numpy as np
import rclpy
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from robot_control_py import names
from robot_control_py.model import robot_names
from robot_control_py.ros_env import try_shutdown
from robot_interfaces_msgs.msg import JointCommand, SimStatus
from robot_interfaces_msgs.srv import ApplyWrench, ResetSim, SwitchController
from robot_sim_py.sim_core import SimCore, SimDiverged

#: Lockstep: republish the current state when no command has answered it for this long (s).
LOCKSTEP_REPUBLISH = 0.5
#: Status period, s (and on every change).
STATUS_PERIOD = 1.0
#: Recent states remembered to match command stamps (0.5 s at 1 kHz: a later answer is not
#: timed), and latencies kept per status window.
LATENCY_HISTORY = 512
MAX_LATENCIES = 100_000
#: ``active_controller`` value that accepts commands from any sender (driving by hand).
ANY_CONTROLLER = '*'

#: Parameters that define the model or the loop: fixed after start-up.
STRUCTURAL = ('robot', 'timestep', 'lockstep', 'surface', 'surface_offset',
              'surface_friction', 'initial_positions', 'velocity_bandwidth',
              'hold_bandwidth')


def _fdesc(text, lo, hi, read_only=False):
    return ParameterDescriptor(
        description=text, read_only=read_only, type=ParameterType.PARAMETER_DOUBLE,
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])


def _desc(text, ptype, constraints='', read_only=False):
    return ParameterDescriptor(description=text, type=ptype, read_only=read_only,
                               additional_constraints=constraints)


def substeps_for(timestep, state_rate):
    """MuJoCo steps per control period, or raise ValueError with the reason.

    Parameters
    ----------
    timestep : float
        MuJoCo step, s.
    state_rate : float
        Control (state publication) rate, Hz.

    Returns
    -------
    int
        ``1 / (state_rate * timestep)``, which must be a whole number >= 1.
    """
    ratio = 1.0 / (state_rate * timestep)
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-9 * ratio:
        raise ValueError(
            f'1 / state_rate must be a whole multiple of timestep: state_rate {state_rate} Hz '
            f'and timestep {timestep} s give {ratio:.6g} steps per period '
            f'(e.g. state_rate {1.0 / (max(k, 1) * timestep):g} Hz)')
    return k


class _Command:
    # origin_ns: sim time the command belongs to (the state it answers, else its arrival).
    __slots__ = ('data', 'stamp_ns', 'received', 'origin_ns')

    def __init__(self, data, stamp_ns, received, origin_ns):
        self.data, self.stamp_ns, self.received = data, stamp_ns, received
        self.origin_ns = origin_ns


class SimNode(Node):
    """The simulated robot: publishes its state, applies the active controller's commands.

    Parameters
    ----------
    node_name : str
        Default ``names.SIM_NODE``.
    start : bool
        Start the control-period thread at once (else call ``start()``).
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ``cli_args``).

    Attributes
    ----------
    core : SimCore
        The simulation. Hold ``lock`` to touch it while the node runs.
    lock : threading.RLock
        Guards ``core`` and the publishers the loop uses.
    """

    def __init__(self, node_name=names.SIM_NODE, *, start=True, **kwargs):
        super().__init__(node_name, **kwargs)
        self.lock = threading.RLock()
        self._cond = threading.Condition(threading.Lock())
        self._declare_parameters()
        p = {name: self.get_parameter(name).value for name in self._param_names}
        for name, choices in (('command_mode', names.COMMAND_MODES),
                              ('surface', names.SURFACES), ('robot', robot_names())):
            if p[name] not in choices:
                raise ValueError(f"parameter {name} must be one of {', '.join(choices)}, "
                                 f"got '{p[name]}'")
        self._substeps = substeps_for(p['timestep'], p['state_rate'])
        self._check_sensor_arrays(p['wrench_noise_std'], p['wrench_bias'])
        self.core = SimCore(
            p['robot'], timestep=p['timestep'], surface=p['surface'],
            surface_offset=p['surface_offset'], surface_friction=p['surface_friction'],
            command_mode=p['command_mode'], velocity_bandwidth=p['velocity_bandwidth'],
            hold_bandwidth=p['hold_bandwidth'], wrench_noise_std=p['wrench_noise_std'],
            wrench_bias=p['wrench_bias'], wrench_filter_cutoff=p['wrench_filter_cutoff'],
            initial_positions=p['initial_positions'] or None)
        self._n = self.core.n
        self._index = {name: i for i, name in enumerate(self.core.joint_names)}
        self._order_cache = {}
        self._rate = float(p['state_rate'])
        self._lockstep = bool(p['lockstep'])
        self._last_step = time.monotonic()
        self._timeout = float(p['command_timeout'])
        self._max_lag = float(p['max_catch_up'])
        self._publish_clock = bool(p['publish_clock'])
        self._clock_divider = int(p['clock_divider'])
        self._mode = p['command_mode']
        self._active = p['active_controller']
        # Command state (guarded by _cond).
        self._pending = None          # latest valid command, not yet applied
        self._applied = None          # command being applied (zero-order hold)
        self._cmd_time = -math.inf    # monotonic time the applied command arrived
        self._cmd_origin = 0          # its sim time (ns), see _Command
        self._stamp_ns = 0            # stamp of the last published state
        self.rejected_commands = 0
        self.ignored_commands = 0
        self.stale_commands = 0
        self._last_rejection = ''
        # Latency of the commands (guarded by _cond): (stamp, monotonic publish time) of the
        # recent states, and this status window's latencies and in-time answers.
        self._sent = collections.deque(maxlen=LATENCY_HISTORY)
        self._latencies = []
        self._in_time = 0
        self._states_sent = 0
        self._latency_stats = (math.nan, math.nan, math.nan, 0.0)
        # Loop state (guarded by lock).
        self._paused = False
        self._holding = True
        self._hold_reason = 'waiting for the first command from the active controller'
        self._periods = 0
        self._overruns = 0
        self._resync = True
        self._syncing_params = False
        self._status_sig = None
        self._status_next = 0.0
        self._status_last = 0.0
        self._status_counts = (0, 0)
        self._window = (time.monotonic(), 0, self.core.t)
        self._achieved, self._rtf = 0.0, 0.0
        self._stop = threading.Event()
        self._thread = None

        qos = QoSProfile(depth=10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._js_pub = self.create_publisher(JointState, names.JOINT_STATES, qos)
        self._wrench_pub = self.create_publisher(WrenchStamped, names.WRENCH, qos)
        self._clock_pub = self.create_publisher(Clock, names.CLOCK, QoSProfile(depth=1))
        self._status_pub = self.create_publisher(SimStatus, names.SIM_STATUS, qos)
        self._active_pub = self.create_publisher(String, names.ACTIVE_CONTROLLER, latched)
        self.create_subscription(JointCommand, names.JOINT_COMMANDS, self._on_command, qos)
        self.create_service(SwitchController, names.SRV_ACTIVATE, self._on_activate)
        self.create_service(SetBool, names.SRV_PAUSE, self._on_pause)
        self.create_service(Trigger, names.SRV_STEP, self._on_step)
        self.create_service(ResetSim, names.SRV_RESET, self._on_reset)
        self.create_service(ApplyWrench, names.SRV_APPLY_WRENCH, self._on_apply_wrench)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # Preallocated messages: the loop only fills in numbers.
        self._js = JointState()
        self._js.name = list(self.core.joint_names)
        self._ws = WrenchStamped()
        self._ws.header.frame_id = names.FT_FRAME
        self._clock_msg = Clock()
        self._publish_active()
        self.get_logger().info(
            f"{p['robot']}: {self._n} joints, {self._rate:g} Hz x {self._substeps} step(s) "
            f"of {p['timestep']:g} s, {'lockstep' if self._lockstep else 'real time'}, "
            f"{self._mode} commands, active controller '{self._active}'")
        if start:
            self.start()

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self):
        S, B, INT, DA = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_BOOL,
                         ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE_ARRAY)
        decl = [
            ('robot', 'panda', _desc('robot model (fixed at start-up)', S,
                                     ' | '.join(robot_names()), read_only=True)),
            ('timestep', 0.001, _fdesc('MuJoCo time step, s', 1e-5, 0.01)),
            ('state_rate', 1000.0, _fdesc(
                'control periods (= /joint_states messages) per second, Hz; '
                '1/state_rate must be a whole multiple of timestep', 1.0, 10000.0)),
            ('command_mode', names.EFFORT, _desc(
                'what JointCommand.data is: effort (N m) or velocity (rad/s, inner servo)', S,
                ' | '.join(names.COMMAND_MODES))),
            ('command_timeout', 0.02, _fdesc(
                'age of the last valid command that trips the safe hold, s: wall time '
                'since it arrived, or sim time since the state it answers (real-time mode '
                'only; a stale torque is not re-applied for longer)',
                0.001, 10.0)),
            ('max_catch_up', 0.1, _fdesc(
                'real time: after a stall, run the missed periods back to back while the sim '
                'is at most this far behind wall time, s; further behind it skips them '
                '(an overrun)', 0.0, 10.0)),
            ('lockstep', False, _desc(
                'step only when a command for the current state arrives (deterministic)', B)),
            ('surface', 'none', _desc('rigid contact surface', S, ' | '.join(names.SURFACES))),
            ('surface_offset', 0.0, _fdesc('table height z / wall position x, m (world)',
                                           -5.0, 5.0)),
            ('surface_friction', 0.0, _fdesc('Coulomb friction of the surface', 0.0, 10.0)),
            ('wrench_noise_std', [0.0] * 6, _desc(
                'F/T sensor Gaussian noise std [fx fy fz mx my mz], N and N m (1 or 6 values)',
                DA)),
            ('wrench_bias', [0.0] * 6, _desc(
                'F/T sensor offset [fx fy fz mx my mz], N and N m, sensor frame', DA)),
            ('wrench_filter_cutoff', 0.0, _fdesc(
                'F/T first-order low-pass cut-off, Hz (0 = off)', 0.0, 10000.0)),
            ('initial_positions', Parameter.Type.DOUBLE_ARRAY, _desc(
                'start configuration, rad, sim joint order (empty = home)', DA)),
            ('publish_clock', True, _desc('publish sim time on /clock', B)),
            ('clock_divider', 1, ParameterDescriptor(
                description='publish /clock every N control periods', type=INT,
                integer_range=[IntegerRange(from_value=1, to_value=1000, step=1)])),
            ('active_controller', '', _desc(
                "controller whose commands are applied; '' = none, '*' = any sender", S)),
            ('velocity_bandwidth', 20.0, _fdesc('velocity-servo bandwidth, Hz', 0.1, 1000.0)),
            ('hold_bandwidth', 20.0, _fdesc('safe-hold damping rate, rad/s', 0.1, 1000.0)),
        ]
        self._param_names = [d[0] for d in decl]
        self.declare_parameters('', decl)
        try:
            self.get_parameter('initial_positions')
        except ParameterUninitializedException:
            # rclpy cannot declare an empty array with a default (it would be a byte array).
            self.set_parameters([Parameter('initial_positions', Parameter.Type.DOUBLE_ARRAY,
                                           [])])

    def _check_sensor_arrays(self, noise, bias):
        noise, bias = list(noise), list(bias)
        if len(noise) not in (1, 6) or not all(math.isfinite(v) and v >= 0 for v in noise):
            raise ValueError(f'wrench_noise_std must be 1 or 6 numbers >= 0, got {noise}')
        if len(bias) != 6 or not all(math.isfinite(v) for v in bias):
            raise ValueError(f'wrench_bias must be 6 finite numbers, got {bias}')

    def _on_set_parameters(self, params):
        if self._syncing_params:
            return SetParametersResult(successful=True)
        new = {p.name: p.value for p in params}
        for name in new:
            if name in STRUCTURAL:
                return SetParametersResult(successful=False, reason=(
                    f'{name} is fixed after start-up: restart the node with '
                    f'--ros-args -p {name}:=<value>'))
        try:
            rate = float(new.get('state_rate', self._rate))
            substeps = substeps_for(self.core.period, rate)
            mode = new.get('command_mode', self._mode)
            if mode not in names.COMMAND_MODES:
                raise ValueError(f"command_mode must be one of {', '.join(names.COMMAND_MODES)}"
                                 f", got '{mode}'")
            sensor_keys = ('wrench_noise_std', 'wrench_bias', 'wrench_filter_cutoff')
            if any(k in new for k in sensor_keys):
                cur = {k: new.get(k, self.get_parameter(k).value) for k in sensor_keys}
                self._check_sensor_arrays(cur['wrench_noise_std'], cur['wrench_bias'])
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        # Valid: apply.
        with self.lock:
            if 'state_rate' in new:
                self._rate, self._substeps, self._resync = rate, substeps, True
            if 'command_timeout' in new:
                self._timeout = float(new['command_timeout'])
            if 'max_catch_up' in new:
                self._max_lag = float(new['max_catch_up'])
            if 'publish_clock' in new:
                self._publish_clock = bool(new['publish_clock'])
            if 'clock_divider' in new:
                self._clock_divider = int(new['clock_divider'])
            if any(k in new for k in sensor_keys):
                noise = list(cur['wrench_noise_std'])
                self.core.configure_sensor(noise if len(noise) == 6 else noise[0],
                                           cur['wrench_bias'], cur['wrench_filter_cutoff'])
            if 'command_mode' in new and mode != self._mode:
                self._set_mode(mode)
            if 'active_controller' in new:
                self._switch(new['active_controller'])
            self._publish_status(force=True)
        return SetParametersResult(successful=True)

    def _sync_params(self, params):
        self._syncing_params = True
        try:
            self.set_parameters(params)
        finally:
            self._syncing_params = False

    # -------------------------------------------------------------------- commands
    def _on_command(self, msg):
        """Check a JointCommand and store it as the latest one (applied by the loop)."""
        active = self._active
        if msg.controller != active and active != ANY_CONTROLLER:
            with self._cond:
                self.ignored_commands += 1
            return
        reason = None
        if msg.mode != self._mode:
            reason = f"mode '{msg.mode}' but the sim takes {self._mode} commands"
        elif msg.name:
            order = self._order(tuple(msg.name))
            if isinstance(order, str):
                reason = order
            elif len(msg.data) != self._n:
                reason = f'{len(msg.name)} names but {len(msg.data)} values'
        elif len(msg.data) != self._n:
            reason = f'{len(msg.data)} values for {self._n} joints'
        if reason is None:
            data = np.array(msg.data, dtype=float)
            if not np.isfinite(data).all():
                reason = 'non-finite values'
            elif msg.name:
                ordered = np.empty(self._n)
                ordered[order] = data
                data = ordered
        if reason is not None:
            reason = f"rejected command from '{msg.controller}': {reason}"
            with self._cond:
                self.rejected_commands += 1
                self._last_rejection = reason
            self.get_logger().warning(reason, throttle_duration_sec=1.0)
            return
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        now = time.monotonic()
        with self._cond:
            self._record_latency(stamp, now)
            if self._lockstep and stamp != self._stamp_ns:
                self.stale_commands += 1
                return
            origin = stamp if 0 < stamp <= self._stamp_ns else self._stamp_ns
            self._pending = _Command(data, stamp, now, origin)
            if not self._lockstep:
                self._cond.notify_all()
        if self._lockstep:
            # Step right here: handing the command to the loop thread costs a GIL hand-off
            # (milliseconds) per cycle.
            self._lockstep_advance()

    def _record_latency(self, stamp, now):
        """Latency of a valid command answering one of the recent states; _cond held."""
        for ns, t_pub in reversed(self._sent):
            if ns == stamp:
                if len(self._latencies) < MAX_LATENCIES:
                    self._latencies.append(now - t_pub)
                # In time: it answers the newest state, so it beat the next one.
                self._in_time += ns == self._stamp_ns
                return

    def _latency_window(self):
        """p50, p99, max latency (s) and in-time fraction of this window; then restart it."""
        with self._cond:
            lat, in_time, sent = self._latencies, self._in_time, self._states_sent
            self._latencies, self._in_time, self._states_sent = [], 0, 0
        if lat:
            p50, p99 = np.percentile(lat, (50.0, 99.0))
            # An answer may fall in the window after its state's: clip the fraction at 1.
            return float(p50), float(p99), float(max(lat)), min(1.0, in_time / max(sent, 1))
        return math.nan, math.nan, math.nan, 0.0

    def _order(self, joint_names):
        """Sim index of each name in a command, or the reason it is not usable."""
        order = self._order_cache.get(joint_names)
        if order is not None:
            return order
        unknown = [j for j in joint_names if j not in self._index]
        if unknown:
            order = f"unknown joint(s) {', '.join(unknown)}"
        elif len(set(joint_names)) != len(joint_names):
            order = 'duplicate joint names'
        elif len(joint_names) != self._n:
            missing = [j for j in self.core.joint_names if j not in joint_names]
            order = f"missing joint(s) {', '.join(missing)}"
        else:
            order = np.array([self._index[j] for j in joint_names])
        if len(self._order_cache) < 64:
            self._order_cache[joint_names] = order
        return order

    def _take_pending(self):
        """The pending command becomes the applied one; _cond held."""
        cmd, self._pending = self._pending, None
        self._applied, self._cmd_time, self._cmd_origin = cmd.data, cmd.received, cmd.origin_ns

    def _take_command(self, now):
        """Command for this period (zero-order hold), or None for the safe hold."""
        with self._cond:
            if self._pending is not None:
                self._take_pending()
            if self._applied is None:
                return None
            if now - self._cmd_time > self._timeout:
                self._applied = None
                self._hold_reason = (f"watchdog: no valid command from '{self._active}' for "
                                     f'more than {self._timeout:g} s')
            elif (self._stamp_ns - self._cmd_origin) * 1e-9 > self._timeout:
                # Catching up after a stall: the torque belongs to a state too far back.
                self._applied = None
                self._hold_reason = (f"watchdog: the command from '{self._active}' is more "
                                     f'than {self._timeout:g} s of sim time old (catching up '
                                     f'after a stall)')
            return self._applied

    def _set_mode(self, mode):
        """Switch the command mode (lock held); commands in the old mode are dropped."""
        with self._cond:
            self._mode = mode
            self._pending, self._applied = None, None
            self._hold_reason = f'waiting for the first {mode} command'
        self.core.set_command_mode(mode)

    def _switch(self, controller):
        """Make ``controller`` the active one (lock held); return the previous one."""
        with self._cond:
            previous = self._active
            self._active = controller
            # The next applied command comes from the new controller; until it arrives the
            # drive keeps the last torque (zero-order hold) until command_timeout.
            self._pending = None
            self._hold_reason = f"waiting for the first command from '{controller}'"
        if previous != controller:
            self.get_logger().info(f"active controller: '{previous}' -> '{controller}'")
        self._publish_active()
        return previous

    def _publish_active(self):
        self._active_pub.publish(String(data=self._active))

    # --------------------------------------------------------------------- services
    def _on_activate(self, request, response):
        mode = request.mode
        if mode and mode not in names.COMMAND_MODES:
            response.success = False
            response.message = (f"mode must be '' (keep) or one of "
                                f"{', '.join(names.COMMAND_MODES)}, got '{mode}'")
            return response
        with self.lock:
            if mode and mode != self._mode:
                self._set_mode(mode)
            response.previous_controller = self._switch(request.controller)
            self._publish_status(force=True)
        params = [Parameter('active_controller', value=request.controller)]
        if mode:
            params.append(Parameter('command_mode', value=mode))
        self._sync_params(params)
        response.success = True
        response.message = (f"active controller '{request.controller}' ({self._mode} "
                            f"commands)")
        return response

    def _on_pause(self, request, response):
        with self.lock:
            if self._paused != request.data:
                self._paused = request.data
                self._resync = True
                if not self._paused:
                    with self._cond:
                        # A pause is no stale command stream: restart the watchdog's clocks.
                        self._cmd_time, self._cmd_origin = time.monotonic(), self._stamp_ns
                        self._cond.notify_all()
                self.get_logger().info('paused' if self._paused else 'resumed')
                self._publish_status(force=True)
        response.success = True
        response.message = 'paused' if request.data else 'running'
        return response

    def _on_step(self, request, response):
        with self.lock:
            if not self._paused:
                response.success, response.message = False, 'pause first (/sim/pause true)'
                return response
            if self.core.diverged:
                response.success, response.message = False, self.core.message
                return response
            with self._cond:
                if self._pending is not None:
                    self._take_pending()
                cmd = self._applied
            ok = self._step(cmd)
            response.success = ok
            response.message = (f'stepped to t = {self.core.t:.6f} s' if ok
                                else self.core.message)
        return response

    def _on_reset(self, request, response):
        with self.lock:
            config = list(request.positions) if len(request.positions) else \
                request.configuration
            try:
                q = self.core.resolve_configuration(config)
                # The clock never goes back; one period passes so that no command for the
                # state before the reset can answer the new one.
                t = self.core.t + self._substeps * self.core.period
                self.core.reset(q, time=t)
            except ValueError as e:
                response.success, response.message = False, str(e)
                return response
            with self._cond:
                self._pending, self._applied = None, None
                self._hold_reason = 'reset: waiting for a command'
            self._holding = True
            self._publish_state()
            self._publish_status(force=True)
            response.success = True
            response.message = f'reset to {config or "home"} at t = {self.core.t:.6f} s'
        self.get_logger().info(response.message)
        return response

    def _on_apply_wrench(self, request, response):
        f, m = request.wrench.force, request.wrench.torque
        w = [f.x, f.y, f.z, m.x, m.y, m.z]
        with self.lock:
            try:
                self.core.apply_wrench(w, request.duration, body=request.body)
            except ValueError as e:
                response.success, response.message = False, str(e)
                return response
        response.success = True
        response.message = (f"pushing '{request.body or names.TOOL_BODY}' with {w} for "
                            f'{request.duration:g} s' if request.duration > 0
                            else 'push cleared')
        return response

    # ------------------------------------------------------------------------ loop
    def start(self):
        """Start the control-period thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='sim_loop', daemon=True)
            self._thread.start()

    def stop(self):
        """Stop the control-period thread and wait for it."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def destroy_node(self):
        self.stop()
        return super().destroy_node()

    def _run(self):
        with self.lock:
            self._window = (time.monotonic(), self._periods, self.core.t)
        try:
            if self._lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        except Exception as e:       # noqa: B902 - the context went away under us
            if not self._stop.is_set() and self.context.ok():
                self.get_logger().error(f'sim loop stopped: {e!r}')
                raise

    def _run_realtime(self):
        start, k = time.monotonic(), 0
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                idle = self._paused or self.core.diverged
                if self._resync:
                    start, k, self._resync = now, 0, False
                if not idle:
                    self._step(self._take_command(now))
                self._publish_status()
                period, max_lag = 1.0 / self._rate, max(self._max_lag, 1.0 / self._rate)
            if idle:
                self._stop.wait(0.01)
                self._resync = True
                continue
            k += 1
            delay = start + k * period - time.monotonic()
            if delay > 0.0:
                self._stop.wait(delay)
            elif delay < -max_lag:
                # Too far behind to catch up: skip the missed periods.
                self._overruns += 1
                start, k = time.monotonic(), 0

    def _lockstep_ready(self):
        return self._stop.is_set() or (
            self._pending is not None and not self._paused and not self.core.diverged)

    def _run_lockstep(self):
        """Lockstep housekeeping; the commands themselves are stepped in their callback."""
        with self.lock:
            self._publish_state()
            self._last_step = time.monotonic()
        while not self._stop.is_set():
            with self._cond:
                ready = self._cond.wait_for(self._lockstep_ready, timeout=0.05)
            if self._stop.is_set():
                break
            if ready:
                # A command that arrived while paused (or before a resume): step it now.
                self._lockstep_advance()
                continue
            with self.lock:
                if (time.monotonic() - self._last_step > LOCKSTEP_REPUBLISH
                        and not self.core.diverged and not self._paused):
                    # Nobody answered (a controller starting late): say the state again.
                    self._publish_state()
                    self._last_step = time.monotonic()
                self._publish_status()

    def _lockstep_advance(self):
        """Apply the pending command if it answers the current state: step and publish."""
        with self.lock:
            with self._cond:
                cmd, ok = self._pending, False
                if cmd is not None and cmd.stamp_ns != self._stamp_ns:
                    # Answers a state before a step/reset service call: drop it.
                    self._pending = None
                    self.stale_commands += 1
                elif cmd is not None and not self._paused and not self.core.diverged:
                    self._pending, self._applied, ok = None, cmd.data, True
            if ok:
                self._step(cmd.data)
                self._last_step = time.monotonic()
            self._publish_status()

    def _step(self, command):
        """One control period with ``command`` (None = safe hold); lock held."""
        holding = command is None
        try:
            self.core.step(command, self._substeps, force=True)
        except SimDiverged as e:
            self.get_logger().error(str(e))
            self._publish_status(force=True)
            return False
        self._periods += 1
        if holding != self._holding:
            self._holding = holding
            if holding:
                self.get_logger().warning(f'safe hold: {self._hold_reason}')
            else:
                self.get_logger().info(f"leaving safe hold: commands from '{self._active}'")
        self._publish_state()
        return True

    def _publish_state(self):
        """Publish /joint_states, /ft_sensor/wrench and /clock for the current state."""
        s = self.core.state()
        ns = int(round(s.t * 1e9))
        sec, nsec = divmod(ns, 1_000_000_000)
        with self._cond:
            self._stamp_ns = ns
            # Taken before the publish: an answer may arrive before publish() returns.
            self._sent.append((ns, time.monotonic()))
            self._states_sent += 1
        js = self._js
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
        js.position = array('d', s.q.tobytes())
        js.velocity = array('d', s.dq.tobytes())
        js.effort = array('d', s.tau.tobytes())
        self._js_pub.publish(js)
        w = self.core.wrench()
        ws = self._ws
        ws.header.stamp.sec, ws.header.stamp.nanosec = sec, nsec
        f, m = ws.wrench.force, ws.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in w)
        self._wrench_pub.publish(ws)
        if self._publish_clock and self._periods % self._clock_divider == 0:
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = sec, nsec
            self._clock_pub.publish(self._clock_msg)

    def _publish_status(self, force=False):
        """Publish /sim/status about once per second and whenever something changed."""
        core = self.core
        sig = (self._paused, self._holding, core.diverged, self._active, self._mode)
        counts = (self.rejected_commands, self.ignored_commands)
        now = time.monotonic()
        periodic = now >= self._status_next
        # Counter changes publish at most 10 times a second (a flood must not flood).
        counted = counts != self._status_counts and now >= self._status_last + 0.1
        if not (force or periodic or counted or sig != self._status_sig):
            return
        self._status_last, self._status_counts = now, counts
        if periodic:
            w0, p0, t0 = self._window
            dt = now - w0
            if dt >= 0.5 * STATUS_PERIOD:        # a window long enough to mean something
                self._achieved = (self._periods - p0) / dt
                self._rtf = (core.t - t0) / dt
                self._latency_stats = self._latency_window()
                self._window = (now, self._periods, core.t)
            self._status_next = now + STATUS_PERIOD
        self._status_sig = sig
        msg = SimStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.robot = core.robot.name
        msg.command_mode = self._mode
        msg.active_controller = self._active
        msg.paused = self._paused
        msg.lockstep = self._lockstep
        msg.holding = self._holding
        msg.diverged = core.diverged
        msg.message = self._status_message()
        msg.sim_time = core.t
        msg.target_rate = self._rate
        msg.achieved_rate = float(self._achieved)
        msg.real_time_factor = float(self._rtf)
        msg.steps = core.steps
        msg.rejected_commands = self.rejected_commands
        msg.ignored_commands = self.ignored_commands
        msg.overruns = self._overruns
        msg.stale_commands = self.stale_commands
        (msg.latency_p50, msg.latency_p99, msg.latency_max,
         msg.commands_in_time) = self._latency_stats
        self._status_pub.publish(msg)

    def _status_message(self):
        core = self.core
        if core.diverged:
            text = core.message
        elif self._paused:
            text = 'paused (/sim/step steps one period, /sim/pause false resumes)'
        elif self._holding:
            text = f'safe hold: {self._hold_reason}'
        else:
            text = f"running: commands from '{self._active}'"
        extra = []
        if self._overruns:
            extra.append(f'{self._overruns} overrun(s)')
        if self.stale_commands:
            extra.append(f'{self.stale_commands} stale lockstep command(s)')
        if self._last_rejection:
            extra.append(f'last {self._last_rejection}')
        return '; '.join([text] + extra)

    @property
    def overruns(self):
        """Times the real-time loop fell too far behind and resynchronised."""
        return self._overruns


def main(args=None):
    """Entry point of the ``sim_node`` executable (``ros2 run robot_sim_py sim_node``)."""
    rclpy.init(args=args)
    node = None
    try:
        node = SimNode()
        # Not the EventsExecutor: in rclpy 7.1 its services went unanswered across processes.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as e:
        # Invalid start-up parameters: the reason, not a traceback.
        print(f'[sim] {e}', flush=True)
        raise SystemExit(1)
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()


if __name__ == '__main__':
    main()
