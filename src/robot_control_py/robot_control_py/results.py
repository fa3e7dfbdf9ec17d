"""Results of a run: per-controller tracking and step-response metrics, as a table.

Everything is computed from the recorded signals (:class:`~robot_control_py.recording.RunData`)
over the time windows in which each controller was the active one, with the response
metrics of :mod:`robot_control_py.metrics` (seed 002, Modern Robotics 11.2.1: overshoot,
2 % settling time, steady-state error of the error response):

* tracking error: joint scenarios use ``e = q_ref - q`` (rad, norm over the joints, with the
  set-point held between samples); task scenarios use the end-effector position error
  ``p_ref - p(q)`` (m, world frame) on the motion-controlled axes. When a forward-kinematics
  function is given, the EE position error is also computed for joint scenarios
  (``p(q_ref) - p(q)``), so that joint- and task-space laws can be compared on one scale;
* overshoot, settling time and steady-state error are defined for step responses: for every
  jump of the joint set-point inside a window, on each joint that jumped, from the jump to
  the next jump or the end of the window; the table shows the worst joint and step. Without
  a step but with an external push (impedance), the same metrics describe the recovery from
  the end of the push. Otherwise the steady-state error is the mean error over the final
  rest (set-point at rest), and overshoot / settling are not defined (None);
* saturation time: the time with at least one applied joint torque at its effort limit
  (``|tau_i| >= (1 - 1e-3) tau_max,i``, from /joint_states);
* loop rate: the median of the controller's own ``loop_rate`` (ControllerState), Hz, and
  the number of ControllerState messages per second of sim time;
* force error (task scenarios with force-controlled axes): desired minus measured force on
  those axes, N, world frame;
* contact (task scenarios with force-controlled axes, :func:`contact_metrics`): along the
  push direction ``d`` (the direction of the desired force), the touchdown (first measured
  force >= ``CONTACT_THRESHOLD``) and its peak force, overshoot and settling time, the RMS
  force error in contact, the fraction of the contact lost, the friction coefficient while
  sliding and the peak force after the force is released (lift-off).

Pure numpy; the forward kinematics is passed in (see :class:`Kinematics`).
"""

from dataclasses import asdict, dataclass, field
import json
import math
from typing import List, Optional

import numpy as np

from . import metrics

#: Fraction of the effort limit above which a torque counts as saturated.
SATURATION_MARGIN = 1e-3
#: Shortest window (s) that gets metrics.
MIN_WINDOW = 0.05
#: A push recovery starts at the largest error within this many s after the push ends.
PEAK_SEARCH = 0.5
#: Contact metrics: touchdown threshold (N, as the contact transitions' default), the force
#: below which the contact counts as lost (N), the settling band (fraction of the set
#: force), the touchdown peak window (s) and the tangential speed above which the end
#: effector slides (m/s).
CONTACT_THRESHOLD = 2.0
CONTACT_FLOOR = 0.05
FORCE_BAND = 0.05
TOUCHDOWN_WINDOW = 1.0
SLIDING_SPEED = 0.005


@dataclass
class ContactMetrics:
    """What happened at contact, along the push direction (see :func:`contact_metrics`).

    Attributes
    ----------
    set_force : float
        Largest desired force along the push direction, N.
    max_force : float
        Largest measured force along it, N.
    touchdown_time, liftoff_time : float or None
        First sample at or above ``threshold`` and last one above ``floor``, s.
    touchdown_peak : float or None
        Largest force in the ``TOUCHDOWN_WINDOW`` after touchdown (before the release), N.
    overshoot : float or None
        ``100 (touchdown_peak - set_force) / set_force``, % (0 when below).
    settling_time : float or None
        From touchdown until the force stays within ``band`` of the desired force up to the
        release, s (inf: never).
    rms_error : float or None
        RMS of desired minus measured force from touchdown to the release, N.
    contact_loss : float or None
        Fraction of the samples from touchdown to lift-off at or below ``floor``.
    friction_coefficient : float or None
        Median ``|f_t| / f_n`` while sliding (tangential speed above ``SLIDING_SPEED``).
    liftoff_peak : float or None
        Largest force after the release starts (the last sample at full set force), N.
    release_time : float or None
        That last sample, s.
    """

    set_force: float = 0.0
    max_force: float = 0.0
    touchdown_time: Optional[float] = None
    touchdown_peak: Optional[float] = None
    overshoot: Optional[float] = None
    settling_time: Optional[float] = None
    rms_error: Optional[float] = None
    contact_loss: Optional[float] = None
    friction_coefficient: Optional[float] = None
    liftoff_time: Optional[float] = None
    liftoff_peak: Optional[float] = None
    release_time: Optional[float] = None


@dataclass
class ControllerResult:
    """Metrics of one controller over the time it was active.

    Attributes
    ----------
    controller : str
    law : str
    active_time : float
        s of sim time.
    error_unit : str
        'rad' (joint error norm) or 'm' (EE position error norm).
    rms, max : float
        Tracking error RMS and maximum (of the norm), ``error_unit``.
    overshoot : float or None
        Percent, worst joint and step (step responses only).
    settling_time : float or None
        2 % settling time, s, worst joint and step (inf = not settled).
    steady_state_error : float or None
        ``error_unit``, largest magnitude over the joints / axes.
    saturation_time : float
        s with a torque at its limit.
    loop_rate : float
        Median ControllerState.loop_rate, Hz (nan if not reported).
    sim_rate : float
        ControllerState messages per s of sim time.
    ee_rms, ee_max : float or None
        EE position error, m (also for joint scenarios when kinematics are given).
    joint_rms, joint_max : float or None
        Joint error norm, rad (joint scenarios).
    force_rms, force_max : float or None
        Force error on force-controlled axes, N.
    contact : ContactMetrics or None
        Touchdown, force and lift-off metrics (task scenarios with force-controlled axes).
    steps : int
        Number of set-point steps analysed.
    pushes : int
        Number of push recoveries analysed (when there are no steps).
    samples : int
        Joint-state samples in the window.
    """

    controller: str
    law: str = ''
    active_time: float = 0.0
    error_unit: str = 'rad'
    rms: float = math.nan
    max: float = math.nan
    overshoot: Optional[float] = None
    settling_time: Optional[float] = None
    steady_state_error: Optional[float] = None
    saturation_time: float = 0.0
    loop_rate: float = math.nan
    sim_rate: float = math.nan
    ee_rms: Optional[float] = None
    ee_max: Optional[float] = None
    joint_rms: Optional[float] = None
    joint_max: Optional[float] = None
    force_rms: Optional[float] = None
    force_max: Optional[float] = None
    contact: Optional[ContactMetrics] = None
    steps: int = 0
    pushes: int = 0
    samples: int = 0
    windows: List[tuple] = field(default_factory=list)


class Kinematics:
    """Forward kinematics of a robot from :mod:`robot_control_py.model` (Pinocchio).

    Calling it with ``q`` (shape (n,), rad) returns ``(p, R)``: the EE position (3,), m,
    and the rotation (3, 3) of the flange (F/T sensor) frame, world from sensor.
    """

    def __init__(self, robot):
        import pinocchio as pin
        self._pin = pin
        self.model = robot.model
        self.data = self.model.createData()
        self.ee = robot.ee_frame_id
        self.flange = robot.flange_frame_id

    def __call__(self, q):
        self._pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return (np.array(self.data.oMf[self.ee].translation),
                np.array(self.data.oMf[self.flange].rotation))

    def ee_pose(self, q):
        """EE position (3,), m, and rotation (3, 3), world from EE, at ``q`` (rad)."""
        self._pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        m = self.data.oMf[self.ee]
        return np.array(m.translation), np.array(m.rotation)


# ---------------------------------------------------------------- windows

def active_windows(data, t_start=-math.inf, t_end=math.inf):
    """Time windows in which each controller was active, clipped to ``[t_start, t_end]``.

    Uses the active-controller events (sim status, /active_controller); without any, the
    ``active`` flags of the controllers' ControllerState messages.

    Parameters
    ----------
    data : RunData
    t_start, t_end : float
        Sim time, s; ``t_end`` defaults to the last joint-state sample.

    Returns
    -------
    list of (str, float, float)
        ``(controller, t0, t1)`` in time order.
    """
    if not math.isfinite(t_end):
        t_end = float(data.t[-1]) if data.t.size else t_start
    windows = []
    events = [e for e in data.active_events]
    if any(name for _, name in events):
        for k, (t0, name) in enumerate(events):
            t1 = events[k + 1][0] if k + 1 < len(events) else t_end
            if name:
                windows.append((name, t0, t1))
    else:
        for name, c in data.controllers.items():
            t, act = c['t'], c['active']
            k = 0
            while k < t.size:
                if not act[k]:
                    k += 1
                    continue
                j = k
                while j + 1 < t.size and act[j + 1]:
                    j += 1
                t1 = t[j + 1] if j + 1 < t.size else max(t_end, t[j])
                windows.append((name, float(t[k]), float(t1)))
                k = j + 1
        windows.sort(key=lambda w: w[1])
    out = []
    for name, t0, t1 in windows:
        t0, t1 = max(t0, t_start), min(t1, t_end)
        if t1 - t0 >= MIN_WINDOW:
            out.append((name, t0, t1))
    return out


def _mask(t, windows):
    m = np.zeros(t.shape, dtype=bool)
    for _, t0, t1 in windows:
        m |= (t >= t0) & (t < t1)
    return m


def held(t_ref, values, t):
    """Sample-and-hold ``values`` (rows at ``t_ref``) at times ``t``; NaN before the first."""
    idx = np.searchsorted(t_ref, t, side='right') - 1
    out = np.full((t.size,) + values.shape[1:], np.nan)
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out


# ---------------------------------------------------------------- errors

def joint_error(data):
    """``q_ref - q`` at the joint-state times, rad, shape (N, n) (NaN without a reference)."""
    if data.ref_t.size == 0 or data.t.size == 0:
        return np.full(data.q.shape, np.nan)
    ref = held(data.ref_t, data.ref_q, data.t)
    n = min(ref.shape[1], data.q.shape[1])
    e = np.full(data.q.shape, np.nan)
    e[:, :n] = ref[:, :n] - data.q[:, :n]
    return e


def ee_positions(q, kinematics):
    """EE positions of every row of ``q`` (NaN rows stay NaN), shape (N, 3), m."""
    out = np.full((q.shape[0], 3), np.nan)
    for k in range(q.shape[0]):
        if np.all(np.isfinite(q[k])):
            out[k] = kinematics(q[k])[0]
    return out


def ee_error(data, kinematics, kind='joint'):
    """EE position error at the joint-state times, m, world frame, shape (N, 3).

    Joint scenarios: ``p(q_ref) - p(q)``; task scenarios: ``p_ref - p(q)`` with the
    force-controlled axes set to 0.
    """
    p = ee_positions(data.q, kinematics)
    if kind == 'joint':
        if data.ref_t.size == 0:
            return np.full(p.shape, np.nan)
        ref = held(data.ref_t, data.ref_q, data.t)
        return ee_positions(ref, kinematics) - p
    if data.task_t.size == 0:
        return np.full(p.shape, np.nan)
    e = held(data.task_t, data.task_position, data.t) - p
    axes = held(data.task_t, data.task_motion_axes[:, :3].astype(float), data.t)
    return np.where(axes == 0.0, 0.0, e)


def force_error(data, kinematics=None):
    """Desired minus measured force on the force-controlled axes, N, world frame.

    Returns
    -------
    t : ndarray, shape (W,)
        F/T sample times inside the reference's span.
    e : ndarray, shape (W, 3)
        0 on motion-controlled axes.
    any_force : ndarray of bool, shape (W,)
        Whether any linear axis is force-controlled at that time.
    """
    if data.task_t.size == 0 or data.wrench_t.size == 0:
        return np.zeros(0), np.zeros((0, 3)), np.zeros(0, bool)
    t = data.wrench_t[data.wrench_t >= data.task_t[0]]
    f = data.wrench[data.wrench_t >= data.task_t[0], :3]
    if data.wrench_frame not in ('', 'world') and kinematics is not None and data.t.size:
        q = held(data.t, data.q, t)
        f = np.array([kinematics(qk)[1] @ fk if np.all(np.isfinite(qk)) else fk * np.nan
                      for qk, fk in zip(q, f)]).reshape(-1, 3)
    desired = held(data.task_t, data.task_wrench[:, :3], t)
    force_axes = held(data.task_t, (~data.task_motion_axes[:, :3]).astype(float), t) > 0.5
    e = np.where(force_axes, desired - f, 0.0)
    return t, e, force_axes.any(axis=1)


def contact_signals(data, kinematics=None):
    """The measured and desired force along the push direction, from a run's recording.

    The push direction ``d`` is the mean direction of the desired force (world frame) over
    the samples where some linear axis is force-controlled.

    Parameters
    ----------
    data : RunData
    kinematics : callable, optional
        ``q -> (p_ee, R_sensor)``: rotates a sensor-frame wrench to the world frame and gives
        the EE speed for the friction coefficient.

    Returns
    -------
    dict or None
        ``t`` (W,) s; ``normal`` (W,) measured ``f . d``, N; ``desired`` (W,) ``f_d . d``;
        ``force_controlled`` (W,) bool; ``tangential`` (W, 3) ``f - (f . d) d``, N;
        ``speed`` (W,) tangential EE speed, m/s (None without kinematics); ``direction``
        (3,). None without force-controlled samples.
    """
    if data.task_t.size == 0 or data.wrench_t.size == 0:
        return None
    keep = data.wrench_t >= data.task_t[0]
    t, f = data.wrench_t[keep], data.wrench[keep, :3]
    if data.wrench_frame not in ('', 'world') and kinematics is not None and data.t.size:
        q = held(data.t, data.q, t)
        f = np.array([kinematics(qk)[1] @ fk if np.all(np.isfinite(qk)) else fk * np.nan
                      for qk, fk in zip(q, f)]).reshape(-1, 3)
    desired = held(data.task_t, data.task_wrench[:, :3], t)
    axes = held(data.task_t, (~data.task_motion_axes[:, :3]).astype(float), t) > 0.5
    pressing = axes.any(axis=1)
    if not pressing.any():
        return None
    mean = np.nanmean(desired[pressing], axis=0)
    if not np.linalg.norm(mean) > 1e-9:
        return None
    d = mean / np.linalg.norm(mean)
    normal = f @ d
    speed = None
    if kinematics is not None and data.t.size > 2:
        p = ee_positions(data.q, kinematics)
        v = held(data.t, np.gradient(p, data.t, axis=0), t)
        speed = np.linalg.norm(v - np.outer(v @ d, d), axis=1)
    return {'t': t, 'normal': normal, 'desired': np.nan_to_num(desired @ d),
            'force_controlled': pressing, 'tangential': f - np.outer(normal, d),
            'speed': speed, 'direction': d}


def contact_metrics(t, normal, desired, tangential=None, speed=None,
                    threshold=CONTACT_THRESHOLD, floor=CONTACT_FLOOR, band=FORCE_BAND,
                    window=TOUCHDOWN_WINDOW, sliding_speed=SLIDING_SPEED):
    """Touchdown, force regulation and lift-off metrics of one contact.

    Parameters
    ----------
    t : ndarray, shape (W,)
        Sample times, s.
    normal : ndarray, shape (W,)
        Measured force along the push direction, N (what the end effector applies).
    desired : ndarray, shape (W,)
        Desired force along it, N.
    tangential : ndarray, shape (W, 3), optional
        Measured force across the push direction, N (for the friction coefficient).
    speed : ndarray, shape (W,), optional
        Tangential speed of the end effector, m/s.
    threshold, floor, band, window, sliding_speed : float
        See the module constants (N, N, fraction, s, m/s).

    Returns
    -------
    ContactMetrics
        The touchdown fields are None when the force never reaches ``threshold``.
    """
    t = np.asarray(t, dtype=float)
    f = np.nan_to_num(np.asarray(normal, dtype=float))
    fd = np.nan_to_num(np.asarray(desired, dtype=float))
    out = ContactMetrics(set_force=float(fd.max()) if fd.size else 0.0,
                         max_force=float(f.max()) if f.size else 0.0)
    hit = np.flatnonzero(f >= threshold)
    if hit.size == 0:
        return out
    k0 = hit[0]
    on = np.flatnonzero(f > floor)
    k1 = on[-1]
    out.touchdown_time, out.liftoff_time = float(t[k0]), float(t[k1])
    out.contact_loss = float(np.mean(f[k0:k1 + 1] <= floor))
    set_force = out.set_force
    full = np.flatnonzero(fd >= (1.0 - band) * set_force) if set_force > 0 else np.zeros(0)
    kr = int(full[-1]) if full.size and full[-1] >= k0 else k1
    out.release_time = float(t[kr])
    out.liftoff_peak = float(f[kr:].max())
    peak_sel = slice(k0, max(kr, k0) + 1)
    in_window = t[peak_sel] <= t[k0] + window
    out.touchdown_peak = float(f[peak_sel][in_window].max())
    if set_force > 0:
        out.overshoot = max(0.0, 100.0 * (out.touchdown_peak - set_force) / set_force)
        err = fd[k0:kr + 1] - f[k0:kr + 1]
        out.rms_error = float(np.sqrt(np.mean(err ** 2)))
        bad = np.flatnonzero(np.abs(err) > band * set_force)
        if bad.size == 0:
            out.settling_time = 0.0
        elif bad[-1] == err.size - 1:
            out.settling_time = math.inf
        else:
            out.settling_time = float(t[k0 + bad[-1] + 1] - t[k0])
    if tangential is not None and speed is not None:
        ft = np.linalg.norm(np.asarray(tangential, dtype=float), axis=1)
        slide = (np.nan_to_num(np.asarray(speed, dtype=float)) > sliding_speed) \
            & (f >= threshold)
        if slide.any():
            out.friction_coefficient = float(np.median(ft[slide] / f[slide]))
    return out


def step_times(data, threshold=1e-3):
    """Jumps of the joint set-point: list of (time, joints that jumped, shape (n,) bool).

    A jump is a change between consecutive reference samples larger than ``threshold``
    rad plus 5 times what the reference velocity explains.
    """
    if data.ref_t.size < 2:
        return []
    dq = np.diff(data.ref_q, axis=0)
    dt = np.diff(data.ref_t)[:, None]
    v = np.maximum(np.abs(data.ref_dq[1:]), np.abs(data.ref_dq[:-1]))
    jump = np.abs(dq) > threshold + 5.0 * v * dt
    return [(float(data.ref_t[k + 1]), jump[k]) for k in np.flatnonzero(jump.any(axis=1))]


def _norm_stats(e):
    e = e[np.all(np.isfinite(e), axis=1)]
    if e.size == 0:
        return None, None
    n = np.linalg.norm(e, axis=1)
    return float(np.sqrt(np.mean(n ** 2))), float(n.max())


def _response_stats(data, e, starts, windows):
    """Worst overshoot, settling time and |e_ss| over the responses inside ``windows``.

    Parameters
    ----------
    e : ndarray, shape (N, m)
        Error at the joint-state times.
    starts : list of (float, ndarray of bool (m,) or None)
        Start time of each response and the columns to analyse; None = every column that
        moves by at least 10 % of the largest movement (a disturbance response).
    """
    over, settle, ess, count = [], [], [], 0
    for k, (ts, cols) in enumerate(starts):
        win = next(((t0, t1) for _, t0, t1 in windows if t0 <= ts < t1), None)
        if win is None:
            continue
        t_stop = min(win[1], starts[k + 1][0] if k + 1 < len(starts) else math.inf)
        sel = (data.t >= ts) & (data.t < t_stop)
        if sel.sum() < 3:
            continue
        t, ek = data.t[sel], e[sel]
        if not np.isfinite(ek).all():
            continue
        if cols is None:
            span = np.abs(ek[0] - metrics.steady_state_error(ek))
            cols = span >= 0.1 * span.max() if span.max() > 0 else span > 0
        if not np.any(cols):
            continue
        try:
            m = metrics.step_metrics(t - t[0], ek[:, cols])
        except ValueError:
            continue
        count += 1
        over.append(np.max(m.overshoot))
        settle.append(np.max(m.settling_time))
        ess.append(np.max(np.abs(m.steady_state_error)))
    if not count:
        return None, None, None, 0
    return float(max(over)), float(max(settle)), float(max(ess)), count


def _peak_time(data, e, t0, t1):
    """Time of the largest error norm in ``[t0, t1]`` (``t0`` if there are no samples)."""
    sel = (data.t >= t0) & (data.t <= t1)
    if not sel.any():
        return t0
    n = np.linalg.norm(np.nan_to_num(e[sel]), axis=1)
    return float(data.t[sel][int(np.argmax(n))])


def _reference_motion(data, kind):
    """Set-point sample times and whether the set-point moves at each sample."""
    if kind == 'joint' and data.ref_t.size:
        t, q, v = data.ref_t, data.ref_q, data.ref_dq
    elif kind == 'task' and data.task_t.size:
        t, q, v = data.task_t, data.task_position, data.task_twist
    else:
        return None, None
    moving = np.abs(v).max(axis=1) > 1e-9
    moving[1:] |= np.abs(np.diff(q, axis=0)).max(axis=1) > 1e-9
    return t, moving


def _rest_ess(data, e, windows, kind, min_rest=0.2):
    """Largest |mean error| per axis over the final rest inside the last window.

    The rest starts at the first set-point sample after the last moving one before the
    window's end; None when the set-point still moves at the end or rests < ``min_rest`` s.
    """
    t_ref, moving = _reference_motion(data, kind)
    if t_ref is None or not windows:
        return None
    _, t0, t1 = windows[-1]
    idx = np.flatnonzero(moving & (t_ref < t1))
    if idx.size and idx[-1] + 1 >= t_ref.size:
        return None
    t_rest = max(t0, float(t_ref[idx[-1] + 1]) if idx.size else t0)
    if t1 - t_rest < min_rest:
        return None
    sel = (data.t >= t_rest) & (data.t < t1)
    tail = e[sel]
    tail = tail[np.all(np.isfinite(tail), axis=1)]
    if tail.shape[0] < 2:
        return None
    return float(np.max(np.abs(metrics.steady_state_error(tail, tail=0.25))))


def evaluate(data, kind='joint', effort_limit=None, kinematics=None, t_start=-math.inf,
             t_end=math.inf, windows=None, disturbances=()):
    """Per-controller results of a run.

    Parameters
    ----------
    data : RunData
    kind : {'joint', 'task'}
        The scenario's kind (which error is primary).
    effort_limit : array_like, shape (n,), optional
        N m, for the saturation time.
    kinematics : callable, optional
        ``q -> (p_ee (3,), R_sensor (3, 3))``, e.g. :class:`Kinematics`.
    t_start, t_end : float
        Sim-time span of the scenario, s.
    windows : list of (str, float, float), optional
        Default :func:`active_windows`.
    disturbances : list of (float, float)
        Sim-time spans of external pushes: without set-point steps, overshoot, settling
        time and steady-state error describe the recovery from the largest error (within
        ``PEAK_SEARCH`` s after the push ends), on the axes that move by at least 10 % of
        the largest movement.

    Returns
    -------
    list of ControllerResult
        One per controller, in order of first activation.
    """
    if windows is None:
        windows = active_windows(data, t_start, t_end)
    e_joint = joint_error(data) if kind == 'joint' else None
    e_ee = ee_error(data, kinematics, kind) if kinematics is not None else None
    ft, fe, fany = force_error(data, kinematics)
    contact = contact_signals(data, kinematics) if kind == 'task' else None
    dt = np.diff(data.t, append=data.t[-1:]) if data.t.size else np.zeros(0)
    if dt.size > 1:
        dt[-1] = np.median(dt[:-1])
    limit = None if effort_limit is None else np.asarray(effort_limit, dtype=float)
    order = []
    for name, _, _ in windows:
        if name not in order:
            order.append(name)
    results = []
    for name in order:
        wins = [w for w in windows if w[0] == name]
        c = data.controllers.get(name, {})
        r = ControllerResult(controller=name, law=c.get('law', ''),
                             active_time=float(sum(t1 - t0 for _, t0, t1 in wins)),
                             windows=[(t0, t1) for _, t0, t1 in wins])
        sel = _mask(data.t, wins)
        r.samples = int(sel.sum())
        if e_joint is not None:
            r.joint_rms, r.joint_max = _norm_stats(e_joint[sel])
        if e_ee is not None:
            r.ee_rms, r.ee_max = _norm_stats(e_ee[sel])
        if kind == 'joint':
            r.error_unit, r.rms, r.max = 'rad', r.joint_rms, r.joint_max
            r.overshoot, r.settling_time, r.steady_state_error, r.steps = _response_stats(
                data, e_joint, step_times(data), wins)
        else:
            r.error_unit, r.rms, r.max = 'm', r.ee_rms, r.ee_max
        e = e_joint if kind == 'joint' else e_ee
        if r.steps == 0 and e is not None and disturbances:
            starts = [(_peak_time(data, e, t0, t1 + PEAK_SEARCH), None)
                      for t0, t1 in disturbances]
            r.overshoot, r.settling_time, r.steady_state_error, r.pushes = _response_stats(
                data, e, starts, wins)
        if r.steps == 0 and r.pushes == 0 and e is not None:
            r.steady_state_error = _rest_ess(data, e, wins, kind)
        if r.rms is None:
            r.rms = r.max = math.nan
        fsel = _mask(ft, wins) & fany
        if fsel.any():
            r.force_rms, r.force_max = _norm_stats(fe[fsel])
        if contact is not None:
            csel = _mask(contact['t'], wins)
            if (csel & contact['force_controlled']).any():
                r.contact = contact_metrics(
                    contact['t'][csel], contact['normal'][csel], contact['desired'][csel],
                    contact['tangential'][csel],
                    None if contact['speed'] is None else contact['speed'][csel])
        if limit is not None and data.tau.size and data.tau.shape[1] == limit.size:
            sat = np.any(np.abs(data.tau) >= (1.0 - SATURATION_MARGIN) * limit, axis=1)
            r.saturation_time = float(dt[sel & sat].sum())
        if c:
            csel = _mask(c['t'], wins)
            rates = c['loop_rate'][csel]
            rates = rates[np.isfinite(rates) & (rates > 0)]
            if rates.size:
                r.loop_rate = float(np.median(rates))
            if r.active_time > 0:
                r.sim_rate = float(csel.sum() / r.active_time)
        results.append(r)
    return results


# ---------------------------------------------------------------- formatting

def _fmt(value, scale=1.0, digits=3):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if math.isinf(value):
        return 'not settled' if value > 0 else '-inf'
    if abs(value * scale) < 1e-9:
        return '0'
    return f'{value * scale:.{digits}g}'


def table_rows(results):
    """Header and rows (strings) of the results table."""
    unit = {'rad': 'mrad', 'm': 'mm'}
    head = ['controller', 'active [s]', 'RMS err', 'max err', 'overshoot [%]',
            'settling 2% [s]', 'e_ss', 'saturated [s]', 'loop rate [Hz]']
    rows = []
    for r in results:
        u = unit.get(r.error_unit, r.error_unit)
        rows.append([r.controller, _fmt(r.active_time, digits=4),
                     f'{_fmt(r.rms, 1e3)} {u}', f'{_fmt(r.max, 1e3)} {u}',
                     _fmt(r.overshoot), _fmt(r.settling_time),
                     '-' if r.steady_state_error is None
                     else f'{_fmt(r.steady_state_error, 1e3)} {u}',
                     _fmt(r.saturation_time, digits=3), _fmt(r.loop_rate, digits=4)])
    return head, rows


def format_table(results, markdown=False):
    """Results as a plain-text (aligned) or Markdown table.

    Parameters
    ----------
    results : list of ControllerResult
    markdown : bool
    """
    head, rows = table_rows(results)
    if markdown:
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '|'.join('---' for _ in head) + '|']
        lines += ['| ' + ' | '.join(row) + ' |' for row in rows]
        return '\n'.join(lines) + '\n'
    widths = [max(len(x) for x in col) for col in zip(head, *rows)]
    line = '  '.join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, '-' * len(line)]
    out += ['  '.join(x.ljust(w) for x, w in zip(row, widths)) for row in rows]
    return '\n'.join(out) + '\n'


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ('inf' if value > 0 else '-inf')
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value


def to_json(results, **extra):
    """JSON text of the results (NaN -> null, inf -> "inf") plus ``extra`` top-level keys."""
    doc = dict(extra)
    doc['controllers'] = [asdict(r) for r in results]
    return json.dumps(_jsonable(doc), indent=2) + '\n'


def notes(results, kind):
    """Short explanation lines printed under the table."""
    u = 'joint error norm (mrad)' if kind == 'joint' else 'EE position error (mm)'
    worst = 'joint' if kind == 'joint' else 'axis'
    if any(r.steps for r in results):
        what = f'overshoot, 2% settling time: of the set-point steps (seed 002), worst {worst}'
    elif any(r.pushes for r in results):
        what = (f'overshoot, 2% settling time: of the recovery after the push (seed 002), '
                f'worst {worst}')
    else:
        what = 'overshoot, 2% settling time: defined for set-point steps and pushes (none here)'
    lines = [f'errors: {u}; {what}; e_ss: worst {worst} at the end of each response or of '
             f'the final rest']
    for r in results:
        extra = []
        if kind == 'joint' and r.ee_rms is not None:
            extra.append(f'EE RMS {_fmt(r.ee_rms, 1e3)} mm, max {_fmt(r.ee_max, 1e3)} mm')
        if r.force_rms is not None:
            extra.append(f'force RMS err {_fmt(r.force_rms)} N, max {_fmt(r.force_max)} N')
        if math.isfinite(r.sim_rate):
            extra.append(f'{r.sim_rate:.0f} states/s of sim time')
        if extra:
            lines.append(f'{r.controller}: ' + '; '.join(extra))
        if r.contact is not None:
            lines.append(f'{r.controller}: contact: {contact_summary(r.contact)}')
    return lines


def contact_summary(c):
    """One line on a :class:`ContactMetrics` (what the notes print)."""
    if c.touchdown_time is None:
        return (f'no touchdown (set {_fmt(c.set_force)} N, largest force '
                f'{_fmt(c.max_force)} N)')
    parts = [f'set {_fmt(c.set_force)} N', f'touchdown peak {_fmt(c.touchdown_peak)} N '
             f'(overshoot {_fmt(c.overshoot, digits=2)} %)',
             f'settles in {_fmt(c.settling_time)} s',
             f'RMS err {_fmt(c.rms_error)} N in contact',
             f'lost {_fmt(100.0 * c.contact_loss, digits=2)} % of it',
             f'lift-off peak {_fmt(c.liftoff_peak)} N']
    if c.friction_coefficient is not None:
        parts.append(f'friction mu {_fmt(c.friction_coefficient, digits=2)}')
    parts.append(f'largest force {_fmt(c.max_force)} N')
    return ', '.join(parts)


def contact_table(results, markdown=False):
    """The contact metrics of the controllers that had some, as a table ('' if none)."""
    head = ['controller', 'set [N]', 'touchdown peak [N]', 'overshoot [%]', 'settling [s]',
            'RMS err [N]', 'contact lost [%]', 'friction mu', 'lift-off peak [N]',
            'max [N]']
    rows = []
    for r in results:
        c = r.contact
        if c is None:
            continue
        lost = None if c.contact_loss is None else 100.0 * c.contact_loss
        rows.append([r.controller, _fmt(c.set_force), _fmt(c.touchdown_peak),
                     _fmt(c.overshoot, digits=2), _fmt(c.settling_time), _fmt(c.rms_error),
                     _fmt(lost, digits=2), _fmt(c.friction_coefficient, digits=2),
                     _fmt(c.liftoff_peak), _fmt(c.max_force)])
    if not rows:
        return ''
    if markdown:
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '|'.join('---' for _ in head) + '|']
        return '\n'.join(lines + ['| ' + ' | '.join(row) + ' |' for row in rows]) + '\n'
    widths = [max(len(x) for x in col) for col in zip(head, *rows)]
    line = '  '.join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, '-' * len(line)]
    out += ['  '.join(x.ljust(w) for x, w in zip(row, widths)) for row in rows]
    return '\n'.join(out) + '\n'
