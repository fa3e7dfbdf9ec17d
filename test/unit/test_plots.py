"""PNG plots of a run (matplotlib Agg, synthetic RunData)."""

import struct

import numpy as np
import pytest

from robot_control_py import plots
from robot_control_py.recording import RunData


def png_size(path):
    with open(path, 'rb') as f:
        head = f.read(24)
    assert head[:8] == b'\x89PNG\r\n\x1a\n', f'{path} is not a PNG'
    return struct.unpack('>II', head[16:24])


def run(n=7, wrench=False):
    t = np.arange(0.0, 1.0, 0.01)
    q = np.outer(np.sin(t), np.ones(n))
    d = RunData(joint_names=[f'j{k}' for k in range(n)], t=t, q=q, dq=np.zeros_like(q),
                tau=np.outer(np.cos(t), np.arange(n)), ref_t=t, ref_q=q + 0.01,
                ref_dq=np.zeros_like(q), ref_ddq=np.zeros_like(q))
    d.active_events = [(0.0, 'joint_pid_controller'), (0.5, 'computed_torque_controller')]
    if wrench:
        d.wrench_t = t
        d.wrench = np.zeros((t.size, 6))
        d.wrench[:, 2] = -10.0
        d.task_t = t
        d.task_position = q[:, :3]
        d.task_quaternion = np.tile([0.0, 0, 0, 1], (t.size, 1))
        d.task_twist = np.zeros((t.size, 6))
        d.task_wrench = d.wrench.copy()
        d.task_motion_axes = np.ones((t.size, 6), bool)
        d.wrench_frame = 'ft_sensor'
    return d


def kinematics(q):
    return np.asarray(q)[:3], np.diag([1.0, -1.0, -1.0])


def test_joint_run_without_kinematics_or_wrench(tmp_path):
    paths = plots.make_plots(run(), str(tmp_path), 'joint', effort_limit=[87.0] * 7)
    assert sorted(p.split('/')[-1] for p in paths) == ['efforts.png', 'error.png',
                                                       'joints.png']
    w, h = png_size(paths[0])
    assert w > 800 and h > 4 * 150          # 7 joints: 4 rows of 2 panels


def test_task_run_writes_task_and_wrench_plots(tmp_path):
    paths = plots.make_plots(run(3, wrench=True), str(tmp_path), 'task',
                             kinematics=kinematics)
    names = sorted(p.split('/')[-1] for p in paths)
    assert names == ['efforts.png', 'error.png', 'joints.png', 'task.png', 'wrench.png']
    for p in paths:
        png_size(p)


def test_no_samples_no_plots(tmp_path):
    assert plots.make_plots(RunData(), str(tmp_path)) == []


def axes():
    plt = plots._pyplot()
    fig, ax = plt.subplots()
    return plt, fig, ax


def test_a_reference_is_drawn_as_the_zero_order_hold_staircase():
    plt, fig, ax = axes()
    t = np.arange(0.0, 0.02, 0.002)                      # 500 Hz
    y = np.sin(50.0 * t)
    line = plots.reference(ax, t, y, t_end=0.021, t0=0.001)
    x, yd = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
    plt.close(fig)
    assert x.size == yd.size == 2 * t.size
    assert x[0::2].tolist() == pytest.approx((t - 0.001).tolist())      # each step starts
    assert x[1:-1:2].tolist() == pytest.approx(x[2::2].tolist())        # where the next does
    assert x[-1] == pytest.approx(0.020)                                 # held to t_end
    assert yd[0::2].tolist() == yd[1::2].tolist() == y.tolist()         # flat in between
    assert line.get_linestyle() == '-'                                   # no dashes


def test_measured_lines_break_at_gaps_instead_of_bridging_them():
    plt, fig, ax = axes()
    t = np.concatenate([np.arange(0, 10) * 1e-3, 0.05 + np.arange(0, 10) * 1e-3])
    line = plots.measured(ax, t, np.ones(t.size))
    y = np.asarray(line.get_ydata())
    plt.close(fig)
    assert y.size == t.size + 1 and np.isnan(y).sum() == 1 and np.isnan(y[10])


def test_the_joints_plot_has_a_set_point_only_where_one_exists():
    d = run()
    d.t = np.arange(0.0, 1.0, 0.001)
    d.q = np.outer(d.t, np.ones(7))
    d.ref_t = np.arange(0.0, 1.0, 0.002)
    d.ref_q = np.outer(d.ref_t, np.ones(7))
    for kind, labels in (('joint', ['measured', 'set-point']), ('task', ['measured'])):
        fig = plots.joints_figure(d, kind=kind)
        [legend] = fig.legends
        assert [x.get_text() for x in legend.get_texts()] == labels
        assert ('set-point' in fig.texts[0].get_text()) == (kind == 'joint')
        ref = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == 'set-point']
        assert len(ref) == (kind == 'joint')
        if ref:             # the held staircase: 2 points per set-point
            assert len(ref[0].get_xdata()) == 2 * d.ref_t.size
        plots._pyplot().close(fig)


def test_errors_are_drawn_where_a_new_set_point_took_effect():
    t = np.arange(0, 20) * 1e-3
    assert plots.fresh_samples(t, t[::2]).tolist() == list(range(0, 20, 2))
    assert plots.fresh_samples(t, t[::2] + 0.0004).tolist() == list(range(1, 20, 2))
    assert plots.fresh_samples(t, t).tolist() == list(range(20))


class PoseKinematics:
    """EE at q[:3]; rotation about z by q[0] rad."""

    def __call__(self, q):
        return np.asarray(q)[:3], np.eye(3)

    def ee_pose(self, q):
        c, s = np.cos(q[0]), np.sin(q[0])
        return np.asarray(q)[:3], np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_a_pose_task_gets_an_orientation_error_plot(tmp_path):
    d = run(3, wrench=True)
    yaw = d.q[:, 0] + 0.01                                # the reference leads by 10 mrad
    d.task_quaternion = np.column_stack([np.zeros((d.t.size, 2)), np.sin(yaw / 2),
                                         np.cos(yaw / 2)])
    e = plots.orientation_error(d, PoseKinematics())
    assert e[:, 2] == pytest.approx(np.full(d.t.size, 0.01), abs=1e-9)
    assert np.abs(e[:, :2]).max() < 1e-9
    d.task_motion_axes[:50, 3:] = False                   # rotation free: no error to draw
    assert np.isnan(plots.orientation_error(d, PoseKinematics())[:50]).all()
    paths = plots.make_plots(d, str(tmp_path), 'task', kinematics=PoseKinematics())
    assert 'orientation.png' in [p.split('/')[-1] for p in paths]
    png_size(str(tmp_path / 'orientation.png'))


def test_the_index_page_shows_the_table_the_quality_and_every_plot():
    from robot_control_py.launcher.html import index_html
    from robot_control_py.results import ControllerResult
    quality = {'table_lines': ['recording: 10 of 12 /joint_states (83.3 %)',
                               'recording INCOMPLETE: 1 topic(s) lost messages'],
               'recording_lines': ['recording: 10 of 12 /joint_states (83.3 %)'],
               'realtime_lines': ['real time NOT kept: 50 % of the commands in time'],
               'warning_lines': ['3 x WARN sim: safe hold <watchdog>']}
    page = index_html('joint_step <run>', 'desc', [ControllerResult('joint_pid_controller')],
                      ['a note'], quality, ['joints.png', 'error.png'], ['results.md'])
    assert page.startswith('<!DOCTYPE html>') and page.rstrip().endswith('</html>')
    for name in ('joints.png', 'error.png'):
        assert f'<img src="{name}"' in page
    assert '<td>joint_pid_controller</td>' in page and '<th>RMS err</th>' in page
    assert 'class="bad">recording INCOMPLETE' in page and '50 % of the commands' in page
    assert 'joint_step &lt;run&gt;' in page and '&lt;watchdog&gt;' in page
    assert '<a href="results.md">' in page


def test_a_subset_breaks_only_where_the_full_series_has_a_gap():
    plt, fig, ax = axes()
    full = np.concatenate([np.arange(0, 20), np.arange(40, 60)]) * 1e-3   # gap 19 -> 40 ms
    sub = full[::2]                                                       # every other state
    line = plots.measured(ax, sub, np.ones(sub.size), gaps_of=full)
    y = np.asarray(line.get_ydata())
    plt.close(fig)
    assert y.size == sub.size + 1 and np.isnan(y[10]) and np.isnan(y).sum() == 1


def test_an_irregular_reference_gets_its_error_drawn_at_every_state():
    t = np.arange(0, 1000) * 1e-3
    ref = np.concatenate([np.arange(0, 100, 2), np.arange(500, 600, 2), [900]]) * 1e-3
    assert plots.fresh_samples(t, ref).tolist() == list(range(1000))
