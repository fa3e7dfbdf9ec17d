"""The controller's own robot model and the design constants its gain checks use."""

import numpy as np

from robot_control_py.laws.kinematics import LAMBDA_EPS, TaskDynamics
from robot_control_py.model import Dynamics, inertia_bounds, load_robot


class ControllerModel:
    """The controller's own robot model: the robot, its dynamics and the design constants.

    Parameters
    ----------
    robot_name : str
        One of ``robot_control_py.model.robot_names()``.
    mass_scale : float
        Scale of every link mass and inertia (the model error the controller is built with).

    Attributes
    ----------
    robot : robot_control_py.model.Robot
    dyn : robot_control_py.model.Dynamics
        The model-based laws use this object (``mass``, ``nle``, ``gravity``, ``friction``).
    n : int
    j_eff : ndarray, shape (n,)
        Effective joint inertia for independent joint design, kg m^2: the diagonal of
        ``M(home)`` plus the rotor inertia (Pinocchio armature) where the URDF has one
        (seed 001, ``J_eff = J_m + d_kk / r^2`` with ``r = 1``).
    b_eff : ndarray, shape (n,)
        Effective joint damping, the URDF viscous friction, N m s/rad (seed 001, ``B_eff``).
    j_min : ndarray, shape (n,)
        The smallest joint inertia over the workspace, kg m^2 (the gain checks use it).
    task_mass_min : ndarray, shape (6,)
        The smallest apparent mass of each task axis ``1 / (J M^-1 J^T)_ii`` over the
        workspace, kg and kg m^2 (at most ``1 / LAMBDA_EPS``).
    """

    def __init__(self, robot_name, mass_scale=1.0):
        self.robot = load_robot(robot_name, mass_scale=mass_scale)
        self.dyn = Dynamics(self.robot)
        self.n = self.robot.n
        self.mass_scale = float(mass_scale)
        armature = np.array(self.robot.model.armature, dtype=float)
        self.j_eff = np.diag(self.dyn.mass(self.robot.home)).copy() + armature
        self.b_eff = self.robot.damping.copy()
        self._bounds = None

    @property
    def j_min(self):
        self._workspace()
        return self._bounds[0]

    @property
    def task_mass_min(self):
        self._workspace()
        return self._bounds[1]

    def _workspace(self, samples=100):
        if self._bounds is not None:
            return
        m_min = inertia_bounds(self.robot, samples)[0]
        kin = TaskDynamics(self.robot, 'pose')
        rng = np.random.default_rng(1)
        r = self.robot
        lo = np.where(np.isfinite(r.lower), r.lower, -np.pi)
        hi = np.where(np.isfinite(r.upper), r.upper, np.pi)
        apparent = np.full(6, 1.0 / LAMBDA_EPS)
        for q in [r.home] + list(rng.uniform(lo, hi, size=(samples, r.n))):
            diag = np.diag(kin.update(q, np.zeros(r.n)).lambda_inv)
            apparent = np.minimum(apparent, 1.0 / np.maximum(diag, LAMBDA_EPS))
        self._bounds = (m_min, apparent)
