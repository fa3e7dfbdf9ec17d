"""Section 4: the same laws and MuJoCo with no ROS in between (robot_sim_py.direct_loop).

Cycles per wall-clock second of ``direct_loop.run`` on the panda (1 ms MuJoCo step, one
step per control period), with and without recording, split into the law, the sim step and
the loop itself. Each configuration runs as many short runs (0.25 s of sim time each); the
median run is reported (and the overall rate of all runs).
"""

import numpy as np

from common import cprofile_top, stats

#: Target: joint PID on the panda, control cycles per second.
PID_TARGET = 20000.0


def _cases(sim):
    from robot_control_py.laws.base import JointReference, TaskReference
    from robot_control_py.laws.joint_space import ComputedTorque, JointPID, PDGravity
    from robot_control_py.model import Dynamics

    robot = sim.robot
    dyn = Dynamics(robot)
    home = robot.home
    limit = robot.effort_limit
    j_eff = np.diag(dyn.mass(home))
    w = 20.0
    kp, kd = w * w * j_eff, 2 * w * j_eff - robot.damping
    ref = JointReference.hold(home)
    cases = [
        ('joint_pid (JointPID)', lambda: JointPID(kp, 0.3 * kp, kd, u_min=-limit,
                                                  u_max=limit), ref),
        ('pd_gravity (PDGravity)', lambda: PDGravity(dyn, kp, kd, u_min=-limit, u_max=limit),
         ref),
        ('computed_torque (ComputedTorque)', lambda: ComputedTorque(dyn, w * w, 2 * w), ref),
    ]
    try:
        from robot_control_py.laws.task_space import OperationalSpace
    except ImportError:
        return cases
    pose = dyn.ee_pose(home)
    tref = TaskReference(pose.translation.copy(), pose.rotation.copy())
    cases.append(('osc (OperationalSpace, pose + null space)',
                  lambda: OperationalSpace(robot), tref))
    return cases


def target_row(rows):
    """The row the target is read from: joint PID with recording (None if absent)."""
    return next((r for r in rows if r['law'].startswith('joint_pid') and r['record']), None)


def run(quick=False, log=print):
    """Measure the direct loop; return the section's results (dict)."""
    from robot_sim_py.direct_loop import run as direct_run
    from robot_sim_py.sim_core import SimCore

    sim = SimCore('panda', timestep=0.001)
    q0 = sim.robot.home - 0.05
    # Many short runs: the median run is what the loop does while it has a core (a shared
    # VM preempts it now and then); the total rate over all runs is reported too.
    chunk = 0.25
    chunks = 4 if quick else 12
    rows = []
    for name, factory, ref in _cases(sim):
        for record in (True, False):
            runs = [direct_run(sim, factory(), ref, chunk, record=record, q0=q0)
                    for _ in range(chunks)]
            rates = [r.cycles_per_s for r in runs]
            mid = sorted(runs, key=lambda r: r.cycles_per_s)[len(runs) // 2]
            per = 1e6 / mid.steps
            total = sum(r.steps for r in runs) / sum(r.wall_time for r in runs)
            row = {'law': name, 'record': record, 'cycles_per_s': stats(rates)['median'],
                   'cycles_per_s_overall': total, 'cycles_per_s_max': max(rates),
                   'law_us': mid.law_seconds * per, 'sim_step_us': mid.sim_seconds * per,
                   'loop_us': (mid.wall_time - mid.law_seconds - mid.sim_seconds) * per,
                   'runs': chunks, 'steps_per_run': mid.steps}
            rows.append(row)
            log(f'  {name:45s} record={str(record):5s} {row["cycles_per_s"]:8,.0f} cycles/s '
                f'(overall {total:,.0f}; law {row["law_us"]:.1f} us, sim step '
                f'{row["sim_step_us"]:.1f} us, loop {row["loop_us"]:.1f} us)')
    pid = target_row(rows)
    passed = pid['cycles_per_s'] >= PID_TARGET
    out = {'duration_s': chunk, 'rows': rows, 'profiles': {},
           'targets': [{'section': 'direct', 'name': 'direct loop, joint PID on the panda '
                        '(recording)', 'target': f'>= {PID_TARGET:,.0f} cycles/s',
                        'measured': pid['cycles_per_s'], 'unit': 'cycles/s',
                        'passed': passed}]}
    if not passed:
        out['profiles']['direct_pid'] = _profile(sim, q0)
    return out


def _profile(sim, q0):
    """cProfile of the direct loop with joint PID, and the bare MuJoCo step for scale."""
    import time

    import mujoco
    from robot_sim_py.direct_loop import run as direct_run
    name, factory, ref = _cases(sim)[0]
    # (cProfile inflates small calls: read the shares, not the microseconds)
    top = cprofile_top(lambda: direct_run(sim, factory(), ref, 0.2, q0=q0), 5, top=10)
    sim.reset(q0)
    m, d = sim.model, sim.data
    ns = []
    for _ in range(2000):
        t0 = time.perf_counter_ns()
        mujoco.mj_step(m, d)
        ns.append(time.perf_counter_ns() - t0)
    g = sim.dyn.gravity(q0)
    sim.reset(q0)
    ns_step = []
    for _ in range(2000):
        t0 = time.perf_counter_ns()
        sim.step(g)
        ns_step.append(time.perf_counter_ns() - t0)
    sim.reset(q0)
    return {'law': name, 'cprofile_top': top,
            'mj_step_us': stats(ns, 1e-3)['median'],
            'simcore_step_us': stats(ns_step, 1e-3)['median']}
