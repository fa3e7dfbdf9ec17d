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
from robot_control_py.laws.force import constraint_from_normal, ForceControl, HybridMotionForce
from robot_control_py.nodes.controller_base import run
from robot_control_py.nodes.task_controller_base import TaskControllerNode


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
    WRENCH_LAW_TYPES = (HybridMotionForce, ForceControl)

    def __init__(self, node_name=names.HYBRID_FORCE, **kwargs):
        super().__init__(node_name, **kwargs)

    def declare_law_parameters(self):
        """Task, posture, motion gains, force gains and the constraint."""
        super().declare_law_parameters()
        self.declare_motion_gains()
        p = self.params
        p.declare_float_array(
            'k_fp', [0.3], 0.0, 100.0,
            'Proportional force gain per axis (dimensionless); < 1 against stiff contacts.',
            lengths=(1, 3, 6), group='law')
        p.declare_float_array(
            'k_fi', [10.0], 0.0, 1e5,
            'Integral force gain per axis, 1/s (removes the steady force error).',
            lengths=(1, 3, 6), group='law')
        p.declare_float_array(
            'k_damp', [20.0, 20.0, 20.0, 1.0, 1.0, 1.0], 0.0, 1e5,
            'Velocity damping of the force servo per axis, N s/m and N m s/rad (MR 11.5).',
            lengths=(1, 3, 6), group='law')
        p.declare_float_array(
            'i_max', [5.0], 0.0, 1e6,
            'Clamp of the force-error integral per axis, N s and N m s (anti-windup); '
            '0 = no clamp.', lengths=(1, 3, 6), group='law')
        p.declare_float_array(
            'surface_normal', [0.0, 0.0, 0.0], -1e3, 1e3,
            'hybrid: unit normal (world frame, any length) of a fixed contact surface, the '
            'natural constraint n . v = 0 (e.g. [0.0, 0.0, 1.0] for a table); [0, 0, 0] = '
            'take the constraints from the reference motion_axes instead.', lengths=(3,),
            group='law')

    def _force_options(self, values, m):
        i_max = self.axis_vector(values, 'i_max', m)
        return dict(k_fp=self.axis_vector(values, 'k_fp', m),
                    k_fi=self.axis_vector(values, 'k_fi', m),
                    k_damp=self.axis_vector(values, 'k_damp', m),
                    i_max=np.where(i_max > 0, i_max, math.inf))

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
            return ForceControl(model.robot, **opts)
        if law == 'hybrid':
            return HybridMotionForce(model.robot, kp, kd, constraint=constraint, **opts)
        raise ValueError(f'unknown law {law!r}')

    def make_fallback_law(self, values, model):
        """Pure motion control (the hybrid law without constraints) to hold a pose."""
        m = self.task_dim(values)
        kp, kd = self.motion_gains(values, m)
        return HybridMotionForce(model.robot, kp, kd, task=values['task'],
                                 **self.posture_options(values))


def main(args=None):
    """Entry point of ``ros2 run robot_control_py hybrid_force_controller``."""
    return run(HybridForceController, args)


if __name__ == '__main__':
    raise SystemExit(main())
