"""Base of the task-space controller nodes: task_space, hybrid_force and impedance.

``TaskControllerNode`` extends ``controller_base.ControllerNode`` (which it does not change)
with what the three task-space nodes share:

* References. The task reference is ``names.TASK_REFERENCE`` (robot_interfaces_msgs/
  TaskReference, converted and checked by the base). ``names.JOINT_REFERENCE`` is also
  subscribed: for a task law it sets the **null-space posture** of the redundant arm (the
  joint set-point ``q_d, dq_d, ddq_d`` that the self-motion follows, seed 003,
  ``tau_0 = M a_0``); until one arrives after the activation the posture is the
  configuration measured at the activation. For a joint law (the impedance node's
  ``joint``) the joint reference is the reference and task references are only checked.
  Bad references of either kind are rejected and counted (``rejected['reference']``).
* Per-axis arrays (gains, stiffness, ...): 1 value (every axis), ``m`` values (``m = 6``
  for the ``pose`` task ``[x y z rx ry rz]``, 3 for ``position``), or 6 values with the
  ``position`` task (the first three are used). Anything else is refused with the reason.
* Motion gains of unit-mass task error dynamics ``e'' + Kd e' + Kp e = 0`` (seed 000,
  seed 002 11.2.2.2): ``gain_mode`` ``natural_frequency`` gives ``kp = w^2``,
  ``kd = 2 zeta w`` per axis; ``explicit`` takes ``kp``, ``kd`` as given.
* The measured wrench. Laws that need it (force control, hybrid, impedance with inertia
  shaping) get ``wrench_world(q)``: ``/ft_sensor/wrench`` (flange frame, about the sensor
  origin) rotated to world axes and moved to the EE point (``f_w = R f_s``,
  ``m_ee = R m_s + (p_s - p_ee) x f_w``; docs/sim.md). If no wrench has arrived, or the
  last one is older than ``wrench_timeout`` (s of sim time) at the state being answered,
  the node does **not** run that law: it warns once and holds the EE pose measured at that
  moment with a motion-only law (``make_fallback_law``), then restarts the law from the
  measured state when a fresh wrench arrives. ``wrench_holds`` counts these holds.
  In a one-process lockstep run the wrench of state k arrives just after state k, so the
  law uses the reading of state k - 1 (one period of sensor lag).

Parameters declared here (group ``law`` except ``wrench_timeout``): ``task``,
``posture_frequency``, ``posture_damping_ratio``, ``lambda_eps`` and, on nodes with
``USES_WRENCH``, ``wrench_timeout``; ``declare_motion_gains`` adds ``gain_mode``,
``natural_frequency``, ``damping_ratio``, ``kp``, ``kd`` for the nodes that servo motion.
"""

import numpy as np
from trajectory_msgs.msg import JointTrajectory

from robot_control_py import names
from robot_control_py.laws.base import JointReference, TaskReference
from robot_control_py.laws.kinematics import LAMBDA_EPS, TASK_DIM, TASKS
from robot_control_py.metrics import RunningMetrics
from robot_control_py.nodes.controller_base import ControllerNode, TASK_AXES

#: Zero wrench given to a fallback law (it ignores it: all axes are motion axes).
_NO_WRENCH = np.zeros(6)


class AxisMetrics(RunningMetrics):
    """``RunningMetrics`` over the axes of ``~/controller_state`` error: 6 task axes or n joints.

    The base sizes its metrics by the number of joints and passes the per-joint saturation
    flags; the error of a task controller has 6 entries. Here a cycle counts as saturated on
    every axis when any joint command was at its limit, and a change of the error size (the
    law changed between task and joint kind) restarts the metrics.
    """

    def __init__(self):
        super().__init__(None)

    def update(self, error, saturated=None):
        """Add one sample; ``saturated`` (per joint) counts for all axes if any is set."""
        e = np.asarray(error, dtype=float)
        if self.n is not None and e.shape != (self.n,):
            self.n = None
            self.reset()
        super().update(e, None if saturated is None else bool(np.any(saturated)))


class TaskControllerNode(ControllerNode):
    """Common part of the task-space controllers (see the module docstring).

    Subclasses set ``LAWS``, ``USES_WRENCH``, ``JOINT_LAW_TYPES`` (law classes that take a
    ``JointReference``), ``WRENCH_LAW_TYPES`` (law classes that need the measured wrench),
    declare their parameters in ``declare_law_parameters`` (calling this class's first) and
    build the law in ``make_law``; nodes with wrench laws also implement
    ``make_fallback_law``.

    Attributes
    ----------
    posture : JointReference or None
        Null-space posture set-point in use (the last valid ``/joint_reference`` since the
        activation); None: the configuration measured at the activation.
    holding_without_wrench : bool
        True while the node holds the pose because the wrench is missing or stale.
    wrench_holds : int
        Number of times it went into that hold.
    """

    REFERENCE = 'task'
    #: Law classes whose reference is a JointReference (from /joint_reference) ...
    JOINT_LAW_TYPES = ()
    #: ... and the names of those laws (values of the ``law`` parameter).
    JOINT_LAWS = ()
    #: Law classes that need the measured wrench.
    WRENCH_LAW_TYPES = ()
    #: Default task-space natural frequency of the motion servo, rad/s.
    DEFAULT_NATURAL_FREQUENCY = 20.0

    def __init__(self, node_name, **kwargs):
        self.posture = None
        self._posture_new = None
        self._law_seen = None
        self._fallback = None
        self._fallback_ref = None
        self._wrench_t = None
        self._wrench_timeout = 0.0
        self._t_start = None
        self._fallback_quiet = False
        self.holding_without_wrench = False
        self.wrench_holds = 0
        super().__init__(node_name, **kwargs)
        self.metrics = AxisMetrics()
        if self.USES_WRENCH:
            self._wrench_timeout = float(self.get_parameter('wrench_timeout').value)
        self._set_axis_names(self.is_joint_law())
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.create_subscription(JointTrajectory, names.JOINT_REFERENCE,
                                 self._on_joint_topic, 10)

    # -- parameters -------------------------------------------------------------------------

    def declare_law_parameters(self):
        """Declare ``task``, the posture gains, ``lambda_eps`` (and ``wrench_timeout``)."""
        p = self.params
        p.declare_string(
            'task', 'pose',
            'Task space: pose (m = 6: [x y z rx ry rz], position and SO(3) orientation '
            'error, world frame at the EE point) or position (m = 3: [x y z], the '
            'orientation is left to the null space).', choices=TASKS, group='law')
        p.declare_float(
            'posture_frequency', 5.0, 0.0, 1000.0,
            'Natural frequency of the null-space posture servo, rad/s (kp_n = w^2, kd_n = '
            '2 zeta w, applied as tau_0 = M a_0 through the dynamically consistent null '
            'space, seed 003). The posture is /joint_reference, else the configuration at '
            'the activation; 0 = no posture servo.', group='law')
        p.declare_float(
            'posture_damping_ratio', 1.0, 0.0, 20.0,
            'Damping ratio of the null-space posture servo.', group='law')
        p.declare_float(
            'lambda_eps', LAMBDA_EPS, 1e-6, 10.0,
            'Singularity damping of the operational-space inertia Lambda = (J M^-1 J^T)^-1: '
            'eigenvalues of J M^-1 J^T below lambda_eps (1/kg) are filtered, so effective '
            'task masses stay below 1/lambda_eps (kinematics.damped_inverse_psd).',
            group='law')
        if self.USES_WRENCH:
            p.declare_float(
                'wrench_timeout', 0.05, 1e-4, 3600.0,
                'A measured wrench older than this (s of sim time, against the joint state '
                'being answered) is stale: the laws that need it are not run and the node '
                'holds the measured EE pose with motion control until a fresh one arrives.')

    def declare_motion_gains(self, kp_default=400.0, kd_default=40.0):
        """Declare the motion servo gains: ``gain_mode``, ``natural_frequency``, ..., ``kd``."""
        p = self.params
        p.declare_string(
            'gain_mode', 'natural_frequency',
            'natural_frequency: kp = w^2, kd = 2 zeta w on every task axis (unit-mass error '
            "dynamics e'' + kd e' + kp e = 0, seed 000); explicit: kp and kd as given.",
            choices=('natural_frequency', 'explicit'), group='law')
        p.declare_float(
            'natural_frequency', self.DEFAULT_NATURAL_FREQUENCY, 0.1, 1000.0,
            'Natural frequency w of the task error dynamics, rad/s (natural_frequency '
            'gain_mode). Keep w well below pi times the state rate.', group='law')
        p.declare_float(
            'damping_ratio', 1.0, 0.0, 20.0,
            'Damping ratio zeta of the task error dynamics (1 = critical).', group='law')
        p.declare_float_array(
            'kp', [kp_default], 0.0, 1e7,
            'Task stiffness gain per axis, 1/s^2 (explicit gain_mode): 1, 3 (position task) '
            'or 6 values [x y z rx ry rz].', lengths=(1, 3, 6), group='law')
        p.declare_float_array(
            'kd', [kd_default], 0.0, 1e5,
            'Task damping gain per axis, 1/s (explicit gain_mode): 1, 3 or 6 values.',
            lengths=(1, 3, 6), group='law')

    def task_dim(self, values):
        """Task dimension m of ``values['task']`` (3 or 6)."""
        return TASK_DIM[values['task']]

    def axis_vector(self, values, name, m=None):
        """Per-axis array parameter ``name`` as shape (m,) (see the module docstring).

        Raises
        ------
        ValueError
            If its length fits neither 1, m nor (6 for a position task).
        """
        m = self.task_dim(values) if m is None else m
        v = np.asarray(values[name], dtype=float).reshape(-1)
        if v.size == 1:
            return np.full(m, v[0])
        if v.size == m:
            return v.copy()
        if v.size == 6 and m == 3:
            return v[:3].copy()
        raise ValueError(f"{name} has {v.size} values; task '{values['task']}' needs 1 or {m}"
                         + (' (or 6, of which the first 3 are used)' if m == 3 else ''))

    def joint_vector(self, values, name):
        """Per-joint array parameter: 1 value (every joint) or n values, shape (n,)."""
        v = np.asarray(values[name], dtype=float).reshape(-1)
        if v.size == 1:
            return np.full(self.n, v[0])
        if v.size == self.n:
            return v.copy()
        raise ValueError(f'{name} has {v.size} values; it needs 1 or {self.n} (one per joint)')

    def motion_gains(self, values, m=None):
        """Task gains ``(kp, kd)``, each shape (m,), from the motion-gain parameters."""
        m = self.task_dim(values) if m is None else m
        kp, kd = self.axis_vector(values, 'kp', m), self.axis_vector(values, 'kd', m)
        if values['gain_mode'] == 'explicit':
            return kp, kd
        w, zeta = float(values['natural_frequency']), float(values['damping_ratio'])
        return np.full(m, w * w), np.full(m, 2.0 * zeta * w)

    def posture_options(self, values):
        """Keyword options of ``TaskLaw``: posture gains and the singularity damping."""
        return {'posture_frequency': float(values['posture_frequency']),
                'posture_damping_ratio': float(values['posture_damping_ratio']),
                'lambda_eps': float(values['lambda_eps'])}

    def make_fallback_law(self, values, model):
        """Motion-only law that holds a pose while the measured wrench is missing or stale.

        Called with the current parameter values; it must accept a ``TaskReference`` with all
        axes motion-controlled and a zero wrench. Nodes without wrench laws never call it.
        """
        raise NotImplementedError

    def describe_law(self):
        """One line naming the law and its main gains (for logs)."""
        law = self.law
        text = f'{self.get_parameter("law").value} ({type(law).__name__})'
        for attr in ('kp', 'kd', 'stiffness', 'k_fp', 'k_fi'):
            v = getattr(law, attr, None)
            if isinstance(v, np.ndarray):
                text += f' {attr}={np.round(v, 4).tolist()}'
        return text

    def _after_set_parameters(self, params):
        # Runs before the base swaps the law in: go by the law's name.
        for p in params:
            if p.name == 'wrench_timeout':
                self._wrench_timeout = float(p.value)
            elif p.name == 'law':
                self._set_axis_names(p.value in self.JOINT_LAWS)

    # -- references -------------------------------------------------------------------------

    def is_joint_law(self, law=None):
        """True if ``law`` (default: the law in use) takes a JointReference."""
        return isinstance(self.law if law is None else law, self.JOINT_LAW_TYPES)

    def needs_wrench(self, law=None):
        """True if ``law`` (default: the law in use) needs the measured wrench."""
        return isinstance(self.law if law is None else law, self.WRENCH_LAW_TYPES)

    def _set_axis_names(self, joint):
        self._state_out.axis_names = list(self.joint_names) if joint else list(TASK_AXES)

    def hold_reference(self, state):
        """Hold the measured EE pose (task laws) or the measured configuration (joint laws)."""
        if self.is_joint_law():
            return JointReference.hold(state.q)
        return super().hold_reference(state)

    def _on_joint_topic(self, msg):
        """/joint_reference: the reference of a joint law, else the null-space posture."""
        if self.is_joint_law():
            self._on_joint_reference(msg)
            return
        try:
            ref = self._convert_joint_reference(msg)
        except ValueError as exc:
            self._reject('reference', f'posture (/joint_reference): {exc}')
            return
        self._posture_new = ref

    def _on_task_reference(self, msg):
        if self.is_joint_law():
            # Not used by a joint law; still checked, so that bad input is counted.
            try:
                self._convert_task_reference(msg)
            except ValueError as exc:
                self._reject('reference', str(exc))
            return
        super()._on_task_reference(msg)

    # -- wrench -----------------------------------------------------------------------------

    def _on_wrench(self, msg):
        before = self._wrench_raw
        super()._on_wrench(msg)
        if self._wrench_raw is not before:          # accepted
            self._wrench_t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    def wrench_problem(self, t):
        """Why the measured wrench cannot be used at state time ``t`` (None if it can).

        Returns '' (no reason to warn about) while no wrench has arrived yet but the
        activation is less than ``wrench_timeout`` old: the sim publishes a state's wrench
        just after the state, so the first cycle of a fresh node has none yet.
        """
        timeout = self._wrench_timeout
        if self._wrench_raw is None:
            if self._t_start is not None and t - self._t_start <= timeout:
                return ''
            return f'no measured wrench on {self.resolve_topic_name(names.WRENCH)}'
        age = t - self._wrench_t
        if age > timeout:
            return f'the measured wrench is {age:.3f} s old (wrench_timeout = {timeout:g} s)'
        return None

    def _hold_without_wrench(self, state, why):
        if not why:
            # Waiting for the first wrench just after the activation: hold, quietly.
            fallback = self._fallback_law()
            if not self._fallback_quiet:
                self._fallback_quiet = True
                fallback.reset(state)
            return fallback.update(state.t, state, self.hold_reference(state), _NO_WRENCH)
        if not self.holding_without_wrench:
            self.holding_without_wrench = True
            self.wrench_holds += 1
            self.get_logger().warning(
                f'{why}: {self.get_parameter("law").value} needs it; holding the measured EE '
                f'pose with motion control only until a fresh wrench arrives')
            self._fallback_law().reset(state)
            pose = self.model.dyn.ee_pose(state.q)
            self._fallback_ref = TaskReference(position=pose.translation.copy(),
                                               rotation=pose.rotation.copy())
        return self._fallback.update(state.t, state, self._fallback_ref, _NO_WRENCH)

    def _fallback_law(self):
        if self._fallback is None:
            self._fallback = self.make_fallback_law(self.params.values(), self.model)
        return self._fallback

    # -- the control cycle ------------------------------------------------------------------

    def _update_law(self, state):
        law = self.law
        if law is not self._law_seen:
            # A new law (start-up or a parameter change): it keeps the posture in use.
            self._law_seen = law
            self._fallback = None
            self.holding_without_wrench = False
            self._set_axis_names(self.is_joint_law(law))
            if self.posture is not None and not self.is_joint_law(law):
                law.posture = self.posture
        if self.cycles == 0:
            # First cycle since the activation: the posture is the configuration measured
            # at the activation until a /joint_reference arrives (set-point hand-over).
            self._t_start = state.t
            self._fallback_quiet = False
            self.posture = None
            self._posture_new = None
            if not self.is_joint_law(law):
                law.posture = None
        joint_law = self.is_joint_law(law)
        if joint_law != isinstance(self._reference, JointReference):
            # The law changed kind (task <-> joint): hold until a reference of its kind.
            self._reference = self.hold_reference(state)
            self._reference_from_topic = False
        if not joint_law and self._posture_new is not None:
            law.posture = self._posture_new
            self.posture, self._posture_new = self._posture_new, None
        wrench = self.wrench_world(state.q) if self.USES_WRENCH else None
        if self.needs_wrench(law):
            why = self.wrench_problem(state.t)
            if why is not None:
                return self._checked(self._hold_without_wrench(state, why))
            if self.holding_without_wrench or self._fallback_quiet:
                self._fallback_quiet = False
                law.reset(state)
            if self.holding_without_wrench:
                self.holding_without_wrench = False
                self.get_logger().info('a fresh measured wrench arrived: the law restarts '
                                       'from the measured state')
        return self._checked(law.update(state.t, state, self._reference, wrench))

    def _checked(self, u):
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n,) or not np.isfinite(u).all():
            raise ValueError(f'law output {u} is not {self.n} finite numbers')
        return u
