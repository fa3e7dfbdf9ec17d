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
* Divergence: a non-finite or huge (> 1e10) state or a MuJoCo bad-state warning stops the
  sim; the state stays frozen at the last good sample until ``reset``.
"""

import collections
import math

import mujoco
import numpy as np
import pinocchio as pin

from robot_control_py import names
from robot_control_py.laws.base import RobotState
from robot_control_py.model import build_mujoco, Dynamics, load_robot

#: MuJoCo's own bound on a sane state value (mjMAXVAL).
MAX_VALUE = 1e10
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


def transform_wrench(wrench, rotation, from_point, to_point):
    """Re-express a wrench ``[f; m]`` in another frame and about another point.

    Parameters
    ----------
    wrench : array_like, shape (6,)
        ``[f; m]`` in frame A, moment about ``from_point``; N, N m.
    rotation : array_like, shape (3, 3)
        Rotation from frame A to frame B (columns: A's axes in B).
    from_point, to_point : array_like, shape (3,)
        Reference points of the moment, in frame B, m.

    Returns
    -------
    ndarray, shape (6,)
        ``[R f; R m + (from_point - to_point) x R f]`` in frame B.
    """
    w = np.asarray(wrench, dtype=float)
    R = np.asarray(rotation, dtype=float)
    f = R @ w[:3]
    out = np.empty(6)
    out[:3] = f
    out[3:] = R @ w[3:] + _cross(np.asarray(from_point) - np.asarray(to_point), f)
    return out


def _cross(a, b):
    """3-vector cross product (np.cross is slow for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


class SimCore:
    """A MuJoCo robot with torque or velocity drives and a flange force-torque sensor.

    Parameters
    ----------
    robot : str
        One of ``robot_control_py.model.robot_names()``.
    timestep : float
        MuJoCo time step, s. A control period is ``substeps * timestep``.
    surface : {'none', 'table', 'wall'}
        Rigid contact surface (see ``robot_control_py.model.build_mujoco_spec``).
    surface_offset : float
        Table height (z) or wall position (x), m, world frame.
    surface_friction : float
        Coulomb friction coefficient of the surface (0 = frictionless).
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
    """

    def __init__(self, robot='panda', timestep=0.001, surface='none', surface_offset=0.0,
                 surface_friction=0.0, command_mode=names.EFFORT, velocity_bandwidth=20.0,
                 hold_bandwidth=20.0, wrench_noise_std=0.0, wrench_bias=None,
                 wrench_filter_cutoff=0.0, seed=0, initial_positions=None):
        if not (math.isfinite(timestep) and 1e-5 <= timestep <= 0.01):
            raise ValueError(f'timestep must be in [1e-5, 0.01] s, got {timestep}')
        for label, value in (('velocity_bandwidth', velocity_bandwidth),
                             ('hold_bandwidth', hold_bandwidth)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{label} must be a positive number, got {value}')
        if not (math.isfinite(surface_friction) and surface_friction >= 0.0):
            raise ValueError(f'surface_friction must be >= 0, got {surface_friction}')
        if not math.isfinite(surface_offset):
            raise ValueError(f'surface_offset must be finite, got {surface_offset}')
        _install_warning_handler()
        self.robot = load_robot(robot)
        self.model = build_mujoco(self.robot, timestep=timestep, surface=surface,
                                  surface_offset=surface_offset,
                                  surface_friction=surface_friction)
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
        self._b = self.robot.damping.copy()
        self._limit = self.robot.effort_limit.copy()
        self._vlimit = self.robot.velocity_limit.copy()
        self._tool = m.body(names.TOOL_BODY).id
        self._tool_root = m.body_rootid[self._tool]
        self._ft_site = m.site(names.FT_SITE).id
        self._ee_site = m.site(names.EE_SITE).id
        self._warn_ids = np.array([int(getattr(mujoco.mjtWarning, w)) for w in _BAD_WARNINGS])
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
    def reset(self, q=None, dq=None, keep_time=False, time=None):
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
        self._push = None
        self._apply_bias_mode('effort')
        MUJOCO_WARNINGS.clear()
        mujoco.mj_forward(m, d)
        self.diverged = False
        self.message = ''
        self.holding = False
        self.saturated = np.zeros(self.n, dtype=bool)
        self._warn_counts = self._warnings()
        self._filtered = None
        self._record()
        self._wrench = None
        self._sample_sensor()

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
        m = -(ext[:3] + _cross(c - p, ext[3:]))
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
        if not np.isfinite(c).all():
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
        velocity = command is not None and self.command_mode == names.VELOCITY
        if command is None:
            self._apply_bias_mode('hold')
        elif velocity:
            self._apply_bias_mode('velocity')
            dq_cmd = np.clip(command, -self._vlimit, self._vlimit)
            servo = (self._b + self.kv) * dq_cmd
        else:
            self._apply_bias_mode('effort')
            d.ctrl[:] = np.clip(command, -limit, limit)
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
            mujoco.mj_step(m, d)
            self.steps += 1
            s = d.qpos.sum() + d.qvel.sum() + d.qacc.sum()
            if not (-MAX_VALUE < s < MAX_VALUE):
                self._diverge('non-finite or huge state (|x| > 1e10)')
            if self.steps % _WARNING_CHECK_EVERY == 0:
                self._check_warnings()
        self.holding = command is None
        self._record()
        f = self._tau
        self.saturated = np.abs(f) >= limit * (1.0 - 1e-12)
        if self._noisy or self._cutoff > 0.0:
            self._sample_sensor(substeps * self.period)
        else:
            self._wrench = None
        return True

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
        if MUJOCO_WARNINGS:
            why += f' (MuJoCo: {MUJOCO_WARNINGS[-1]})'
            MUJOCO_WARNINGS.clear()
        self.message = f'simulation diverged at t = {self._t:.4f} s: {why}; call reset'
        raise SimDiverged(self.message)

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
        d.xfrc_applied[bid, 3:] = w[3:] + _cross(point - d.xipos[bid], w[:3])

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
