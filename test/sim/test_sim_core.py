"""SimCore (MuJoCo, no ROS) against rigid-body theory and the Pinocchio model."""

import math

import numpy as np
import pytest

from robot_control_py import names
from robot_control_py.spatial import transform_wrench
from robot_sim_py.sim_core import SimCore, SimDiverged


def bare(*args, **kwargs):
    """The plant alone: these tests drive it where the protective stop would brake
    (free fall, saturation, a hard press); test/safety tests the stop."""
    return SimCore(*args, safety=False, **kwargs)


@pytest.fixture(scope='module')
def panda():
    return bare('panda')


def _random_state(sim, rng):
    r = sim.robot
    lo, hi = np.maximum(r.lower, -np.pi) + 0.1, np.minimum(r.upper, np.pi) - 0.1
    return rng.uniform(lo, hi), rng.uniform(-1.0, 1.0, sim.n)


@pytest.mark.parametrize('robot', ['panda', 'ur5', 'double_pendulum'])
def test_zero_torque_first_step_matches_pinocchio_forward_dynamics(robot):
    sim = bare(robot)
    dyn, dt = sim.dyn, sim.period
    B = np.diag(sim.robot.damping)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q0, dq0 = _random_state(sim, rng)
        sim.reset(q0, dq0)
        sim.step(np.zeros(sim.n))
        ddq = dyn.forward_dynamics(q0, dq0, np.zeros(sim.n))   # M^-1 (0 - h - b dq)
        np.testing.assert_allclose(sim.acceleration(), ddq, rtol=1e-8,
                                   atol=1e-9 * max(1.0, np.abs(ddq).max()))
        # Implicit-fast Euler treats the joint damping implicitly:
        # dq1 = dq0 + dt (M + dt B)^-1 (tau - h - B dq0), q1 = q0 + dt dq1.
        M, h = dyn.mass(q0), dyn.nle(q0, dq0)
        dq1 = dq0 + dt * np.linalg.solve(M + dt * B, -h - B @ dq0)
        s = sim.state()
        np.testing.assert_allclose(s.dq, dq1, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(s.q, q0 + dt * dq1, rtol=1e-12, atol=1e-12)
        assert s.t == pytest.approx(dt)
        np.testing.assert_array_equal(s.tau, 0.0)


def test_state_is_a_read_only_snapshot(panda):
    panda.reset()
    s = panda.state()
    assert panda.joint_names == panda.robot.joint_names and len(s.q) == panda.n == 7
    np.testing.assert_array_equal(s.q, panda.robot.home)
    with pytest.raises(ValueError):
        s.q[0] = 1.0
    panda.step(np.zeros(7))
    np.testing.assert_array_equal(s.q, panda.robot.home)   # old snapshot unchanged
    assert panda.state().t == pytest.approx(panda.period)


def test_efforts_saturate_at_the_urdf_limits_and_the_state_shows_it(panda):
    panda.reset()
    limit = panda.robot.effort_limit
    cmd = np.array([2.0, -2.0, 0.5, -3.0, 1.5, -0.2, 10.0]) * limit
    panda.step(cmd)
    tau = panda.state().tau
    np.testing.assert_array_equal(tau, np.clip(cmd, -limit, limit))
    np.testing.assert_array_equal(panda.saturated, np.abs(cmd) >= limit)
    # Below the limits the applied torque is the command, to the bit.
    cmd = 0.3 * limit
    panda.step(cmd)
    np.testing.assert_array_equal(panda.state().tau, cmd)
    assert not panda.saturated.any()


def test_bad_commands_are_refused_and_change_nothing(panda):
    panda.reset()
    before = panda.state()
    steps = panda.steps
    for bad in (np.zeros(6), np.zeros(8), [np.nan] * 7, [0, 0, np.inf, 0, 0, 0, 0],
                np.zeros((7, 1))):
        with pytest.raises(ValueError):
            panda.step(bad)
    after = panda.state()
    assert panda.steps == steps and after.t == before.t
    np.testing.assert_array_equal(after.q, before.q)
    with pytest.raises(ValueError, match='outside its limits'):
        panda.reset(np.full(7, 10.0))
    with pytest.raises(ValueError, match='unknown configuration'):
        panda.reset('sideways')
    with pytest.raises(ValueError, match='command_mode'):
        panda.set_command_mode('position')
    with pytest.raises(ValueError, match='unknown body'):
        panda.apply_wrench(np.zeros(6), 1.0, body='nose')
    with pytest.raises(ValueError, match='timestep'):
        SimCore('panda', timestep=-1.0)


def test_static_press_on_the_table_balances_the_joint_torques():
    """Static contact (seed 002, 11.5): tau - g(q) = J^T(q) F_tip, F_tip at the EE."""
    probe = bare('panda')
    dyn = probe.dyn
    z_ee = dyn.ee_pose(probe.robot.home).translation[2]
    # Table 2 cm below the EE sphere's bottom: the arm must come down onto it.
    offset = z_ee - probe.robot.spec.contact_radius - 0.02
    sim = bare('panda', surface='table', surface_offset=offset)
    push = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0])   # desired F_tip, world, at the EE
    for _ in range(3000):
        s = sim.state()
        sim.step(dyn.gravity(s.q) + dyn.jacobian(s.q).T @ push - 2.0 * s.dq)
    s = sim.state()
    assert np.abs(s.dq).max() < 1e-4                     # it is at rest
    F = sim.wrench_world()
    J, g = dyn.jacobian(s.q), dyn.gravity(s.q)
    # Residual = M ddq + h - g + damping terms at |dq| < 1e-4: below 1e-3 N m.
    np.testing.assert_allclose(s.tau - g, J.T @ F, atol=1e-3)
    # Frictionless table, contact point straight below the EE: F_tip = [0 0 -20 0 0 0].
    np.testing.assert_allclose(F, push, atol=0.02)
    # The sensor frame reading is the same wrench, rotated and moved to the flange.
    d = sim.data
    R = d.site_xmat[sim.model.site(names.FT_SITE).id].reshape(3, 3)
    p_s = d.site_xpos[sim.model.site(names.FT_SITE).id]
    p_e = d.site_xpos[sim.model.site(names.EE_SITE).id]
    np.testing.assert_allclose(transform_wrench(sim.wrench(), R, p_s, p_e), F, atol=1e-9)
    # The EE sphere rests on the table.
    assert sim.ee_position()[2] == pytest.approx(offset + probe.robot.spec.contact_radius,
                                                 abs=2e-3)


def test_free_motion_reads_zero_wrench(panda):
    panda.reset()
    for _ in range(200):
        panda.step(np.full(7, 3.0))
    np.testing.assert_array_equal(panda.wrench(), 0.0)
    assert np.abs(panda.state().dq).max() > 0.1          # it did move (tool accelerated)


def test_safe_hold_keeps_the_end_effector_within_1_mm_for_2_s():
    sim = bare('panda')
    dq0 = np.full(7, 0.005)             # a slow drift at the moment the watchdog trips
    sim.reset(dq=dq0)
    start = sim.ee_position()
    worst = 0.0
    for _ in range(2000):
        sim.step(None)
        worst = max(worst, np.linalg.norm(sim.ee_position() - start))
    assert sim.holding
    # Damping Kd = 20 diag(M(home)): the slowest mode of M^-1 Kd decays at 20 * 0.51 =
    # 10 rad/s (eigenvalues of M^-1 diag(M) at home: 0.51 ... 3.9), so the joints stop
    # within about |dq0| / 10 = 0.5 mrad; at 0.6-0.9 m of reach that is below 1 mm.
    assert worst < 1e-3
    assert np.abs(sim.state().dq).max() < 1e-4
    # Without the hold the arm falls: the test can fail.
    sim.reset(dq=dq0)
    for _ in range(2000):
        sim.step(np.zeros(7))
    assert np.linalg.norm(sim.ee_position() - start) > 0.05


def test_velocity_mode_tracks_a_constant_joint_velocity():
    sim = bare('panda', command_mode='velocity', velocity_bandwidth=20.0)
    dyn, dt = sim.dyn, sim.period
    q0 = sim.robot.home
    cmd = np.array([0.2, -0.1, 0.1, 0.2, -0.3, 0.2, 0.4])
    sim.step(cmd)
    # The servo tau = g + b dq_cmd + kv (dq_cmd - dq), kv = 2 pi 20 M_jj(home), its -kv dq
    # and the joint damping taken implicitly: from rest at home (g cancels h exactly),
    # dq1 = dt (M + dt (B + Kv))^-1 (B + Kv) dq_cmd.
    np.testing.assert_allclose(sim.kv, 2 * math.pi * 20.0 * dyn.mass(q0).diagonal())
    BK = np.diag(sim.robot.damping + sim.kv)
    dq1 = dt * np.linalg.solve(dyn.mass(q0) + dt * BK, BK @ cmd)
    np.testing.assert_allclose(sim.state().dq, dq1, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(sim.state().tau, dyn.gravity(q0) + BK @ cmd, rtol=1e-9)
    for k in range(299):
        sim.step(cmd)
    # After 0.3 s only the Coriolis and inertia-change disturbance / kv is left.
    np.testing.assert_allclose(sim.state().dq, cmd, rtol=0.02, atol=2e-3)
    assert not sim.saturated.any()
    # Velocity commands are clipped to the URDF velocity limits.
    vlim = sim.robot.velocity_limit
    assert np.all(np.isfinite(vlim))
    taus = []
    for scale in (1.5, 1.0, 0.9):
        sim.reset()
        sim.step(vlim * scale)
        taus.append(sim.state().tau)
    np.testing.assert_array_equal(taus[0], taus[1])
    assert not np.array_equal(taus[1], taus[2])


def test_push_with_apply_wrench_is_read_by_the_sensor_and_ends_after_duration():
    sim = bare('panda')
    push = np.array([0.0, 5.0, 0.0, 0.0, 0.0, 0.3])
    sim.apply_wrench(push, duration=0.05)
    start = sim.ee_position()
    for _ in range(10):
        sim.step(None)
    # The EE applies minus the push to whoever pushes (F_tip = -F_ext).
    # (The push's moment arm lags one step behind the arm's rotation: 1e-5 N m.)
    np.testing.assert_allclose(sim.wrench_world(), -push, atol=1e-5)
    for _ in range(60):
        sim.step(None)
    assert not sim.pushing
    np.testing.assert_array_equal(sim.wrench(), 0.0)
    assert sim.ee_position()[1] - start[1] > 1e-4        # it moved along +y


def test_sensor_bias_noise_and_low_pass_filter():
    """Noise std, bias and the first-order filter's noise gain sqrt(a / (2 - a))."""
    bias = [1.0, -2.0, 0.5, 0.01, 0.02, -0.03]
    n = 4000
    raw = bare('double_pendulum', wrench_noise_std=0.5, wrench_bias=bias, seed=3)
    fil = bare('double_pendulum', wrench_noise_std=0.5, wrench_bias=bias, seed=3,
               wrench_filter_cutoff=20.0)
    a, b = [], []
    for _ in range(n):
        raw.step(None)
        fil.step(None)
        a.append(raw.wrench())
        b.append(fil.wrench())
    a, b = np.array(a), np.array(b)
    # Means: the bias (true wrench is 0 in free space), within 4 standard errors.
    np.testing.assert_allclose(a.mean(axis=0), bias, atol=4 * 0.5 / math.sqrt(n))
    np.testing.assert_allclose(a.std(axis=0), 0.5, rtol=0.06)
    alpha = 1.0 - math.exp(-2.0 * math.pi * 20.0 * raw.period)
    expected = 0.5 * math.sqrt(alpha / (2.0 - alpha))
    np.testing.assert_allclose(b[200:].std(axis=0), expected, rtol=0.15)
    np.testing.assert_array_equal(raw.exact_wrench(), 0.0)
    with pytest.raises(ValueError, match='wrench_bias'):
        raw.configure_sensor(bias=[1.0, 2.0])


def test_divergence_stops_the_sim_and_reset_recovers():
    sim = bare('panda')
    for _ in range(5):
        sim.step(np.zeros(7))
    good = sim.state()
    sim.data.qvel[3] = np.nan                     # the test hook: corrupt the state
    with pytest.raises(SimDiverged, match='diverged'):
        sim.step(np.zeros(7))
    assert sim.diverged and 'reset' in sim.message
    np.testing.assert_array_equal(sim.state().q, good.q)   # frozen at the last good state
    with pytest.raises(SimDiverged):
        sim.step(np.zeros(7))
    sim.reset('home')
    assert not sim.diverged and sim.message == ''
    for _ in range(100):
        sim.step(None)
    assert np.all(np.isfinite(sim.state().q))
    np.testing.assert_allclose(sim.state().q, sim.robot.home, atol=1e-6)


def test_pause_blocks_step_unless_forced(panda):
    panda.reset()
    panda.pause()
    try:
        assert panda.step(np.zeros(7)) is False
        assert panda.state().t == 0.0
        assert panda.step(np.zeros(7), force=True) is True
        assert panda.state().t == pytest.approx(panda.period)
    finally:
        panda.resume()
    assert panda.step(np.zeros(7), substeps=4)
    assert panda.state().t == pytest.approx(5 * panda.period)
