"""PNG plots of a run (matplotlib, Agg backend: no display needed).

Each function takes a :class:`~robot_control_py.recording.RunData` (sim time, s) and writes
one PNG; :func:`make_plots` writes all that the data supports. The time axis is the sim
time relative to ``t0`` (the scenario start); the windows in which each controller was
active are shaded and labelled.

* ``joints.png``: joint set-point (dashed) vs measured position per joint, rad;
* ``task.png``: EE position set-point vs measured (from forward kinematics), m, world frame;
* ``error.png``: tracking error per joint (rad) or EE position error (mm);
* ``efforts.png``: applied joint torques with the effort limits (N m);
* ``wrench.png``: measured F/T force (world frame when kinematics are given) and the
  desired contact force, N (the force the end effector applies to the environment).
"""

import math
import os

import numpy as np

from . import results as res

_COLORS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b', '#e377c2',
           '#7f7f7f', '#bcbd22', '#17becf')


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _shade(axes, windows, t0, label=True):
    """Shade the active-controller windows on every axis; label them on the first."""
    for k, (name, a, b) in enumerate(windows):
        for i, ax in enumerate(axes):
            ax.axvspan(a - t0, b - t0, color=_COLORS[k % len(_COLORS)], alpha=0.07, lw=0)
            if label and i == 0:
                ax.text((a + b) / 2 - t0, 1.0, name.replace('_controller', ''),
                        transform=ax.get_xaxis_transform(), ha='center', va='bottom',
                        fontsize=7)


def _grid(plt, n, title, height=1.8):
    cols = 1 if n <= 3 else 2
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, height * rows + 0.8),
                             sharex=True, squeeze=False)
    fig.suptitle(title)
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel('sim time [s]')
    return fig, flat[:n]


def _save(plt, fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_joints(data, path, t0=0.0, windows=()):
    """Joint set-point vs measured position, one panel per joint (rad)."""
    plt = _pyplot()
    n = data.q.shape[1]
    fig, axes = _grid(plt, n, 'joint positions: set-point (dashed) vs measured')
    for j, ax in enumerate(axes):
        ax.plot(data.t - t0, data.q[:, j], lw=1.0, label='measured')
        if data.ref_t.size and j < data.ref_q.shape[1]:
            ax.step(data.ref_t - t0, data.ref_q[:, j], where='post', ls='--', lw=1.0,
                    label='set-point')
        name = data.joint_names[j] if j < len(data.joint_names) else f'joint {j + 1}'
        ax.set_ylabel(f'{name} [rad]', fontsize=8)
    axes[0].legend(fontsize=7, loc='best')
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def plot_task(data, path, kinematics, t0=0.0, windows=(), kind='joint'):
    """EE position set-point vs measured, x/y/z panels (m, world frame)."""
    plt = _pyplot()
    p = res.ee_positions(data.q, kinematics)
    if kind == 'joint' and data.ref_t.size:
        ref_t, ref_p = data.ref_t, res.ee_positions(data.ref_q, kinematics)
    else:
        ref_t, ref_p = data.task_t, data.task_position
    fig, axes = _grid(plt, 3, 'end-effector position: set-point (dashed) vs measured')
    for i, ax in enumerate(axes):
        ax.plot(data.t - t0, p[:, i], lw=1.0, label='measured')
        if ref_t.size:
            ax.step(ref_t - t0, ref_p[:, i], where='post', ls='--', lw=1.0, label='set-point')
        ax.set_ylabel(f'{"xyz"[i]} [m]')
    axes[0].legend(fontsize=7, loc='best')
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def plot_error(data, path, t0=0.0, windows=(), kind='joint', kinematics=None):
    """Tracking error: per joint (rad) for joint scenarios, EE position (mm) for task ones."""
    plt = _pyplot()
    fig, axes = _grid(plt, 1, 'tracking error', height=3.0)
    ax = axes[0]
    if kind == 'joint':
        e = res.joint_error(data)
        for j in range(e.shape[1]):
            name = data.joint_names[j] if j < len(data.joint_names) else f'joint {j + 1}'
            ax.plot(data.t - t0, e[:, j], lw=0.9, color=_COLORS[j % len(_COLORS)], label=name)
        ax.set_ylabel('q_ref - q [rad]')
    else:
        e = res.ee_error(data, kinematics, kind) * 1e3
        for i in range(3):
            ax.plot(data.t - t0, e[:, i], lw=0.9, label='xyz'[i])
        ax.set_ylabel('p_ref - p [mm]')
    ax.axhline(0.0, color='k', lw=0.5)
    ax.legend(fontsize=7, ncol=4, loc='best')
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def plot_efforts(data, path, effort_limit=None, t0=0.0, windows=()):
    """Applied joint torques, one panel per joint, with +-effort limits (N m)."""
    plt = _pyplot()
    n = data.tau.shape[1]
    fig, axes = _grid(plt, n, 'applied joint torques and effort limits')
    for j, ax in enumerate(axes):
        ax.plot(data.t - t0, data.tau[:, j], lw=0.9)
        if effort_limit is not None and j < len(effort_limit):
            for s in (1, -1):
                ax.axhline(s * effort_limit[j], color='r', ls=':', lw=0.8)
        name = data.joint_names[j] if j < len(data.joint_names) else f'joint {j + 1}'
        ax.set_ylabel(f'{name} [N m]', fontsize=8)
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def plot_wrench(data, path, kinematics=None, t0=0.0, windows=()):
    """Measured contact force and the desired one (N); world frame when it can rotate it."""
    plt = _pyplot()
    f = data.wrench[:, :3]
    frame = data.wrench_frame or 'sensor'
    if data.wrench_frame not in ('', 'world') and kinematics is not None and data.t.size:
        q = res.held(data.t, data.q, data.wrench_t)
        f = np.array([kinematics(qk)[1] @ fk if np.all(np.isfinite(qk)) else fk * np.nan
                      for qk, fk in zip(q, f)]).reshape(-1, 3)
        frame = 'world'
    fig, axes = _grid(plt, 3, f'force the end effector applies ({frame} frame): '
                              'measured vs desired (dashed)')
    for i, ax in enumerate(axes):
        ax.plot(data.wrench_t - t0, f[:, i], lw=0.9, label='measured')
        if data.task_t.size:
            ax.step(data.task_t - t0, data.task_wrench[:, i], where='post', ls='--', lw=1.0,
                    label='desired')
        ax.set_ylabel(f'f{"xyz"[i]} [N]')
    axes[0].legend(fontsize=7, loc='best')
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def make_plots(data, folder, kind='joint', effort_limit=None, kinematics=None, t0=0.0,
               windows=None):
    """Write every plot the data supports into ``folder``; return the paths written.

    Parameters
    ----------
    data : RunData
    folder : str
    kind : {'joint', 'task'}
    effort_limit : array_like, shape (n,), optional
        N m.
    kinematics : callable, optional
        ``q -> (p_ee, R_sensor)`` (see :class:`robot_control_py.results.Kinematics`); needed
        for ``task.png`` and for task-space errors.
    t0 : float
        Sim time shown as 0, s.
    windows : list of (str, float, float), optional
        Active-controller windows (default from the data).
    """
    if windows is None:
        windows = res.active_windows(data)
    os.makedirs(folder, exist_ok=True)
    out = []
    if data.t.size == 0:
        return out
    out.append(plot_joints(data, os.path.join(folder, 'joints.png'), t0, windows))
    if kinematics is not None:
        out.append(plot_task(data, os.path.join(folder, 'task.png'), kinematics, t0,
                             windows, kind))
    if kind == 'joint' or kinematics is not None:
        out.append(plot_error(data, os.path.join(folder, 'error.png'), t0, windows, kind,
                              kinematics))
    out.append(plot_efforts(data, os.path.join(folder, 'efforts.png'), effort_limit, t0,
                            windows))
    if data.wrench_t.size:
        out.append(plot_wrench(data, os.path.join(folder, 'wrench.png'), kinematics, t0,
                               windows))
    return out
