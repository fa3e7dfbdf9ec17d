"""Base of the joint-space controller nodes: gains, gain design and the servo options.

Gains (``gain_mode``):

* ``natural_frequency`` (default): ``kp`` and ``kd`` are derived from ``natural_frequency``
  ``w`` (rad/s) and ``damping_ratio`` ``zeta`` with ``design.gains_from_natural_frequency``.
  For model-based laws with unit-mass error dynamics (computed torque): ``kp = w^2``,
  ``kd = 2 zeta w`` (seed 000, seed 002 11.4). For laws acting on the physical joint (PID, PD,
  PD + gravity): ``kp = w^2 J_eff``, ``kd = 2 zeta w J_eff - B_eff`` (seed 001, independent
  joint control) with ``J_eff`` the diagonal of ``M(home)`` of the controller's model and
  ``B_eff`` the URDF damping. For velocity PI: ``ki = w^2``, ``kp = 2 zeta w`` (seed 002
  11.3). ``ki`` is always taken from the parameter.
* ``explicit``: ``kp``, ``ki``, ``kd`` as given (one value for all joints or one each).

A ``ki`` at or above the third-order Routh-Hurwitz bound ``(b + kd) kp / m``
(``design.pid_ki_upper_bound``; seed 002 11.4.1) is refused while ``check_stability`` is
true, and only warned about otherwise.
"""

import numpy as np

from robot_control_py.design import (DEFAULT_NATURAL_FREQUENCY, gains_from_natural_frequency,
                                     pid_ki_upper_bound, sampled_velocity_pi_radius)
from robot_control_py.laws.checks import broadcast
from robot_control_py.nodes.controller_base import ControllerNode
from robot_control_py.nodes.controller_specs import UNUSED_NOTE
from robot_control_py.params import Bool, Float, FloatArray, String

#: Gain design kinds: unit-mass error dynamics, the physical joint, velocity PI.
GAIN_KINDS = ('acceleration', 'torque', 'velocity')


def joint_gain_specs(n, gains=(100.0, 0.0, 2.0), natural_frequency=DEFAULT_NATURAL_FREQUENCY):
    """Specs of the joint servo: gain mode, gains, w and zeta, and the servo options."""
    kp0, ki0, kd0 = gains
    return (
        String('gain_mode', 'natural_frequency',
               'natural_frequency: derive kp, kd from natural_frequency and damping_ratio '
               '(computed torque: kp = w^2, kd = 2 zeta w; PID/PD on the joint: kp = w^2 '
               'J_eff, kd = 2 zeta w J_eff - B_eff; velocity PI: ki = w^2, kp = 2 zeta w; ki '
               'is always the ki parameter); explicit: use kp, ki, kd as given.',
               choices=('natural_frequency', 'explicit'), group='law'),
        FloatArray('kp', [kp0], 0.0, 1e7,
                   'Proportional gain per joint (explicit gain_mode): N m/rad for PID/PD laws, '
                   '1/s^2 for computed torque, 1/s for velocity PI. ' + UNUSED_NOTE,
                   lengths=(1, n), group='law'),
        FloatArray('ki', [ki0], 0.0, 1e8,
                   'Integral gain per joint, used in both gain modes: N m/(rad s) for PID, '
                   '1/s^3 for computed torque, 1/s^2 for velocity PI (explicit mode; '
                   'natural_frequency mode derives it for velocity PI). 0 = no integral '
                   'action. ' + UNUSED_NOTE, lengths=(1, n), group='law'),
        FloatArray('kd', [kd0], 0.0, 1e6,
                   'Derivative gain per joint (explicit gain_mode): N m s/rad for PID/PD '
                   'laws, 1/s for computed torque; unused by velocity PI. ' + UNUSED_NOTE,
                   lengths=(1, n), group='law'),
        Float('natural_frequency', natural_frequency, 0.1, 1000.0,
              'Closed-loop natural frequency w of the error dynamics, rad/s '
              '(natural_frequency gain_mode). Keep w well below pi times the state rate. '
              + UNUSED_NOTE, group='law'),
        Float('damping_ratio', 1.0, 0.01, 20.0,
              'Damping ratio zeta of the error dynamics (1 = critical; natural_frequency '
              'gain_mode). ' + UNUSED_NOTE, group='law'),
    ) + servo_specs(n)


def servo_specs(n):
    """Specs of the servo options: stability check, anti-windup, clamps and filters."""
    return (
        Bool('check_stability', True,
             'Refuse a ki at or above the Routh-Hurwitz bound (b + kd) kp / m (seed 002); '
             'false only warns (to watch the divergence).', group='law'),
        String('antiwindup', 'conditional_integration',
               'Integrator anti-windup under saturation (control_toolbox names): none, '
               'conditional_integration (freeze while saturated and pushing further), '
               'back_calculation (bleed off the excess with tracking_time_constant).',
               choices=('none', 'conditional_integration', 'back_calculation'), group='law'),
        Float('tracking_time_constant', 0.0, 0.0, 100.0,
              'Back-calculation tracking time constant T_t, s; 0 = default sqrt(kd/ki) (or '
              'kp/ki without kd).', group='law'),
        FloatArray('i_clamp', [0.0], 0.0, 1e6,
                   'Limit on the magnitude of the integral term per joint, in the output unit '
                   'of the servo (N m; rad/s^2 for computed torque; rad/s for velocity PI); 0 '
                   '= no clamp.', lengths=(1, n), group='law'),
        String('derivative_on', 'error',
               'What the derivative term acts on: error (kd (dq_d - dq)) or measurement '
               '(-kd dq: no kick on set-point steps, no velocity feed-forward through kd).',
               choices=('error', 'measurement'), group='law'),
        String('velocity_source', 'measured',
               'Joint velocity from the sim (measured) or from differenced positions '
               '(difference, low-pass filtered with velocity_cutoff_hz; seed 002 11.1).',
               choices=('measured', 'difference'), group='law'),
        Float('velocity_cutoff_hz', 0.0, 0.0, 100000.0,
              'Low-pass cut-off of the differenced velocity, Hz; 0 = no filter.', group='law'),
    )


class JointControllerNode(ControllerNode):
    """Base of the joint-space controllers (see the module docstring)."""

    #: Defaults of the explicit gains (torque units).
    #: (kd 2 N m s/rad: 10 makes the wrist's 0.0067 kg m^2 unstable at 1 kHz in real time)
    DEFAULT_GAINS = (100.0, 0.0, 2.0)
    #: Law -> its gain design kind (GAIN_KINDS); None: no gains (open loop).
    GAIN_KIND = {}
    #: Laws without an integral term.
    NO_INTEGRAL = ('pd', 'pd_gravity')

    def ignored_parameters(self, values):
        """The gains that ``values['law']`` and ``gain_mode`` do not use (name -> why)."""
        law, mode = values['law'], values['gain_mode']
        gains = ('gain_mode', 'kp', 'ki', 'kd', 'natural_frequency', 'damping_ratio')
        if law not in self.GAIN_KIND:
            return {}
        kind = self.GAIN_KIND[law]
        if kind is None:
            return {k: f'law {law} is open loop (it uses no gains)' for k in gains}
        out = {}
        if mode == 'explicit':
            why = ('gain_mode is explicit, so the law uses kp, ki and kd as given (set '
                   'gain_mode natural_frequency to derive them)')
            out.update({k: why for k in ('natural_frequency', 'damping_ratio')})
        else:
            derived = ('kp', 'ki') if kind == 'velocity' else ('kp', 'kd')
            why = (f'gain_mode is natural_frequency, so the law derives {" and ".join(derived)} '
                   f'from natural_frequency and damping_ratio (set gain_mode explicit to use '
                   f'{" and ".join(derived)})')
            out.update({k: why for k in derived})
        if kind == 'velocity':
            out['kd'] = f'law {law} has no derivative term'
        if law in self.NO_INTEGRAL:
            out['ki'] = f'law {law} has no integral term'
        return out

    @classmethod
    def law_specs(cls, n):
        """The joint servo's specs."""
        return joint_gain_specs(n, cls.DEFAULT_GAINS)

    # -- gain design ------------------------------------------------------------------------

    def _vector(self, values, name):
        return broadcast(values[name], self.n, name)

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
        w = np.full(self.n, float(values['natural_frequency']))
        zeta = float(values['damping_ratio'])
        if kind == 'acceleration':
            kp, kd = gains_from_natural_frequency(w, zeta)
            return kp, ki, kd
        if kind == 'velocity':
            ki, kp = gains_from_natural_frequency(w, zeta)
            return kp, ki, np.zeros(self.n)
        kp, kd = gains_from_natural_frequency(w, zeta, model.j_eff, model.b_eff)
        bad = np.flatnonzero(kd < 0.0)
        if bad.size:
            j = bad[0]
            raise ValueError(
                f'{self.joint_names[j]}: its damping B_eff = {model.b_eff[j]:g} N m s/rad '
                f'exceeds 2 zeta w J_eff = {kd[j] + model.b_eff[j]:g}; raise '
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

    def check_velocity_pi(self, kp, ki):
        """Refuse velocity-PI gains that make the loop sampled at ``state_rate`` unstable."""
        for j in range(self.n):
            r = sampled_velocity_pi_radius(kp[j], ki[j], self.period)
            if r >= 1.0:
                raise ValueError(
                    f'velocity PI gains on {self.joint_names[j]} (kp {kp[j]:g}, ki {ki[j]:g}) '
                    f'make the loop sampled at {1.0 / self.period:g} Hz unstable (spectral '
                    f'radius {r:.3f} >= 1); lower them')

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
