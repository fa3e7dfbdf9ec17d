"""impedance_controller: Cartesian impedance (with or without inertia shaping) and joint impedance.

``ros2 run robot_control_py impedance_controller`` starts the node ``names.IMPEDANCE``. Every
law makes the robot behave like a spring-damper around its reference, so that in steady state
a push ``F_ext`` on the end effector deflects it by ``x - x_d = K^-1 F_ext`` (Cartesian) or
``q - q_d = K_q^-1 J^T F_ext`` (joint), gravity being compensated exactly. ``law``:

* ``cartesian`` (default, ``laws.impedance.CartesianSpringDamper``): a spring and a damper at
  the EE, ``tau = J^T (K e + D e') + h + b dq + N^T M a_0`` with ``e = x_d - x``
  (``[p_d - p; log(R_d R^T)]``), the robot's own task inertia and no force sensor;
  ``D = 2 zeta sqrt(K_i Lambda_ii(q))`` from ``damping_ratio`` unless ``damping`` is given;
  ``feedforward`` adds ``J^T Lambda (xdd_d - Jdot dq)`` for moving references;
* ``cartesian_inertia`` (``CartesianImpedance``; seed 003, impedance control with a force
  sensor at the EE): the target ``M_d e'' + D e' + K e = F_tip`` with the measured wrench,
  ``a = xdd_d + M_d^-1 (D e' + K e - F_tip)``,
  ``tau = J^T (Lambda (a - Jdot dq) + F_tip) + h + b dq + N^T M a_0``;
  ``D = 2 zeta sqrt(K M_d)``; ``inertia`` ``M_d`` (0 = the apparent mass
  ``1 / (J M^-1 J^T)_ii`` at the activation). It needs ``/ft_sensor/wrench``: while that is
  missing or stale the node holds the pose with the spring-damper law instead (warned);
* ``joint`` (``JointImpedance``): ``tau = K_q (q_d - q) + D_q (dq_d - dq) + h + b dq``
  (+ ``M ddq_d`` with ``feedforward``), reference ``/joint_reference``;
  ``D_q = 2 zeta sqrt(K_q,i M_ii(q))`` unless ``joint_damping`` is given.

The Cartesian laws follow ``/task_reference`` and take ``/joint_reference`` as the null-space
posture. Push the EE with ``/sim/apply_wrench`` to see the compliance
(docs/task_controllers.md).
"""

import numpy as np

from robot_control_py import names
from robot_control_py.design import DELAY_MARGIN_SHARE, pd_delay_margin
from robot_control_py.laws.impedance import (CartesianImpedance, CartesianSpringDamper,
                                             JointImpedance)
from robot_control_py.nodes.task_controller_base import contact_specs, TaskControllerNode
from robot_control_py.params import Bool, Float, FloatArray
from robot_control_py.ros_env import run


class ImpedanceController(TaskControllerNode):
    """Cartesian and joint impedance control (spring-damper behaviour under contact).

    Parameters
    ----------
    node_name : str
        Default ``names.IMPEDANCE``.
    **kwargs
        Passed to ``rclpy.node.Node``.
    """

    LAWS = ('cartesian', 'cartesian_inertia', 'joint')
    LAW_DESCRIPTION = (
        'cartesian: J^T (K e + D de) + h + b dq (spring-damper at the EE, no inertia shaping); '
        "cartesian_inertia: target M_d e'' + D e' + K e = F_tip with the measured wrench "
        '(seed 003); joint: K_q (q_d - q) + D_q (dq_d - dq) + h + b dq on /joint_reference.')
    USES_WRENCH = True

    def __init__(self, node_name=names.IMPEDANCE, **kwargs):
        super().__init__(node_name, **kwargs)

    @classmethod
    def law_specs(cls, n):
        """Task, posture, stiffness, damping, inertia and the joint-law gains."""
        return super().law_specs(n) + (
            FloatArray('stiffness', [800.0, 800.0, 800.0, 40.0, 40.0, 40.0], 0.0, 1e6,
                       'Cartesian stiffness K per axis, N/m and N m/rad: 1, 3 (position task) '
                       'or 6 values [x y z rx ry rz]; a push F deflects the EE by K^-1 F.',
                       lengths=(1, 3, 6), group='law'),
            FloatArray('damping', [0.0], 0.0, 1e6,
                       'Cartesian damping D per axis, N s/m and N m s/rad; all zero (default) '
                       '= derive it from damping_ratio (cartesian: 2 zeta sqrt(K '
                       'Lambda_ii(q)); cartesian_inertia: 2 zeta sqrt(K M_d)).',
                       lengths=(1, 3, 6), group='law'),
            Float('damping_ratio', 1.0, 0.0, 20.0,
                  'Damping ratio zeta of the derived damping (every law; 1 = critical).',
                  group='law'),
            FloatArray('inertia', [0.0], 0.0, 1e4,
                       'cartesian_inertia: target inertia M_d per axis, kg and kg m^2; all zero '
                       '(default) = the apparent mass 1 / (J M^-1 J^T)_ii at the activation.',
                       lengths=(1, 3, 6), group='law'),
            FloatArray('joint_stiffness', [100.0], 0.0, 1e6,
                       'joint: stiffness K_q per joint, N m/rad (1 value or one per joint).',
                       lengths=(1, n), group='law'),
            FloatArray('joint_damping', [0.0], 0.0, 1e5,
                       'joint: damping D_q per joint, N m s/rad; all zero (default) = '
                       '2 zeta sqrt(K_q M_ii(q)).', lengths=(1, n), group='law'),
            Bool('feedforward', False,
                 'Add the reference acceleration feedforward (cartesian: J^T Lambda (xdd_d - '
                 'Jdot dq); joint: M ddq_d) for tracking moving references; false = a pure '
                 'spring-damper around the reference (cartesian_inertia always uses xdd_d).',
                 group='law'),
        ) + contact_specs()

    def ignored_parameters(self, values):
        """The gains that ``values['law']`` does not use (name -> why)."""
        law = values['law']
        joint = ('joint_stiffness', 'joint_damping')
        if law == 'joint':
            why = 'law joint uses joint_stiffness and joint_damping'
            return {k: why for k in ('stiffness', 'damping', 'inertia')}
        out = {k: f'law {law} uses stiffness and damping (joint_* are for law joint)'
               for k in joint}
        if law == 'cartesian':
            out['inertia'] = 'inertia is the target inertia of law cartesian_inertia only'
        return out

    def delay_tolerance(self, values, model):
        """A share of the delay margin of the fastest axis of the law in use (issue 15).

        Each axis is a mass-spring-damper: Cartesian axes with their smallest apparent mass
        (or the target inertia), joints with their smallest inertia, as in
        ``_check_impedance``. Under a loaded machine the sim applies commands late; past
        this age it holds the arm instead of running a spring that the delay destabilises.
        """
        zeta = float(values['damping_ratio'])
        if values['law'] == 'joint':
            K = self.joint_vector(values, 'joint_stiffness')
            mass = model.j_min
            D = self.joint_vector(values, 'joint_damping')
        else:
            m = self.task_dim(values)
            K = self.axis_vector(values, 'stiffness', m)
            inertia = self.axis_vector(values, 'inertia', m)
            mass = (inertia if values['law'] == 'cartesian_inertia' and inertia.any()
                    else model.task_mass_min[:m])
            D = self.axis_vector(values, 'damping', m)
        if not D.any():
            D = 2.0 * zeta * np.sqrt(K * mass)
        live = (K > 0.0) | (D > 0.0)
        if not live.any():
            return 0.0
        margin = pd_delay_margin(K[live] / mass[live], D[live] / mass[live])
        return DELAY_MARGIN_SHARE * float(np.min(margin))

    def _cartesian_options(self, values):
        m = self.task_dim(values)
        damping = self.axis_vector(values, 'damping', m)
        return dict(stiffness=self.axis_vector(values, 'stiffness', m),
                    damping=damping if damping.any() else None,
                    damping_ratio=float(values['damping_ratio']), task=values['task'],
                    **self.posture_options(values))

    def _check_impedance(self, values, cartesian, inertia, joint_k, joint_d):
        """Refuse stiffness and damping that make the sampled loop unstable.

        A spring ``K`` and damper ``D`` on a mass ``m`` are the unit-mass gains ``K / m``,
        ``D / m``: Cartesian axes with their smallest apparent mass (or the target inertia
        ``M_d``), joints with their smallest inertia; derived damping is ``2 zeta sqrt(K m)``.
        """
        zeta = float(values['damping_ratio'])
        m = len(cartesian['stiffness'])
        mass = inertia if inertia.any() else self.model.task_mass_min[:m]
        K = cartesian['stiffness']
        D = cartesian['damping'] if cartesian['damping'] is not None else \
            2.0 * zeta * np.sqrt(K * mass)
        self.check_sampled(K, D, inertia=mass, labels=list(names.TASK_AXES[:m]),
                           what='stiffness and damping')
        j = self.model.j_min
        Dq = joint_d if joint_d.any() else 2.0 * zeta * np.sqrt(joint_k * j)
        self.check_sampled(joint_k, Dq, inertia=j, what='joint_stiffness and joint_damping')

    def make_law(self, values, model):
        """Build the law named by ``values['law']`` (see the module docstring).

        Every array is checked whichever law is chosen, so that a later change of ``law``
        cannot fail on a value accepted earlier.
        """
        cartesian = self._cartesian_options(values)
        inertia = self.axis_vector(values, 'inertia')
        if inertia.any() and not inertia.all():
            raise ValueError('inertia must be all zero (the apparent mass) or positive on '
                             f'every axis, got {inertia.tolist()}')
        joint_stiffness = self.joint_vector(values, 'joint_stiffness')
        joint_damping = self.joint_vector(values, 'joint_damping')
        self._check_impedance(values, cartesian, inertia, joint_stiffness, joint_damping)
        law = values['law']
        if law == 'cartesian':
            return self.with_contact(CartesianSpringDamper(
                model.robot, feedforward=bool(values['feedforward']), **cartesian), values)
        if law == 'cartesian_inertia':
            return self.with_contact(CartesianImpedance(
                model.robot, inertia=inertia if inertia.any() else None, **cartesian), values)
        if law == 'joint':
            return JointImpedance(model.robot, joint_stiffness,
                                  joint_damping if joint_damping.any() else None,
                                  damping_ratio=float(values['damping_ratio']),
                                  feedforward=bool(values['feedforward']))
        raise ValueError(f'unknown law {law!r}')

    def make_fallback_law(self, values, model):
        """The spring-damper law with the same stiffness: holds a pose without the wrench."""
        return CartesianSpringDamper(model.robot, **self._cartesian_options(values))


def main(args=None):
    """Entry point of ``ros2 run robot_control_py impedance_controller``."""
    return run(ImpedanceController, args, name=names.IMPEDANCE)


if __name__ == '__main__':
    raise SystemExit(main())
