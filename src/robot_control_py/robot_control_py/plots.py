"""PNG plots of a run (matplotlib, Agg backend: no display needed).

Each function takes a :class:`~robot_control_py.recording.RunData` (sim time, s) and writes
one PNG; :func:`make_plots` writes all that the data supports. The time axis is the sim
time relative to ``t0`` (the scenario start); the windows in which each controller was
active are shaded and labelled. How they are drawn:

* references are drawn as the zero-order hold the controller used: each set-point held
  until the next one arrived (a staircase, :func:`~robot_control_py.quality.zoh_steps`),
  in a solid dark line, so that a 500 Hz reference against 1 kHz states reads as a line
  and not as a band of dashes;
* measured signals break at gaps in the recording (more than 1.5 sample periods,
  :func:`~robot_control_py.quality.break_gaps`) instead of bridging them with a straight
  line;
* errors are drawn at the instants a new set-point took effect when the reference is
  slower than the states (:func:`fresh_samples`): against a 500 Hz reference, the held
  set-point's error alternates from one 1 kHz state to the next by the reference's motion
  in a millisecond, which drawn at every state fills a band;
* legends sit below the panels, outside the data.

The plots:

* ``joints.png``: measured position per joint, rad, and the joint set-point (joint
  scenarios; a task scenario has none to draw);
* ``task.png``: EE position set-point vs measured (from forward kinematics), m, world frame;
* ``error.png``: tracking error per joint (rad) or EE position error (mm);
* ``orientation.png`` (task scenarios whose kinematics give the EE rotation): the EE
  orientation error ``log(R_ref R^T)`` per world axis and its norm, mrad (seed 000: the
  SO(3) counterpart of ``x_d - x``), on the rotation axes the reference controls;
* ``efforts.png``: applied joint torques with the effort limits (N m);
* ``wrench.png``: measured F/T force (world frame when kinematics are given) and the
  desired contact force, N (the force the end effector applies to the environment);
* ``contact.png`` (task runs with force-controlled axes): the force along the push direction,
  set against measured, with touchdown, release and lift-off marked, on a scale set by the
  set force (up to 2x) so that a spike does not swamp it (spikes beyond are clipped and
  their peak written on the plot); below it, the friction ratio ``|f_t| / f_n`` in contact.
"""

import math
import os

import numpy as np

from . import quality
from . import results as res
from .spatial import quaternion_matrix, so3_error

#: References: drawn under the measured line, wider and lighter, so that both show when
#: the tracking is good.
REFERENCE_COLOR = '#ff7f0e'
REFERENCE_STYLE = {'lw': 2.0, 'alpha': 0.55, 'zorder': 1}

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
    # 'tight' keeps the legends placed below the panels (outside the figure box)
    fig.savefig(path, dpi=90, bbox_inches='tight')
    plt.close(fig)
    return path


def _legend(fig, axes, ncol=None):
    """One legend for the figure, below the panels (outside the data); none if no label."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if labels:
        fig.legend(handles, labels, loc='upper center', bbox_to_anchor=(0.5, 0.0),
                   ncol=ncol or min(len(labels), 8), fontsize=7, frameon=False)


def _period(t):
    """Median sample spacing of ``t`` (s); inf with fewer than two samples."""
    u = np.unique(t)
    return float(np.median(np.diff(u))) if u.size > 1 else math.inf


def measured(ax, t, y, t0=0.0, gaps_of=None, **kw):
    """Plot ``y(t)`` with a break (NaN) at every gap above 1.5 sample periods; returns the
    line. ``gaps_of``: the series whose gaps count (``t`` is a subset of it, e.g. the
    states at which a new set-point took effect); default ``t``."""
    if gaps_of is None:
        tb, yb = quality.break_gaps(t, y, max_gap=quality.GAP_FACTOR * _period(t))
    else:
        src = np.asarray(gaps_of, dtype=float)
        last = src[:-1][np.diff(src) > quality.GAP_FACTOR * _period(src)]
        at = np.unique(np.searchsorted(t, last, side='right'))
        at = at[(at > 0) & (at < len(t))]
        y = np.asarray(y, dtype=float)
        tb = np.insert(np.asarray(t, dtype=float), at, 0.5 * (t[at - 1] + t[at]))
        yb = np.insert(y, at, np.nan, axis=0)
    return ax.plot(tb - t0, yb, **kw)[0]


def reference(ax, t, y, t_end=None, t0=0.0, label='set-point', **kw):
    """Plot the zero-order hold of samples ``y(t)``: each held until the next sample (the
    last until ``t_end``), as the explicit staircase; returns the line."""
    x, ys = quality.zoh_steps(t, y, t_end)
    kw.setdefault('color', REFERENCE_COLOR)
    for key, value in REFERENCE_STYLE.items():
        kw.setdefault(key, value)
    return ax.plot(x - t0, ys, label=label, **kw)[0]


def fresh_samples(t, ref_t):
    """Indices of the states at which a new set-point took effect (the first state at or
    after each reference stamp), when the reference comes regularly and slower than the
    states; else every state (an irregular reference, e.g. a generator starved in real
    time, is held for long stretches: the error is drawn at every state then).

    Parameters
    ----------
    t : ndarray, shape (N,)
        State times, s (sorted).
    ref_t : ndarray, shape (M,)
        Reference times, s (sorted).

    Returns
    -------
    ndarray of int
    """
    t, ref_t = np.asarray(t, dtype=float), np.asarray(ref_t, dtype=float)
    if t.size < 2 or ref_t.size < 2 or _period(ref_t) <= 1.5 * _period(t):
        return np.arange(t.size)
    spacing = np.diff(np.unique(ref_t))
    held = spacing[spacing > quality.GAP_FACTOR * np.median(spacing)].sum()
    if held > 0.1 * spacing.sum():          # held longer than its period for 10 % of the time
        return np.arange(t.size)
    idx = np.searchsorted(t, ref_t - 1e-9, side='left')
    return np.unique(idx[idx < t.size])


def _t_end(data):
    return float(data.t[-1]) if data.t.size else None


def plot_joints(data, path, t0=0.0, windows=(), kind='joint'):
    """Measured position per joint (rad) and, in joint scenarios, the joint set-point."""
    return _save(_pyplot(), joints_figure(data, t0, windows, kind), path)


def joints_figure(data, t0=0.0, windows=(), kind='joint'):
    """The figure of :func:`plot_joints` (not saved)."""
    plt = _pyplot()
    n = data.q.shape[1]
    with_ref = kind == 'joint' and data.ref_t.size > 0
    fig, axes = _grid(plt, n, 'joint positions: set-point (held) vs measured' if with_ref
                      else 'joint positions (measured)')
    for j, ax in enumerate(axes):
        measured(ax, data.t, data.q[:, j], t0, lw=1.0, label='measured')
        if with_ref and j < data.ref_q.shape[1]:
            reference(ax, data.ref_t, data.ref_q[:, j], _t_end(data), t0)
        name = data.joint_names[j] if j < len(data.joint_names) else f'joint {j + 1}'
        ax.set_ylabel(f'{name} [rad]', fontsize=8)
    _legend(fig, axes)
    _shade(axes, windows, t0)
    return fig


def plot_task(data, path, kinematics, t0=0.0, windows=(), kind='joint'):
    """EE position set-point vs measured, x/y/z panels (m, world frame)."""
    plt = _pyplot()
    p = res.ee_positions(data.q, kinematics)
    if kind == 'joint' and data.ref_t.size:
        ref_t, ref_p = data.ref_t, res.ee_positions(data.ref_q, kinematics)
    else:
        ref_t, ref_p = data.task_t, data.task_position
    fig, axes = _grid(plt, 3, 'end-effector position: set-point (held) vs measured')
    for i, ax in enumerate(axes):
        measured(ax, data.t, p[:, i], t0, lw=1.0, label='measured')
        if ref_t.size:
            reference(ax, ref_t, ref_p[:, i], _t_end(data), t0)
        ax.set_ylabel(f'{"xyz"[i]} [m]')
    _legend(fig, axes)
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def orientation_error(data, kinematics):
    """EE orientation error ``log(R_ref R^T)`` at the joint-state times, rad, world frame,
    shape (N, 3), with the set-point held between samples; NaN before the first one and
    where the reference does not control the rotation (its motion axes 3-5 all off).

    ``kinematics`` must have ``ee_pose(q) -> (p, R)`` (see
    :class:`~robot_control_py.results.Kinematics`)."""
    e = np.full((data.t.size, 3), np.nan)
    if data.task_t.size == 0 or data.t.size == 0:
        return e
    quat = res.held(data.task_t, data.task_quaternion, data.t)
    axes = res.held(data.task_t, data.task_motion_axes[:, 3:].astype(float), data.t)
    for k in range(data.t.size):
        if not (np.all(np.isfinite(quat[k])) and np.all(np.isfinite(data.q[k]))):
            continue
        if not np.any(axes[k] > 0.5):
            continue
        _, R = kinematics.ee_pose(data.q[k])
        e[k] = so3_error(quaternion_matrix(quat[k]), R)
    return e


def plot_orientation(data, path, kinematics, t0=0.0, windows=()):
    """EE orientation error per world axis and its norm (mrad). Returns the path, or None
    when there is no task reference or the kinematics give no EE rotation."""
    if data.task_t.size == 0 or not hasattr(kinematics, 'ee_pose'):
        return None
    k = fresh_samples(data.t, data.task_t)
    t = data.t[k]
    e = orientation_error(data, kinematics)[k] * 1e3
    if not np.isfinite(e).any():
        return None
    plt = _pyplot()
    fig, axes = _grid(plt, 1, 'end-effector orientation error log(R_ref R^T), world frame',
                      height=3.0)
    ax = axes[0]
    for i in range(3):
        measured(ax, t, e[:, i], t0, data.t, lw=0.9, color=_COLORS[i], label=f'r{"xyz"[i]}')
    measured(ax, t, np.linalg.norm(e, axis=1), t0, data.t, lw=1.0, color='k', label='|e_R|')
    ax.axhline(0.0, color='k', lw=0.5)
    ax.set_ylabel('orientation error [mrad]')
    _legend(fig, axes)
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def plot_error(data, path, t0=0.0, windows=(), kind='joint', kinematics=None):
    """Tracking error: per joint (rad) for joint scenarios, EE position (mm) for task ones."""
    plt = _pyplot()
    fig, axes = _grid(plt, 1, 'tracking error', height=3.0)
    ax = axes[0]
    if kind == 'joint':
        e = res.joint_error(data)
        k = fresh_samples(data.t, data.ref_t)
        for j in range(e.shape[1]):
            name = data.joint_names[j] if j < len(data.joint_names) else f'joint {j + 1}'
            measured(ax, data.t[k], e[k, j], t0, data.t, lw=0.9,
                     color=_COLORS[j % len(_COLORS)], label=name)
        ax.set_ylabel('q_ref - q [rad]')
    else:
        e = res.ee_error(data, kinematics, kind) * 1e3
        k = fresh_samples(data.t, data.task_t)
        for i in range(3):
            measured(ax, data.t[k], e[k, i], t0, data.t, lw=0.9, label='xyz'[i])
        ax.set_ylabel('p_ref - p [mm]')
    ax.axhline(0.0, color='k', lw=0.5)
    _legend(fig, axes)
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def plot_efforts(data, path, effort_limit=None, t0=0.0, windows=()):
    """Applied joint torques, one panel per joint, with +-effort limits (N m)."""
    plt = _pyplot()
    n = data.tau.shape[1]
    fig, axes = _grid(plt, n, 'applied joint torques and effort limits')
    for j, ax in enumerate(axes):
        measured(ax, data.t, data.tau[:, j], t0, lw=0.9)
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
                              'measured vs desired (held)')
    t_end = float(data.wrench_t[-1]) if data.wrench_t.size else None
    for i, ax in enumerate(axes):
        measured(ax, data.wrench_t, f[:, i], t0, lw=0.9, label='measured')
        if data.task_t.size:
            reference(ax, data.task_t, data.task_wrench[:, i], t_end, t0, label='desired')
        ax.set_ylabel(f'f{"xyz"[i]} [N]')
    _legend(fig, axes)
    _shade(axes, windows, t0)
    return _save(plt, fig, path)


def plot_contact(data, path, kinematics=None, t0=0.0, windows=()):
    """Force along the push direction: set vs measured, touchdown and lift-off marked (N).

    Returns the path, or None when the run has no force-controlled samples.
    """
    sig = res.contact_signals(data, kinematics)
    if sig is None:
        return None
    c = res.contact_metrics(sig['t'], sig['normal'], sig['desired'], sig['tangential'],
                            sig['speed'])
    plt = _pyplot()
    fig, axes = _grid(plt, 2, 'contact force along the push direction '
                              f'{np.round(sig["direction"], 3).tolist()}', height=2.6)
    t = sig['t'] - t0
    ax = axes[0]
    measured(ax, sig['t'], sig['normal'], t0, lw=0.9, label='measured')
    # the desired force is held at the state times already (res.contact_signals)
    ax.plot(*quality.zoh_steps(t, sig['desired']), color=REFERENCE_COLOR, lw=0.9,
            label='set')
    top = 2.0 * max(c.set_force, res.CONTACT_THRESHOLD)
    ax.set_ylim(min(-0.1 * top, float(np.nanmin(sig['normal'])) - 0.05 * top), top)
    if c.max_force > top:
        k = int(np.nanargmax(sig['normal']))
        ax.annotate(f'peak {c.max_force:.3g} N', xy=(t[k], top), xytext=(t[k], 0.85 * top),
                    fontsize=7, ha='center', arrowprops=dict(arrowstyle='->', lw=0.6))
    ax.set_ylabel('f . d [N]')
    ratio = np.where(sig['normal'] > res.CONTACT_THRESHOLD,
                     np.linalg.norm(sig['tangential'], axis=1)
                     / np.maximum(sig['normal'], 1e-9), np.nan)
    measured(axes[1], sig['t'], ratio, t0, lw=0.9, color=_COLORS[2])
    axes[1].set_ylim(0.0, max(1.0, float(np.nanmax(ratio)) if np.isfinite(ratio).any()
                              else 1.0))
    axes[1].set_ylabel('|f_t| / f_n')
    for name, when, color, y in (('touchdown', c.touchdown_time, 'g', 0.98),
                                 ('release', c.release_time, 'k', 0.98),
                                 ('lift-off', c.liftoff_time, 'r', 0.90)):
        if when is None:
            continue
        for a in axes:
            a.axvline(when - t0, color=color, ls=':', lw=0.9)
        ax.text(when - t0, y, f' {name}', transform=ax.get_xaxis_transform(),
                fontsize=7, va='top', color=color)
    _legend(fig, axes)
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
    out.append(plot_joints(data, os.path.join(folder, 'joints.png'), t0, windows, kind))
    if kinematics is not None:
        out.append(plot_task(data, os.path.join(folder, 'task.png'), kinematics, t0,
                             windows, kind))
    if kind == 'joint' or kinematics is not None:
        out.append(plot_error(data, os.path.join(folder, 'error.png'), t0, windows, kind,
                              kinematics))
    if kind == 'task' and kinematics is not None:
        path = plot_orientation(data, os.path.join(folder, 'orientation.png'), kinematics,
                                t0, windows)
        if path is not None:
            out.append(path)
    out.append(plot_efforts(data, os.path.join(folder, 'efforts.png'), effort_limit, t0,
                            windows))
    if data.wrench_t.size:
        out.append(plot_wrench(data, os.path.join(folder, 'wrench.png'), kinematics, t0,
                               windows))
        if kind == 'task':
            path = plot_contact(data, os.path.join(folder, 'contact.png'), kinematics, t0,
                                windows)
            if path is not None:
                out.append(path)
    return out
