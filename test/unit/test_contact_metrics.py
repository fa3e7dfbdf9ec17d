"""Contact metrics and the contact plot on a synthetic contact whose answers are known.

The synthetic contact, sampled at 1 kHz (t = k ms): the desired force along the push
direction ramps 0 -> 10 N over [1.0, 1.5] s, holds 10 N to 4.0 s and ramps down at 30 N/s
(to 0 at 4.333 s). The measured force is 0 before 1.2 s, a 14 N spike on [1.2, 1.25) s, then
exactly the desired force except for a lost contact (0 N) on [2.0, 2.1) s. So: touchdown at
1.2 s with a 14 N peak (40 % over the set 10 N); the error leaves the 5 % band last at
2.099 s (settling 0.9 s); 100 of the samples from touchdown to lift-off are lost; the release
(last sample at >= 9.5 N desired) is at 4.016 s. Between 2.5 and 3.5 s the end effector
slides at 5 cm/s with a tangential force of 0.3 times the normal one (elsewhere 0.1, at rest).
"""

import numpy as np
import pytest

from robot_control_py import plots
from robot_control_py import results as res
from robot_control_py.recording import RunData

T = np.arange(0, 6000) * 1e-3


def synthetic():
    desired = np.clip((T - 1.0) / 0.5, 0.0, 1.0) * 10.0
    down = T >= 4.0
    desired[down] = np.maximum(10.0 - 30.0 * (T[down] - 4.0), 0.0)
    measured = desired.copy()
    measured[T < 1.2] = 0.0
    measured[(T >= 1.2) & (T < 1.25)] = 14.0
    measured[(T >= 2.0) & (T < 2.1)] = 0.0
    sliding = (T >= 2.5) & (T < 3.5)
    speed = np.where(sliding, 0.05, 0.0)
    tangential = np.zeros((T.size, 3))
    tangential[:, 0] = np.where(sliding, 0.3, 0.1) * measured
    return measured, desired, tangential, speed


def test_contact_metrics_of_the_synthetic_contact():
    f, fd, ft, v = synthetic()
    c = res.contact_metrics(T, f, fd, ft, v)
    assert c.set_force == 10.0 and c.max_force == 14.0
    assert c.touchdown_time == pytest.approx(1.2)
    assert c.touchdown_peak == 14.0
    assert c.overshoot == pytest.approx(40.0)
    assert c.settling_time == pytest.approx(2.1 - 1.2)
    assert c.release_time == pytest.approx(4.016)
    assert c.liftoff_peak == pytest.approx(10.0 - 30.0 * 0.016)
    # lift-off: the last sample above 0.05 N (10 - 30 (t - 4) > 0.05 up to 4.331 s)
    assert c.liftoff_time == pytest.approx(4.331)
    k0, k1 = 1200, 4331
    assert c.contact_loss == pytest.approx(100 / (k1 - k0 + 1))
    kr = 4016
    err = fd[k0:kr + 1] - f[k0:kr + 1]
    expected = np.sqrt((np.sum((fd[1200:1250] - 14.0) ** 2) + 100 * 10.0 ** 2) / err.size)
    assert c.rms_error == pytest.approx(expected)
    assert c.friction_coefficient == pytest.approx(0.3)


def test_no_touchdown_and_a_clean_contact():
    f, fd, ft, v = synthetic()
    none = res.contact_metrics(T, np.full(T.size, 1.0), fd)
    assert none.touchdown_time is None and none.touchdown_peak is None
    assert none.set_force == 10.0 and none.max_force == 1.0
    assert 'no touchdown' in res.contact_summary(none)
    clean = res.contact_metrics(T, fd, fd)
    assert clean.overshoot == 0.0 and clean.settling_time == 0.0
    assert clean.rms_error == 0.0 and clean.contact_loss == 0.0
    assert clean.friction_coefficient is None            # no speed given
    stuck = fd.copy()
    stuck[3990:4017] = 0.0                               # still off at the release
    assert res.contact_metrics(T, stuck, fd).settling_time == float('inf')


def run_data(sensor_frame=False):
    """A task run whose F/T force (world, or sensor = world rotated by diag(1, -1, -1))
    is the synthetic contact pressing down (-z), x force-free, z force-controlled in
    [0.9, 4.5) s."""
    f, fd, ft, v = synthetic()
    n = T.size
    d = RunData(joint_names=['x', 'y', 'z'], t=T, q=np.zeros((n, 3)), dq=np.zeros((n, 3)),
                tau=np.zeros((n, 3)))
    d.active_events = [(0.0, 'hybrid_force_controller')]
    w = np.zeros((n, 6))
    w[:, 2] = -f
    w[:, 0] = ft[:, 0]
    if sensor_frame:
        w[:, 1:3] *= -1.0
        d.wrench_frame = 'ft_sensor'
    d.wrench_t, d.wrench = T.copy(), w
    d.task_t = T.copy()
    d.task_position = np.zeros((n, 3))
    d.task_quaternion = np.tile([0.0, 0, 0, 1], (n, 1))
    d.task_twist = np.zeros((n, 6))
    d.task_wrench = np.zeros((n, 6))
    d.task_wrench[:, 2] = -fd
    axes = np.ones((n, 6), bool)
    axes[(T >= 0.9) & (T < 4.5), 2] = False
    d.task_motion_axes = axes
    return d


def kinematics(q):
    return np.asarray(q)[:3], np.diag([1.0, -1.0, -1.0])


@pytest.mark.parametrize('sensor_frame', [False, True])
def test_results_report_the_contact_of_a_run(sensor_frame):
    data = run_data(sensor_frame)
    sig = res.contact_signals(data, kinematics if sensor_frame else None)
    np.testing.assert_allclose(sig['direction'], [0, 0, -1])
    f, fd, _, _ = synthetic()
    np.testing.assert_allclose(sig['normal'], f, atol=1e-12)
    np.testing.assert_allclose(sig['desired'], fd, atol=1e-12)
    (r,) = res.evaluate(data, 'task', kinematics=kinematics if sensor_frame else None)
    assert r.contact.touchdown_peak == 14.0
    assert r.contact.contact_loss == pytest.approx(100 / (4331 - 1200 + 1))
    assert r.contact.friction_coefficient is None          # the EE never moves here
    lines = res.notes([r], 'task')
    assert any('contact: set 10 N, touchdown peak 14 N (overshoot 40 %)' in x for x in lines)
    table = res.contact_table([r], markdown=True).splitlines()
    assert table[0].startswith('| controller | set [N] | touchdown peak [N]')
    assert table[2].split(' | ')[2] == '14'
    assert res.contact_table([res.ControllerResult('x')]) == ''
    doc = res.to_json([r])
    assert '"touchdown_peak": 14.0' in doc


def test_the_contact_plot_marks_the_phases(tmp_path):
    data = run_data()
    path = plots.plot_contact(data, str(tmp_path / 'contact.png'))
    with open(path, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'
    paths = plots.make_plots(data, str(tmp_path), 'task', kinematics=kinematics)
    assert 'contact.png' in [p.split('/')[-1] for p in paths]
    data.task_motion_axes[:] = True                       # no force control: no contact plot
    assert plots.plot_contact(data, str(tmp_path / 'none.png')) is None
