"""computed_torque_controller: model-based joint control (computed torque, feedforward, PD + g).

``ros2 run robot_control_py computed_torque_controller`` starts the node
``names.COMPUTED_TORQUE``. Its parameter ``law`` picks one of the pure laws:

* ``computed_torque`` (default): ``tau = M(q) (ddq_d + Kp e + Ki int(e) dt + Kd edot)
  + h(q, dq)`` (``ComputedTorque``; seed 000, seed 002 11.4.1.3/11.4.2): with an exact model
  the error obeys ``edd + Kd ed + Kp e (+ Ki int e) = 0`` on every joint, so
  ``natural_frequency`` ``w`` and ``damping_ratio`` ``zeta`` give ``kp = w^2``,
  ``kd = 2 zeta w`` and, for ``zeta = 1``, ``e(t) = e0 (1 + w t) exp(-w t)``;
* ``feedforward``: ``tau = M(q_d) ddq_d + h(q_d, dq_d)``, open loop (seed 002 11.4.1.2);
* ``pd_gravity``: ``tau = Kp e + Kd edot + g(q)`` with physical gains
  ``kp = w^2 J_eff``, ``kd = 2 zeta w J_eff - B_eff`` (seed 001).

``model_mass_scale`` builds the controller's model with scaled masses and inertias, so users
can watch computed torque lose its exact linearisation (the sim is unchanged).
"""

from robot_control_py import names
from robot_control_py.laws.joint_space import ComputedTorque, Feedforward, PDGravity
from robot_control_py.nodes.joint_controller import JointControllerNode
from robot_control_py.ros_env import run


class ComputedTorqueController(JointControllerNode):
    """Computed torque with a PID servo in unit-mass (acceleration) units.

    ``ki`` (1/s^3) is checked against the Routh-Hurwitz bound of the unit-mass error
    dynamics, ``ki < kd kp`` per joint (seed 000: ``max eig(Ki) < min eig(Kd) min eig(Kp)``;
    seed 002 with ``m = 1``, ``b = 0``). ``i_clamp`` limits the integral term in rad/s^2.

    Parameters
    ----------
    node_name : str
    **kwargs
        Passed to ``rclpy.node.Node``.
    """

    LAWS = ('computed_torque', 'feedforward', 'pd_gravity')
    LAW_DESCRIPTION = (
        'computed_torque: M(q) (ddq_d + Kp e + Ki int(e) + Kd edot) + h(q, dq) (gains in '
        '1/s^2, 1/s^3, 1/s); feedforward: M(q_d) ddq_d + h(q_d, dq_d), open loop; '
        'pd_gravity: Kp e + Kd edot + g(q) (gains in N m/rad, N m s/rad).')
    DEFAULT_GAINS = (400.0, 0.0, 40.0)
    GAIN_KIND = {'computed_torque': 'acceleration', 'feedforward': None,
                 'pd_gravity': 'torque'}

    def __init__(self, node_name=names.COMPUTED_TORQUE, **kwargs):
        super().__init__(node_name, **kwargs)

    def make_law(self, values, model):
        """Build the law named by ``values['law']`` (see the module docstring)."""
        law = values['law']
        if law == 'feedforward':
            return Feedforward(model.dyn)
        if law == 'computed_torque':
            kp, ki, kd = self.gains(values, model, 'acceleration')
            self.check_ki(values, kp, ki, kd, 1.0, 0.0)
            self.check_sampled(kp, kd, ki)
            return ComputedTorque(model.dyn, kp, kd, ki=ki, **self.servo_options(values))
        if law == 'pd_gravity':
            kp, _, kd = self.gains(values, model, 'torque')
            self.check_sampled(kp, kd, 0.0, model.j_min)
            return PDGravity(model.dyn, kp, kd, gravity_compensation=True,
                             **self.servo_options(values, u_limit=model.robot.effort_limit,
                                                  integral=False))
        raise ValueError(f'unknown law {law!r}')


def main(args=None):
    """Entry point of ``ros2 run robot_control_py computed_torque_controller``."""
    return run(ComputedTorqueController, args, name=names.COMPUTED_TORQUE)


if __name__ == '__main__':
    raise SystemExit(main())
