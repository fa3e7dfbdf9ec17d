"""Independent joint control through geared DC motors (seed 001).

Pure numpy (no rclpy). Each joint ``k`` is a motor (rotor inertia ``J_m``, damping ``B_m``,
torque constant ``K_m``, back-emf constant ``K_b``, armature resistance ``R``) driving the
link through a gear ``theta_m = r q``. With the coupling treated as a disturbance ``d``
(seed 001):

``J_eff thdd_m + B_eff thd_m = K V - d``,
``J_eff = J_m + d_kk / r^2``, ``B_eff = B_m + K_b K_m / R``, ``K = K_m / R``,
``d = (sum_{j != k} d_kj qdd_j + sum_ij c_ijk qd_i qd_j + g_k(q)) / r``.

A set-point PD ``V = Kp (th_md - th_m) - Kv thd_m`` gives, with ``e = th_md - th_m``,
``J_eff edd + (B_eff + K Kv) ed + K Kp e = d``: ``K Kp = w^2 J_eff``,
``K Kv = 2 zeta w J_eff - B_eff``, and a constant ``d`` leaves ``e_ss = d / (K Kp)``.

Multiplying the motor equation by ``r`` gives the link-side form used by
``IndependentJointLaw``, whose output is the joint (link) torque ``tau = r K V``, N m:

``(r^2 J_eff) qdd + (r^2 B_eff) qd = tau - r d``,
``kp_link = r^2 K Kp = w^2 r^2 J_eff``, ``kd_link = r^2 K Kv``.

Motor-side quantities (rad of the motor, V) and link-side ones (rad of the joint, N m) are
named as such below. Vectors have one entry per joint, shape ``(n,)``.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..design import pid_ki_upper_bound
from .joint_space import JointFeedbackLaw
from .pid import as_joint_vector


@dataclass
class MotorModel:
    """Per-joint DC motor and gear parameters (seed 001 notation).

    Attributes
    ----------
    r : float or ndarray, shape (n,)
        Gear ratio ``theta_m / q`` (> 0).
    J_m : float or ndarray
        Rotor inertia, kg m^2 (>= 0).
    B_m : float or ndarray
        Motor viscous damping, N m s/rad (>= 0).
    K_m : float or ndarray
        Torque constant, N m/A (> 0).
    K_b : float or ndarray
        Back-emf constant, V s/rad (>= 0).
    R : float or ndarray
        Armature resistance, Ohm (> 0).
    """

    r: Any = 1.0
    J_m: Any = 0.0
    B_m: Any = 0.0
    K_m: Any = 1.0
    K_b: Any = 0.0
    R: Any = 1.0

    def __post_init__(self):
        for name in ('r', 'J_m', 'B_m', 'K_m', 'K_b', 'R'):
            setattr(self, name, as_joint_vector(getattr(self, name), f'MotorModel.{name}'))
        for name in ('r', 'K_m', 'R'):
            if (getattr(self, name) <= 0).any():
                raise ValueError(f'MotorModel.{name} must be > 0, got {getattr(self, name)}')

    @property
    def K(self):
        """Voltage-to-motor-torque gain ``K = K_m / R``, N m/V."""
        return self.K_m / self.R

    @property
    def B_eff(self):
        """Effective motor damping ``B_m + K_b K_m / R``, N m s/rad (motor side)."""
        return self.B_m + self.K_b * self.K_m / self.R

    def J_eff(self, d_kk):
        """Effective inertia ``J_m + d_kk / r^2``, kg m^2 (motor side).

        Parameters
        ----------
        d_kk : float or ndarray, shape (n,)
            Diagonal of the link inertia matrix (a constant average, seed 001), kg m^2.
        """
        return self.J_m + np.asarray(d_kk, dtype=float) / self.r ** 2

    def link_inertia(self, d_kk):
        """Link-side effective inertia ``r^2 J_eff = r^2 J_m + d_kk``, kg m^2."""
        return self.r ** 2 * self.J_eff(d_kk)

    @property
    def link_damping(self):
        """Link-side effective damping ``r^2 B_eff``, N m s/rad."""
        return self.r ** 2 * self.B_eff

    def link_torque(self, voltage):
        """Joint torque produced by an armature voltage (quasi-static), ``r K V``, N m."""
        return self.r * self.K * np.asarray(voltage, dtype=float)

    def voltage(self, tau):
        """Armature voltage for a joint torque, ``tau / (r K)``, V."""
        return np.asarray(tau, dtype=float) / (self.r * self.K)


def independent_joint_gains(motor, d_kk, omega, zeta=1.0):
    """Motor-side PD gains from natural frequency and damping ratio (seed 001).

    ``K Kp = w^2 J_eff`` and ``K Kv = 2 zeta w J_eff - B_eff``.

    Parameters
    ----------
    motor : MotorModel
    d_kk : float or ndarray, shape (n,)
        Average diagonal link inertia, kg m^2.
    omega : float or ndarray
        Closed-loop natural frequency, rad/s (keep ``omega <= w_res / 2``).
    zeta : float or ndarray
        Damping ratio (1: critical).

    Returns
    -------
    kp : ndarray
        V per motor rad.
    kv : ndarray
        V s per motor rad.

    Raises
    ------
    ValueError
        If the motor's own damping exceeds the target (``kv < 0``): raise ``omega`` or
        ``zeta``.
    """
    omega = as_joint_vector(omega, 'omega')
    zeta = as_joint_vector(zeta, 'zeta')
    j_eff = motor.J_eff(d_kk)
    if (j_eff <= 0).any():
        raise ValueError('J_eff must be > 0: give J_m > 0 or a positive d_kk')
    kp = omega ** 2 * j_eff / motor.K
    kv = (2.0 * zeta * omega * j_eff - motor.B_eff) / motor.K
    if (kv < 0).any():
        raise ValueError(
            f'the motor damping B_eff = {motor.B_eff} already exceeds 2 zeta w J_eff; '
            f'raise omega or zeta (or accept the extra damping with kv = 0)')
    return kp, kv


def link_side_gains(motor, d_kk, omega, zeta=1.0):
    """Joint-torque PD gains ``(r^2 K Kp, r^2 K Kv)``, N m/rad and N m s/rad (seed 001)."""
    kp, kv = independent_joint_gains(motor, d_kk, omega, zeta)
    scale = motor.r ** 2 * motor.K
    return scale * kp, scale * kv


def steady_state_error(d, K, kp):
    """Motor-side set-point error under a constant disturbance, ``e_ss = d / (K Kp)``.

    Seed 001 (PD compensator, steady-state error; use integral action to eliminate it).

    Parameters
    ----------
    d : float or ndarray
        Motor-side disturbance torque, N m.
    K : float or ndarray
        ``K_m / R``, N m/V.
    kp : float or ndarray
        Motor-side proportional gain, V/rad.

    Returns
    -------
    float or ndarray
        Motor rad (divide by ``r`` for the joint angle).
    """
    return np.asarray(d, dtype=float) / (np.asarray(K, dtype=float) * np.asarray(kp, float))


def computed_disturbance(q_d, dq_d, ddq_d, mass, bias, r=None):
    """Expected coupling disturbance along the desired trajectory (seed 001, computed torque).

    ``d_d = (sum_{j != k} d_kj(q_d) qdd_jd + sum_ij c_ijk(q_d) qd_id qd_jd + g_k(q_d)) / r``,
    i.e. ``(M(q_d) - diag(M(q_d))) ddq_d + bias(q_d, dq_d)``, divided by ``r`` for the motor
    side. The diagonal term is left out because ``J_eff`` accounts for it.

    Parameters
    ----------
    q_d, dq_d, ddq_d : ndarray, shape (n,)
        Desired joint position, velocity, acceleration.
    mass : callable
        ``mass(q) -> (n, n)`` link inertia matrix ``D(q)``.
    bias : callable
        ``bias(q, dq) -> (n,)`` Coriolis, centrifugal and gravity torques (e.g. a
        ``DynamicsModel``'s ``nle``).
    r : float or ndarray, optional
        Gear ratio; when given the motor-side value (``/ r``) is returned.

    Returns
    -------
    ndarray, shape (n,)
        Link-side torque, N m (or motor-side torque if ``r`` is given).
    """
    D = np.asarray(mass(q_d), dtype=float)
    ddq_d = np.asarray(ddq_d, dtype=float)
    d = D @ ddq_d - np.diagonal(D) * ddq_d + np.asarray(bias(q_d, dq_d), dtype=float)
    return d if r is None else d / np.asarray(r, dtype=float)


class IndependentJointLaw(JointFeedbackLaw):
    """Decentralised PD/PID per joint through a geared motor, output at the link side.

    ``tau = [J_l qdd_d + B_l qd_d] + [d_d] + kp e + ki int(e) dt + kd edot``, with
    ``J_l = r^2 J_eff``, ``B_l = r^2 B_eff`` and gains from ``link_side_gains`` (seed 001:
    PD compensator, trajectory tracking feed-forward ``(J_eff thdd_md + B_eff thd_md) / K``,
    and the computed-disturbance feed-forward ``d_d``). Each joint uses only its own
    measurements (plus the model for ``d_d``).

    The plant this is designed for is ``(r^2 J_m + D(q)) qdd + r^2 B_eff qd + c + g = tau``;
    if the simulated robot has no rotor inertia or back-emf damping, set ``J_m``, ``B_m``,
    ``K_b`` accordingly (e.g. 0) so that the design matches.

    Parameters
    ----------
    motor : MotorModel
    d_kk : float or array_like, shape (n,)
        Average diagonal link inertia used in ``J_eff``, kg m^2.
    omega : float or array_like, shape (n,)
        Closed-loop natural frequency, rad/s.
    zeta : float or array_like
        Damping ratio (default 1).
    ki : float or array_like, shape (n,)
        Link-side integral gain, N m/(rad s) (default 0: PD).
    mass, bias : callable, optional
        ``mass(q)`` and ``bias(q, dq)`` for ``d_d`` (e.g. ``model.mass``, ``model.nle``).
    disturbance_feedforward : bool, optional
        Add ``d_d`` (default: True when ``mass`` and ``bias`` are given).
    trajectory_feedforward : bool
        Add ``J_l qdd_d + B_l qd_d`` (default True).
    check_stability : bool
        Reject ``ki >= (B_l + kd) kp / J_l`` (seed 002 third-order bound; default True).
    **options
        See ``JointFeedbackLaw`` (``u_min``/``u_max`` are joint torque limits, N m).

    Attributes
    ----------
    kp_motor, kv_motor : ndarray, shape (n,)
        Motor-side gains, V/rad and V s/rad.
    kp, kd : ndarray, shape (n,)
        Link-side gains, N m/rad and N m s/rad.
    """

    def __init__(self, motor, d_kk, omega, zeta=1.0, ki=0.0, *, mass=None, bias=None,
                 disturbance_feedforward=None, trajectory_feedforward=True,
                 check_stability=True, **options):
        if not isinstance(motor, MotorModel):
            raise TypeError('motor must be a MotorModel')
        self.motor = motor
        self.kp_motor, self.kv_motor = independent_joint_gains(motor, d_kk, omega, zeta)
        scale = motor.r ** 2 * motor.K
        self.kp, self.kd = scale * self.kp_motor, scale * self.kv_motor
        self.link_inertia = motor.link_inertia(d_kk)
        self.link_damping = motor.link_damping
        ki = as_joint_vector(ki, 'ki')
        if check_stability and (ki > 0).any():
            bound = pid_ki_upper_bound(self.kp, self.kd, self.link_inertia, self.link_damping)
            if np.any((ki > 0) & (ki >= bound)):
                raise ValueError(
                    f'ki = {ki} is not below the stability bound (B_l + kd) kp / J_l = '
                    f'{bound} (seed 002); lower ki or pass check_stability=False')
        super().__init__(self.kp, ki, self.kd, **options)
        if disturbance_feedforward is None:
            disturbance_feedforward = mass is not None and bias is not None
        if disturbance_feedforward and (mass is None or bias is None):
            raise ValueError('disturbance_feedforward needs mass(q) and bias(q, dq) callables')
        self.mass, self.bias = mass, bias
        self.disturbance_feedforward = bool(disturbance_feedforward)
        self.trajectory_feedforward = bool(trajectory_feedforward)

    def update(self, t, state, reference, wrench=None):
        """Return joint (link) torques, shape (n,), N m."""
        dt, dq = self._step(t, state)
        ff = None
        if self.trajectory_feedforward:
            ff = self.link_inertia * reference.ddq + self.link_damping * reference.dq
        if self.disturbance_feedforward:
            d_d = computed_disturbance(reference.q, reference.dq, reference.ddq,
                                       self.mass, self.bias)
            ff = d_d if ff is None else ff + d_d
        return self.pid.compute(reference.q - state.q, reference.dq - dq, dt,
                                feedforward=ff, measured_dot=dq)
