"""Tests of the response metrics against seed-002 analytic values (pure numpy)."""

import math
from pathlib import Path
import sys

import numpy as np
import pytest

try:
    import robot_control_py  # noqa: F401
except ImportError:  # source tree without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'src' / 'robot_control_py'))

from robot_control_py import design, metrics  # noqa: E402


def simulate_pd(w, zeta, d_over_m=0.0, T=8.0, dt=1e-3):
    """RK4 of the unit-mass PD loop edd + 2 zeta w ed + w^2 e = d/m from e0 = 1, ed0 = 0."""
    def f(s):
        return np.array([s[1], d_over_m - 2 * zeta * w * s[1] - w * w * s[0]])
    steps = int(round(T / dt))
    x = np.array([1.0, 0.0])
    out = np.empty(steps + 1)
    out[0] = x[0]
    for k in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x[0]
    return np.arange(steps + 1) * dt, out


@pytest.mark.parametrize('zeta', [0.2, 0.5, 0.7])
def test_underdamped_metrics_match_the_analytic_values(zeta):
    w = 4.0
    t, e = simulate_pd(w, zeta, T=12.0)
    assert metrics.overshoot(e, 0.0) == pytest.approx(design.overshoot_second_order(zeta),
                                                      abs=0.01)
    ts = metrics.settling_time(t, e, 0.0)
    assert ts == pytest.approx(design.settling_time_second_order_exact(w, zeta), rel=1e-3)
    # the seed-002 approximation 4 / (zeta w) is within 10 % for these damping ratios
    assert abs(ts - design.settling_time_second_order(w, zeta)) < 0.1 * ts


def test_overshoot_and_settling_relative_to_a_nonzero_steady_state():
    # constant load on a PD loop: e_ss = (d/m) / w^2, response e_ss + (1 - e_ss) x(t)
    w, zeta, a = 5.0, 0.4, 5.0
    t, e = simulate_pd(w, zeta, d_over_m=a)
    e_ss = a / w ** 2
    assert metrics.steady_state_error(e) == pytest.approx(e_ss, abs=1e-6)
    assert metrics.overshoot(e) == pytest.approx(design.overshoot_second_order(zeta), abs=0.01)
    assert metrics.settling_time(t, e) == pytest.approx(
        design.settling_time_second_order_exact(w, zeta), rel=1e-3)
    # measured against e_ss = 0 instead, the overshoot would be different: the check matters
    assert abs(metrics.overshoot(e, 0.0) - design.overshoot_second_order(zeta)) > 5.0


def test_first_order_metrics():
    tau = 0.2
    t = np.linspace(0.0, 3.0, 30001)
    e = design.first_order_error_response(t, tau, e0=-2.0)       # negative start: same metrics
    m = metrics.step_metrics(t, e, e_ss=0.0)
    assert m.overshoot == 0.0
    assert m.settling_time == pytest.approx(-math.log(0.02) * tau, rel=1e-4)
    assert abs(m.settling_time - 4.0 * tau) < 0.1 * 4.0 * tau     # seed: ~ 4 tau
    assert m.rise_time == pytest.approx(tau * math.log(9.0), rel=1e-4)   # 10 % -> 90 %
    assert m.max_abs == pytest.approx(2.0)
    assert m.rms == pytest.approx(np.sqrt(np.mean(e ** 2)))


def test_critically_damped_rise_and_settling():
    w = 3.0
    t = np.linspace(0.0, 6.0, 60001)
    e = (1 + w * t) * np.exp(-w * t)
    assert metrics.overshoot(e, 0.0) == 0.0
    assert metrics.settling_time(t, e, 0.0) == pytest.approx(
        design.settling_time_second_order_exact(w, 1.0), rel=1e-4)
    # 10-90 %: (1 + x) exp(-x) = 0.9 at x = 0.5318, = 0.1 at x = 3.8897
    assert metrics.rise_time(t, e, 0.0) == pytest.approx((3.8897 - 0.5318) / w, rel=1e-3)


def test_vector_input_is_per_joint():
    t = np.linspace(0.0, 10.0, 10001)
    cols = np.column_stack([design.second_order_error_response(t, 2.0, z) for z in (0.3, 0.6)])
    m = metrics.step_metrics(t, cols, e_ss=0.0)
    assert np.shape(m.overshoot) == (2,)
    for j, z in enumerate((0.3, 0.6)):
        assert m.overshoot[j] == pytest.approx(metrics.overshoot(cols[:, j], 0.0))
        assert m.settling_time[j] == pytest.approx(metrics.settling_time(t, cols[:, j], 0.0))
        assert m.overshoot[j] == pytest.approx(design.overshoot_second_order(z), abs=0.01)
    np.testing.assert_allclose(metrics.rms_error(cols), np.sqrt(np.mean(cols ** 2, axis=0)))
    np.testing.assert_allclose(metrics.max_error(cols), np.abs(cols).max(axis=0))


def test_not_settled_and_not_risen_are_inf():
    t = np.linspace(0.0, 1.0, 101)
    e = np.exp(-t)                        # far from 0 at the end
    assert metrics.settling_time(t, e, 0.0) == math.inf
    assert metrics.rise_time(t, e, 0.0) == math.inf
    # a jump into the band between samples 0 and 1: linear interpolation of the crossing
    jump = np.zeros(101)
    jump[0] = 1.0
    assert metrics.settling_time(t, jump, 0.0) == pytest.approx(0.01 * 0.98 / 1.0)


@pytest.mark.parametrize('call, match', [
    (lambda: metrics.overshoot([]), 'at least 2'),
    (lambda: metrics.rms_error(np.empty((0, 3))), 'at least 1'),
    (lambda: metrics.overshoot(np.ones(50)), 'does not move'),
    (lambda: metrics.settling_time(np.arange(3.0), np.column_stack(
        [[1.0, 0.5, 0.0], [2.0, 2.0, 2.0]])), r'column\(s\) \[1\]'),
    (lambda: metrics.settling_time(np.arange(4.0), [1.0, 0.5, 0.0]), 'match'),
    (lambda: metrics.settling_time([0.0, 1.0, 1.0], [1.0, 0.5, 0.0]), 'increasing'),
    (lambda: metrics.overshoot([1.0, np.nan, 0.0]), 'NaN'),
    (lambda: metrics.overshoot(np.ones((2, 2, 2))), 'shape'),
    (lambda: metrics.steady_state_error([1.0, 0.0], tail=0.0), 'tail'),
    (lambda: metrics.rise_time([0.0, 1.0], [1.0, 0.0], low=0.9, high=0.1), 'low'),
])
def test_degenerate_inputs_raise_clear_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_running_metrics_match_batch_values():
    rng = np.random.default_rng(3)
    e = rng.normal(size=(500, 3)) * [1.0, 0.1, 3.0]
    sat = rng.random((500, 3)) < [0.0, 0.25, 0.5]
    rm = metrics.RunningMetrics()
    with pytest.raises(ValueError, match='no samples'):
        rm.rms
    for k in range(500):
        rm.update(e[k], sat[k])
    assert rm.count == 500
    np.testing.assert_allclose(rm.rms, metrics.rms_error(e))
    np.testing.assert_allclose(rm.max_abs, metrics.max_error(e))
    np.testing.assert_allclose(rm.saturation_fraction, sat.mean(axis=0))
    assert rm.rms_norm == pytest.approx(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
    summary = rm.summary()
    assert summary['count'] == 500 and len(summary['rms']) == 3
    rm.reset()
    assert rm.count == 0
    rm.update([1.0, -2.0, 0.0], saturated=True)     # one flag for all joints
    np.testing.assert_allclose(rm.saturation_fraction, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(rm.max_abs, [1.0, 2.0, 0.0])
