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

import collections
import math
import os
import secrets
import threading
import time

import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile

from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String as StringMsg
from std_srvs.srv import SetBool, Trigger

from robot_control_py import health, names
from robot_control_py.base_node import LoopNode
from robot_control_py.conversions import (command_data, JointIndex, seconds_to_nanoseconds,
                                          set_stamp, wrench_vector)
from robot_control_py.diagnostics import DiagnosticsPublisher
from robot_control_py.model import robot_names
from robot_control_py.params import Bool, Float, FloatArray, Int, ParameterTable, String
from robot_control_py.ros_env import run
from robot_control_py.serialized import JointCommandReader, JointStateBytes, WrenchBytes
from robot_control_py.tap import RECORD_FILE, wanted
from robot_interfaces_msgs.msg import JointCommand, SimStatus
from robot_interfaces_msgs.srv import ApplyWrench, ResetSim, SwitchController
from robot_sim_py.sim_core import SimCore, SimDiverged
from robot_sim_py.tf_publisher import RobotStatePublisher

#: Lockstep: republish the current state when no command has answered it for this long (s).
LOCKSTEP_REPUBLISH = 0.5
#: Period of the rate, real-time factor and latency windows of /sim/status, s.
STATUS_PERIOD = 1.0
#: /sim/status is also published at least this often (and on every change), s.
STATUS_HEARTBEAT = 0.2
#: The executable looks this long for another sim before it publishes anything, s (the
#: discovery of a running one took 0.05-2.6 s here); one seen later still stops the newer.
UNIQUE_CHECK = 3.0
#: Period of the executor-thread housekeeping (command subscription, foreign publishers), s.
HOUSEKEEPING_PERIOD = 0.1
#: Recent states remembered to match command stamps (0.5 s at 1 kHz: a later answer is not
#: timed), and latencies kept per status window.
LATENCY_HISTORY = 512
MAX_LATENCIES = 100_000
#: ``active_controller`` value that accepts commands from any sender (driving by hand).
ANY_CONTROLLER = '*'

#: The sim's parameters (docs/sim.md). The read-only ones define the model or the loop.
SPECS = (
    String('robot', 'panda', 'robot model', choices=robot_names(), read_only=True),
    Float('timestep', 0.001, 1e-5, 0.01, 'MuJoCo time step, s', read_only=True),
    Float('state_rate', 1000.0, 1.0, 10000.0,
          'control periods (= /joint_states messages) per second, Hz; 1/state_rate must be a '
          'whole multiple of timestep'),
    String('command_mode', names.EFFORT,
           'what JointCommand.data is: effort (N m) or velocity (rad/s, inner servo)',
           choices=names.COMMAND_MODES),
    Float('command_timeout', 0.02, 0.001, 10.0,
          'age of the last valid command that trips the safe hold, s: wall time since it '
          'arrived, or sim time since the state it answers (real-time mode only; a stale '
          'torque is not re-applied for longer)'),
    Float('max_catch_up', 0.1, 0.0, 10.0,
          'real time: after a stall, run the missed periods back to back while the sim is at '
          'most this far behind wall time, s; further behind it skips them (an overrun)'),
    Bool('lockstep', False,
         'step only when a command for the current state arrives (deterministic)',
         read_only=True),
    String('surface', 'none', 'rigid contact surface', choices=names.SURFACES,
           read_only=True),
    Float('surface_offset', 0.0, -5.0, 5.0,
          'table height z / wall position x / plane offset n . x, m (world)', read_only=True),
    FloatArray('surface_normal', [0.0, 0.0, 1.0], -1.0, 1.0,
               "plane: normal of the surface, world frame, pointing to the robot (any length)",
               lengths=(3,), read_only=True),
    Float('surface_friction', 0.0, 0.0, 10.0, 'Coulomb friction of the surface',
          read_only=True),
    FloatArray('wrench_noise_std', [0.0] * 6, 0.0, 1e6,
               'F/T sensor Gaussian noise std [fx fy fz mx my mz], N and N m (1 or 6 values)',
               lengths=(1, 6)),
    FloatArray('wrench_bias', [0.0] * 6, -1e6, 1e6,
               'F/T sensor offset [fx fy fz mx my mz], N and N m, sensor frame',
               lengths=(6,)),
    Float('wrench_filter_cutoff', 0.0, 0.0, 10000.0,
          'F/T first-order low-pass cut-off, Hz (0 = off)'),
    FloatArray('initial_positions', None, -1e3, 1e3,
               'start configuration, rad, sim joint order ([] = home)', read_only=True),
    Bool('publish_clock', True, 'publish sim time on /clock'),
    Int('clock_divider', 1, 1, 1000, 'publish /clock every N control periods'),
    String('active_controller', '',
           "controller whose commands are applied; '' = none, '*' = any sender",
           command=True),
    Float('velocity_bandwidth', 20.0, 0.1, 1000.0, 'velocity-servo bandwidth, Hz',
          read_only=True),
    Float('hold_bandwidth', 20.0, 0.1, 1000.0, 'safe-hold damping rate, rad/s',
          read_only=True),
    # The protective stop (robot_sim_py.safety, docs/sim.md): limits can only be narrowed.
    FloatArray('joint_lower_limits', None, -1e3, 1e3,
               'protective stop: lower end of each joint range, rad, sim joint order ([] = '
               'the URDF range; only narrower)', read_only=True),
    FloatArray('joint_upper_limits', None, -1e3, 1e3,
               'protective stop: upper end of each joint range, rad ([] = the URDF '
               'range; only narrower)', read_only=True),
    FloatArray('joint_velocity_limits', None, 0.0, 1e3,
               'protective stop: joint speed limits, rad/s ([] = the URDF limits; only '
               'lower)', read_only=True),
    Float('position_margin', 0.0, 0.0, 0.5,
          'protective stop: keep the predicted stopping point of every joint this far inside '
          'its range, rad', read_only=True),
    Float('max_ee_speed', 1.7, 0.01, 10.0,
          'protective stop: linear speed limit of the end-effector point, m/s', read_only=True),
    Float('max_contact_force', 150.0, 1.0, 10000.0,
          'protective stop: largest contact force between the tool and the world, N',
          read_only=True),
    Float('stop_bandwidth', 100.0, 1.0, 1000.0,
          "protective stop: damping rate of the brake, rad/s (kd_j = stop_bandwidth M_jj(home))",
          read_only=True),
    Float('stop_repeat_window', 10.0, 0.0, 3600.0,
          'a second protective stop caused by the same controller within this many s of sim '
          'time deactivates it (no recover/trip loops)'),
    Float('max_command_ratio', 2.0, 1.0, 100.0,
          'a command beyond this multiple of the effort (velocity) limit is malformed: '
          'rejected and counted, not clipped'),
    Float('max_push_force', 100.0, 0.0, 10000.0, '/sim/apply_wrench: largest force, N'),
    Float('max_push_torque', 10.0, 0.0, 1000.0, '/sim/apply_wrench: largest torque, N m'),
    Float('max_push_duration', 10.0, 0.0, 3600.0, '/sim/apply_wrench: longest push, s'),
    Float('tf_rate', 100.0, 0.0, 10000.0,
          "/tf messages per second of sim time (robot_state_publisher's publish_frequency), "
          'from the measured state; 0 = no /tf (/tf_static and /robot_description are '
          'published once at start-up either way)'),
    Float('diagnostics_rate', 1.0, 0.0, 100.0,
          '/diagnostics messages per second of wall time (also while paused); 0 = none'),
    RECORD_FILE,
)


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
    # max_age: the sim-time age beyond which it is not applied (the sender's delay tolerance).
    __slots__ = ('data', 'stamp_ns', 'received', 'origin_ns', 'max_age')

    def __init__(self, data, stamp_ns, received, origin_ns, max_age=0.0):
        self.data, self.stamp_ns, self.received = data, stamp_ns, received
        self.origin_ns, self.max_age = origin_ns, max_age


class SimNode(LoopNode):
    """The simulated robot: publishes its state, applies the active controller's commands.

    Parameters
    ----------
    node_name : str
        Default ``names.SIM_NODE``.
    start : bool
        Start the control-period thread at once (else call ``start()``).
    unique_check : float
        Before publishing anything, look this long (s, wall clock) for another sim on the
        domain and refuse to start (ValueError naming it) if there is one. The executable
        uses 1 s; 0 skips the look (a sim seen later still makes the newer one stop).
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ``cli_args``).

    Attributes
    ----------
    core : SimCore
        The simulation. Hold ``lock`` to touch it while the node runs.
    lock : threading.RLock
        Guards ``core`` and the publishers the loop uses.
    """

    @classmethod
    def parameter_specs(cls):
        """Every parameter of the node, as declared (the parameter reference)."""
        return SPECS

    def __init__(self, node_name=names.SIM_NODE, *, start=True, unique_check=0.0, **kwargs):
        super().__init__(node_name, **kwargs)
        self._refuse_beside_another_sim(unique_check)
        self.lock = threading.RLock()
        self._cond = threading.Condition(threading.Lock())
        self.params = ParameterTable(self)
        p = self.params.declare(SPECS)
        self._substeps = substeps_for(p['timestep'], p['state_rate'])
        noise = p['wrench_noise_std']
        self.core = SimCore(
            p['robot'], timestep=p['timestep'], surface=p['surface'],
            surface_offset=p['surface_offset'], surface_friction=p['surface_friction'],
            surface_normal=p['surface_normal'] if p['surface'] == 'plane' else None,
            command_mode=p['command_mode'], velocity_bandwidth=p['velocity_bandwidth'],
            hold_bandwidth=p['hold_bandwidth'],
            wrench_noise_std=noise if len(noise) == 6 else noise[0],
            wrench_bias=p['wrench_bias'], wrench_filter_cutoff=p['wrench_filter_cutoff'],
            initial_positions=p['initial_positions'] or None,
            stop_bandwidth=p['stop_bandwidth'], safety={
                'lower': p['joint_lower_limits'], 'upper': p['joint_upper_limits'],
                'velocity': p['joint_velocity_limits'], 'max_ee_speed': p['max_ee_speed'],
                'max_contact_force': p['max_contact_force'],
                'position_margin': p['position_margin']})
        self._n = self.core.n
        self.index = JointIndex(self.core.joint_names, p['robot'])
        self._rate = float(p['state_rate'])
        self._lockstep = bool(p['lockstep'])
        self._last_step = time.monotonic()
        self._timeout = float(p['command_timeout'])
        self._max_lag = float(p['max_catch_up'])
        self._publish_clock = bool(p['publish_clock'])
        self._clock_divider = int(p['clock_divider'])
        self._command_ratio = float(p['max_command_ratio'])
        self.conflict = ''            # another sim on this domain (then this one refuses)
        self._destroyed = False
        self._mode = p['command_mode']
        self._active = p['active_controller']
        self.sim_id = f'{time.time_ns():x}-{secrets.token_hex(3)}'
        # Who may command (guarded by _cond): the activation counter, the token of a
        # controller activated through the service (0: the by-hand path, /joint_commands).
        self._activation = 0
        self._token = 0
        self._bound_node = ''         # node name of the activated controller
        self._command_topic = names.JOINT_COMMANDS
        self._command_sub = None
        self._commands = JointCommandReader()
        self._trips = {}              # controller -> sim time of its last protective stop
        self._foreign = []            # the writers, when more than one publishes on the topic
        self._stop_reported = False
        self._stop_text = ''
        self.resets = 0               # successful /sim/reset calls
        self._reset_time = 0.0        # sim time of the state after the latest reset, s
        # Command state (guarded by _cond).
        self._pending = None          # latest valid command, not yet applied
        self._applied = None          # command being applied (zero-order hold)
        self._cmd_time = -math.inf    # monotonic time the applied command arrived
        self._cmd_origin = 0          # its sim time (ns), see _Command
        self._cmd_max_age = 0.0       # its max_age, s (0 = command_timeout)
        self._stamp_ns = 0            # stamp of the last published state
        self.rejected_commands = 0
        self.ignored_commands = 0
        self.stale_commands = 0
        self.watchdog_holds = 0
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
        loop = QoSProfile(depth=names.LOOP_HISTORY)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._js_pub = self.create_publisher(JointState, names.JOINT_STATES, loop, tap=True)
        self._wrench_pub = self.create_publisher(WrenchStamped, names.WRENCH, loop, tap=True)
        self._clock_pub = self.create_publisher(Clock, names.CLOCK, loop)
        self._status_pub = self.create_publisher(SimStatus, names.SIM_STATUS, loop)
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_other_status, qos)
        self._active_pub = self.create_publisher(StringMsg, names.ACTIVE_CONTROLLER, latched)
        self._bind_commands()
        self.create_service(SwitchController, names.SRV_ACTIVATE, self._on_activate)
        self.create_service(Trigger, names.SRV_RECOVER, self._on_recover)
        self.create_service(SetBool, names.SRV_PAUSE, self._on_pause)
        self.create_service(Trigger, names.SRV_STEP, self._on_step)
        self.create_service(ResetSim, names.SRV_RESET, self._on_reset)
        self.create_service(ApplyWrench, names.SRV_APPLY_WRENCH, self._on_apply_wrench)
        self.params.install(validate=self._validate_parameters, commit=self._commit_parameters)

        # Preallocated and serialised: the loop only writes numbers into bytes.
        self._js_bytes = JointStateBytes(self.core.joint_names)
        self._wrench_bytes = WrenchBytes(names.FT_FRAME)
        self._clock_msg = Clock()
        self._robot_state = RobotStatePublisher(self, self.core.robot, p['tf_rate'],
                                                seconds_to_nanoseconds(self.core.t))
        self._diagnostics = DiagnosticsPublisher(
            self, p['diagnostics_rate'], self.health,
            lambda now, before: health.sim_checks(now, before, self.get_name(),
                                                  self.core.robot.name),
            stamp=self._sim_stamp)
        self._housekeeping = self.create_timer(
            HOUSEKEEPING_PERIOD, self._on_housekeeping,
            clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._publish_active()
        self.get_logger().info(
            f"{p['robot']}: {self._n} joints, {self._rate:g} Hz x {self._substeps} step(s) "
            f"of {p['timestep']:g} s, {'lockstep' if self._lockstep else 'real time'}, "
            f"{self._mode} commands, active controller '{self._active}'")
        if start:
            self.start()

    def _refuse_beside_another_sim(self, wait):
        """Raise ValueError naming the other sim if one publishes on this domain."""
        if wait <= 0.0:
            return
        from rclpy.executors import SingleThreadedExecutor
        heard = []
        sub = self.create_subscription(SimStatus, names.SIM_STATUS, heard.append,
                                       QoSProfile(depth=10))
        ex = SingleThreadedExecutor(context=self.context)
        ex.add_node(self)
        deadline = time.monotonic() + wait
        try:
            while True:
                others = {f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                          for topic in (names.SIM_STATUS, names.JOINT_STATES)
                          for i in self.get_publishers_info_by_topic(topic)}
                if others or heard:
                    who = ', '.join(sorted(others)) or f'sim_id {heard[0].sim_id}'
                    domain = os.environ.get('ROS_DOMAIN_ID', '0')
                    raise ValueError(f'another sim runs on ROS_DOMAIN_ID {domain}: {who} '
                                     f'publishes {names.SIM_STATUS}; stop it or use another '
                                     'ROS_DOMAIN_ID')
                if time.monotonic() >= deadline:
                    return
                ex.spin_once(timeout_sec=0.05)
        finally:
            ex.remove_node(self)
            self.destroy_subscription(sub)

    # ------------------------------------------------------------------ parameters
    def _validate_parameters(self, changes, proposed):
        """Cross-parameter check (the specs checked types, ranges, choices and lengths)."""
        if self._syncing_params or 'state_rate' not in changes:
            return None
        try:
            substeps_for(self.core.period, float(changes['state_rate']))
        except ValueError as e:
            return str(e)
        return None

    def _commit_parameters(self, new):
        """Apply accepted run-time changes."""
        if self._syncing_params:
            return
        with self.lock:
            if 'state_rate' in new:
                self._rate = float(new['state_rate'])
                self._substeps = substeps_for(self.core.period, self._rate)
                self._resync = True
            if 'command_timeout' in new:
                self._timeout = float(new['command_timeout'])
            if 'max_catch_up' in new:
                self._max_lag = float(new['max_catch_up'])
            if 'publish_clock' in new:
                self._publish_clock = bool(new['publish_clock'])
            if 'clock_divider' in new:
                self._clock_divider = int(new['clock_divider'])
            if 'max_command_ratio' in new:
                self._command_ratio = float(new['max_command_ratio'])
            if 'tf_rate' in new:
                self._robot_state.set_rate(new['tf_rate'])
            if 'diagnostics_rate' in new:
                self._diagnostics.set_rate(new['diagnostics_rate'])
            sensor = ('wrench_noise_std', 'wrench_bias', 'wrench_filter_cutoff')
            if any(k in new for k in sensor):
                cur = {k: self.params.value(k) for k in sensor}
                noise = cur['wrench_noise_std']
                self.core.configure_sensor(noise if len(noise) == 6 else noise[0],
                                           cur['wrench_bias'], cur['wrench_filter_cutoff'])
            if 'command_mode' in new and new['command_mode'] != self._mode:
                old = self._mode
                self._set_mode(new['command_mode'])
                if self._active not in ('', ANY_CONTROLLER):
                    self.get_logger().warning(
                        f"command_mode changed from {old} to {new['command_mode']}: "
                        f"'{self._active}' (commanding {old}) is deactivated")
                    self._switch('')
            if 'active_controller' in new:
                self._switch(new['active_controller'])
            self._publish_status(force=True)
        self._bind_commands()

    def _sync_params(self, params):
        self._syncing_params = True
        try:
            self.set_parameters(params)
        finally:
            self._syncing_params = False

    # -------------------------------------------------------------------- commands
    def _on_command(self, data):
        """Check a JointCommand (bytes) and store it as the latest one (applied by the
        loop)."""
        if self._destroyed:
            return
        try:
            msg = self._commands(data)
        except ValueError as e:
            self._reject_command(f'rejected command: {e}')
            return
        try:
            if msg.mode != self._mode:
                raise ValueError(f"mode '{msg.mode}' but the sim takes {self._mode} commands")
            data = command_data(msg, self.index)
            if not (math.isfinite(msg.max_age) and msg.max_age >= 0.0):
                raise ValueError(f'max_age must be a finite number >= 0 s, got {msg.max_age}')
            limit = (self.core.robot.velocity_limit if self._mode == names.VELOCITY
                     else self.core.robot.effort_limit)
            over = np.abs(data) > self._command_ratio * limit
            if over.any():
                j = int(np.flatnonzero(over)[0])
                raise ValueError(f'{self.core.joint_names[j]} = {data[j]:g} is beyond '
                                 f'{self._command_ratio:g} x its limit {limit[j]:g}: malformed')
        except ValueError as e:
            self._reject_command(f"rejected command from '{msg.controller}': {e}")
            return
        active = self._active
        if (msg.controller != active and active != ANY_CONTROLLER) or self._foreign or (
                self._token and msg.token != self._token):
            # Not from the activated controller: another sender, or an old activation.
            with self._cond:
                self.ignored_commands += 1
            return
        stamp = msg.stamp_ns
        now = time.monotonic()
        with self._cond:
            self._record_latency(stamp, now)
            if self._lockstep and stamp != self._stamp_ns:
                self.stale_commands += 1
                return
            origin = stamp if 0 < stamp <= self._stamp_ns else self._stamp_ns
            self._pending = _Command(data, stamp, now, origin, msg.max_age)
            if not self._lockstep:
                self._cond.notify_all()
        if self._lockstep:
            # Step right here: handing the command to the loop thread costs a GIL hand-off
            # (milliseconds) per cycle.
            self._lockstep_advance()

    def _reject_command(self, reason):
        with self._cond:
            self.rejected_commands += 1
            self._last_rejection = reason
        self.get_logger().warning(reason, throttle_duration_sec=1.0)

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

    def _take_pending(self):
        """The pending command becomes the applied one; _cond held."""
        cmd, self._pending = self._pending, None
        self._applied, self._cmd_time, self._cmd_origin = cmd.data, cmd.received, cmd.origin_ns
        self._cmd_max_age = cmd.max_age

    def _take_command(self, now):
        """Command for this period (zero-order hold), or None for the safe hold."""
        with self._cond:
            if self._pending is not None:
                self._take_pending()
            if self._applied is None:
                return None
            if now - self._cmd_time > self._timeout:
                self._applied = None
                self.watchdog_holds += 1
                self._hold_reason = (f"watchdog: no valid command from '{self._active}' for "
                                     f'more than {self._timeout:g} s')
            elif (self._stamp_ns - self._cmd_origin) * 1e-9 > self._max_age():
                # Catching up after a stall, or a loop slower than the sender's gains allow:
                # the torque belongs to a state too far back.
                self._applied = None
                self.watchdog_holds += 1
                self._hold_reason = (f"watchdog: the command from '{self._active}' is more "
                                     f'than {self._max_age():g} s of sim time old ('
                                     f'{self._age_limit_source()})')
            return self._applied

    def _max_age(self):
        """Sim-time age beyond which the applied command is dropped, s; _cond held."""
        age = self._cmd_max_age
        return min(age, self._timeout) if age > 0.0 else self._timeout

    def _age_limit_source(self):
        if 0.0 < self._cmd_max_age < self._timeout:
            return "the delay its gains tolerate (JointCommand.max_age)"
        return 'catching up after a stall'

    def _set_mode(self, mode):
        """Switch the command mode (lock held); commands in the old mode are dropped."""
        with self._cond:
            self._mode = mode
            self._pending, self._applied = None, None
            self._hold_reason = f'waiting for the first {mode} command'
        self.core.set_command_mode(mode)

    def _switch(self, controller, topic=None, bound=False):
        """Make ``controller`` the active one (lock held); return the previous one.

        ``bound``: activated through the service: its commands come on ``topic`` with a new
        token. Otherwise (a parameter, by hand) they come on ``names.JOINT_COMMANDS``.
        """
        with self._cond:
            previous = self._active
            self._active = controller
            self._activation += 1
            self._token = secrets.randbits(63) | 1 if bound else 0
            self._bound_node = controller if bound else ''
            self._command_topic = topic if bound else names.JOINT_COMMANDS
            # The next applied command comes from the new controller; until it arrives the
            # drive keeps the last torque (zero-order hold) until command_timeout.
            self._pending = None
            self._hold_reason = f"waiting for the first command from '{controller}'"
        if previous != controller:
            self.get_logger().info(f"active controller: '{previous}' -> '{controller}'")
        self._publish_active()
        return previous

    def _bind_commands(self):
        """Listen to the command topic of the active controller only (executor thread)."""
        want = None if self._active == '' else self._command_topic
        sub = self._command_sub
        if sub is not None and (want is None or sub.topic_name != want):
            self.destroy_subscription(sub)
            self._command_sub = sub = None
        if sub is None and want is not None:
            # Bytes: serialized.JointCommandReader reads them (the same checks follow).
            self._command_sub = self.create_subscription(JointCommand, want, self._on_command,
                                                         QoSProfile(depth=10), raw=True)

    def _reactivate(self, why):
        """The active controller must activate again (new token) before it commands."""
        with self._cond:
            if self._token:
                self._activation += 1
                self._token = secrets.randbits(63) | 1
                self._pending, self._applied = None, None
                self._hold_reason = f"{why}: waiting for '{self._active}' to activate again"

    def _publish_active(self):
        self._active_pub.publish(StringMsg(data=self._active))

    # --------------------------------------------------------------------- services
    def _on_activate(self, request, response):
        mode = request.mode
        reason = self._activation_problem(request)
        if reason:
            response.success, response.message = False, reason
            self.get_logger().warning(f"activation of '{request.controller}' refused: {reason}")
            return response
        topic = request.command_topic or f'/{request.controller}/commands'
        with self.lock:
            if mode and mode != self._mode:
                self._set_mode(mode)
            response.previous_controller = self._switch(
                request.controller, topic=topic, bound=request.controller != '')
            response.token, response.activation = self._token, self._activation
            self._publish_status(force=True)
            if (self._lockstep and request.controller and not self.core.diverged
                    and self._thread is not None
                    and response.previous_controller in ('', request.controller)):
                # Nothing stepped the sim: the state to answer again, for the new controller
                # (it subscribes to the states only when it activates; a controller taking
                # over from another one has seen states flow first).
                self._publish_state()
        self._bind_commands()
        params = [Parameter('active_controller', value=request.controller)]
        if mode:
            params.append(Parameter('command_mode', value=mode))
        self._sync_params(params)
        response.success = True
        response.message = (f"active controller '{request.controller}' ({self._mode} "
                            f"commands on {topic})" if request.controller else
                            'no active controller: the sim holds the arm')
        return response

    def _activation_problem(self, request):
        """Why an activation request is refused ('' if it is not)."""
        mode = request.mode
        if mode and mode not in names.COMMAND_MODES:
            return (f"mode must be '' (keep) or one of {', '.join(names.COMMAND_MODES)}, "
                    f"got '{mode}'")
        if request.controller == ANY_CONTROLLER:
            return (f"'{ANY_CONTROLLER}' (any sender) is set by hand, with the "
                    f'active_controller parameter')
        joints = list(request.joint_names)
        if joints and sorted(joints) != sorted(self.core.joint_names):
            return (f'its joints {joints} are not the joints of this sim '
                    f'({self.core.robot.name}: {list(self.core.joint_names)})')
        if self.conflict:
            return self.conflict
        return ''

    def _on_recover(self, request, response):
        """/sim/recover: clear a latched protective stop once the arm is at rest."""
        with self.lock:
            try:
                cleared = self.core.recover()
            except ValueError as e:
                response.success, response.message = False, str(e)
                return response
            if cleared:
                self._stop_reported = False
                self._reactivate('recovered from a protective stop')
            self._publish_status(force=True)
        response.success = True
        response.message = f'cleared: {cleared}' if cleared else 'no protective stop to clear'
        if cleared:
            self.get_logger().info(f'/sim/recover cleared the {cleared}')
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
            self.resets += 1
            self._reset_time = self.core.t
            with self._cond:
                self._pending, self._applied = None, None
                self._hold_reason = 'reset: waiting for a command'
            self._stop_reported = False
            self._reactivate('reset')
            self._holding = True
            # The status (resets, last_reset_time) first: the generator and the controllers
            # then most likely know of the reset when its state arrives.
            self._publish_status(force=True)
            self._publish_state()
            response.success = True
            response.message = f'reset to {config or "home"} at t = {self.core.t:.6f} s'
        self.get_logger().info(response.message)
        return response

    def _on_apply_wrench(self, request, response):
        w = wrench_vector(request.wrench)
        problem = self._push_problem(w, request.duration)
        if problem:
            response.success, response.message = False, problem
            return response
        w = w.tolist()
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

    def _push_problem(self, w, duration):
        """Why a push is refused ('' if it is within the max_push_* bounds)."""
        get = self.params.value
        f, m = float(np.linalg.norm(w[:3])), float(np.linalg.norm(w[3:]))
        if not (math.isfinite(f) and math.isfinite(m) and math.isfinite(duration)):
            return 'the wrench and the duration must be finite'
        for what, value, key, unit in (('force', f, 'max_push_force', 'N'),
                                       ('torque', m, 'max_push_torque', 'N m'),
                                       ('duration', duration, 'max_push_duration', 's')):
            if value > get(key):
                return (f'push {what} {value:g} {unit} is above {key} = {get(key):g} {unit} '
                        f'(a sim parameter)')
        return ''

    # ----------------------------------------------------------------- housekeeping
    def _on_housekeeping(self):
        """Executor-thread chores: the command subscription, a second publisher on it."""
        self._bind_commands()
        sub = self._command_sub
        if sub is None or not self._bound_node:
            return
        writers = sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                         for i in self.get_publishers_info_by_topic(sub.topic_name))
        foreign = writers if len(writers) > 1 else []
        with self._cond:
            if foreign and self._foreign != foreign:
                self._pending, self._applied = None, None
                self._hold_reason = (f'{len(writers)} publishers on {sub.topic_name} '
                                     f'({", ".join(writers)}): commands held until one is left')
                self.get_logger().error(self._hold_reason)
            self._foreign = foreign

    def _on_other_status(self, msg):
        """Another sim on this domain: the one that started later refuses to run."""
        if msg.sim_id == self.sim_id or self.conflict:
            return
        if msg.sim_id < self.sim_id:
            self.conflict = (f'another sim runs on this ROS_DOMAIN_ID (sim_id {msg.sim_id}, '
                             f'robot {msg.robot}): this one ({self.sim_id}) refuses to run')
            self.get_logger().error(self.conflict)
            self._stop.set()
            self.exit_code = 1              # the executable exits with it (ros_env.run)
            self.context.try_shutdown()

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
        self._destroyed = True          # a command still queued in an executor is dropped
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
        if self.core.stop is not None and not self._stop_reported:
            self._report_stop()
            holding = True
        if holding != self._holding:
            self._holding = holding
            if holding:
                self.get_logger().warning(f'safe hold: {self._hold_reason}')
            else:
                self.get_logger().info(f"leaving safe hold: commands from '{self._active}'")
        self._publish_state()
        return True

    def _report_stop(self):
        """A protective stop latched in this period: one ERROR line, and a repeat rule."""
        self._stop_reported = True
        active, t = self._active, self.core.t
        text = f"{self.core.stop.text()}; active controller '{active or 'none'}'"
        last = self._trips.get(active)
        window = self.params.value('stop_repeat_window')
        if active not in ('', ANY_CONTROLLER):
            self._trips[active] = t
            if last is not None and t - last <= window:
                text += (f"; its second stop within {window:g} s: '{active}' is deactivated "
                         f'(check its gains and references)')
                self._switch('')
        text += '. Clear it with /sim/recover (at rest) or /sim/reset.'
        self.get_logger().error(text)
        self._stop_text = text
        self._publish_status(force=True)

    def _publish_state(self):
        """Publish /joint_states, /ft_sensor/wrench and /clock for the current state."""
        s = self.core.state()
        ns = seconds_to_nanoseconds(s.t)
        with self._cond:
            self._stamp_ns = ns
            # Taken before the publish: an answer may arrive before publish() returns.
            self._sent.append((ns, time.monotonic()))
            self._states_sent += 1
        # The state first: it is what every controller answers (a force controller in
        # lockstep also waits for the wrench of the state's stamp, published right after).
        self._js_pub.publish(self._js_bytes(ns, s))
        if wanted(self._wrench_pub):     # (a force controller, a tap, a recorder)
            self._wrench_pub.publish(self._wrench_bytes(ns, self.core.wrench()))
        self._robot_state.update(ns, s.q)
        if self._publish_clock and self._periods % self._clock_divider == 0:
            set_stamp(self._clock_msg.clock, ns)
            self._clock_pub.publish(self._clock_msg)

    def _publish_status(self, force=False):
        """Publish /sim/status about once per second and whenever something changed."""
        core = self.core
        sig = (self._paused, self._holding, core.diverged, core.stop is None, self._active,
               self._mode, self._activation, self.resets)
        counts = (self.rejected_commands, self.ignored_commands)
        now = time.monotonic()
        periodic = now >= self._status_next
        heartbeat = now >= self._status_last + STATUS_HEARTBEAT
        # Counter changes publish at most 10 times a second (a flood must not flood).
        counted = counts != self._status_counts and now >= self._status_last + 0.1
        if not (force or periodic or heartbeat or counted or sig != self._status_sig):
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
        msg.protective_stop = core.stopped
        msg.stop_reason = (core.message if core.diverged else
                           self._stop_text if core.stop is not None else '')
        msg.protective_stops = core.stops
        msg.activation = self._activation
        msg.sim_id = self.sim_id
        msg.resets = self.resets
        msg.last_reset_time = self._reset_time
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
        elif core.stop is not None:
            text = self._stop_text
        elif self.conflict:
            text = self.conflict
        elif self._paused:
            text = 'paused (/sim/step steps one period, /sim/pause false resumes)'
        elif self._holding:
            text = f'safe hold: {self._hold_reason}'
        else:
            text = f"running: commands from '{self._active}'"
        extra = []
        if self._foreign:
            extra.append(f'commands held: {len(self._foreign)} publishers on '
                         f'{self._command_topic} ({", ".join(self._foreign)})')
        if self._overruns:
            extra.append(f'{self._overruns} overrun(s)')
        if self.stale_commands:
            extra.append(f'{self.stale_commands} stale lockstep command(s)')
        if self._last_rejection:
            extra.append(f'last {self._last_rejection}')
        return '; '.join([text] + extra)

    def health(self):
        """The counters /diagnostics judges (``health.SimSnapshot``); any thread."""
        core = self.core
        return health.SimSnapshot(
            wall=time.monotonic(), sim_time=core.t, periods=self._periods,
            target_rate=self._rate, lockstep=self._lockstep, paused=self._paused,
            diverged=core.diverged, stopped=core.stopped, holding=self._holding,
            active=self._active, stops=core.stops, overruns=self._overruns,
            watchdog_holds=self.watchdog_holds, rejected=self.rejected_commands,
            ignored=self.ignored_commands, stale=self.stale_commands,
            latency=self._latency_stats,
            stop_text=(core.message if core.diverged else
                       self._stop_text if core.stop is not None else ''),
            hold_reason=self._hold_reason, last_rejection=self._last_rejection,
            problem=core.message if core.diverged else self.conflict,
            foreign=tuple(self._foreign))

    def _sim_stamp(self):
        """builtin_interfaces/Time of the current sim time."""
        from builtin_interfaces.msg import Time
        stamp = Time()
        set_stamp(stamp, seconds_to_nanoseconds(self.core.t))
        return stamp

    @property
    def overruns(self):
        """Times the real-time loop fell too far behind and resynchronised."""
        return self._overruns


def main(args=None):
    """Entry point of the ``sim_node`` executable (``ros2 run robot_sim_py sim_node``)."""
    # Not the EventsExecutor: in rclpy 7.1 its services went unanswered across processes.
    return run(lambda: SimNode(unique_check=UNIQUE_CHECK), args, name=names.SIM_NODE)


if __name__ == '__main__':
    raise SystemExit(main())
