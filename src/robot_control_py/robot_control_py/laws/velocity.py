"""Velocity-input (kinematic) joint control, Modern Robotics ch. 11.3.

Pure numpy (no rclpy). The laws command joint velocities (rad/s, ``output = 'velocity'``)
for a robot whose low-level joint loops impose commanded velocities (seed 001, kinematic
control of robots; seed 002, ch. 11.3, motion control with velocity inputs):

* feed-forward ``qd = qd_d`` (open loop: errors accumulate);
* P ``qd = Kp e``: first-order error ``ed + Kp e = 0`` (time constant ``1/Kp``); on a ramp
  ``qd_d = c`` it lags with ``e_ss = c / Kp``;
* PI ``qd = Kp e + Ki int(e) dt``: ``edd + Kp ed + Ki e = 0``, ``w_n = sqrt(Ki)``,
  ``zeta = Kp / (2 sqrt(Ki))``;
* PI + feed-forward ``qd = qd_d + Kp e + Ki int(e) dt`` (the preferred law, seed 002).

``e = q_d - q`` (rad). With velocity limits the command is clamped to ``[-v_max, v_max]`` and
the integrator is frozen on clamped joints while the error pushes further into the limit
(conditional integration).
"""

import numpy as np

from .base import ControlLaw
from .pid import Pid, as_joint_vector


class VelocityLaw(ControlLaw):
    """Joint velocity command ``qd = [qd_d] + Kp e + Ki int(e) dt``, clamped to ``v_max``.

    Parameters
    ----------
    kp : float or array_like, shape (n,)
        1/s (>= 0).
    ki : float or array_like, shape (n,)
        1/s^2 (>= 0).
    feedforward : bool
        Add the reference velocity ``qd_d``.
    v_max : float or array_like, shape (n,), optional
        Joint velocity limits, rad/s (> 0). None: no clamp.
    n : int, optional
        Number of joints (else inferred from gains or the first state).
    i_min, i_max : float or array_like, shape (n,), optional
        Clamp of the integral term ``Ki int(e) dt``, rad/s.
    antiwindup : str
        Pid strategy (default 'conditional_integration').

    Attributes
    ----------
    pid : Pid
        The servo (``pid.i_term`` is the integral term, rad/s).
    """

    output = 'velocity'

    def __init__(self, kp=0.0, ki=0.0, *, feedforward=True, v_max=None, n=None, i_min=None,
                 i_max=None, antiwindup='conditional_integration'):
        u_min = u_max = None
        if v_max is not None:
            v_max = as_joint_vector(v_max, 'v_max', n, allow_inf=True)
            if (v_max <= 0).any():
                raise ValueError(f'v_max must be > 0 (rad/s), got {v_max}')
            u_min, u_max = -v_max, v_max
        self.pid = Pid(kp, ki, 0.0, n=n, u_min=u_min, u_max=u_max, i_min=i_min, i_max=i_max,
                       antiwindup=antiwindup)
        self.feedforward = bool(feedforward)
        self._t_prev = None

    def reset(self, state):
        """Zero the integrator and restart the clock at ``state.t`` (bumpless start)."""
        self.pid.reset(n=np.asarray(state.q).shape[0])
        self._t_prev = float(state.t)

    def update(self, t, state, reference, wrench=None):
        """Return joint velocities, shape (n,), rad/s."""
        dt = self.advance(t, state)
        ff = reference.dq if self.feedforward else None
        return self.pid.compute(reference.q - state.q, None, dt, feedforward=ff)


class VelocityFeedforward(VelocityLaw):
    """Feed-forward velocity control ``qd = qd_d`` (seed 002, ch. 11.3.1, open loop)."""

    def __init__(self, *, v_max=None, n=None):
        super().__init__(0.0, 0.0, feedforward=True, v_max=v_max, n=n)


class VelocityP(VelocityLaw):
    """P velocity control ``qd = Kp e`` (seed 002, ch. 11.3.1, first-order error dynamics)."""

    def __init__(self, kp, *, feedforward=False, v_max=None, n=None):
        super().__init__(kp, 0.0, feedforward=feedforward, v_max=v_max, n=n)


class VelocityPI(VelocityLaw):
    """PI velocity control ``qd = Kp e + Ki int(e) dt`` (seed 002, ch. 11.3.1, second order)."""

    def __init__(self, kp, ki, *, feedforward=False, v_max=None, n=None, **options):
        super().__init__(kp, ki, feedforward=feedforward, v_max=v_max, n=n, **options)


class VelocityPIFeedforward(VelocityLaw):
    """PI plus feed-forward ``qd = qd_d + Kp e + Ki int(e) dt`` (seed 002, preferred law)."""

    def __init__(self, kp, ki, *, v_max=None, n=None, **options):
        super().__init__(kp, ki, feedforward=True, v_max=v_max, n=n, **options)
