"""Shared interface of the pure control laws (numpy in, numpy out, no rclpy).

Conventions used by every law:

* Joint vectors have shape ``(n,)`` in the model's joint order, SI units
  (rad, rad/s, rad/s^2, N m).
* Spatial vectors (twist, acceleration, wrench) have shape ``(6,)`` and are
  ordered ``[linear; angular]`` (Pinocchio's order, and the field order of
  geometry_msgs Twist/Wrench), expressed in the world frame at the end-effector
  point (Pinocchio's LOCAL_WORLD_ALIGNED) unless a docstring says otherwise.
  Modern Robotics writes ``[angular; linear]``; the laws convert where they cite it.
* Wrenches are the wrench the end effector applies to the environment
  (Modern Robotics' ``F_tip``), the convention of /ft_sensor/wrench.
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass
class RobotState:
    """Measured state of the robot.

    Attributes
    ----------
    t : float
        Time, s.
    q : ndarray, shape (n,)
        Joint positions, rad.
    dq : ndarray, shape (n,)
        Joint velocities, rad/s.
    tau : ndarray, shape (n,) or None
        Joint torques actually applied (after saturation), N m.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    tau: Optional[np.ndarray] = None


@dataclass
class JointReference:
    """Joint-space set-point: position, velocity, acceleration, each shape (n,)."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray

    @classmethod
    def hold(cls, q):
        """Return a reference that holds ``q`` at rest."""
        q = np.asarray(q, dtype=float)
        return cls(q.copy(), np.zeros_like(q), np.zeros_like(q))


@dataclass
class TaskReference:
    """Task-space set-point of the end effector, in the world frame.

    Attributes
    ----------
    position : ndarray, shape (3,)
        Desired end-effector position, m.
    rotation : ndarray, shape (3, 3)
        Desired end-effector orientation (rotation matrix, world from EE).
    twist : ndarray, shape (6,)
        Desired spatial velocity ``[v; w]``, m/s and rad/s.
    accel : ndarray, shape (6,)
        Desired spatial acceleration ``[a; alpha]``.
    wrench : ndarray, shape (6,)
        Desired wrench applied to the environment ``[f; m]``, N and N m.
    motion_axes : ndarray of bool, shape (6,)
        Per-axis selection ``[x y z rx ry rz]``: True = motion controlled,
        False = force controlled (hybrid control's artificial constraints).
    """

    position: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    accel: np.ndarray = field(default_factory=lambda: np.zeros(6))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    motion_axes: np.ndarray = field(default_factory=lambda: np.ones(6, dtype=bool))


@dataclass
class SensorWrench:
    """A force-torque reading as the sensor gives it: in the sensor (flange) frame.

    The laws that need the wrench move it into world axes about the EE point with their own
    kinematics of the cycle (``TaskDynamics.wrench_world``), so that a cycle runs forward
    kinematics once.

    Attributes
    ----------
    wrench : ndarray, shape (6,)
        ``[f; m]`` applied by the end effector to the environment, N and N m, sensor frame,
        moment about the sensor origin.
    """

    wrench: np.ndarray


class ControlLaw:
    """Base class of every control law.

    Subclasses keep their integrator and filter state explicitly as attributes,
    so that ``reset`` is the single place that defines a bumpless start.
    """

    #: 'effort' (N m) or 'velocity' (rad/s): what ``update`` returns.
    output = 'effort'
    #: 'joint' (``update`` takes a JointReference) or 'task' (a TaskReference).
    reference_kind = 'joint'
    #: Whether ``update`` needs the measured wrench (force control, impedance with a sensor).
    uses_wrench = False

    def reset(self, state):
        """Reset integrators and filters so that control starts from ``state``.

        Parameters
        ----------
        state : RobotState
            Measured state at the hand-over instant.
        """

    def advance(self, t, state):
        """Move the law's clock (``self._t_prev``) to ``t``; return ``dt``, s.

        The first call after construction resets the law at ``state`` (``dt = 0``).

        Raises
        ------
        ValueError
            If time runs backwards: call ``reset(state)`` after a clock jump.
        """
        if getattr(self, '_t_prev', None) is None:
            self.reset(state)
        dt = float(t) - self._t_prev
        if dt < 0.0:
            raise ValueError(
                f'time went backwards (dt = {dt} s); call reset(state) after a clock jump')
        self._t_prev = float(t)
        return dt

    def update(self, t, state, reference, wrench=None):
        """Compute one command.

        Parameters
        ----------
        t : float
            Time, s.
        state : RobotState
            Measured state.
        reference : JointReference or TaskReference
            Set-point for this cycle.
        wrench : ndarray, shape (6,), or SensorWrench, optional
            Measured end-effector wrench ``[f; m]``: world-aligned at the EE point, or the
            raw sensor reading.

        Returns
        -------
        ndarray, shape (n,)
            Joint efforts (N m) or joint velocities (rad/s), see ``output``.
        """
        raise NotImplementedError
