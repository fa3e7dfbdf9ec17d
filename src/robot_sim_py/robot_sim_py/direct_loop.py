"""The direct loop: a pure control law driving ``SimCore`` in one Python loop, no ROS.

It runs the same law objects (``robot_control_py.laws``) on the same MuJoCo sim as the
``sim`` node and the controller nodes do, with nothing in between, so it is the fast path
for evaluation, regression tests and gain sweeps (tens of thousands of control cycles per
second instead of a few thousand through DDS)::

    from robot_sim_py.direct_loop import run, sweep
    sim = SimCore('panda')
    law = ComputedTorque(Dynamics(sim.robot), 400.0, 40.0)
    res = run(sim, law, JointReference.hold(sim.robot.home), 1.0, q0=sim.robot.home - 0.1)
    res.error()            # (N+1, n) reference - q, rad
    res.cycles_per_s       # achieved control cycles per second (wall clock)

One control period (``substeps * sim.period`` s) is exactly what the lockstep sim node and an
event-driven controller do for one /joint_states message (seed 002, 11.1: the controller
samples the sensors and holds its output until the next sample):

1. read the measured state ``x_k = (t_k, q_k, dq_k)`` (and, when the law uses it, the
   force-torque reading ``F_k``, world-aligned at the EE point, ``SimCore.wrench_world``);
2. evaluate the reference at ``t_k`` and the law, ``u_k = law.update(t_k, x_k, r_k, F_k)``,
   through the controllers' own ``robot_control_py.cycle.ControlCycle`` (the same hand-over
   and output checks as the nodes);
3. apply ``u_k`` over ``[t_k, t_k+1]`` (zero-order hold; the sim saturates it at the
   effort limits, or runs its velocity servo in velocity mode) and step.

So a run of ``N`` periods records ``N + 1`` samples of the state and ``N`` commands:

* per sample (shape ``(N + 1, ...)``): ``t`` (s), ``q`` (rad), ``dq`` (rad/s),
  ``reference`` (joint references: ``q_d``, rad; task references: ``[p_d; log(R_d)]``, m and
  rad, world frame) and ``wrench`` (measured ``[f; m]``, N and N m, the wrench the end
  effector applies to the environment, world-aligned at the EE point; ``None`` when not
  measured);
* per period (shape ``(N, n)``): ``command`` (``u_k``, the law's output: N m or rad/s) and
  ``tau`` (the joint torque actually applied over the period, after saturation, N m).

Recording writes rows of arrays allocated once before the loop; ``record=False`` records
nothing (only the final state and the timing), for throughput measurements.
"""

from dataclasses import dataclass, field
import math
import time
from typing import Any, Optional

import numpy as np
import pinocchio as pin

from robot_control_py.cycle import ControlCycle
from robot_control_py.laws.base import JointReference, TaskReference
from robot_control_py.spatial import pose_vector, so3_error
from robot_sim_py.sim_core import SimDiverged

#: Values of ``DirectResult.stopped``.
COMPLETED = ''
STOPPED_BY_CALLBACK = 'on_step'
DIVERGED = 'diverged'
PAUSED = 'paused'


def needs_wrench(law):
    """Whether ``law.update`` uses the measured wrench (``law.uses_wrench``), so the loop
    must measure it: the force and impedance laws that need the force-torque reading, and any
    law with ``wrench_feedforward`` switched on."""
    return bool(getattr(law, 'uses_wrench', False))


def _reference_row(ref):
    """Recorded form of a reference: ``q_d`` (n,), or ``[p_d; log(R_d)]`` (6,)."""
    if isinstance(ref, JointReference):
        return np.asarray(ref.q, dtype=float)
    if isinstance(ref, TaskReference):
        return pose_vector(ref.position, ref.rotation)
    raise TypeError(f'reference must be a JointReference or a TaskReference (or a callable '
                    f'returning one), got {type(ref).__name__}')


@dataclass
class DirectResult:
    """What ``run`` recorded (see the module docstring for the timing of each array).

    Attributes
    ----------
    t : ndarray, shape (N + 1,)
        Sample times, s (sim time).
    q, dq : ndarray, shape (N + 1, n)
        Measured joint positions (rad) and velocities (rad/s).
    reference : ndarray, shape (N + 1, r)
        ``q_d`` (r = n, rad) for joint references; ``[p_d; log(R_d)]`` (r = 6, m and rad,
        world frame) for task references.
    reference_kind : {'joint', 'task'}
    reference_wrench : ndarray, shape (N + 1, 6), or None
        Desired wrench ``F_d`` of task references (N, N m), else None.
    reference_rotation : ndarray, shape (N + 1, 3, 3), or None
        ``R_d`` of task references, else None.
    wrench : ndarray, shape (N + 1, 6), or None
        Measured wrench ``[f; m]`` applied by the EE to the environment, world-aligned at
        the EE point, N and N m; None when it was not measured.
    command : ndarray, shape (N, n)
        Law output per period (N m or rad/s, before the sim's saturation).
    tau : ndarray, shape (N, n)
        Joint torque actually applied over each period, N m.
    steps : int
        Control periods run (N).
    wall_time : float
        Wall-clock duration of the loop, s.
    law_seconds, sim_seconds : float
        Wall-clock time spent in the control cycle (``law.update``) and in ``sim.step``, s.
    stopped : str
        '' (ran the whole duration), 'on_step' (the callback ended it), 'diverged' or
        'paused'.
    message : str
        Why the run stopped early ('' otherwise).
    final_state : RobotState
        The state after the last period.
    """

    t: Optional[np.ndarray]
    q: Optional[np.ndarray]
    dq: Optional[np.ndarray]
    reference: Optional[np.ndarray]
    reference_kind: str
    command: Optional[np.ndarray]
    tau: Optional[np.ndarray]
    wrench: Optional[np.ndarray] = None
    reference_wrench: Optional[np.ndarray] = None
    reference_rotation: Optional[np.ndarray] = None
    steps: int = 0
    wall_time: float = 0.0
    law_seconds: float = 0.0
    sim_seconds: float = 0.0
    stopped: str = COMPLETED
    message: str = ''
    final_state: Any = None

    @property
    def cycles_per_s(self):
        """Control cycles per wall-clock second achieved by the loop."""
        return self.steps / self.wall_time if self.wall_time > 0.0 else math.inf

    @property
    def recorded(self):
        """True when the arrays were recorded (``record=True``)."""
        return self.t is not None

    def error(self):
        """Joint error ``q_d - q``, shape (N + 1, n), rad (joint references only).

        Raises
        ------
        ValueError
            For task references (use ``task_error``) or a run without recording.
        """
        self._need('joint')
        return self.reference - self.q

    def ee_pose(self, robot):
        """Measured EE position and orientation along the run, from the recorded ``q``.

        Parameters
        ----------
        robot : robot_control_py.model.Robot
            The model whose ``ee_frame_id`` is the task point (the sim's ``robot``).

        Returns
        -------
        p : ndarray, shape (N + 1, 3)
            EE position, m, world frame.
        R : ndarray, shape (N + 1, 3, 3)
            EE orientation (world from EE).
        """
        self._need(None)
        model = robot.model
        data = model.createData()
        fid = robot.ee_frame_id
        p = np.empty((len(self.t), 3))
        R = np.empty((len(self.t), 3, 3))
        for k, q in enumerate(self.q):
            pin.framesForwardKinematics(model, data, q)
            p[k] = data.oMf[fid].translation
            R[k] = data.oMf[fid].rotation
        return p, R

    def task_error(self, robot):
        """Task error ``[p_d - p; log(R_d R^T)]``, shape (N + 1, 6), m and rad, world frame.

        The error of ``robot_control_py.spatial.pose_error`` (and of the controllers'
        ControllerState) for task references.
        """
        self._need('task')
        p, R = self.ee_pose(robot)
        out = np.empty((len(self.t), 6))
        out[:, :3] = self.reference[:, :3] - p
        for k in range(len(self.t)):
            out[k, 3:] = so3_error(self.reference_rotation[k], R[k])
        return out

    def _need(self, kind):
        if not self.recorded:
            raise ValueError('nothing was recorded: run with record=True')
        if kind is not None and self.reference_kind != kind:
            raise ValueError(f'this run has {self.reference_kind} references; '
                             f'{"task_error" if kind == "joint" else "error"}() fits it')


def run(sim, law, reference, duration, record=True, on_step=None, *, q0=None, dq0=None,
        substeps=1, wrench='auto', reset_law=True):
    """Run ``law`` on ``sim`` for ``duration`` seconds of sim time, no ROS in between.

    Parameters
    ----------
    sim : robot_sim_py.sim_core.SimCore
        The plant; its ``command_mode`` must match ``law.output``.
    law : robot_control_py.laws.base.ControlLaw
    reference : JointReference or TaskReference, or callable
        A constant set-point, or ``reference(t) -> JointReference | TaskReference``
        evaluated at every sample time ``t`` (s).
    duration : float
        Sim seconds; ``round(duration / (substeps * sim.period))`` periods are run.
    record : bool
        Record the arrays of ``DirectResult`` (preallocated, one row per sample).
    on_step : callable, optional
        ``on_step(k, state, command)``, called every period after the law and before the
        step (push the robot with ``sim.apply_wrench`` here, say). Returning True ends the
        run after this period.
    q0, dq0 : array_like, shape (n,), optional
        First reset the sim to ``q0`` (default: its current positions) with velocities
        ``dq0`` (default 0) and its clock to 0 (so that runs from the same initial state are
        bit-identical); a push applied before goes on for the rest of its duration. Without
        either, the run continues from the sim's current state.
    substeps : int
        MuJoCo steps per control period (>= 1).
    wrench : {'auto', True, False}
        Measure the wrench and pass it to the law: 'auto' does so for the laws that use
        it (``needs_wrench``); measuring costs about as much as a joint PID update.
    reset_law : bool
        Start with a hand-over (``ControlCycle.activate``: ``law.reset(state)``, the bumpless
        start of a controller activation).

    Returns
    -------
    DirectResult

    Raises
    ------
    ValueError
        Bad arguments (non-positive duration or substeps, the law's output does not match
        the sim's command mode, a bad initial state); nothing is run then. Errors raised by
        the law (e.g. a wrong-size reference) propagate.
    """
    given = duration
    try:
        duration = float(duration)
    except (TypeError, ValueError):
        duration = math.nan
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f'duration must be a positive number of seconds, got {given!r}')
    substeps = int(substeps)
    if substeps < 1:
        raise ValueError(f'substeps must be >= 1, got {substeps}')
    if wrench not in ('auto', True, False):
        raise ValueError(f"wrench must be 'auto', True or False, got {wrench!r}")
    output = getattr(law, 'output', 'effort')
    if output != sim.command_mode:
        raise ValueError(f"the law commands {output} but the sim takes {sim.command_mode} "
                         f"commands: use SimCore(command_mode='{output}') or "
                         f"sim.set_command_mode('{output}')")
    if sim.diverged:
        raise ValueError(f'the sim has diverged ({sim.message}); reset it first')
    period = substeps * sim.period
    steps = int(round(duration / period))
    if steps < 1:
        raise ValueError(f'duration {duration} s is shorter than one control period '
                         f'({period} s)')
    measure = needs_wrench(law) if wrench == 'auto' else bool(wrench)
    if q0 is not None or dq0 is not None:
        sim.reset(sim.state().q if q0 is None else q0, dq0, keep_push=True)
    state = sim.state()
    # The rules of the controller nodes, without ROS; the loop records its own arrays.
    cycle = ControlCycle(law, sim.robot, measure=False)
    if reset_law:
        cycle.activate()
    dynamic = callable(reference)
    ref = reference(state.t) if dynamic else reference
    row = _reference_row(ref)
    kind = 'joint' if isinstance(ref, JointReference) else 'task'
    n = sim.n

    res = DirectResult(None, None, None, None, kind, None, None)
    if record:
        T = np.empty(steps + 1)
        Q = np.empty((steps + 1, n))
        DQ = np.empty((steps + 1, n))
        REF = np.empty((steps + 1, row.shape[0]))
        U = np.empty((steps, n))
        TAU = np.empty((steps, n))
        W = np.empty((steps + 1, 6)) if measure else None
        task = kind == 'task'
        FD = np.empty((steps + 1, 6)) if task else None
        RD = np.empty((steps + 1, 3, 3)) if task else None
        if not dynamic:
            REF[:] = row
            if task:
                FD[:] = ref.wrench
                RD[:] = ref.rotation

    step, control = sim.step, cycle.step
    clock = time.perf_counter
    law_s = sim_s = 0.0
    k, last = 0, steps
    stopped, message = COMPLETED, ''
    w = sim.wrench_world() if measure else None
    start = clock()
    while True:
        if record:
            T[k] = state.t
            Q[k] = state.q
            DQ[k] = state.dq
            if measure:
                W[k] = w
            if dynamic:
                REF[k] = _reference_row(ref)
                if task:
                    FD[k] = ref.wrench
                    RD[k] = ref.rotation
        if k == last:
            break
        c0 = clock()
        if measure:
            cycle.set_wrench(w, state.t)
        cycle.offer(ref)
        u = control(state).law_output
        c1 = clock()
        if on_step is not None and on_step(k, state, u):
            # This period still runs; its end state is the last sample.
            last = k + 1
            stopped, message = STOPPED_BY_CALLBACK, f'on_step ended the run after {k + 1} periods'
        c2 = clock()
        try:
            advanced = step(u, substeps)
        except SimDiverged as exc:
            stopped, message = DIVERGED, str(exc)
            break
        c3 = clock()
        law_s += c1 - c0
        sim_s += c3 - c2
        if not advanced:
            stopped, message = PAUSED, 'the sim is paused (SimCore.resume() lets it run)'
            break
        state = sim.state()
        if record:
            U[k] = u
            TAU[k] = state.tau
        k += 1
        if measure:
            w = sim.wrench_world()
        if dynamic:
            ref = reference(state.t)
    res.wall_time = clock() - start
    res.steps = k
    res.law_seconds, res.sim_seconds = law_s, sim_s
    res.stopped, res.message = stopped, message
    res.final_state = state
    if record:
        # Samples 0..k and periods 0..k-1 were filled (fewer on an early stop).
        res.t, res.q, res.dq, res.reference = T[:k + 1], Q[:k + 1], DQ[:k + 1], REF[:k + 1]
        res.command, res.tau = U[:k], TAU[:k]
        res.wrench = None if W is None else W[:k + 1]
        if task:
            res.reference_wrench, res.reference_rotation = FD[:k + 1], RD[:k + 1]
    return res


@dataclass
class SweepPoint:
    """One run of a sweep: its parameters, its result and the metric's value.

    Attributes
    ----------
    params : object
        The item of ``params`` the law was built from.
    result : DirectResult or None
        None when the sweep was asked not to keep results.
    value : object
        ``metric(result)``, or None without a metric.
    """

    params: Any
    result: Optional[DirectResult]
    value: Any = None
    extra: dict = field(default_factory=dict)


def sweep(sim, law_factory, params, reference, duration, *, metric=None, q0=None, dq0=None,
          keep=True, **run_options):
    """Run one law per parameter set from the same initial state (gain sweeps).

    Parameters
    ----------
    sim : SimCore
    law_factory : callable
        ``law_factory(p) -> ControlLaw`` for each ``p`` in ``params``.
    params : iterable
        Parameter sets (numbers, dicts, tuples: whatever ``law_factory`` takes).
    reference, duration
        As ``run``.
    metric : callable, optional
        ``metric(result) -> value`` stored in ``SweepPoint.value`` (e.g. the RMS error).
    q0, dq0 : array_like, shape (n,), optional
        Initial state of every run; default: the sim's state when ``sweep`` is called.
    keep : bool
        Keep each run's ``DirectResult`` (False keeps only the metric values).
    **run_options
        Passed to ``run`` (``substeps``, ``wrench``, ``on_step``, ``record``).

    Returns
    -------
    list of SweepPoint
        In the order of ``params``.
    """
    start = sim.state()
    q0 = np.array(start.q) if q0 is None else np.asarray(q0, dtype=float)
    dq0 = np.array(start.dq) if dq0 is None else np.asarray(dq0, dtype=float)
    out = []
    for p in params:
        law = law_factory(p)
        res = run(sim, law, reference, duration, q0=q0, dq0=dq0, **run_options)
        value = metric(res) if metric is not None else None
        out.append(SweepPoint(p, res if keep else None, value))
    return out


__all__ = ['COMPLETED', 'DIVERGED', 'DirectResult', 'PAUSED', 'STOPPED_BY_CALLBACK',
           'SweepPoint', 'needs_wrench', 'run', 'sweep']
