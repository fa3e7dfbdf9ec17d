"""Tests of the vectorised PID and the velocity estimator (pure numpy, no ROS)."""

from pathlib import Path
import sys

import numpy as np
import pytest

try:
    import robot_control_py  # noqa: F401
except ImportError:  # source tree without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'src' / 'robot_control_py'))

from robot_control_py.design import pid_ki_upper_bound  # noqa: E402
from robot_control_py.laws.pid import Pid, VelocityEstimator  # noqa: E402


def simulate_mass(pid, m=1.0, b=0.0, d=0.0, x_ref=1.0, T=10.0, dt=1e-3):
    """Plant m xdd + b xd = u - d under ``pid``, semi-implicit Euler; returns x samples."""
    x = v = 0.0
    xs = np.empty(int(round(T / dt)))
    for k in range(xs.size):
        u = pid.compute(np.array([x_ref - x]), np.array([-v]), dt)[0]
        v += dt * (u - d - b * v) / m
        x += dt * v
        xs[k] = x
    return xs


# -- terms and state ---------------------------------------------------------------------

def test_terms_and_integrator_order():
    pid = Pid([2.0, 3.0], [0.5, 1.0], [0.1, 0.2])
    e, ed, dt = np.array([1.0, -2.0]), np.array([0.5, 1.0]), 0.01
    u = pid.compute(e, ed, dt)
    # output uses the integrator before this cycle's integration (control_toolbox order)
    np.testing.assert_allclose(u, [2.0 + 0.05, -6.0 + 0.2])
    np.testing.assert_allclose(pid.i_term, [0.5 * 1.0 * dt, 1.0 * -2.0 * dt])
    u2 = pid.compute(e, ed, dt)
    np.testing.assert_allclose(u2, u + pid.i_term / 2.0)


def test_integral_of_constant_error():
    pid = Pid(0.0, 2.0, 0.0)
    for _ in range(1000):
        pid.compute(np.array([0.3]), None, 1e-3)
    np.testing.assert_allclose(pid.i_term, [2.0 * 0.3 * 1.0], rtol=1e-12)


def test_dt_zero_computes_without_integrating():
    pid = Pid(1.0, 1.0, 0.0)
    u = pid.compute([0.5], None, 0.0)
    np.testing.assert_allclose(u, [0.5])
    np.testing.assert_array_equal(pid.i_term, [0.0])


@pytest.mark.parametrize('kwargs, hint', [
    (dict(kp=-1.0), '>= 0'),
    (dict(kp=1.0, kd=-0.1), '>= 0'),
    (dict(kp=np.nan), 'finite'),
    (dict(kp=np.inf), 'finite'),
    (dict(kp=np.diag([1.0, 2.0])), 'np.diag'),
    (dict(kp=[[1.0, 2.0], [3.0, 4.0]]), 'diagonal'),
    (dict(kp=[1.0, 2.0], n=3), 'one value per joint'),
    (dict(kp=[1.0, 2.0], kd=[1.0, 2.0, 3.0]), 'same length'),
    (dict(kp='fast'), 'number'),
    (dict(kp=1.0, u_min=1.0, u_max=-1.0), 'u_min must be <= u_max'),
    (dict(kp=1.0, i_min=0.5, i_max=0.1), 'i_min must be <= i_max'),
    (dict(kp=1.0, u_max=np.nan), 'number'),
    (dict(kp=1.0, antiwindup='clamp'), 'antiwindup'),
    (dict(kp=1.0, derivative_on='output'), 'derivative_on'),
    (dict(kp=0.0, ki=1.0, antiwindup='back_calculation'), 'tracking_time_constant'),
])
def test_invalid_parameters_raise_with_hint(kwargs, hint):
    with pytest.raises(ValueError, match=hint.replace('(', r'\(')):
        Pid(**kwargs)


def test_invalid_runtime_inputs():
    pid = Pid([1.0, 1.0], 0.0, 1.0)
    with pytest.raises(ValueError, match='dt must be >= 0'):
        pid.compute([0.0, 0.0], [0.0, 0.0], -1e-3)
    with pytest.raises(ValueError, match='non-finite'):
        pid.compute([np.nan, 0.0], [0.0, 0.0], 1e-3)
    with pytest.raises(ValueError, match='shape'):
        pid.compute([0.0, 0.0, 0.0], None, 1e-3)
    with pytest.raises(ValueError, match='rate'):
        pid.compute([0.0, 0.0], [np.inf, 0.0], 1e-3)
    meas = Pid(1.0, 0.0, 1.0, derivative_on='measurement')
    with pytest.raises(ValueError, match='measured'):
        meas.compute([1.0], None, 1e-3)


def test_scalar_gains_bind_size_lazily_and_set_gains_is_bumpless():
    pid = Pid(1.0, 2.0, 0.0)
    assert pid.n is None
    pid.compute(np.ones(3), None, 0.1)
    assert pid.n == 3
    np.testing.assert_allclose(pid.i_term, 0.2 * np.ones(3))
    pid.set_gains([1.0, 2.0, 3.0], 2.0, 0.0)
    np.testing.assert_allclose(pid.i_term, 0.2 * np.ones(3))   # kept
    np.testing.assert_allclose(pid.compute(np.ones(3), None, 0.0), [1.2, 2.2, 3.2])
    with pytest.raises(ValueError, match='one value per joint'):
        pid.set_gains([1.0, 2.0], 0.0, 0.0)
    pid.reset()
    np.testing.assert_array_equal(pid.i_term, np.zeros(3))
    pid.reset(i_term=[0.1, 0.2, 0.3])
    np.testing.assert_allclose(pid.compute(np.zeros(3), None, 0.0), [0.1, 0.2, 0.3])


# -- saturation and anti-windup ----------------------------------------------------------

def test_output_saturation_and_integral_clamp_per_joint():
    pid = Pid([10.0, 1.0], 1.0, 0.0, u_min=-1.0, u_max=[1.0, 5.0], i_min=-0.05, i_max=0.05)
    for _ in range(1000):
        u = pid.compute(np.array([1.0, 1.0]), None, 1e-3)
    # joint 0 clipped at 1, joint 1 free: 1 * 1 + i_term (clamped at 0.05)
    np.testing.assert_allclose(u, [1.0, 1.05])
    np.testing.assert_array_equal(pid.saturated, [True, False])
    np.testing.assert_allclose(pid.i_term, [0.05, 0.05])
    np.testing.assert_allclose(pid.command_unsat, [10.05, 1.05])


def test_conditional_integration_freezes_only_when_pushing_into_the_limit():
    pid = Pid(10.0, 1.0, 0.0, u_min=-1.0, u_max=1.0, antiwindup='conditional_integration')
    for _ in range(100):
        pid.compute([1.0], None, 1e-2)       # saturated high, error pushes up: frozen
    np.testing.assert_array_equal(pid.i_term, [0.0])
    pid.compute([-0.05], None, 1e-2)          # not saturated: integrates
    np.testing.assert_allclose(pid.i_term, [-0.05 * 1e-2])
    pid.reset()
    # saturated high by a feed-forward while the error pulls down: integrates (leaves limit)
    pid.compute([-0.1], None, 1e-2, feedforward=[5.0])
    assert pid.saturated[0]
    np.testing.assert_allclose(pid.i_term, [-0.1 * 1e-2])


def test_back_calculation_integrator_equilibrium():
    # di/dt = ki e + (u_max - (kp e + i)) / T_t = 0  ->  i* = u_max + T_t ki e - kp e
    kp, ki, e, u_max = 2.0, 4.0, 1.0, 1.0
    for tt, expected_tt in ((None, kp / ki), (0.1, 0.1)):
        pid = Pid(kp, ki, 0.0, u_max=u_max, antiwindup='back_calculation',
                  tracking_time_constant=tt)
        np.testing.assert_allclose(pid.tracking_gain, [1.0 / expected_tt])
        for _ in range(10000):
            pid.compute([e], None, 1e-3)
        np.testing.assert_allclose(pid.i_term, [u_max + expected_tt * ki * e - kp * e],
                                   atol=1e-6)
    # with a derivative gain the default is sqrt(kd / ki) (Astrom-Hagglund sqrt(Ti Td))
    pid = Pid(kp, ki, 0.25, antiwindup='back_calculation')
    np.testing.assert_allclose(pid.tracking_gain, [1.0 / np.sqrt(0.25 / ki)])


def test_antiwindup_reduces_overshoot_of_a_saturated_step():
    # double integrator, PID well inside the Routh-Hurwitz bound, torque limited to +-2
    kp, ki, kd = 20.0, 20.0, 8.0
    assert ki < pid_ki_upper_bound(kp, kd, 1.0)
    peaks = {}
    for strategy in ('none', 'conditional_integration', 'back_calculation'):
        pid = Pid(kp, ki, kd, u_min=-2.0, u_max=2.0, antiwindup=strategy)
        x = simulate_mass(pid, T=12.0)
        peaks[strategy] = x.max() - 1.0
        assert abs(x[-1] - 1.0) < 1e-2, strategy          # all converge
    assert peaks['none'] > 0.2
    assert peaks['conditional_integration'] < 0.5 * peaks['none']
    assert peaks['back_calculation'] < 0.5 * peaks['none']


def test_pd_leaves_d_over_kp_and_pid_removes_it():
    # unit mass, constant load d: PD e_ss = d / kp (seed 000/001); PID drives it to zero
    kp, kd, d = 25.0, 10.0, 2.0
    x = simulate_mass(Pid(kp, 0.0, kd), d=d, T=8.0)
    assert abs((1.0 - x[-1]) - d / kp) < 1e-6
    ki = 20.0
    assert ki < pid_ki_upper_bound(kp, kd, 1.0)
    x = simulate_mass(Pid(kp, ki, kd), d=d, T=20.0)
    assert abs(1.0 - x[-1]) < 1e-4


# -- derivative ----------------------------------------------------------------------------

def test_derivative_on_measurement_has_no_setpoint_kick():
    kp, kd, dt = 2.0, 0.5, 1e-3
    on_error = Pid(kp, 0.0, kd)
    on_meas = Pid(kp, 0.0, kd, derivative_on='measurement')
    y = 0.3
    on_error.reset(x_prev=[0.0 - y])
    on_meas.reset(x_prev=[y])
    u_e = on_error.compute([1.0 - y], None, dt)           # reference jumps 0 -> 1
    u_m = on_meas.compute([1.0 - y], None, dt, measured=[y])
    np.testing.assert_allclose(u_e, [kp * 0.7 + kd * 1.0 / dt])
    np.testing.assert_allclose(u_m, [kp * 0.7])
    # with a measured rate, the derivative is -kd * rate
    np.testing.assert_allclose(on_meas.compute([0.7], None, dt, measured_dot=[0.4]),
                               [kp * 0.7 - kd * 0.4])


def test_internal_differencing_of_the_error():
    dt = 1e-3
    pid = Pid(0.0, 0.0, 1.0)
    t = np.arange(0.0, 1.0, dt)
    pid.reset(x_prev=[np.sin(t[0])])
    for tk in t[1:]:
        u = pid.compute([np.sin(tk)], None, dt)
    # backward difference = derivative at the mid-point, error O(dt^2)
    assert abs(u[0] - np.cos(t[-1] - dt / 2)) < dt ** 2


# -- velocity estimator ------------------------------------------------------------------

def test_velocity_estimator_differencing_is_exact_on_a_ramp():
    est = VelocityEstimator()
    dt = 2e-3
    est.reset([0.5, -1.0])
    for k in range(1, 6):
        v = est.update([0.5 + 2.0 * k * dt, -1.0 - 3.0 * k * dt], dt)
        np.testing.assert_allclose(v, [2.0, -3.0], rtol=1e-9)
    first = VelocityEstimator()
    np.testing.assert_array_equal(first.update([4.0], dt), [0.0])   # self-seeding


def test_velocity_filter_step_response_is_first_order():
    fc, dt = 5.0, 1e-3
    tau = 1.0 / (2 * np.pi * fc)
    est = VelocityEstimator(cutoff_hz=fc)
    est.reset([0.0])
    v = []
    for k in range(1, 301):
        v.append(est.update([k * dt], dt)[0])        # unit velocity from t = 0
    t = np.arange(1, 301) * dt
    np.testing.assert_allclose(v, 1.0 - np.exp(-t / tau), atol=1e-12)


def test_velocity_filter_noise_attenuation_matches_theory():
    # q = white noise (std s): raw difference std = s sqrt(2) / dt; the filtered estimate
    # v_k = alpha sum (1-alpha)^j v_raw,k-j has variance (alpha s / dt)^2 2 / (2 - alpha),
    # so filtered/raw = alpha / sqrt(2 - alpha).
    rng = np.random.default_rng(1)
    dt, fc, s = 1e-3, 20.0, 1e-3
    alpha = 1.0 - np.exp(-2 * np.pi * fc * dt)
    noise = rng.normal(0.0, s, 40001)
    raw, filt = VelocityEstimator(), VelocityEstimator(cutoff_hz=fc)
    raw.reset(noise[:1])
    filt.reset(noise[:1])
    vr = np.array([raw.update(noise[k:k + 1], dt)[0] for k in range(1, noise.size)])
    vf = np.array([filt.update(noise[k:k + 1], dt)[0] for k in range(1, noise.size)])
    assert abs(vr.std() / (s * np.sqrt(2) / dt) - 1.0) < 0.03
    assert abs(vf[1000:].std() / vr.std() / (alpha / np.sqrt(2 - alpha)) - 1.0) < 0.05


def test_velocity_estimator_rejects_bad_cutoff():
    with pytest.raises(ValueError, match='cutoff_hz'):
        VelocityEstimator(cutoff_hz=-1.0)
