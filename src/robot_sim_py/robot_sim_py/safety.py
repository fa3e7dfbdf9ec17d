"""The sim's safety controller: a latched protective stop, as a real arm's (a Franka reflex, a
UR protective stop). Pure numpy and Pinocchio; ``SimCore`` runs it every control period.

Before a command is applied, ``SafetyMonitor.check_command`` predicts the state one control
period ahead with the sim's exact model (``ddq`` from the forward dynamics of the torque the
command produces, ``dq1 = dq + T ddq``, ``q1 = q + T dq1``) and refuses a command that would

* take a joint faster than its velocity limit (2 % of tolerance),
* move a joint towards an end of its range that it could no longer stop before: its stopping
  point ``q1 + dq1 |dq1| / (2 b)`` (``b``: a conservative braking deceleration of the joint,
  from its effort limit, its largest inertia and gravity over the workspace) beyond the range
  less ``position_margin``,
* move the end-effector point faster than ``max_ee_speed``.

After every MuJoCo step ``check_state`` is the backstop on what happened anyway (pushes,
contacts, an unmodelled effect): a joint out of its range by more than
``position_tolerance``, faster than ``velocity_tolerance`` times its limit, the EE too fast,
or a contact force above ``max_contact_force``. Either way the stop latches: the sim brakes
(``g(q) - D dq`` with ``D = stop_bandwidth M_jj(home)``, saturated at the effort limits) and
applies no command until it is cleared.

All limits default to the URDF's; they can only be tightened.
"""

from dataclasses import dataclass
import math

import numpy as np
import pinocchio as pin

from robot_control_py.model import inertia_bounds

#: A command may take a joint at most this fraction over its speed limit (a velocity
#: servo commanded at the limit overshoots it by a hair): the brake starts below
#: ``velocity_tolerance``.
PREDICTED_SPEED_TOLERANCE = 1.02

#: Kinds of violation.
POSITION, VELOCITY, EE_SPEED, CONTACT, DIVERGED = (
    'position', 'velocity', 'ee_speed', 'contact_force', 'diverged')


@dataclass
class SafetyLimits:
    """What the protective stop enforces (defaults: ``SafetyLimits.from_robot``).

    Attributes
    ----------
    lower, upper : ndarray, shape (n,)
        Joint range, rad (the URDF's, or tighter).
    velocity : ndarray, shape (n,)
        Joint velocity limits, rad/s.
    max_ee_speed : float
        Linear speed limit of the EE point, m/s.
    max_contact_force : float
        Largest contact force between the tool and the world, N.
    position_margin : float
        The predictive stop keeps the stopping point this far inside the range, rad.
    position_tolerance : float
        Backstop: a joint this far out of its range stops the arm, rad.
    velocity_tolerance : float
        Backstop: a joint faster than this times its limit stops the arm.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    max_ee_speed: float = 1.7
    max_contact_force: float = 150.0
    position_margin: float = 0.0
    position_tolerance: float = 0.02
    velocity_tolerance: float = 1.05

    @classmethod
    def from_robot(cls, robot, **overrides):
        """The URDF limits of ``robot`` (``Robot.lower``, ``upper``, ``velocity_limit``).

        Parameters
        ----------
        robot : robot_control_py.model.Robot
        **overrides
            ``lower``, ``upper``, ``velocity`` (None = the URDF's) and the scalar limits.

        Raises
        ------
        ValueError
            A limit looser than the URDF's, a wrong size, or a non-positive scalar.
        """
        # A continuous joint has an infinite range, a joint without a speed limit inf.
        urdf = {'lower': robot.lower, 'upper': robot.upper, 'velocity': robot.velocity_limit}
        arrays = {}
        for key, default in urdf.items():
            value = overrides.pop(key, None)
            v = np.array(default if value is None or len(value) == 0 else value, dtype=float)
            if v.shape != (robot.n,) or np.isnan(v).any():
                raise ValueError(f'{key} limits must be {robot.n} numbers, got {value}')
            arrays[key] = v
        names = robot.joint_names
        for j in range(robot.n):
            if arrays['lower'][j] < robot.lower[j] or arrays['upper'][j] > robot.upper[j]:
                raise ValueError(f'{names[j]}: the range can only be narrowed within the URDF '
                                 f'range [{robot.lower[j]:g}, {robot.upper[j]:g}] rad')
            if not 0.0 < arrays['velocity'][j] <= robot.velocity_limit[j]:
                raise ValueError(f'{names[j]}: the velocity limit must be in (0, '
                                 f'{robot.velocity_limit[j]:g}] rad/s (the URDF limit)')
            if arrays['lower'][j] >= arrays['upper'][j]:
                raise ValueError(f'{names[j]}: lower limit not below the upper one')
        limits = cls(**arrays, **overrides)
        for key in ('max_ee_speed', 'max_contact_force', 'velocity_tolerance'):
            if not (math.isfinite(getattr(limits, key)) and getattr(limits, key) > 0.0):
                raise ValueError(f'{key} must be a positive number')
        return limits


@dataclass
class Violation:
    """Why the protective stop tripped.

    Attributes
    ----------
    kind : str
        POSITION, VELOCITY, EE_SPEED, CONTACT or DIVERGED.
    name : str
        The joint ('' for the EE speed, the contact force or a divergence).
    value, limit : float
        What was measured or predicted, and its limit (rad, rad/s, m/s or N).
    predicted : bool
        Refused before it happened (the command would have caused it).
    time : float
        Sim time, s.
    """

    kind: str
    name: str
    value: float
    limit: float
    predicted: bool
    time: float = 0.0

    def text(self):
        """One line: what, where, the value and the limit."""
        when = 'would reach' if self.predicted else 'reached'
        if self.kind == POSITION:
            what = f'{self.name} position {when} {self.value:.4f} rad (range limit ' \
                   f'{self.limit:.4f} rad)'
        elif self.kind == VELOCITY:
            what = f'{self.name} speed {when} {self.value:.3f} rad/s (limit {self.limit:.3f})'
        elif self.kind == EE_SPEED:
            what = f'end-effector speed {when} {self.value:.3f} m/s (limit {self.limit:.3f})'
        elif self.kind == CONTACT:
            what = f'contact force {self.value:.1f} N (limit {self.limit:.1f} N)'
        else:
            what = self.name
        return f'protective stop at t = {self.time:.4f} s: {what}'


def braking_deceleration(robot):
    """A conservative braking deceleration per joint, rad/s^2, shape (n,).

    Half of ``(effort limit - largest |g_j|) / largest M_jj`` over the workspace
    (``model.inertia_bounds``): what the brake can surely do against gravity at the worst
    inertia.
    """
    _, m_max, g_max = inertia_bounds(robot)
    spare = np.maximum(robot.effort_limit - g_max, 0.1 * robot.effort_limit)
    return 0.5 * spare / m_max


class SafetyMonitor:
    """Predictive and measured checks of the protective stop (see the module docstring).

    Parameters
    ----------
    robot : robot_control_py.model.Robot
        The sim's exact model.
    limits : SafetyLimits
    """

    def __init__(self, robot, limits):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.ee = robot.ee_frame_id
        self.effort = robot.effort_limit.copy()
        self._neg_effort = -self.effort
        self.damping = robot.damping.copy()
        self.brake = braking_deceleration(robot)
        self._half_over_brake = 0.5 / self.brake
        self.names = robot.joint_names
        self.limits = limits

    @property
    def limits(self):
        """The :class:`SafetyLimits` checked."""
        return self._limits

    @limits.setter
    def limits(self, limits):
        # The bounds are made once here, not every period.
        self._limits = limits
        self._speed_bound = PREDICTED_SPEED_TOLERANCE * limits.velocity
        self._stop_upper = limits.upper - limits.position_margin
        self._stop_lower = limits.lower + limits.position_margin
        self._q_upper = limits.upper + limits.position_tolerance
        self._q_lower = limits.lower - limits.position_tolerance
        self._dq_bound = limits.velocity_tolerance * limits.velocity

    def predict(self, q, dq, tau, period):
        """``(q1, dq1)`` one period ahead under joint torque ``tau`` (clipped), rad, rad/s."""
        tau = np.minimum(np.maximum(tau, self._neg_effort), self.effort)
        ddq = pin.aba(self.model, self.data, q, dq, tau - self.damping * dq)
        dq1 = dq + period * ddq
        return q + period * dq1, dq1

    def check_command(self, q, dq, tau, period, t=0.0, speed=True):
        """The violation that torque ``tau`` held for ``period`` s would cause, or None.

        ``speed`` False skips the predicted joint speeds (a velocity drive clips its own
        commands at the limits; the measured speed is still checked after the step).
        """
        q1, dq1 = self.predict(q, dq, tau, period)
        lim = self.limits
        speed1 = np.abs(dq1)
        if speed and np.count_nonzero(speed1 > self._speed_bound):
            j = int(np.argmax(speed1 - lim.velocity))
            return Violation(VELOCITY, self.names[j], float(speed1[j]),
                             float(lim.velocity[j]), True, t)
        stop = q1 + dq1 * speed1 * self._half_over_brake
        over, under = stop > self._stop_upper, stop < self._stop_lower
        # A stopping point out of bounds is needed for a violation (and rare): then the
        # direction decides (a joint moving back inside is let go).
        if np.count_nonzero(over) or np.count_nonzero(under):
            up, down = over & (dq1 > 0.0), under & (dq1 < 0.0)
            if np.count_nonzero(up) or np.count_nonzero(down):
                j = int(np.flatnonzero(up | down)[0])
                bound = lim.upper[j] if up[j] else lim.lower[j]
                return Violation(POSITION, self.names[j], float(stop[j]), float(bound), True,
                                 t)
        v = self.ee_speed(q, dq1)
        if v > lim.max_ee_speed:
            return Violation(EE_SPEED, '', v, lim.max_ee_speed, True, t)
        return None

    def check_state(self, q, dq, contact_force=0.0, t=0.0):
        """The violation in a measured state (the backstop), or None."""
        lim = self.limits
        if np.count_nonzero(q > self._q_upper) or np.count_nonzero(q < self._q_lower):
            out = np.maximum(lim.lower - q, q - lim.upper)
            j = int(np.argmax(out))
            bound = lim.upper[j] if q[j] > lim.upper[j] else lim.lower[j]
            return Violation(POSITION, self.names[j], float(q[j]), float(bound), False, t)
        speed = np.abs(dq)
        if np.count_nonzero(speed > self._dq_bound):
            j = int(np.argmax(speed / lim.velocity))
            return Violation(VELOCITY, self.names[j], float(speed[j]),
                             float(lim.velocity[j]), False, t)
        if contact_force > lim.max_contact_force:
            return Violation(CONTACT, '', float(contact_force), lim.max_contact_force, False, t)
        v = self.ee_speed(q, dq)
        if v > lim.max_ee_speed * lim.velocity_tolerance:
            return Violation(EE_SPEED, '', v, lim.max_ee_speed, False, t)
        return None

    def ee_speed(self, q, dq):
        """Linear speed of the EE point, m/s (the Jacobian at ``q``: cheaper to compute
        than to look up)."""
        v = pin.computeFrameJacobian(self.model, self.data, q, self.ee,
                                     pin.LOCAL_WORLD_ALIGNED)[:3].dot(dq)
        return math.sqrt(v.dot(v))

    def at_rest(self, dq, fraction=0.05):
        """True when every joint is slower than ``fraction`` of its velocity limit."""
        return bool(np.all(np.abs(dq) <= fraction * self.limits.velocity))


__all__ = ['CONTACT', 'DIVERGED', 'EE_SPEED', 'POSITION', 'SafetyLimits', 'SafetyMonitor',
           'VELOCITY', 'Violation', 'braking_deceleration']
