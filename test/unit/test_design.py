"""Tests of gain design, stability checks and analytic error responses (pure numpy)."""

import math
from pathlib import Path
import sys

import numpy as np
import pytest

try:
    import robot_control_py  # noqa: F401
except ImportError:  # source tree without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'src' / 'robot_control_py'))

from robot_control_py import design  # noqa: E402


def rk4(f, x0, dt, steps):
    """Classic RK4 of xdot = f(x); returns the states at 0, dt, ..., steps*dt."""
    x = np.array(x0, dtype=float)
    out = np.empty((steps + 1, x.size))
    out[0] = x
    for k in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x
    return out


# -- gains ---------------------------------------------------------------------------------

def test_critical_damping_gains_reproduce_the_seed001_table():
    # xdd + xd = f (m = 1, b = 1): w = 4, 8, 12 -> (16, 7), (64, 15), (144, 23)
    for w, expected in ((4, (16, 7)), (8, (64, 15)), (12, (144, 23))):
        assert design.critical_damping_gains(w, m=1.0, b=1.0) == pytest.approx(expected)
    kp, kd = design.critical_damping_gains(np.array([4.0, 8.0]), m=2.0, b=1.0, k=3.0)
    np.testing.assert_allclose(kp, 2.0 * np.array([16.0, 64.0]) - 3.0)
    np.testing.assert_allclose(kd, 2.0 * np.sqrt(2.0 * 2.0 * np.array([16.0, 64.0])) - 1.0)


@pytest.mark.parametrize('w', [4.0, 8.0, 12.0])
def test_table_gains_give_a_critically_damped_response(w):
    # closed loop xdd + (1 + kd) xd + kp x = 0 must be (1 + w t) exp(-w t) from x0 = 1
    dt, T = 1e-3, 8.0 / w
    steps = int(round(T / dt))
    t = np.arange(steps + 1) * dt
    expected = (1 + w * t) * np.exp(-w * t)

    def run(kp, kd):
        return rk4(lambda s: np.array([s[1], -kp * s[0] - (1.0 + kd) * s[1]]),
                   [1.0, 0.0], dt, steps)[:, 0]

    x = run(*design.critical_damping_gains(w, m=1.0, b=1.0))
    assert np.max(np.abs(x - expected)) < 1e-6       # RK4 error ~ (w dt)^4
    assert x.min() > -1e-9                            # no overshoot
    # ignoring the plant damping (kd = 2 w) is visibly overdamped: the check discriminates
    x_wrong = run(w ** 2, 2 * w)
    assert np.max(np.abs(x_wrong - expected)) > 1e-2


def test_gains_from_natural_frequency_round_trip():
    kp, kd = design.gains_from_natural_frequency(3.0, 0.7, inertia=2.0, damping=0.5)
    assert (kp, kd) == pytest.approx((18.0, 2 * 0.7 * 3.0 * 2.0 - 0.5))
    w, zeta = design.natural_frequency_and_damping(kp, kd, m=2.0, b=0.5)
    assert (w, zeta) == pytest.approx((3.0, 0.7))
    with pytest.raises(ValueError, match='stiffness'):
        design.natural_frequency_and_damping(-1.0, 1.0)
    with pytest.raises(ValueError, match='w must be positive'):
        design.gains_from_natural_frequency(-3.0, 1.0)


# -- stability -------------------------------------------------------------------------------

def simulate_pid_mass(kp, ki, kd, m, b, d, T, dt=1e-3):
    """RK4 of m xdd + b xd = u - d, u = kp e + ki z + kd ed, e = 1 - x; returns e(t)."""
    def f(s):
        z, x, v = s
        e = 1.0 - x
        u = kp * e + ki * z + kd * (-v)
        return np.array([e, v, (u - d - b * v) / m])
    states = rk4(f, [0.0, 0.0, 0.0], dt, int(round(T / dt)))
    return 1.0 - states[:, 1]


def test_pid_ki_upper_bound_separates_convergence_from_divergence():
    m, b, kp, kd, d = 2.0, 0.5, 40.0, 6.0, 3.0
    bound = design.pid_ki_upper_bound(kp, kd, m, b)
    assert bound == pytest.approx((b + kd) * kp / m)
    # +-20 % around the bound: slowest roots -0.23 +- 4.3j and +0.20 +- 4.6j (1/s)
    e = simulate_pid_mass(kp, 0.8 * bound, kd, m, b, d, T=40.0)
    # decays (to zero: the integral removes the load's e_ss = d / kp = 0.075)
    assert np.abs(e[-2000:]).max() < 1e-2 * np.abs(e[:2000]).max()
    e = simulate_pid_mass(kp, 1.2 * bound, kd, m, b, d, T=40.0)
    assert np.abs(e[-2000:]).max() > 100.0 * np.abs(e[:2000]).max()    # grows
    assert design.is_pid_stable(kp, 0.8 * bound, kd, m, b)
    assert not design.is_pid_stable(kp, 1.2 * bound, kd, m, b)


def test_is_pid_stable_agrees_with_the_roots():
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(400):
        m, b = rng.uniform(0.2, 3.0), rng.uniform(-0.5, 1.0)
        kp, kd, ki = rng.uniform(-5, 50), rng.uniform(-2, 10), rng.uniform(0.01, 200)
        bound = (b + kd) * kp / m
        if abs(ki - bound) < 1e-3 * max(1.0, abs(bound)):
            continue
        roots = np.roots([m, b + kd, kp, ki])
        assert design.is_pid_stable(kp, ki, kd, m, b) == bool(np.all(roots.real < 0))
        checked += 1
    assert checked > 300
    # ki = 0 is PD: second-order conditions
    assert design.is_pid_stable(10.0, 0.0, 1.0, 1.0)
    assert not design.is_pid_stable(10.0, 0.0, -1.0, 1.0, b=0.5)


def test_pid_matrix_condition_seed000():
    Kp, Kv = np.array([100.0, 400.0]), np.array([20.0, 40.0])
    assert design.pid_matrix_bound(Kp, Kv) == pytest.approx(20.0 * 100.0)
    ok, not_ok = np.array([1500.0, 1900.0]), np.array([1500.0, 2100.0])
    assert design.pid_matrix_condition(Kp, Kv, ok)
    assert not design.pid_matrix_condition(Kp, Kv, not_ok)
    # unit-mass joints edd' + kv ed' + kp e' + ki e = 0: all stable when the condition holds
    for kp, kv, ki in zip(Kp, Kv, ok):
        assert np.all(np.roots([1.0, kv, kp, ki]).real < 0)
    # ... and it is only sufficient: joint 2 with ki = 2100 < 40 * 400 is still stable
    assert np.all(np.roots([1.0, Kv[1], Kp[1], not_ok[1]]).real < 0)
    # full symmetric matrices: eigenvalues count, not diagonals
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, -s], [s, c]])
    assert design.pid_matrix_condition(R @ np.diag(Kp) @ R.T, np.diag(Kv),
                                       R @ np.diag(ok) @ R.T)
    assert not design.pid_matrix_condition(R @ np.diag(Kp) @ R.T, np.diag(Kv),
                                           R @ np.diag(not_ok) @ R.T)
    # one joint, unit mass: the same as the scalar Routh-Hurwitz bound
    assert design.pid_matrix_bound([7.0], [3.0]) == pytest.approx(
        design.pid_ki_upper_bound(7.0, 3.0, 1.0))
    with pytest.raises(ValueError, match='symmetric'):
        design.pid_matrix_condition(np.array([[1.0, 2.0], [0.0, 1.0]]), Kv, ok)


def test_bandwidth_rule():
    assert design.max_bandwidth(20.0) == pytest.approx(10.0)
    assert design.check_bandwidth(10.0, 20.0)
    assert not design.check_bandwidth(10.1, 20.0)
    np.testing.assert_array_equal(design.check_bandwidth(np.array([5.0, 15.0]), 20.0),
                                  [True, False])


def test_pi_velocity_damping_and_frequency_seed002_example():
    # seed 002: Kp = 20, Ki = 100 is critically damped with s1 = s2 = -10
    assert design.pi_damping_ratio(20.0, 100.0) == pytest.approx(1.0)
    assert design.pi_natural_frequency(100.0) == pytest.approx(10.0)
    np.testing.assert_allclose(np.roots([1.0, 20.0, 100.0]), [-10.0, -10.0], atol=1e-6)
    zeta, w = design.pi_damping_ratio(20.0, 400.0), design.pi_natural_frequency(400.0)
    assert zeta == pytest.approx(0.5)
    roots = np.sort_complex(np.roots([1.0, 20.0, 400.0]))
    np.testing.assert_allclose(roots, np.sort_complex(
        [complex(-zeta * w, -w * np.sqrt(1 - zeta ** 2)),
         complex(-zeta * w, w * np.sqrt(1 - zeta ** 2))]))


# -- closed forms ----------------------------------------------------------------------------

@pytest.mark.parametrize('zeta', [0.0, 0.3, 1.0, 1.0 + 1e-9, 2.5])
def test_second_order_closed_form_matches_integration(zeta):
    w, e0, ed0, dt, T = 3.0, 1.5, -0.7, 1e-3, 4.0
    steps = int(round(T / dt))
    sim = rk4(lambda s: np.array([s[1], -2 * zeta * w * s[1] - w * w * s[0]]),
              [e0, ed0], dt, steps)[:, 0]
    t = np.arange(steps + 1) * dt
    np.testing.assert_allclose(design.second_order_error_response(t, w, zeta, e0, ed0), sim,
                               atol=1e-9)


def test_second_order_constants():
    w = 2.0
    # overdamped, unit error response: the seed's c1,2 = 1/2 +- zeta / (2 sqrt(zeta^2 - 1))
    zeta = 1.5
    kind, c1, c2, s1, s2 = design.second_order_error_constants(w, zeta)
    assert kind == 'overdamped'
    half = zeta / (2 * np.sqrt(zeta ** 2 - 1))
    assert (c1, c2) == pytest.approx((0.5 + half, 0.5 - half))
    assert (s1.real, s2.real) == pytest.approx(
        (-zeta * w + w * np.sqrt(zeta ** 2 - 1), -zeta * w - w * np.sqrt(zeta ** 2 - 1)))
    # critical: c1 = 1, c2 = w
    kind, c1, c2, _, _ = design.second_order_error_constants(w, 1.0)
    assert (kind, c1, c2) == ('critical', 1.0, pytest.approx(w))
    # underdamped: derived constants, c1 = e0, c2 = (ed0 + zeta w e0) / w_d
    zeta, e0, ed0 = 0.4, 0.8, 0.6
    kind, c1, c2, s1, _ = design.second_order_error_constants(w, zeta, e0, ed0)
    w_d = w * np.sqrt(1 - zeta ** 2)
    assert (kind, c1, c2, s1.imag) == ('underdamped', e0, pytest.approx((ed0 + zeta * w * e0)
                                                                        / w_d), pytest.approx(w_d))
    h = 1e-6
    e = design.second_order_error_response(np.array([0.0, h, -h]), w, zeta, e0, ed0)
    assert e[0] == pytest.approx(e0)
    assert (e[1] - e[2]) / (2 * h) == pytest.approx(ed0, rel=1e-6)
    with pytest.raises(ValueError, match='zeta'):
        design.second_order_error_constants(w, -0.1)


def test_first_order_response_and_settling_time():
    tau = 0.25
    t_s = design.settling_time_first_order(tau)
    assert t_s == pytest.approx(-math.log(0.02) * tau)
    assert 3.9 * tau < t_s < 4.0 * tau                 # seed: 3.9 tau ~ 4 tau
    assert design.first_order_error_response(t_s, tau) == pytest.approx(0.02)
    # nonhomogeneous form (P control on a ramp): e_ss + (e0 - e_ss) exp(-t / tau)
    assert design.first_order_error_response(tau, tau, e0=1.0, e_ss=0.2) == pytest.approx(
        0.2 + 0.8 * math.exp(-1.0))


def test_exact_second_order_settling_time():
    # critical: (1 + x) exp(-x) = 0.02 -> x = ln(50 (1 + x)), fixed-point iteration
    x = 5.0
    for _ in range(100):
        x = math.log(50.0 * (1.0 + x))
    w = 2.0
    assert design.settling_time_second_order_exact(w, 1.0) == pytest.approx(x / w, rel=1e-9)
    # underdamped: |e(T)| on the band, inside after, outside just before
    zeta = 0.5
    T = design.settling_time_second_order_exact(w, zeta)
    assert abs(design.second_order_error_response(T, w, zeta)) == pytest.approx(0.02, abs=1e-9)
    after = np.linspace(T + 1e-6, T + 20.0, 20001)
    assert np.abs(design.second_order_error_response(after, w, zeta)).max() <= 0.02
    assert abs(design.second_order_error_response(T - 1e-3, w, zeta)) > 0.02
    # overdamped: slow root dominates, t ~ ln(c1 / 0.02) / |s1|
    zeta = 3.0
    _, c1, _, s1, _ = design.second_order_error_constants(w, zeta)
    assert design.settling_time_second_order_exact(w, zeta) == pytest.approx(
        math.log(c1 / 0.02) / -s1.real, rel=1e-3)


@pytest.mark.parametrize('zeta', [0.2, 0.5, 0.7])
def test_settling_time_approximation_within_ten_percent(zeta):
    w = 5.0
    exact = design.settling_time_second_order_exact(w, zeta)
    assert design.settling_time_second_order(w, zeta) == pytest.approx(4.0 / (zeta * w))
    assert abs(4.0 / (zeta * w) - exact) / exact < 0.10


def test_overshoot_formula_matches_closed_form_minimum():
    w = 3.0
    t = np.linspace(0.0, 10.0, 200001)
    for zeta in (0.1, 0.5, 0.8):
        e = design.second_order_error_response(t, w, zeta)
        assert design.overshoot_second_order(zeta) == pytest.approx(-100.0 * e.min(), rel=1e-6)
        t_peak = math.pi / (w * math.sqrt(1 - zeta ** 2))
        assert t[np.argmin(e)] == pytest.approx(t_peak, abs=1e-4)
    for zeta in (1.0, 2.0):
        assert design.overshoot_second_order(zeta) == 0.0
        assert design.second_order_error_response(t, w, zeta).min() > -1e-12


# -- steady-state errors -------------------------------------------------------------------

def test_steady_state_error_formulas():
    # P velocity control on a ramp: first order, converges to c / kp
    c, kp = 0.5, 4.0
    assert design.steady_state_error_p_velocity_ramp(c, kp) == pytest.approx(0.125)
    assert design.first_order_error_response(10.0, 1 / kp, 0.0, 0.125) == pytest.approx(0.125)
    # PD under a constant load: m xdd + b xd = kp e - kd xd - d settles at e = d / kp
    kp, kd, d = 25.0, 10.0, 2.0
    sim = rk4(lambda s: np.array([s[1], kp * (1 - s[0]) - kd * s[1] - d]), [0.0, 0.0],
              1e-3, 8000)
    assert 1.0 - sim[-1, 0] == pytest.approx(design.steady_state_error_pd_disturbance(d, kp),
                                             abs=1e-7)
    # joint PD: Kp^-1 g, diagonal and matrix forms agree
    g = np.array([3.0, -1.0])
    np.testing.assert_allclose(design.steady_state_error_joint_pd([30.0, 10.0], g),
                               [0.1, -0.1])
    np.testing.assert_allclose(design.steady_state_error_joint_pd(np.diag([30.0, 10.0]), g),
                               [0.1, -0.1])


@pytest.mark.parametrize('zeta', [0.5, 1.0, 2.0])
def test_sampled_response_approaches_the_closed_form_as_o_w_dt(zeta):
    w, T = 10.0, 1.0
    gaps = []
    for dt in (1e-3, 1e-4):
        steps = int(round(T / dt))
        e = design.sampled_second_order_error_response(w, zeta, steps, dt)
        exact = design.second_order_error_response(np.arange(steps) * dt, w, zeta)
        gaps.append(np.abs(e - exact).max())
    assert gaps[0] < w * 1e-3                    # O(w dt)
    assert gaps[1] < 0.2 * gaps[0]               # first order in dt


def _delayed_pd_peak(kp, kd, tau, t_end, dt=2e-5):
    """|e| over the last quarter of e'' = -(kp e(t - tau) + kd e'(t - tau)), e(0) = 1 (semi-
    implicit Euler with a delay line of tau / dt steps)."""
    lag = int(round(tau / dt))
    e_hist = np.ones(lag + 1)
    v_hist = np.zeros(lag + 1)
    e, v, k, peak = 1.0, 0.0, 0, 0.0
    steps = int(t_end / dt)
    for i in range(steps):
        j = k % (lag + 1)                        # the oldest sample: lag steps ago
        a = -(kp * e_hist[j] + kd * v_hist[j])
        e_hist[j], v_hist[j] = e, v
        k += 1
        v += dt * a
        e += dt * v
        if i > 0.75 * steps:
            peak = max(peak, abs(e))
    return peak


@pytest.mark.parametrize('w, zeta', [(30.0, 1.0), (75.0, 1.0), (40.0, 0.5), (20.0, 2.0)])
def test_pd_delay_margin_separates_decay_from_growth(w, zeta):
    """A PD loop through a pure delay decays below tau_max and grows above it."""
    kp, kd = w * w, 2.0 * zeta * w
    tau = design.pd_delay_margin(kp, kd)
    t_end = 60.0 / w
    assert _delayed_pd_peak(kp, kd, 0.85 * tau, t_end) < 0.5
    assert _delayed_pd_peak(kp, kd, 1.15 * tau, t_end) > 1.0


def test_pd_delay_margin_closed_forms():
    # Critical damping: 0.6474 / w; a pure damper: pi / 2 / kd; no damping: none at all.
    w = np.array([10.0, 20.0, 77.5])
    wc = w * math.sqrt(2.0 + math.sqrt(5.0))
    np.testing.assert_allclose(design.pd_delay_margin(w * w, 2.0 * w),
                               np.arctan(2.0 * wc / w) / wc, rtol=1e-12)
    np.testing.assert_allclose(design.pd_delay_margin(w * w, 2.0 * w) * w, 0.6474, atol=1e-4)
    assert design.pd_delay_margin(0.0, 50.0) == pytest.approx(math.pi / 2 / 50.0)
    assert design.pd_delay_margin(400.0, 0.0) == 0.0
    with pytest.raises(ValueError):
        design.pd_delay_margin(0.0, 0.0)
    with pytest.raises(ValueError):
        design.pd_delay_margin(-1.0, 2.0)
