"""The simulated robot without ROS: MuJoCo plus numpy, a drive and a force-torque sensor.

``SimCore`` is the hardware that every controller talks to. The ``sim`` node is a thin
rclpy wrapper around it, and closed-loop tests of the control laws drive it directly::

    sim = SimCore('panda')
    state = sim.state()
    for _ in range(1000):
        tau = law.update(state.t, state, reference, sim.wrench_world())
        sim.step(tau)
        state = sim.state()

Conventions (see ``robot_control_py.laws.base``): joint vectors have shape (n,) in the URDF
joint order (``joint_names``), SI units; spatial vectors are ``[linear; angular]``.

What the sim models, and where it comes from:

* Actuators (seed 001, actuator saturation): each joint has a torque motor whose output is
  clipped to the model's effort limit; ``state().tau`` is the torque actually applied.
* Effort mode: the command is the joint torque, held constant over the control period.
* Velocity mode: an inner joint velocity servo like an industrial drive's,
  ``tau = g(q) + b dq_cmd + kv (dq_cmd - dq)``, saturated, with
  ``kv_j = 2 pi velocity_bandwidth M_jj(q_home)`` (a first-order velocity loop of about
  ``velocity_bandwidth`` Hz per joint, tuned once at home like a drive), ``b`` the URDF
  viscous friction (feed-forward, so a constant ``dq_cmd`` is tracked without error) and
  ``dq_cmd`` clipped to the URDF velocity limits. The servo runs at the MuJoCo time step,
  and its ``-kv dq`` term is an affine actuator bias that MuJoCo's implicit-fast integrator
  treats implicitly, so any bandwidth is stable.
* Safe hold (the watchdog's state): ``tau = g(q) - kd dq`` with ``kd_j = hold_bandwidth
  M_jj(q_home)`` (rad/s times kg m^2), gravity from the sim's own exact model: a resting arm
  stays where it is and a moving one stops within about ``1 / hold_bandwidth`` seconds.
* Force-torque sensor at the flange (site ``names.FT_SITE``): it reads the wrench the end
  effector applies to the environment (Modern Robotics' ``F_tip``, seed 002, 11.5), computed
  exactly as minus the external wrench on the tool body (contact forces plus any pushes from
  ``apply_wrench``, MuJoCo's ``cfrc_ext``). The tool's own weight and inertia are thus not in
  the reading: in free motion it reads 0 (a real sensor needs tool compensation for that).
  ``wrench()`` gives it in the sensor frame about the sensor origin, ``wrench_world()``
  world-aligned about the EE point, the frame of the Jacobian (so ``tau - g = J^T F`` holds
  in a static press). Optional imperfections (seed 002, 11.1: force signals are noisy and
  need filtering): Gaussian noise, a constant bias and a first-order low-pass filter,
  ``measured = LPF(F + noise) + bias``, sampled once per ``step`` call.
* Protective stop (``robot_sim_py.safety``): every period the command is checked against
  the joint range, the joint and EE speed limits one period ahead with the exact model, and
  the measured state against the same limits and the contact force limit. A violation
  latches ``stop``: the arm brakes (``g(q) - kd_stop dq``, ``kd_stop = stop_bandwidth
  M_jj(home)``, saturated) and no command is applied until ``recover`` (at rest) or
  ``reset``.
* Contact (docs/sim.md, contact model): the end effector's contact sphere against a rigid
  surface (a table, a wall or a tilted plane). MuJoCo resolves the normal contact, a
  critically damped mass-spring in the contact's apparent mass with time constant
  ``contact_timeconst``; Coulomb friction ``surface_friction`` is applied here, at the contact
  point, every MuJoCo step: the tangential force that stops the contact point within the step
  if it lies inside the friction cone (stick), else the cone's edge ``mu f_n`` (slip), with
  the normal force of the same step. (MuJoCo's own convex friction makes a sliding contact
  separate at about ``mu |v_t|``, so a tool pressed with 10 N hops off the surface.)
  ``contact()`` gives the exact contact force of the last step and its peak over the last
  ``step`` call's substeps.
* Divergence: a non-finite or huge (> 1e10) state or a MuJoCo bad-state warning stops the
  sim; the state stays frozen at the last good sample until ``reset``.
"""

import collections
from dataclasses import dataclass
import math
from typing import Optional

import mujoco
import numpy as np
import pinocchio as pin

from robot_control_py import names
from robot_control_py.laws.base import RobotState
from robot_control_py.model import (build_mujoco, CONTACT_DAMPRATIO, Dynamics, load_robot,
                                    surface_plane)
from robot_control_py.numeric import all_finite, clip
from robot_control_py.spatial import cross, transform_wrench
from robot_sim_py.safety import SafetyLimits, SafetyMonitor

#: MuJoCo's own bound on a sane state value (mjMAXVAL).
MAX_VALUE = 1e10
MAX_SQUARED = MAX_VALUE * MAX_VALUE
#: MuJoCo warnings that mean the simulation has gone bad.
_BAD_WARNINGS = ('mjWARN_BADQPOS', 'mjWARN_BADQVEL', 'mjWARN_BADQACC', 'mjWARN_BADCTRL')
#: How often (steps) the MuJoCo warning counters are read (reading them is slow).
_WARNING_CHECK_EVERY = 64

HOME = 'home'
ZERO = 'zero'

#: The last MuJoCo warning texts (MuJoCo would otherwise write MUJOCO_LOG.TXT in the cwd).
MUJOCO_WARNINGS = collections.deque(maxlen=8)


def _on_mujoco_warning(text):
    MUJOCO_WARNINGS.append(str(text).strip())


def _install_warning_handler():
    """Route MuJoCo's warnings to ``MUJOCO_WARNINGS`` unless someone else handles them."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_on_mujoco_warning)


class SimDiverged(RuntimeError):
    """The simulation produced a non-finite or huge state; call ``SimCore.reset``."""


@dataclass(frozen=True)
class ContactForce:
    """The exact contact force between the end effector and the surface.

    Forces are those the end effector applies to the surface (the sign of ``F_tip``): pressing
    down on a table is ``force = [0, 0, -f_n]``.

    Attributes
    ----------
    normal : float
        Normal force ``f_n >= 0`` of the last MuJoCo step, N (0 out of contact).
    friction : ndarray, shape (3,)
        Tangential (friction) force of the last step, N, world frame.
    force : ndarray, shape (3,)
        ``-f_n n + friction`` (``n``: the surface normal), N, world frame.
    point : ndarray, shape (3,) or None
        Contact point, world frame, m (None out of contact).
    peak_normal : float
        Largest ``f_n`` over the MuJoCo steps of the last ``SimCore.step`` call, N.
    peak_force : float
        Largest ``|force|`` over those steps, N.
    """

    normal: float
    friction: np.ndarray
    force: np.ndarray
    point: Optional[np.ndarray]
    peak_normal: float
    peak_force: float

    @property
    def in_contact(self):
        """True when the last step had a positive normal force."""
        return self.normal > 0.0


class SimCore:
    """A MuJoCo robot with torque or velocity drives and a flange force-torque sensor.

    Parameters
    ----------
    robot : str
        One of ``robot_control_py.model.robot_names()``.
    timestep : float
        MuJoCo time step, s. A control period is ``substeps * timestep``.
    surface : {'none', 'table', 'wall', 'plane'}
        Rigid contact surface (see ``robot_control_py.model.surface_plane``): the table
        z = offset, the wall x = offset (normal -x), or the plane ``n . x = offset`` of normal
        ``surface_normal``.
    surface_offset : float
        Table height (z), wall position (x) or the plane's offset along its normal, m, world
        frame.
    surface_friction : float
        Coulomb friction coefficient mu of the surface, >= 0 (0 = frictionless; chalk on a
        board is about 0.3-0.5).
    surface_normal : array_like, shape (3,), optional
        Normal of the 'plane' surface, world frame, any non-zero length, pointing out of the
        surface towards the robot; default ``[0, 0, 1]``. Ignored for the other surfaces.
    contact_timeconst : float, optional
        Time constant of the normal contact (MuJoCo ``solref[0]``), s, >= ``2 * timestep``;
        default ``max(0.005, 2 * timestep)``. With the default impedance
        (``robot_control_py.model.CONTACT_SOLIMP``) the contact stiffens with load: on the
        panda 2 N press the sphere 0.024 mm in and 10 N 0.068 mm (about 1.5e5 N/m).
    contact_dampratio : float
        Damping ratio of the normal contact (> 0; 1 = critical, no bounce).
    friction_model : {'coulomb', 'mujoco'}
        'coulomb' (default): Coulomb friction applied by the sim every MuJoCo step (see the
        module docstring); 'mujoco': MuJoCo's own pyramidal friction cone (hops while
        sliding; kept to show why).
    command_mode : {'effort', 'velocity'}
        What ``step`` commands are: joint torques (N m) or joint velocities (rad/s).
    velocity_bandwidth : float
        Velocity-servo bandwidth, Hz (velocity mode).
    hold_bandwidth : float
        Damping rate of the safe hold, rad/s (kd_j = hold_bandwidth * M_jj(home)).
    wrench_noise_std : float or array_like, shape (6,)
        Standard deviation of the sensor's Gaussian noise, N (force), N m (torque).
    wrench_bias : array_like, shape (6,)
        Constant sensor offset, N and N m, sensor frame.
    wrench_filter_cutoff : float
        Cut-off of the sensor's first-order low-pass filter, Hz; 0 disables it.
    seed : int
        Seed of the sensor-noise generator (runs with the same seed are identical).
    initial_positions : array_like, shape (n,), optional
        Start configuration, rad; default: the robot's home.
    safety : dict or False, optional
        Overrides of the protective stop's ``SafetyLimits`` (``lower``, ``upper``,
        ``velocity``, ``max_ee_speed``, ``max_contact_force``, ``position_margin``, ...).
        False: no protective stop, the bare plant (physics tests only; the ``sim`` node
        always has it).
    stop_bandwidth : float
        Damping rate of the protective stop's brake, rad/s.

    Attributes
    ----------
    robot : robot_control_py.model.Robot
    model : mujoco.MjModel
    data : mujoco.MjData
    dyn : robot_control_py.model.Dynamics
        The sim's own exact dynamics (gravity of the drives and the hold).
    n : int
    joint_names : tuple of str
    period : float
        ``timestep``; one ``step(substeps=1)``.
    saturated : ndarray of bool, shape (n,)
        Joints whose torque was at its effort limit in the last step.
    holding : bool
        The last step applied the safe hold.
    diverged : bool
        Stopped after a divergence; ``reset`` clears it.
    message : str
        Why the sim diverged ('' while healthy).
    paused : bool
        ``step`` does nothing while paused unless ``force=True``.
    steps : int
        MuJoCo steps since construction.
    surface_normal : ndarray, shape (3,) or None
        Unit normal of the surface, world frame, pointing towards the robot (None: no
        surface).
    surface_point : ndarray, shape (3,) or None
        The surface's point nearest the world origin, m.
    surface_friction : float
        mu.
    """

    def __init__(self, robot='panda', timestep=0.001, surface='none', surface_offset=0.0,
                 surface_friction=0.0, command_mode=names.EFFORT, velocity_bandwidth=20.0,
                 hold_bandwidth=20.0, wrench_noise_std=0.0, wrench_bias=None,
                 wrench_filter_cutoff=0.0, seed=0, initial_positions=None, safety=None,
                 stop_bandwidth=100.0, *, surface_normal=None, contact_timeconst=None,
                 contact_dampratio=CONTACT_DAMPRATIO, friction_model='coulomb'):
        if not (math.isfinite(timestep) and 1e-5 <= timestep <= 0.01):
            raise ValueError(f'timestep must be in [1e-5, 0.01] s, got {timestep}')
        for label, value in (('velocity_bandwidth', velocity_bandwidth),
                             ('hold_bandwidth', hold_bandwidth),
                             ('stop_bandwidth', stop_bandwidth)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{label} must be a positive number, got {value}')
        if not (math.isfinite(surface_friction) and surface_friction >= 0.0):
            raise ValueError(f'surface_friction must be >= 0, got {surface_friction}')
        if not math.isfinite(surface_offset):
            raise ValueError(f'surface_offset must be finite, got {surface_offset}')
        _install_warning_handler()
        self.robot = load_robot(robot)
        self.surface_normal, self.surface_point = surface_plane(surface, surface_offset,
                                                                surface_normal)
        self.model = build_mujoco(self.robot, timestep=timestep, surface=surface,
                                  surface_offset=surface_offset,
                                  surface_friction=surface_friction,
                                  surface_normal=surface_normal,
                                  contact_timeconst=contact_timeconst,
                                  contact_dampratio=contact_dampratio,
                                  friction_model=friction_model)
        m = self.model
        # A bad state stops the sim (we report it) instead of MuJoCo's silent reset.
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        # We clip efforts ourselves; MuJoCo clips the actuator force (velocity mode, hold).
        m.actuator_ctrllimited[:] = 0
        m.actuator_forcelimited[:] = 1
        m.actuator_forcerange[:, 0] = -self.robot.effort_limit
        m.actuator_forcerange[:, 1] = self.robot.effort_limit
        # force = ctrl + biasprm[2] * dq: the drives' velocity feedback (see _apply_bias_mode).
        m.actuator_biastype[:] = int(mujoco.mjtBias.mjBIAS_AFFINE)
        m.actuator_biasprm[:] = 0.0
        self.data = mujoco.MjData(m)
        self.dyn = Dynamics(self.robot)
        self.n = self.robot.n
        self.joint_names = self.robot.joint_names
        self.period = float(timestep)
        self.surface = surface
        self._pin_model, self._pin_data = self.robot.model, self.robot.model.createData()
        M_home = self.dyn.mass(self.robot.home).diagonal()
        self.velocity_bandwidth = float(velocity_bandwidth)
        self.kv = 2.0 * math.pi * velocity_bandwidth * M_home
        self.kd_hold = hold_bandwidth * M_home
        self.kd_stop = stop_bandwidth * M_home
        self.safety = None if safety is False else SafetyMonitor(
            self.robot, SafetyLimits.from_robot(self.robot, **(safety or {})))
        self.stop = None
        self.stops = 0
        self._b = self.robot.damping.copy()
        self._limit = self.robot.effort_limit.copy()
        self._neg_limit = -self._limit
        self._saturation = self._limit * (1.0 - 1e-12)
        self._vlimit = self.robot.velocity_limit.copy()
        self._tool = m.body(names.TOOL_BODY).id
        self._tool_root = m.body_rootid[self._tool]
        self._ft_site = m.site(names.FT_SITE).id
        self._ee_site = m.site(names.EE_SITE).id
        self._warn_ids = np.array([int(getattr(mujoco.mjtWarning, w)) for w in _BAD_WARNINGS])
        self._setup_contact(float(surface_friction), friction_model)
        self._bias_mode = None
        self.set_command_mode(command_mode)
        self.configure_sensor(wrench_noise_std, wrench_bias, wrench_filter_cutoff, seed)
        self.steps = 0
        self.paused = False
        self._push = None
        self.reset(initial_positions)

    # ----------------------------------------------------------------- configuration
    def set_command_mode(self, mode):
        """Choose what ``step`` commands are: 'effort' (N m) or 'velocity' (rad/s)."""
        if mode not in names.COMMAND_MODES:
            raise ValueError(f"command_mode must be one of {names.COMMAND_MODES}, got '{mode}'")
        self.command_mode = mode

    def configure_sensor(self, noise_std=0.0, bias=None, filter_cutoff=0.0, seed=None):
        """Set the force-torque sensor's imperfections (see the module docstring).

        Parameters
        ----------
        noise_std : float or array_like, shape (6,)
            Gaussian noise standard deviation, N and N m; 0 = none.
        bias : array_like, shape (6,), optional
            Constant offset, N and N m, sensor frame; None = none.
        filter_cutoff : float
            First-order low-pass cut-off, Hz; 0 = no filter.
        seed : int, optional
            Re-seed the noise generator.
        """
        std = np.broadcast_to(np.asarray(noise_std, dtype=float), (6,)).copy()
        b = np.zeros(6) if bias is None else np.asarray(bias, dtype=float).reshape(-1)
        if b.shape != (6,) or not np.all(np.isfinite(b)):
            raise ValueError(f'wrench_bias must be 6 finite numbers, got {bias}')
        if not (np.all(np.isfinite(std)) and np.all(std >= 0.0)):
            raise ValueError(f'wrench_noise_std must be >= 0, got {noise_std}')
        if not (math.isfinite(filter_cutoff) and filter_cutoff >= 0.0):
            raise ValueError(f'wrench_filter_cutoff must be >= 0 Hz, got {filter_cutoff}')
        self._noise_std = std
        self._noisy = bool(np.any(std > 0.0))
        self._bias = b
        self._cutoff = float(filter_cutoff)
        self._alpha_cache = {}
        if seed is not None or not hasattr(self, '_rng'):
            self._rng = np.random.default_rng(0 if seed is None else seed)
        self._filtered = None

    def _alpha(self, dt):
        """Discrete first-order low-pass gain for sampling period dt (exact, ZOH)."""
        a = self._alpha_cache.get(dt)
        if a is None:
            a = 1.0 - math.exp(-2.0 * math.pi * self._cutoff * dt)
            self._alpha_cache[dt] = a
        return a

    # ------------------------------------------------------------------- state access
    def reset(self, q=None, dq=None, keep_time=False, time=None, keep_push=False):
        """Put the robot at rest (or moving with ``dq``) at ``q`` and clear every fault.

        Parameters
        ----------
        q : array_like, shape (n,), or 'home' or 'zero', optional
            Joint positions, rad; default home. Must be finite and within the joint limits.
        dq : array_like, shape (n,), optional
            Joint velocities, rad/s; default zero.
        keep_time : bool
            Keep the sim clock running on (the node's /clock must not jump back).
        time : float, optional
            Set the sim clock to this time, s (overrides ``keep_time``).
        keep_push : bool
            Keep an ``apply_wrench`` push for the rest of its duration (else it ends).

        Raises
        ------
        ValueError
            Wrong size, non-finite or out-of-limit input; nothing is changed then.
        """
        q = self.resolve_configuration(q)
        dq = np.zeros(self.n) if dq is None else np.asarray(dq, dtype=float).reshape(-1)
        if dq.shape != (self.n,) or not np.all(np.isfinite(dq)):
            raise ValueError(f'velocities must be {self.n} finite numbers')
        if time is not None and not math.isfinite(time):
            raise ValueError(f'time must be finite, got {time}')
        m, d = self.model, self.data
        t = d.time
        mujoco.mj_resetData(m, d)
        if time is not None:
            d.time = float(time)
        elif keep_time:
            d.time = t
        d.qpos[:] = q
        d.qvel[:] = dq
        push, self._push = self._push if keep_push else None, None
        if push is not None:
            bid, w, t_end, at_ee = push
            self._push = (bid, w, d.time + (t_end - t), at_ee)
        self._apply_bias_mode('effort')
        MUJOCO_WARNINGS.clear()
        mujoco.mj_forward(m, d)
        self.diverged = False
        self.message = ''
        self.stop = None
        self.holding = False
        self.saturated = np.zeros(self.n, dtype=bool)
        self._warn_counts = self._warnings()
        self._filtered = None
        self._record()
        self._wrench = None
        self._sample_sensor()
        self._friction_force[:] = 0.0
        self._peak_normal = self._peak_force = 0.0
        if self._surface_geom >= 0:
            self._read_contact()

    def resolve_configuration(self, q):
        """Return joint positions for ``q`` ('home', '', 'zero', None or an array).

        Raises
        ------
        ValueError
            Unknown name, wrong size, non-finite or outside the joint limits.
        """
        if q is None or (isinstance(q, str) and q in (HOME, '')):
            return self.robot.home.copy()
        if isinstance(q, str):
            if q == ZERO:
                return np.clip(np.zeros(self.n), self.robot.lower, self.robot.upper)
            raise ValueError(f"unknown configuration '{q}': use 'home', 'zero' or positions")
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.n,):
            raise ValueError(f'positions must have {self.n} entries, got {q.size}')
        if not np.all(np.isfinite(q)):
            raise ValueError('positions must be finite')
        bad = np.flatnonzero((q < self.robot.lower) | (q > self.robot.upper))
        if bad.size:
            j = bad[0]
            raise ValueError(f'{self.joint_names[j]} = {q[j]:.4f} rad is outside its limits '
                             f'[{self.robot.lower[j]:.4f}, {self.robot.upper[j]:.4f}]')
        return q

    @property
    def t(self):
        """Sim time, s."""
        return self._t

    def state(self):
        """Measured state: time, positions, velocities and applied torques.

        Returns
        -------
        RobotState
            ``t`` (s), ``q`` (rad), ``dq`` (rad/s), ``tau`` (N m, after saturation), each
            shape (n,), read-only arrays that the sim never changes later. Frozen at the
            last good sample after a divergence.
        """
        return RobotState(self._t, self._q, self._dq, self._tau)

    def acceleration(self):
        """Joint accelerations of the last step, MuJoCo's forward dynamics at the state
        before it, shape (n,), rad/s^2."""
        return self.data.qacc.copy()

    def ee_position(self):
        """End-effector point in the world frame, shape (3,), m (at the current state)."""
        pin.framesForwardKinematics(self._pin_model, self._pin_data, self._q)
        return self._pin_data.oMf[self.robot.ee_frame_id].translation.copy()

    def wrench(self):
        """Measured force-torque sensor reading, ``[f; m]`` shape (6,), N and N m.

        The wrench the end effector applies to the environment, in the sensor (flange)
        frame ``names.FT_FRAME``, moment about the sensor origin, with the configured
        noise, filter and bias. Sampled at the last ``step`` (the contact forces of that
        step), or at ``reset``.
        """
        if self._wrench is None:
            self._sample_sensor()
        return self._wrench.copy()

    def wrench_world(self, exact=False):
        """The sensor reading in world-aligned axes about the EE point, shape (6,).

        The frame of ``Dynamics.jacobian`` (LOCAL_WORLD_ALIGNED at the EE), so that a
        static press satisfies ``tau - g(q) = J^T F`` (seed 002, 11.5).

        Parameters
        ----------
        exact : bool
            True: the true wrench, without noise, filter or bias.
        """
        w = self.exact_wrench() if exact else self.wrench()
        d = self.data
        R = d.site_xmat[self._ft_site].reshape(3, 3)
        return transform_wrench(w, R, d.site_xpos[self._ft_site], d.site_xpos[self._ee_site])

    def exact_wrench(self):
        """True wrench the EE applies to the environment, sensor frame, shape (6,).

        Minus the external wrench on the tool body (``cfrc_ext``: contacts and
        ``apply_wrench`` pushes), moved to the sensor origin and rotated into its frame.
        """
        d = self.data
        ext = d.cfrc_ext[self._tool]            # [torque about c; force], world axes
        c = d.subtree_com[self._tool_root]
        p = d.site_xpos[self._ft_site]
        f = -ext[3:]
        m = -(ext[:3] + cross(c - p, ext[3:]))
        R = d.site_xmat[self._ft_site].reshape(3, 3)
        out = np.empty(6)
        out[:3] = R.T @ f
        out[3:] = R.T @ m
        return out

    def _sample_sensor(self, dt=None):
        w = self.exact_wrench()
        if self._noisy:
            w += self._noise_std * self._rng.standard_normal(6)
        if self._cutoff > 0.0:
            if self._filtered is None or dt is None:
                self._filtered = w.copy()
            else:
                self._filtered += self._alpha(dt) * (w - self._filtered)
            w = self._filtered.copy()
        w += self._bias
        self._wrench = w

    def _record(self):
        d = self.data
        self._t = float(d.time)
        self._q = d.qpos.copy()
        self._dq = d.qvel.copy()
        self._tau = d.actuator_force.copy()
        self._q.flags.writeable = False
        self._dq.flags.writeable = False
        self._tau.flags.writeable = False

    # -------------------------------------------------------------------- actuation
    def hold_torque(self):
        """Safe-hold torque at the current state, ``g(q) - kd dq``, saturated, shape (n,)."""
        tau = self.dyn.gravity(self._q) - self.kd_hold * self._dq
        return np.clip(tau, -self._limit, self._limit)

    def check_command(self, command):
        """Return ``command`` as a float array of shape (n,) or raise ValueError."""
        c = np.asarray(command, dtype=float)
        if c.shape != (self.n,):
            raise ValueError(f'command must have {self.n} entries, got shape {c.shape}')
        if not all_finite(c):
            raise ValueError('command has non-finite entries')
        return c

    def _apply_bias_mode(self, kind):
        # The affine actuator bias holds the velocity-feedback gain (implicit in MuJoCo).
        if kind == self._bias_mode:
            return
        m = self.model
        if kind == 'velocity':
            m.actuator_biasprm[:, 2] = -self.kv
        elif kind == 'hold':
            m.actuator_biasprm[:, 2] = -self.kd_hold
        elif kind == 'stop':
            m.actuator_biasprm[:, 2] = -self.kd_stop
        else:
            m.actuator_biasprm[:, 2] = 0.0
        self._bias_mode = kind

    def step(self, command=None, substeps=1, force=False):
        """Advance ``substeps`` MuJoCo steps with one command (one control period).

        Parameters
        ----------
        command : array_like, shape (n,), or None
            Joint torques, N m (effort mode) or joint velocities, rad/s (velocity mode),
            held over the period. None applies the safe hold (``hold_torque``).
        substeps : int
            MuJoCo steps per control period.
        force : bool
            Step even while paused (a single step).

        Returns
        -------
        bool
            True when the sim advanced (False while paused).

        Raises
        ------
        ValueError
            Wrong size or non-finite command: nothing is applied.
        SimDiverged
            The state went bad in this step, or had before; ``reset`` recovers.
        """
        if self.diverged:
            raise SimDiverged(self.message)
        if command is not None:
            command = self.check_command(command)
        if self.paused and not force:
            return False
        m, d = self.model, self.data
        limit = self._limit
        if command is not None and self.stop is None and self.safety is not None:
            self._trip(self.safety.check_command(
                self._q, self._dq, self.command_torque(command), substeps * self.period,
                self._t, speed=self.command_mode != names.VELOCITY))
        if self.stop is not None:
            command = None                  # latched: brake, apply nothing
        velocity = command is not None and self.command_mode == names.VELOCITY
        if self.stop is not None:
            self._apply_bias_mode('stop')
        elif command is None:
            self._apply_bias_mode('hold')
        elif velocity:
            self._apply_bias_mode('velocity')
            dq_cmd = np.clip(command, -self._vlimit, self._vlimit)
            servo = (self._b + self.kv) * dq_cmd
        else:
            self._apply_bias_mode('effort')
            d.ctrl[:] = clip(command, self._neg_limit, limit)
        self._peak_normal = self._peak_force = 0.0
        for _ in range(int(substeps)):
            if command is None:
                # ctrl + bias: g(q) - kd dq, gravity from the exact model.
                d.ctrl[:] = pin.computeGeneralizedGravity(self._pin_model, self._pin_data,
                                                          d.qpos)
            elif velocity:
                d.ctrl[:] = pin.computeGeneralizedGravity(self._pin_model, self._pin_data,
                                                          d.qpos) + servo
            if self._push is not None:
                self._update_push()
            if self._coulomb:
                self._step_with_friction()
            else:
                mujoco.mj_step(m, d)
            self.steps += 1
            if self._surface_geom >= 0:
                self._read_contact()
            # NaN fails the comparison; the squares make no cancellation possible.
            s = d.qpos.dot(d.qpos) + d.qvel.dot(d.qvel) + d.qacc.dot(d.qacc)
            if not s < MAX_SQUARED:
                self._diverge('non-finite or huge state (|(q, dq, ddq)| > 1e10)')
            if self.steps % _WARNING_CHECK_EVERY == 0:
                self._check_warnings()
        self.holding = command is None
        self._record()
        if self.stop is None and self.safety is not None:
            self._trip(self.safety.check_state(self._q, self._dq, self.peak_contact_force(),
                                               self._t))
        self.saturated = np.abs(self._tau) >= self._saturation
        if self._noisy or self._cutoff > 0.0:
            self._sample_sensor(substeps * self.period)
        else:
            self._wrench = None
        return True

    def command_torque(self, command):
        """Joint torque a command would produce now, shape (n,), N m (before saturation).

        Effort: the command itself. Velocity: the drive's servo ``g(q) + b dq_cmd + kv (dq_cmd -
        dq)`` with ``dq_cmd`` clipped at the velocity limits.
        """
        if self.command_mode != names.VELOCITY:
            return np.asarray(command, dtype=float)
        dq_cmd = np.clip(command, -self._vlimit, self._vlimit)
        return self.dyn.gravity(self._q) + (self._b + self.kv) * dq_cmd - self.kv * self._dq

    def _trip(self, violation):
        """Latch the protective stop for ``violation`` (None: nothing to do)."""
        if violation is not None and self.stop is None:
            self.stop = violation
            self.stops += 1

    @property
    def stopped(self):
        """True while the protective stop is latched (or the sim diverged)."""
        return self.stop is not None or self.diverged

    def recover(self):
        """Clear a latched protective stop once the arm is at rest.

        Returns
        -------
        str
            What was cleared ('' when no stop was latched).

        Raises
        ------
        ValueError
            The sim diverged (``reset`` it), or the arm still moves (wait for the brake).
        """
        if self.diverged:
            raise ValueError(f'{self.message}: only /sim/reset recovers from a divergence')
        if self.stop is None:
            return ''
        if not self.safety.at_rest(self._dq):
            j = int(np.argmax(np.abs(self._dq) / self.safety.limits.velocity))
            raise ValueError(f'still braking: {self.joint_names[j]} moves at '
                             f'{self._dq[j]:.3f} rad/s; recover once the arm is at rest')
        text, self.stop = self.stop.text(), None
        return text

    def _warnings(self):
        return self.data.warning.number[self._warn_ids].tolist()

    def _check_warnings(self):
        counts = self._warnings()
        if counts != self._warn_counts:
            bad = [w for w, a, b in zip(_BAD_WARNINGS, counts, self._warn_counts) if a != b]
            self._warn_counts = counts
            self._diverge('MuJoCo warning ' + ', '.join(bad))

    def _diverge(self, why):
        self.diverged = True
        self.stops += self.stop is None
        if MUJOCO_WARNINGS:
            why += f' (MuJoCo: {MUJOCO_WARNINGS[-1]})'
            MUJOCO_WARNINGS.clear()
        self.message = f'simulation diverged at t = {self._t:.4f} s: {why}; call reset'
        raise SimDiverged(self.message)

    # ----------------------------------------------------------------------- contact
    def _setup_contact(self, mu, friction_model):
        m = self.model
        self.surface_friction = mu
        self._ee_geom = m.geom(names.EE_GEOM).id
        self._surface_geom = (m.geom(names.SURFACE_GEOM).id if self.surface_normal is not None
                              else -1)
        self._coulomb = self._surface_geom >= 0 and mu > 0.0 and friction_model == 'coulomb'
        self._friction_force = np.zeros(3)      # on the tool, world frame, N
        self._contact = None
        self._peak_normal = self._peak_force = 0.0
        if self._surface_geom >= 0:
            n = self.surface_normal
            helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            t1 = np.cross(helper, n)
            t1 /= np.linalg.norm(t1)
            self._tangents = np.column_stack((t1, np.cross(n, t1)))       # (3, 2)
        self._jacp = np.zeros((3, m.nv))
        self._minv_jt = np.zeros((3, m.nv))
        self._f6 = np.zeros(6)

    def _surface_contacts(self):
        """Indices of the active contacts between the EE sphere and the surface."""
        d = self.data
        pair = (self._ee_geom, self._surface_geom)
        return [i for i in range(d.ncon)
                if (d.contact[i].geom1, d.contact[i].geom2) in (pair, pair[::-1])
                and d.contact[i].efc_address >= 0]

    def _step_with_friction(self):
        """One MuJoCo step with the Coulomb friction of the EE contact (see the module doc).

        The friction-free accelerations of this step give the tangential force ``f`` that
        brings the contact point's tangential velocity to zero by the end of the step,
        ``v_t + dt (a_t + W f) = 0`` (``W``: the contact point's tangential mobility with the
        normal contact answering, ``W_tt - W_tn W_nt / (W_nn + R)`` from ``J M^-1 J^T`` and
        MuJoCo's regulariser ``R``); beyond the cone ``|f| <= mu f_n'`` (``f_n'`` the normal
        force with the friction, ``f_n + c . f``) it slides: ``f = mu f_n' e`` along the
        stick direction ``e``. It acts on the tool at the contact point, through
        ``xfrc_applied``, so the force-torque sensor reads it.
        """
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)
        contacts = self._surface_contacts()
        self._friction_force[:] = 0.0
        if not contacts:
            mujoco.mj_step2(m, d)
            return
        # The forward dynamics of this step without friction: accelerations, normal force.
        mujoco.mj_fwdActuation(m, d)
        mujoco.mj_fwdAcceleration(m, d)
        mujoco.mj_fwdConstraint(m, d)
        con = d.contact[contacts[0]]
        fn = sum(float(d.efc_force[d.contact[i].efc_address]) for i in contacts)
        if fn <= 0.0:
            mujoco.mj_step2(m, d)
            return
        point = con.pos.copy()
        J = self._jacp
        mujoco.mj_jac(m, d, J, None, point, self._tool)
        mujoco.mj_solveM(m, d, self._minv_jt, J)
        W = J.dot(self._minv_jt.T)
        n, T = self.surface_normal, self._tangents
        WT, Wn = W.dot(T), W.dot(n)
        w_tn = T.T.dot(Wn)
        # MuJoCo's soft normal constraint answers a tangential force f with the normal force
        # c . f, c = -w_tn / (W_nn + R) (R: its regulariser, efc_R), so the contact point's
        # tangential mobility is the Schur complement W_tt - w_tn w_tn^T / (W_nn + R).
        c = -w_tn / (n.dot(Wn) + float(d.efc_R[con.efc_address]))
        W_eff = T.T.dot(WT) + np.outer(w_tn, c)
        v_t = T.T.dot(J.dot(d.qvel))
        a_t = T.T.dot(J.dot(d.qacc))
        f = -np.linalg.solve(W_eff, v_t / m.opt.timestep + a_t)
        size = math.hypot(f[0], f[1])
        mu = self.surface_friction
        if size > mu * (fn + c.dot(f)):
            # Sliding: f = mu f_n' e along the stick direction e, f_n' = f_n + mu f_n' c.e.
            # Near the Painlevé jam (mu c.e -> 1) the amplification is capped at 5.
            e = f / size
            f = mu * fn / max(1.0 - mu * c.dot(e), 0.2) * e
        F = T.dot(f)
        self._friction_force[:] = F
        saved = d.xfrc_applied[self._tool].copy()
        d.xfrc_applied[self._tool, :3] += F
        d.xfrc_applied[self._tool, 3:] += cross(point - d.xipos[self._tool], F)
        mujoco.mj_step2(m, d)
        d.xfrc_applied[self._tool] = saved

    def _read_contact(self):
        """Record the contact force of the step just taken (and the peaks of this call)."""
        m, d = self.model, self.data
        contacts = self._surface_contacts()
        n = self.surface_normal
        fn, friction, point = 0.0, np.zeros(3), None
        if contacts:
            for i in contacts:
                mujoco.mj_contactForce(m, d, i, self._f6)
                fn += self._f6[0]
                if d.contact[i].dim > 1:
                    # The contact frame's rows are [normal; t1; t2] and the force is the one
                    # on geom2; the tool's share is minus that when the tool is geom2.
                    frame = d.contact[i].frame.reshape(3, 3)
                    on_tool = frame[1:].T.dot(self._f6[1:3])
                    if d.contact[i].geom2 != self._ee_geom:
                        on_tool = -on_tool
                    friction -= on_tool
            if self._coulomb:
                friction = -self._friction_force
            point = d.contact[contacts[0]].pos.copy()
        force = friction - fn * n
        self._contact = (fn, friction, force, point)
        self._peak_normal = max(self._peak_normal, fn)
        self._peak_force = max(self._peak_force, float(np.linalg.norm(force)))

    def contact(self):
        """The exact contact force between the end effector and the surface.

        Returns
        -------
        ContactForce
            The normal and friction forces of the last MuJoCo step (the forces that acted
            over it, applied by the EE to the surface, world frame) and their peaks over the
            MuJoCo steps of the last ``step`` call. All zero without a surface.
        """
        if self._contact is None:
            return ContactForce(0.0, np.zeros(3), np.zeros(3), None, 0.0, 0.0)
        fn, friction, force, point = self._contact
        return ContactForce(float(fn), friction.copy(), force.copy(),
                            None if point is None else point.copy(),
                            float(self._peak_normal), float(self._peak_force))

    def peak_contact_force(self):
        """Largest contact force magnitude ``|F|`` over the last ``step`` call's MuJoCo steps, N.

        The measurement for a contact-force reflex (``max_contact_force``): the peak of the
        exact force between the end effector and the surface over the last control period.
        """
        return float(self._peak_force)

    # ----------------------------------------------------------------- external pushes
    def apply_wrench(self, wrench, duration, body=''):
        """Push ``body`` with a world-frame wrench for ``duration`` seconds of sim time.

        Parameters
        ----------
        wrench : array_like, shape (6,)
            ``[f; m]``, N and N m, world axes; the force acts at the EE point for the tool
            body ('' or ``names.TOOL_BODY``) and at the body origin otherwise.
        duration : float
            Sim seconds; <= 0 clears any push.
        body : str
            MuJoCo body name (bodies are named after the URDF links); '' = the tool.

        Raises
        ------
        ValueError
            Unknown body or a wrong-size / non-finite wrench; nothing changes.
        """
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError('wrench must be 6 finite numbers [fx fy fz mx my mz]')
        if not math.isfinite(duration):
            raise ValueError(f'duration must be finite, got {duration}')
        name = body or names.TOOL_BODY
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid <= 0:
            raise ValueError(f"unknown body '{name}'")
        self.data.xfrc_applied[:] = 0.0
        if duration <= 0.0:
            self._push = None
            return
        self._push = (bid, w, self.data.time + duration, bid == self._tool)

    def _update_push(self):
        bid, w, t_end, at_ee = self._push
        d = self.data
        if d.time >= t_end - 1e-12:
            d.xfrc_applied[bid] = 0.0
            self._push = None
            return
        # xfrc_applied acts at the body's centre of mass: move the moment there.
        point = d.site_xpos[self._ee_site] if at_ee else d.xpos[bid]
        d.xfrc_applied[bid, :3] = w[:3]
        d.xfrc_applied[bid, 3:] = w[3:] + cross(point - d.xipos[bid], w[:3])

    @property
    def pushing(self):
        """True while an ``apply_wrench`` push is active."""
        return self._push is not None

    # ----------------------------------------------------------------- pause, step
    def pause(self):
        """Stop ``step`` from advancing (except with ``force=True``)."""
        self.paused = True

    def resume(self):
        """Let ``step`` advance again."""
        self.paused = False
