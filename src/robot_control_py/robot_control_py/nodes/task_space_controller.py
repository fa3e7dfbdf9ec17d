"""task_space_controller: end-effector motion control (operational space, task-space ID).

``ros2 run robot_control_py task_space_controller`` starts the node ``names.TASK_SPACE``.
It servos the end effector to ``/task_reference`` (robot_interfaces_msgs/TaskReference:
pose, twist and acceleration in the world frame at the EE point) with the task-space
PD(+I) servo of seed 000,

    a_x = xdd_d + Kd (xd_d - xd) + Kp e (+ Ki int e dt),   e = [p_d - p; log(R_d R^T)],

and realises ``a_x`` with the law picked by ``law``:

* ``operational_space`` (default, ``laws.task_space.OperationalSpace``; seed 003, Khatib):
  ``tau = J^T Lambda (a_x - Jdot dq) + h + b dq + N^T M a_0``,
  ``Lambda = (J M^-1 J^T)^-1``, ``N^T = I - J^T Jbar^T``;
* ``inverse_dynamics`` (``TaskSpaceInverseDynamics``; seed 000, task-space trajectory
  tracking): ``ddq = J^+ (a_x - Jdot dq) + (I - J^+ J) a_0``, ``tau = M ddq + h + b dq``.

With an exact model either gives ``e'' + Kd e' + Kp e = 0`` per task axis (``kp = w^2``,
``kd = 2 zeta w`` from ``natural_frequency`` and ``damping_ratio``). ``task`` is ``pose``
(6 axes) or ``position`` (3 axes; the orientation is left to the null space). The null-space
posture ``a_0 = ddq_p + kd_n (dq_p - dq) + kp_n (q_p - q)`` follows ``/joint_reference`` when
one is streamed (the trajectory generator does, together with the FK task reference, for
joint goals), else the configuration at the activation. Near singularities ``Lambda`` is
damped with ``lambda_eps`` and ``J^+`` with ``pinv_eps`` (``laws.kinematics``), so the torques
stay bounded. Parameters: docs/task_controllers.md.
"""

import math

import numpy as np

from robot_control_py import names
from robot_control_py.laws.kinematics import PINV_EPS
from robot_control_py.laws.task_space import (OperationalSpace, PROJECTIONS,
                                              TaskSpaceInverseDynamics)
from robot_control_py.nodes.task_controller_base import motion_gain_specs, TaskControllerNode
from robot_control_py.params import Float, FloatArray, String
from robot_control_py.ros_env import run


class TaskSpaceController(TaskControllerNode):
    """Operational-space / task-space inverse dynamics control of the end effector.

    Parameters
    ----------
    node_name : str
        Default ``names.TASK_SPACE``.
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    LAWS = ('operational_space', 'inverse_dynamics')
    LAW_DESCRIPTION = (
        'operational_space: tau = J^T Lambda (a_x - Jdot dq) + h + b dq + N^T M a_0 (seed 003); '
        'inverse_dynamics: ddq = J^+ (a_x - Jdot dq) + (I - J^+ J) a_0, tau = M ddq + h + b dq '
        '(seed 000). a_x = xdd_d + Kd (xd_d - xd) + Kp e + Ki int e.')

    def __init__(self, node_name=names.TASK_SPACE, **kwargs):
        super().__init__(node_name, **kwargs)

    @classmethod
    def law_specs(cls, n):
        """Task, posture and damping parameters, motion gains, ki, i_max, pinv_eps."""
        return super().law_specs(n) + motion_gain_specs() + (
            FloatArray('ki', [0.0], 0.0, 1e8,
                       'Integral gain of the task servo per axis, 1/s^3 (both gain modes; 0 = '
                       'none). The error dynamics are then third order: ki at or above kd kp '
                       '(Routh-Hurwitz, seed 002) is refused.', lengths=(1, 3, 6),
                       group='law'),
            FloatArray('i_max', [0.0], 0.0, 1e6,
                       'Clamp of the integrated task error per axis, m s and rad s '
                       '(anti-windup); 0 = no clamp.', lengths=(1, 3, 6), group='law'),
            Float('pinv_eps', PINV_EPS, 1e-8, 1.0,
                  'inverse_dynamics: singularity damping of J^+ = J^T (J J^T)^-1; eigenvalues '
                  'of J J^T below pinv_eps (m^2) are filtered, so |J^+| <= 1/sqrt(pinv_eps).',
                  group='law'),
            String('projection', 'dynamic',
                   'operational_space: null-space projection of the posture torque, dynamic '
                   '(I - J^T Jbar^T, dynamically consistent: the EE feels nothing) or '
                   'kinematic (I - J^T J^+T, leaks into the task; for comparison).',
                   choices=PROJECTIONS, group='law'),
        )

    def make_law(self, values, model):
        """Build the law named by ``values['law']`` (see the module docstring)."""
        m = self.task_dim(values)
        kp, kd = self.motion_gains(values, m)
        ki = self.axis_vector(values, 'ki', m)
        i_max = self.axis_vector(values, 'i_max', m)
        if (ki > 0).any() and (ki >= kd * kp)[ki > 0].any():
            i = int(np.flatnonzero((ki > 0) & (ki >= kd * kp))[0])
            raise ValueError(f'ki[{i}] = {ki[i]:g} is not below kd kp = {kd[i] * kp[i]:g}, the '
                             f'Routh-Hurwitz bound of the unit-mass error dynamics (seed 002)')
        self.check_sampled(kp, kd, ki, labels=list(names.TASK_AXES[:m]), what='the task gains')
        opts = dict(ki=ki, i_max=np.where(i_max > 0, i_max, math.inf), task=values['task'],
                    **self.posture_options(values))
        law = values['law']
        if law == 'operational_space':
            return OperationalSpace(model.robot, kp, kd, projection=values['projection'],
                                    **opts)
        if law == 'inverse_dynamics':
            return TaskSpaceInverseDynamics(model.robot, kp, kd,
                                            pinv_eps=float(values['pinv_eps']), **opts)
        raise ValueError(f'unknown law {law!r}')


def main(args=None):
    """Entry point of ``ros2 run robot_control_py task_space_controller``."""
    return run(TaskSpaceController, args, name=names.TASK_SPACE)


if __name__ == '__main__':
    raise SystemExit(main())
