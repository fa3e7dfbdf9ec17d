"""Results table of a run against analytic responses (pure numpy, synthetic RunData).

The synthetic joint run: two joints sampled at 1 kHz for 5 s; controller A is active on
[0, 3.5) s and sees a 0.2 rad set-point step of joint 1 at t = 1 s, tracked with the
error response of a second-order system, zeta = 0.5 and w_n = 10 rad/s (seed 002, Modern
Robotics 11.2.2.2):

    e(tau) = e0 exp(-zeta w_n tau) (cos w_d tau + zeta / sqrt(1 - zeta^2) sin w_d tau),

so the overshoot is exp(-pi zeta / sqrt(1 - zeta^2)) = 16.3 %, the 2 % settling time lies
between the envelope bound minus half a period and the envelope bound
ln(1 / (0.02 sqrt(1 - zeta^2))) / (zeta w_n) = 0.811 s, and the integral of e^2 is
e0^2 (1 + 4 zeta^2) / (4 zeta w_n) = 0.004 rad^2 s (the response has decayed to 1e-6 rad by
the end of A's window, so the steady state is 0). Controller B is active on [3.5, 5] s with a
constant 1 mrad error and joint 2 held at its effort limit on [4, 4.25) s.
"""

import json
import math

import numpy as np
import pytest

from robot_control_py import results as res
from robot_control_py.recording import RunData

ZETA, WN, E0, DT = 0.5, 10.0, 0.2, 1e-3
LIMIT = np.array([87.0, 12.0])


def second_order_error(tau):
    wd = WN * math.sqrt(1 - ZETA ** 2)
    return E0 * np.exp(-ZETA * WN * tau) * (
        np.cos(wd * tau) + ZETA / math.sqrt(1 - ZETA ** 2) * np.sin(wd * tau))


def controller_states(t, active, loop_rate):
    n = t.size
    return {'t': t, 'active': active, 'error': np.zeros((n, 2)),
            'reference': np.zeros((n, 2)), 'feedback': np.zeros((n, 2)),
            'command': np.zeros((n, 2)), 'error_rms': np.zeros(n), 'error_max': np.zeros(n),
            'saturation_fraction': np.zeros(n), 'loop_rate': np.full(n, loop_rate),
            'cycles': np.arange(n), 'axis_names': ['j1', 'j2'], 'joint_names': ['j1', 'j2'],
            'law': 'test'}


def joint_run(events=True):
    t = np.arange(0.0, 5.0, DT)
    q0 = np.array([0.3, -0.5])
    ref = np.tile(q0, (t.size, 1))
    ref[t >= 1.0, 0] += E0
    e = np.zeros((t.size, 2))
    a = (t >= 1.0) & (t < 3.5)
    e[a, 0] = second_order_error(t[a] - 1.0)
    e[t >= 3.5, 0] = 1e-3
    tau = np.zeros((t.size, 2))
    tau[(t >= 4.0) & (t < 4.25), 1] = LIMIT[1]
    d = RunData(joint_names=['j1', 'j2'], t=t, q=ref - e, dq=np.zeros_like(e), tau=tau,
                ref_t=t.copy(), ref_q=ref, ref_dq=np.zeros_like(ref),
                ref_ddq=np.zeros_like(ref))
    tc = np.arange(0.0, 5.0, 0.01)
    d.controllers['A'] = controller_states(tc, tc < 3.5, 1000.0)
    d.controllers['B'] = controller_states(tc, tc >= 3.5, 500.0)
    if events:
        d.active_events = [(0.0, 'A'), (3.5, 'B')]
    return d


def by_name(results):
    return {r.controller: r for r in results}


def test_windows_from_events_and_from_active_flags():
    expected = [('A', 0.0, 3.5), ('B', 3.5, 5.0 - DT)]
    for events in (True, False):
        w = res.active_windows(joint_run(events))
        assert [x[0] for x in w] == ['A', 'B']
        np.testing.assert_allclose([x[1:] for x in w], [x[1:] for x in expected], atol=0.011)


def test_windows_are_clipped_to_the_scenario():
    w = res.active_windows(joint_run(), t_start=0.5, t_end=4.0)
    assert w == [('A', 0.5, 3.5), ('B', 3.5, 4.0)]


def test_step_response_metrics_match_the_second_order_theory():
    r = by_name(res.evaluate(joint_run(), 'joint', LIMIT))['A']
    assert r.steps == 1
    overshoot = 100 * math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA ** 2))
    assert r.overshoot == pytest.approx(overshoot, rel=2e-3)
    envelope = math.log(1 / (0.02 * math.sqrt(1 - ZETA ** 2))) / (ZETA * WN)
    half_period = math.pi / (WN * math.sqrt(1 - ZETA ** 2))
    assert envelope - half_period < r.settling_time <= envelope + DT
    assert abs(r.steady_state_error) < 1e-6
    ise = E0 ** 2 * (1 + 4 * ZETA ** 2) / (4 * ZETA * WN)
    # the sample mean is a left Riemann sum: the integral plus half the first sample
    assert r.rms == pytest.approx(math.sqrt((ise + E0 ** 2 * DT / 2) / 3.5), rel=2e-4)
    assert r.max == pytest.approx(E0)
    assert r.error_unit == 'rad' and r.active_time == pytest.approx(3.5)
    assert r.saturation_time == 0.0
    assert r.loop_rate == 1000.0 and r.sim_rate == pytest.approx(100.0, rel=0.01)


def test_constant_error_saturation_and_rest_steady_state():
    r = by_name(res.evaluate(joint_run(), 'joint', LIMIT))['B']
    assert r.steps == 0 and r.overshoot is None and r.settling_time is None
    assert r.rms == pytest.approx(1e-3) and r.max == pytest.approx(1e-3)
    assert r.steady_state_error == pytest.approx(1e-3)
    assert r.saturation_time == pytest.approx(0.25, abs=2 * DT)
    assert r.loop_rate == 500.0


def test_saturation_needs_the_limit():
    below = joint_run()
    below.tau[:, 1] *= 0.99
    assert by_name(res.evaluate(below, 'joint', LIMIT))['B'].saturation_time == 0.0


def test_step_detection_ignores_smooth_motion():
    d = joint_run()
    t = d.ref_t
    s = np.clip((t - 1.0) / 2.0, 0, 1)
    d.ref_q[:, 1] = 1.5 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)     # quintic, 1.5 rad
    d.ref_dq[:, 1] = 1.5 * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / 2.0
    steps = res.step_times(d)
    assert len(steps) == 1 and steps[0][0] == pytest.approx(1.0)
    assert steps[0][1].tolist() == [True, False]


def test_rest_steady_state_needs_a_final_rest():
    d = joint_run()
    moving = d.ref_t >= 3.5                     # still moving at the end of B's window
    d.ref_dq[moving, 1] = 0.1
    d.ref_q[moving, 1] += 0.1 * (d.ref_t[moving] - 3.5)
    assert by_name(res.evaluate(d, 'joint', LIMIT))['B'].steady_state_error is None


def cartesian_kinematics(q):
    """A Cartesian robot: the EE position is q, the sensor frame is the world frame."""
    return np.asarray(q, dtype=float)[:3], np.eye(3)


def task_run(frame='world', t_end=2.0):
    t = np.arange(0.0, t_end, DT)
    p_ref = np.array([0.4, 0.0, 0.3])
    offset = np.array([1e-3, 0.0, 2e-3])
    d = RunData(joint_names=['x', 'y', 'z'], t=t, q=np.tile(p_ref - offset, (t.size, 1)),
                dq=np.zeros((t.size, 3)), tau=np.zeros((t.size, 3)))
    d.task_t = t.copy()
    d.task_position = np.tile(p_ref, (t.size, 1))
    d.task_quaternion = np.tile([1.0, 0, 0, 0], (t.size, 1))
    d.task_twist = np.zeros((t.size, 6))
    d.task_wrench = np.zeros((t.size, 6))
    d.task_motion_axes = np.ones((t.size, 6), dtype=bool)
    force = t >= 1.0
    d.task_motion_axes[force, 2] = False       # z force controlled from 1 s
    d.task_wrench[force, 2] = -10.0
    d.wrench_t = t.copy()
    d.wrench = np.zeros((t.size, 6))
    d.wrench[force, 2] = -9.5
    d.wrench_frame = frame
    d.active_events = [(0.0, 'A'), (1.0, 'B')]
    return d


def test_task_errors_use_the_motion_axes_and_the_force_axes():
    rs = by_name(res.evaluate(task_run(), 'task', None, cartesian_kinematics))
    a, b = rs['A'], rs['B']
    assert a.error_unit == 'm'
    assert a.rms == pytest.approx(math.sqrt(5) * 1e-3)       # x and z in motion control
    assert b.rms == pytest.approx(1e-3)                      # z force controlled: x only
    assert a.force_rms is None
    assert b.force_rms == pytest.approx(0.5) and b.force_max == pytest.approx(0.5)
    assert b.steady_state_error == pytest.approx(1e-3)


def test_force_is_rotated_from_the_sensor_frame():
    d = task_run(frame='ft_sensor')
    d.wrench[:, 2] *= -1.0                     # sensor z axis points down

    def flipped(q):
        return np.asarray(q, dtype=float)[:3], np.diag([1.0, -1.0, -1.0])

    b = by_name(res.evaluate(d, 'task', None, flipped))['B']
    assert b.force_rms == pytest.approx(0.5)


def test_joint_scenario_also_reports_the_ee_error():
    d = joint_run()
    d.q = np.hstack([d.q, np.zeros((d.t.size, 1))])
    d.ref_q = np.hstack([d.ref_q, np.zeros((d.ref_t.size, 1))])
    d.ref_dq = np.zeros_like(d.ref_q)
    b = by_name(res.evaluate(d, 'joint', None, cartesian_kinematics))['B']
    assert b.ee_rms == pytest.approx(1e-3) and b.joint_rms == pytest.approx(1e-3)


def test_table_markdown_and_json():
    rs = res.evaluate(joint_run(), 'joint', LIMIT)
    rs[1].settling_time = math.inf
    text = res.format_table(rs)
    head = text.splitlines()[0]
    for col in ('controller', 'RMS err', 'max err', 'overshoot', 'settling 2%', 'e_ss',
                'saturated', 'loop rate'):
        assert col in head
    row_a = text.splitlines()[2]
    assert row_a.split()[0] == 'A' and '16.3' in row_a and '200 mrad' in row_a
    assert 'not settled' in text.splitlines()[3]
    md = res.format_table(rs, markdown=True).splitlines()
    assert md[1].startswith('|---') and md[2].startswith('| A |')
    doc = json.loads(res.to_json(rs, scenario='x'))
    assert doc['scenario'] == 'x'
    assert doc['controllers'][0]['overshoot'] == pytest.approx(rs[0].overshoot)
    assert doc['controllers'][1]['settling_time'] == 'inf'
    assert doc['controllers'][1]['overshoot'] is None


def test_push_recovery_is_a_second_order_error_response():
    """Pushed along y until t = 1 s, the EE returns with the zeta = 0.5 error response."""
    d = task_run(t_end=3.5)         # the response decays to 1e-7 m by the end
    d.task_motion_axes[:] = True
    d.task_wrench[:] = 0.0
    d.wrench[:] = 0.0
    t = d.t
    p_ref = d.task_position[0]
    q = np.tile(p_ref, (t.size, 1))
    push = (t >= 0.8) & (t < 1.0)
    q[push, 1] += 0.01 * (t[push] - 0.8) / 0.2           # displaced while pushed
    after = t >= 1.0
    q[after, 1] += second_order_error(t[after] - 1.0) * 0.01 / E0
    d.q = q
    d.active_events = [(0.0, 'impedance_controller')]
    [r] = res.evaluate(d, 'task', None, cartesian_kinematics, disturbances=[(0.8, 1.0)])
    assert r.pushes == 1 and r.steps == 0
    overshoot = 100 * math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA ** 2))
    assert r.overshoot == pytest.approx(overshoot, rel=2e-3)
    envelope = math.log(1 / (0.02 * math.sqrt(1 - ZETA ** 2))) / (ZETA * WN)
    half_period = math.pi / (WN * math.sqrt(1 - ZETA ** 2))
    assert envelope - half_period < r.settling_time <= envelope + DT
    assert r.max == pytest.approx(0.01) and abs(r.steady_state_error) < 1e-7
    # without the push the same run has no response to analyse
    [r] = res.evaluate(d, 'task', None, cartesian_kinematics)
    assert r.pushes == 0 and r.overshoot is None
