"""Base of the task-space controller nodes: task_space, hybrid_force and impedance.

What the three share on top of ``controller_base.ControllerNode``:

* References. ``names.TASK_REFERENCE`` is the reference of the task laws and
  ``names.JOINT_REFERENCE`` their null-space posture (the joint set-point that the
  self-motion follows, seed 003, ``tau_0 = M a_0``; until one arrives after the activation
  the posture is the configuration measured at the activation). For a joint law (the
  impedance node's ``joint``) the joint reference is the reference and task references are
  only checked. The control cycle routes them (``ControlCycle.offer``).
* Per-axis arrays (gains, stiffness, ...): 1 value (every axis), ``m`` values (``m = 6``
  for the ``pose`` task ``[x y z rx ry rz]``, 3 for ``position``), or 6 values with the
  ``position`` task (the first three are used). Anything else is refused with the reason.
* Motion gains of unit-mass task error dynamics ``e'' + Kd e' + Kp e = 0`` (seed 000,
  seed 002 11.2.2.2): ``gain_mode`` ``natural_frequency`` gives ``kp = w^2``,
  ``kd = 2 zeta w`` per axis; ``explicit`` takes ``kp``, ``kd`` as given.
* The measured wrench (``USES_WRENCH``): ``/ft_sensor/wrench`` goes to the laws in the sensor
  frame; they move it to world axes at the EE point with their own kinematics. While it is
  missing or older than ``wrench_timeout`` the cycle holds the EE pose with
  ``make_fallback_law`` (see ``robot_control_py.cycle``). In a one-process lockstep run the
  wrench of state k arrives just after state k, so the law uses the reading of state k - 1
  (one period of sensor lag).
"""

import numpy as np

from robot_control_py import names
from robot_control_py.design import DEFAULT_NATURAL_FREQUENCY, gains_from_natural_frequency
from robot_control_py.laws import contact
from robot_control_py.laws.checks import broadcast
from robot_control_py.laws.kinematics import LAMBDA_EPS, TASK_DIM, TASKS
from robot_control_py.nodes.controller_base import ControllerNode
from robot_control_py.nodes.controller_specs import UNUSED_NOTE
from robot_control_py.params import Bool, Float, FloatArray, String


def task_specs(uses_wrench):
    """Specs of every task node: ``task``, posture gains, ``lambda_eps`` (and the wrench's)."""
    specs = (
        String('task', 'pose',
               'Task space: pose (m = 6: [x y z rx ry rz], position and SO(3) orientation '
               'error, world frame at the EE point) or position (m = 3: [x y z], the '
               'orientation is left to the null space).', choices=TASKS, group='law'),
        Float('posture_frequency', 5.0, 0.0, 1000.0,
              'Natural frequency of the null-space posture servo, rad/s (kp_n = w^2, kd_n = '
              '2 zeta w, applied as tau_0 = M a_0 through the dynamically consistent null '
              'space, seed 003). The posture is /joint_reference, else the configuration at '
              'the activation; 0 = no posture servo.', group='law'),
        Float('posture_damping_ratio', 1.0, 0.0, 20.0,
              'Damping ratio of the null-space posture servo.', group='law'),
        Float('lambda_eps', LAMBDA_EPS, 1e-6, 10.0,
              'Singularity damping of the operational-space inertia Lambda = (J M^-1 J^T)^-1: '
              'eigenvalues of J M^-1 J^T below lambda_eps (1/kg) are filtered, so effective '
              'task masses stay below 1/lambda_eps (kinematics.damped_inverse_psd).',
              group='law'),
    )
    if uses_wrench:
        specs += (Float(
            'wrench_timeout', 0.05, 1e-4, 3600.0,
            'A measured wrench older than this (s of sim time, against the joint state being '
            'answered) is stale: the laws that need it are not run and the node holds the '
            'measured EE pose with motion control until a fresh one arrives.'),)
    return specs


def contact_specs():
    """Specs of the guarded touchdown and lift-off (``laws.contact.ContactTransitions``)."""
    return (
        Bool('contact_transitions', True,
             'Guarded touchdown and lift-off (laws.contact.ContactTransitions): when the '
             'reference asks for force, approach along the force direction at approach_speed '
             'until the measured force reaches contact_threshold, then ramp the force in over '
             'force_ramp_in; before an axis goes back to motion control ramp the force out '
             'over force_ramp_out and take the set-point at the measured position. false = '
             'the law alone.', group='law'),
        Float('approach_speed', contact.APPROACH_SPEED, 1e-4, 0.1,
              'Speed of the guarded approach along the force direction, m/s.', group='law'),
        Float('contact_threshold', contact.CONTACT_THRESHOLD, 0.1, 100.0,
              'Measured force along the push direction that counts as touchdown, N.',
              group='law'),
        Float('force_ramp_in', contact.FORCE_RAMP_IN, 0.0, 10.0,
              'Time of the force ramp from touchdown to the set force, s.', group='law'),
        Float('force_ramp_out', contact.FORCE_RAMP_OUT, 0.0, 10.0,
              'Time of the force ramp to zero before an axis goes back to motion control, s.',
              group='law'),
        Float('max_approach_distance', contact.MAX_APPROACH_DISTANCE, 1e-3, 1.0,
              'An approach that finds no contact within this distance stops and holds, m.',
              group='law'),
        Float('contact_loss_time', contact.CONTACT_LOSS_TIME, 1e-3, 10.0,
              'A contact lost this long in force control goes back to a guarded approach, s.',
              group='law'),
    )


def motion_gain_specs(kp_default=400.0, kd_default=40.0):
    """Specs of the motion servo: ``gain_mode``, ``natural_frequency``, ..., ``kd``."""
    return (
        String('gain_mode', 'natural_frequency',
               'natural_frequency: kp = w^2, kd = 2 zeta w on every task axis (unit-mass error '
               "dynamics e'' + kd e' + kp e = 0, seed 000); explicit: kp and kd as given.",
               choices=('natural_frequency', 'explicit'), group='law'),
        Float('natural_frequency', DEFAULT_NATURAL_FREQUENCY, 0.1, 1000.0,
              'Natural frequency w of the task error dynamics, rad/s (natural_frequency '
              'gain_mode). Keep w well below pi times the state rate. ' + UNUSED_NOTE,
              group='law'),
        Float('damping_ratio', 1.0, 0.0, 20.0,
              'Damping ratio zeta of the task error dynamics (1 = critical; natural_frequency '
              'gain_mode). ' + UNUSED_NOTE, group='law'),
        FloatArray('kp', [kp_default], 0.0, 1e7,
                   'Task stiffness gain per axis, 1/s^2 (explicit gain_mode): 1, 3 (position '
                   'task) or 6 values [x y z rx ry rz]. ' + UNUSED_NOTE, lengths=(1, 3, 6),
                   group='law'),
        FloatArray('kd', [kd_default], 0.0, 1e5,
                   'Task damping gain per axis, 1/s (explicit gain_mode): 1, 3 or 6 values. '
                   + UNUSED_NOTE, lengths=(1, 3, 6), group='law'),
    )


class TaskControllerNode(ControllerNode):
    """Common part of the task-space controllers (see the module docstring).

    Subclasses set ``LAWS`` and ``USES_WRENCH``, add their specs in ``law_specs`` (calling this
    class's first) and build the law in ``make_law``; nodes with wrench laws also implement
    ``make_fallback_law``.
    """

    REFERENCE = 'task'

    @classmethod
    def law_specs(cls, n):
        """Task, posture and damping specs (and ``wrench_timeout`` with a wrench)."""
        return task_specs(cls.USES_WRENCH)

    def ignored_parameters(self, values):
        """The motion gains that ``gain_mode`` does not use (name -> why)."""
        if 'gain_mode' not in values:
            return {}
        if values['gain_mode'] == 'explicit':
            why = ('gain_mode is explicit, so the law uses kp and kd as given (set gain_mode '
                   'natural_frequency to derive them)')
            return {k: why for k in ('natural_frequency', 'damping_ratio')}
        why = ('gain_mode is natural_frequency, so the law derives kp = w^2 and kd = 2 zeta w '
               'from natural_frequency and damping_ratio (set gain_mode explicit to use kp and '
               'kd)')
        return {k: why for k in ('kp', 'kd')}

    # -- views ------------------------------------------------------------------------------

    @property
    def posture(self):
        """Null-space posture in use (None: the configuration at the activation)."""
        return self.cycle.posture

    @property
    def holding_without_wrench(self):
        """True while the node holds the pose because the wrench is missing or stale."""
        return self.cycle.holding_without_wrench

    @property
    def wrench_holds(self):
        """Number of times it went into that hold."""
        return self.cycle.wrench_holds

    # -- parameters -------------------------------------------------------------------------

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
        try:
            return broadcast(values[name], m, name, longer=(6,) if m == 3 else ())
        except ValueError:
            size = len(values[name])
            raise ValueError(
                f"{name} has {size} values; task '{values['task']}' needs 1 or {m}"
                + (' (or 6, of which the first 3 are used)' if m == 3 else '')) from None

    def joint_vector(self, values, name):
        """Per-joint array parameter: 1 value (every joint) or n values, shape (n,)."""
        try:
            return broadcast(values[name], self.n, name)
        except ValueError:
            raise ValueError(f'{name} has {len(values[name])} values; it needs 1 or '
                             f'{self.n} (one per joint)') from None

    def motion_gains(self, values, m=None):
        """Task gains ``(kp, kd)``, each shape (m,), from the motion-gain parameters.

        Raises
        ------
        ValueError
            If they make the loop sampled at ``state_rate`` unstable.
        """
        m = self.task_dim(values) if m is None else m
        kp, kd = self.axis_vector(values, 'kp', m), self.axis_vector(values, 'kd', m)
        if values['gain_mode'] != 'explicit':
            kp, kd = gains_from_natural_frequency(
                np.full(m, float(values['natural_frequency'])), float(values['damping_ratio']))
        self.check_sampled(kp, kd, labels=list(names.TASK_AXES[:m]), what='the task gains')
        return kp, kd

    def with_contact(self, law, values, normal=None):
        """``law`` inside ``ContactTransitions`` when ``contact_transitions`` is true."""
        if not values['contact_transitions']:
            return law
        return contact.ContactTransitions(
            law, normal=normal, approach_speed=values['approach_speed'],
            contact_threshold=values['contact_threshold'],
            force_ramp_in=values['force_ramp_in'], force_ramp_out=values['force_ramp_out'],
            max_approach_distance=values['max_approach_distance'],
            contact_loss_time=values['contact_loss_time'])

    def posture_options(self, values):
        """Keyword options of ``TaskLaw``: posture gains and the singularity damping.

        Raises
        ------
        ValueError
            If the posture gains make the sampled loop unstable.
        """
        w, zeta = float(values['posture_frequency']), float(values['posture_damping_ratio'])
        self.check_sampled(w * w, 2.0 * zeta * w, labels=['the posture'],
                           what='posture_frequency and posture_damping_ratio')
        return {'posture_frequency': float(values['posture_frequency']),
                'posture_damping_ratio': float(values['posture_damping_ratio']),
                'lambda_eps': float(values['lambda_eps'])}
