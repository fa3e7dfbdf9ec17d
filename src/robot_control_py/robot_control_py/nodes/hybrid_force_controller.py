"""hybrid_force_controller: hybrid motion-force control, and pure force control as its case.

``ros2 run robot_control_py hybrid_force_controller`` starts the node ``names.HYBRID_FORCE``.
Wrenches are the wrench the end effector applies to the environment (Modern Robotics'
``F_tip``, the sign of ``/ft_sensor/wrench``): pressing down on a table is ``f_z < 0``. The
desired wrench ``F_d`` is ``/task_reference`` ``wrench``; the measured one is
``/ft_sensor/wrench`` rotated to world axes about the EE point. ``law``:

* ``hybrid`` (default, ``laws.force.HybridMotionForce``; seed 002, MR 11.6 eq. 11.61):
  ``tau = J^T (P Lambda a + (I - P) F_f - Lambda Jdot dq) + h + b dq + N^T M a_0`` with the
  natural constraints ``A V = 0``, ``P = I - A^T (A Lambda^-1 A^T)^-1 A Lambda^-1``, the motion
  servo ``a = xdd_d + Kd V_e + Kp X_e`` and the force servo
  ``F_f = S (F_d + K_fp F_e + K_fi int F_e dt - K_damp V)``, ``F_e = F_d - F_tip``.
  The constraints come from the reference's ``motion_axes`` (false = force-controlled axis,
  the artificial constraints; all true = pure motion control, the desired wrench is then
  ignored), or, when ``surface_normal`` is set, from that fixed surface normal (a
  frictionless point contact: the EE pushes along the normal and moves tangent to it);
* ``force`` (``laws.force.ForceControl``; MR 11.5 eq. 11.54 with damping): pure force
  control, ``tau = g(q) + b dq + J^T (F_d + K_fp F_e + K_fi int F_e dt - K_damp V)``
  (+ the null-space posture on a redundant arm). With nothing to push against, the arm
  accelerates until ``K_damp V`` balances the force error: use it in contact.

Every law here needs the measured wrench: with none, or one older than ``wrench_timeout``,
the node warns and holds the measured EE pose with motion control (the hybrid law with every
axis motion-controlled) until a fresh wrench arrives, then restarts the law. Keep
``k_fp < 1`` against stiff contacts (MR 11.5: one cycle of the loop is
``F[k+1] ~ (1 + k_fp) F_d - k_fp F[k]``) and let ``k_fi`` remove the steady error; ``i_max``
clamps the force integral (anti-windup). Parameters: docs/task_controllers.md.
"""

import math

import numpy as np

from robot_control_py import names
from robot_control_py.design import force_loop_radius, sampled_velocity_pi_radius
from robot_control_py.laws.force import (constraint_from_normal, ForceControl, HybridMotionForce,
                                         I_MAX, K_DAMP, K_FI, K_FP)
from robot_control_py.nodes.task_controller_base import (contact_specs, motion_gain_specs,
                                                         TaskControllerNode)
from robot_control_py.params import Float, FloatArray
from robot_control_py.ros_env import run


class HybridForceController(TaskControllerNode):
    """Hybrid motion-force (MR 11.61) and PI force control (MR 11.5) of the end effector.

    Parameters
    ----------
    node_name : str
        Default ``names.HYBRID_FORCE``.
    **kwargs
        Passed to ``rclpy.node.Node``.
    """

    LAWS = ('hybrid', 'force')
    LAW_DESCRIPTION = (
        'hybrid: motion along the motion axes and force along the force axes (MR 11.6, eq. '
        '11.61), constraints from motion_axes or surface_normal; force: pure PI force control '
        'g(q) + J^T (F_d + k_fp F_e + k_fi int F_e - k_damp V) (MR 11.5).')
    USES_WRENCH = True

    def __init__(self, node_name=names.HYBRID_FORCE, **kwargs):
        super().__init__(node_name, **kwargs)

    @classmethod
    def law_specs(cls, n):
        """Task, posture, motion gains, force gains and the constraint."""
        return super().law_specs(n) + motion_gain_specs() + (
            FloatArray('k_fp', [K_FP], 0.0, 100.0,
                       'Proportional force gain per axis (dimensionless); < 1 against stiff '
                       'contacts.', lengths=(1, 3, 6), group='law'),
            FloatArray('k_fi', [K_FI], 0.0, 1e5,
                       'Integral force gain per axis, 1/s (removes the steady force error).',
                       lengths=(1, 3, 6), group='law'),
            FloatArray('k_damp', K_DAMP, 0.0, 1e5,
                       'Velocity damping of the force servo per axis, N s/m and N m s/rad '
                       '(MR 11.5).', lengths=(1, 3, 6), group='law'),
            FloatArray('i_max', [I_MAX], 0.0, 1e6,
                       'Clamp of the force-error integral per axis, N s and N m s '
                       '(anti-windup); 0 = no clamp.', lengths=(1, 3, 6), group='law'),
            FloatArray('surface_normal', [0.0, 0.0, 0.0], -1e3, 1e3,
                       'hybrid: unit normal (world frame, any length) of a fixed contact '
                       'surface, the natural constraint n . v = 0 (e.g. [0.0, 0.0, 1.0] for a '
                       'table); [0, 0, 0] = take the constraints from the reference '
                       'motion_axes instead.', lengths=(3,), group='law'),
            Float('friction_compensation', 1.0, 0.0, 2.0,
                  'hybrid: feed the measured friction forward along the commanded motion, '
                  'capped at this times the normal force (0 = MR 11.61 as it is).', group='law'),
            Float('friction_time_constant', 0.01, 0.0, 1.0,
                  'hybrid: low-pass time constant of the friction feed-forward, s.',
                  group='law'),
        ) + contact_specs()

    def _force_options(self, values, m):
        i_max = self.axis_vector(values, 'i_max', m)
        opts = dict(k_fp=self.axis_vector(values, 'k_fp', m),
                    k_fi=self.axis_vector(values, 'k_fi', m),
                    k_damp=self.axis_vector(values, 'k_damp', m),
                    i_max=np.where(i_max > 0, i_max, math.inf))
        self._check_force_loop(opts['k_fp'], opts['k_fi'], opts['k_damp'])
        return opts

    def _check_force_loop(self, k_fp, k_fi, k_damp):
        """Refuse force gains that make the sampled force loop unstable (MR 11.5).

        Against a stiff contact ``e[k+1] = -k_fp e[k] - k_fi I[k]`` (``design.force_loop_radius``:
        ``k_fp < 1`` without integral action); the velocity damping ``k_damp V`` acts on the
        smallest apparent mass of its axis.
        """
        mass = self.model.task_mass_min
        for i, axis in enumerate(names.TASK_AXES[:len(k_fp)]):
            r = force_loop_radius(k_fp[i], k_fi[i], self.period)
            if r >= 1.0:
                raise ValueError(f'k_fp {k_fp[i]:g} and k_fi {k_fi[i]:g} on {axis} make the '
                                 f'force loop unstable against a stiff contact (spectral '
                                 f'radius {r:.3f} >= 1; MR 11.5: keep k_fp < 1)')
            r = sampled_velocity_pi_radius(k_damp[i] / mass[i], 0.0, self.period)
            if r >= 1.0:
                raise ValueError(f'k_damp {k_damp[i]:g} on {axis} makes the velocity damping '
                                 f'unstable at {1.0 / self.period:g} Hz for an apparent mass '
                                 f'of {mass[i]:.3g} (spectral radius {r:.3f} >= 1)')

    def make_law(self, values, model):
        """Build the law named by ``values['law']`` (see the module docstring).

        The motion gains and the surface normal are checked for both laws, so that a later
        change of ``law`` cannot fail on a value accepted earlier.
        """
        m = self.task_dim(values)
        opts = dict(task=values['task'], **self._force_options(values, m),
                    **self.posture_options(values))
        kp, kd = self.motion_gains(values, m)
        normal = np.asarray(values['surface_normal'], dtype=float)
        constraint = None
        if np.linalg.norm(normal) > 0.0:
            constraint = constraint_from_normal(normal, values['task'])
        law = values['law']
        if law == 'force':
            return self.with_contact(ForceControl(model.robot, **opts), values,
                                     normal if constraint is not None else None)
        if law == 'hybrid':
            return self.with_contact(HybridMotionForce(
                model.robot, kp, kd, constraint=constraint,
                friction_compensation=float(values['friction_compensation']),
                friction_time_constant=float(values['friction_time_constant']), **opts), values)
        raise ValueError(f'unknown law {law!r}')

    def make_fallback_law(self, values, model):
        """Pure motion control (the hybrid law without constraints) to hold a pose."""
        m = self.task_dim(values)
        kp, kd = self.motion_gains(values, m)
        return HybridMotionForce(model.robot, kp, kd, task=values['task'],
                                 **self.posture_options(values))


def main(args=None):
    """Entry point of ``ros2 run robot_control_py hybrid_force_controller``."""
    return run(HybridForceController, args, name=names.HYBRID_FORCE)


if __name__ == '__main__':
    raise SystemExit(main())
