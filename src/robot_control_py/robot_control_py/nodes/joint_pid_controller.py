"""joint_pid_controller: independent joint control (PID, PD, PD + gravity, feedforward, PI).

``ros2 run robot_control_py joint_pid_controller`` starts the node ``names.JOINT_PID``. Its
parameter ``law`` picks one of the pure laws of ``robot_control_py.laws``:

* ``pid``: ``tau = Kp e + Ki int(e) dt + Kd edot`` (``JointPID``; seed 002, Modern Robotics
  11.4.1, PID control), saturated at the effort limits with anti-windup;
* ``pd_gravity`` (default): ``tau = Kp e + Kd edot + g(q)`` (``PDGravity``; seed 001, PD
  control with gravity compensation: ``e_ss = 0``);
* ``pd``: ``tau = Kp e + Kd edot``, which settles at ``e_ss = Kp^-1 g(q)`` (seed 003);
* ``feedforward``: open-loop inverse dynamics ``tau = M(q_d) ddq_d + h(q_d, dq_d)``
  (``Feedforward``; seed 002 11.4.1.2);
* ``velocity_pi``: joint velocity commands ``qd = [qd_d] + Kp e + Ki int(e) dt``
  (``VelocityPI``; seed 002 11.3, command_mode velocity), clamped at the velocity limits.

``e = q_d - q`` (rad), joint vectors in the model joint order. Gains and the common
parameters are described in ``controller_base`` and ``docs/controllers.md``.
"""

import numpy as np

from robot_control_py import names
from robot_control_py.laws.joint_space import Feedforward, JointPID, PDGravity
from robot_control_py.laws.velocity import VelocityLaw
from robot_control_py.nodes.joint_controller import JointControllerNode
from robot_control_py.params import Bool
from robot_control_py.ros_env import run


class JointPidController(JointControllerNode):
    """Per-joint PID family on the physical joint (independent joint control, seed 001).

    Gains in ``natural_frequency`` mode: ``kp = w^2 J_eff``, ``kd = 2 zeta w J_eff - B_eff``
    with ``J_eff`` = diagonal of ``M(home)`` of the controller's model and ``B_eff`` the
    URDF damping; ``ki`` from the parameter, checked against ``(B_eff + kd) kp / J_eff``
    (seed 002). For ``velocity_pi``: ``ki = w^2``, ``kp = 2 zeta w``.

    Parameters
    ----------
    node_name : str
    **kwargs
        Passed to ``rclpy.node.Node``.
    """

    LAWS = ('pd_gravity', 'pid', 'pd', 'feedforward', 'velocity_pi')
    VELOCITY_LAWS = ('velocity_pi',)
    LAW_DESCRIPTION = (
        'pd_gravity: Kp e + Kd edot + g(q); pid: Kp e + Ki int(e) + Kd edot (effort-limited, '
        'anti-windup); pd: Kp e + Kd edot (e_ss = Kp^-1 g); feedforward: M(q_d) ddq_d + '
        'h(q_d, dq_d), open loop; velocity_pi: joint velocities qd_d + Kp e + Ki int(e) '
        '(command_mode velocity).')
    #: (kd 2 N m s/rad: 10 makes the wrist's 0.0067 kg m^2 unstable at 1 kHz in real time)
    DEFAULT_GAINS = (100.0, 0.0, 2.0)
    GAIN_KIND = {'pd_gravity': 'torque', 'pid': 'torque', 'pd': 'torque', 'feedforward': None,
                 'velocity_pi': 'velocity'}

    def __init__(self, node_name=names.JOINT_PID, **kwargs):
        super().__init__(node_name, **kwargs)

    @classmethod
    def law_specs(cls, n):
        """Gains and servo options, plus the velocity law's feed-forward switch."""
        return super().law_specs(n) + (Bool(
            'velocity_feedforward', True,
            'velocity_pi: add the reference velocity qd_d to the command (seed 002 11.3, '
            'the preferred PI + feed-forward law).', group='law'),)

    def make_law(self, values, model):
        """Build the law named by ``values['law']`` (see the module docstring)."""
        law = values['law']
        robot = model.robot
        if law == 'feedforward':
            return Feedforward(model.dyn)
        if law == 'velocity_pi':
            kp, ki, _ = self.gains(values, model, 'velocity')
            self.check_velocity_pi(kp, ki)
            opts = self.servo_options(values, integral=True)
            vmax = robot.velocity_limit
            return VelocityLaw(kp, ki, feedforward=bool(values['velocity_feedforward']),
                               v_max=None if not np.isfinite(vmax).any() else vmax,
                               n=self.n, i_min=opts.get('i_min'), i_max=opts.get('i_max'),
                               antiwindup=opts['antiwindup'])
        kp, ki, kd = self.gains(values, model, 'torque')
        limit = robot.effort_limit
        if law == 'pid':
            self.check_ki(values, kp, ki, kd, model.j_eff, model.b_eff)
        self.check_sampled(kp, kd, ki if law == 'pid' else 0.0, model.j_min)
        if law == 'pid':
            return JointPID(kp, ki, kd, **self.servo_options(values, u_limit=limit))
        if law in ('pd', 'pd_gravity'):
            return PDGravity(model.dyn, kp, kd, gravity_compensation=law == 'pd_gravity',
                             **self.servo_options(values, u_limit=limit, integral=False))
        raise ValueError(f'unknown law {law!r}')


def main(args=None):
    """Entry point of ``ros2 run robot_control_py joint_pid_controller``."""
    return run(JointPidController, args, name=names.JOINT_PID)


if __name__ == '__main__':
    raise SystemExit(main())
