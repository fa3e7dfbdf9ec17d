"""PNG plots of a run (matplotlib Agg, synthetic RunData)."""

import struct

import numpy as np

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
