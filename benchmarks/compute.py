"""Section 1: compute per control cycle of every law on the panda, against a Pinocchio floor.

Each law is timed one ``update`` call at a time (``time.perf_counter_ns``) over a set of
random states near home (so no cache is warmer than in a real loop), with monotonically
increasing time, in blocks of 200 calls interleaved with the other laws (round robin), so
that the ratios between laws come from the same machine conditions. The floor of a law is
the bare Pinocchio calls it cannot avoid, timed the same way on the same states: the
difference is the Python/numpy cost of the law itself.
"""

import gc
import importlib
import time

import numpy as np
import pinocchio as pin

from common import cprofile_top, stats

#: Target: operational-space law with null space, median us per cycle.
OSC_TARGET_US = 30.0


def _floors(robot):
    """name -> (description, callable(q, dq)) of the Pinocchio calls each law family makes."""
    model = robot.model
    data = model.createData()
    ee = robot.ee_frame_id

    def gravity(q, dq):
        pin.computeGeneralizedGravity(model, data, q)

    def mass_and_bias(q, dq):
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, dq)

    zero = np.zeros(model.nv)

    def task(q, dq):
        # TaskDynamics.update: M and the joint Jacobians, v and a with ddq = 0, the EE frame.
        pin.crba(model, data, q, pin.Convention.WORLD)
        pin.forwardKinematics(model, data, q, dq, zero)
        pin.updateFramePlacement(model, data, ee)
        pin.getFrameJacobian(model, data, ee, pin.LOCAL_WORLD_ALIGNED)
        pin.getFrameClassicalAcceleration(model, data, ee, pin.LOCAL_WORLD_ALIGNED)

    def task_rnea(q, dq):
        task(q, dq)
        pin.rnea(model, data, q, dq, zero)

    def task_h(q, dq):
        task(q, dq)
        pin.nonLinearEffects(model, data, q, dq)

    calls = ('crba (WORLD) + forwardKinematics + updateFramePlacement + getFrameJacobian + '
             'getFrameClassicalAcceleration')
    return {
        'none': ('no model calls', None),
        'gravity': ('computeGeneralizedGravity', gravity),
        'mass_bias': ('crba + nonLinearEffects', mass_and_bias),
        'task_rnea': (calls + ' + rnea', task_rnea),
        'task_h': (calls + ' + nonLinearEffects', task_h),
    }


def _laws(robot, pkg='robot_control_py'):
    """(name, floor, factory() -> (law, reference, wrench)) for every law.

    ``pkg`` names the package the laws come from (``ab_laws.py`` passes an older copy).
    """
    def mod(name):
        return importlib.import_module(f'{pkg}.{name}')

    base, ij, js = mod('laws.base'), mod('laws.independent_joint'), mod('laws.joint_space')
    JointReference, TaskReference = base.JointReference, base.TaskReference
    IndependentJointLaw, MotorModel = ij.IndependentJointLaw, ij.MotorModel
    ComputedTorque, Feedforward, JointPID, PDGravity = (js.ComputedTorque, js.Feedforward,
                                                        js.JointPID, js.PDGravity)
    VelocityLaw = mod('laws.velocity').VelocityLaw
    Dynamics = mod('model').Dynamics

    dyn = Dynamics(robot)
    n = robot.n
    home = robot.home
    limit = robot.effort_limit
    j_eff = np.diag(dyn.mass(home))
    w = 20.0
    kp, kd = w * w * j_eff, 2 * w * j_eff - robot.damping
    jref = JointReference(home + 0.05, np.full(n, 0.1), np.full(n, 0.2))
    laws = [
        ('joint_pid (JointPID)', 'none', lambda: (JointPID(
            kp, 0.3 * kp, kd, u_min=-limit, u_max=limit,
            antiwindup='conditional_integration'), jref, None)),
        ('pd (PDGravity, no g)', 'none', lambda: (PDGravity(
            dyn, kp, kd, gravity_compensation=False, u_min=-limit, u_max=limit), jref, None)),
        ('pd_gravity (PDGravity)', 'gravity', lambda: (PDGravity(
            dyn, kp, kd, u_min=-limit, u_max=limit), jref, None)),
        ('velocity_pi (VelocityLaw)', 'none', lambda: (VelocityLaw(
            20.0, 100.0, v_max=robot.velocity_limit, n=n), jref, None)),
        ('feedforward (Feedforward)', 'mass_bias', lambda: (Feedforward(dyn), jref, None)),
        ('computed_torque (ComputedTorque)', 'mass_bias', lambda: (ComputedTorque(
            dyn, w * w, 2 * w, n=n), jref, None)),
        ('independent_joint (IndependentJointLaw)', 'mass_bias', lambda: (IndependentJointLaw(
            MotorModel(), j_eff, w, mass=dyn.mass, bias=dyn.nle), jref, None)),
    ]
    try:
        force, imp, ts = mod('laws.force'), mod('laws.impedance'), mod('laws.task_space')
    except ImportError:
        return laws, dyn
    ForceControl, HybridMotionForce = force.ForceControl, force.HybridMotionForce
    CartesianImpedance, CartesianSpringDamper, JointImpedance = (
        imp.CartesianImpedance, imp.CartesianSpringDamper, imp.JointImpedance)
    OperationalSpace, TaskSpaceInverseDynamics = ts.OperationalSpace, ts.TaskSpaceInverseDynamics
    pose = dyn.ee_pose(home)
    p0, R0 = pose.translation.copy(), pose.rotation.copy()
    tref = TaskReference(p0 + [0.02, -0.01, 0.01], R0, twist=np.full(6, 0.01),
                         accel=np.full(6, 0.02))
    fref = TaskReference(p0, R0, wrench=np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]),
                         motion_axes=np.array([True, True, False, True, True, True]))
    wrench = np.array([0.5, -0.2, -9.0, 0.01, 0.02, 0.0])
    stiff = [500.0] * 3 + [30.0] * 3
    laws += [
        ('task_space_id (TaskSpaceInverseDynamics, pose + null space)', 'task_rnea',
         lambda: (TaskSpaceInverseDynamics(robot), tref, None)),
        ('osc (OperationalSpace, pose + null space)', 'task_rnea',
         lambda: (OperationalSpace(robot), tref, None)),
        ('osc_position (OperationalSpace, position + null space)', 'task_rnea',
         lambda: (OperationalSpace(robot, task='position'), tref, None)),
        ('force (ForceControl, pose)', 'task_h',
         lambda: (ForceControl(robot, k_fp=0.5, k_fi=5.0), fref, wrench)),
        ('hybrid (HybridMotionForce, z force)', 'task_h',
         lambda: (HybridMotionForce(robot, k_fp=0.5, k_fi=5.0), fref, wrench)),
        ('impedance (CartesianImpedance)', 'task_h',
         lambda: (CartesianImpedance(robot, stiff), tref, wrench)),
        ('spring_damper (CartesianSpringDamper)', 'task_h',
         lambda: (CartesianSpringDamper(robot, stiff), tref, wrench)),
        ('joint_impedance (JointImpedance)', 'task_h',
         lambda: (JointImpedance(robot, kp), jref, None)),
    ]
    return laws, dyn


def _states(robot, count, rng):
    from robot_control_py.laws.base import RobotState
    q = robot.home + rng.uniform(-0.3, 0.3, (count, robot.n))
    q = np.clip(q, robot.lower + 0.05, robot.upper - 0.05)
    dq = rng.uniform(-0.5, 0.5, (count, robot.n))
    return [RobotState(0.0, q[i], dq[i]) for i in range(count)]


def _time_calls(fn, states, reps):
    """Per-call ns of ``fn(k, state)`` over ``reps`` calls cycling through ``states``."""
    out = np.empty(reps, dtype=np.int64)
    clock = time.perf_counter_ns
    m = len(states)
    for k in range(reps):
        s = states[k % m]
        t0 = clock()
        fn(k, s)
        out[k] = clock() - t0
    return out


def run(quick=False, log=print):
    """Time every law and its floor; return the section's results (dict)."""
    from robot_control_py.model import load_robot
    robot = load_robot('panda')
    reps = 600 if quick else 4000
    rng = np.random.default_rng(1)
    states = _states(robot, 256, rng)
    floors = _floors(robot)
    laws, _ = _laws(robot)
    # Every law and floor is timed in interleaved blocks (round robin), so that a change
    # in the machine's load during the section affects them all alike.
    items = [('empty', None, lambda k, s: None)]
    for key, (desc, fn) in floors.items():
        if fn is not None:
            fn(states[0].q, states[0].dq)
            items.append((('floor', key), None, lambda k, s, fn=fn: fn(s.q, s.dq)))
    for name, floor, factory in laws:
        law, ref, wrench = factory()
        law.reset(states[0])
        dt = 1e-3
        clock = [0]

        def call(k, s, law=law, ref=ref, wrench=wrench, clock=clock):
            clock[0] += 1
            law.update(clock[0] * dt, s, ref, wrench)

        call(0, states[0])
        items.append((('law', name), floor, call))
    block = 200
    samples = {key: [] for key, _, _ in items}
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for b in range(max(1, reps // block)):
            for key, _, fn in items:
                samples[key].append(_time_calls(fn, states[(b * 7) % len(states):] + states,
                                                block))
    finally:
        if gc_was:
            gc.enable()
    empty = np.concatenate(samples['empty'])
    floor_stats = {}
    for key, (desc, fn) in floors.items():
        st = stats(np.concatenate(samples[('floor', key)]), 1e-3) if fn is not None else None
        floor_stats[key] = (desc, st)
    rows = []
    for name, floor, _ in laws:
        st = stats(np.concatenate(samples[('law', name)]), 1e-3)
        fdesc, fst = floor_stats[floor]
        row = {'law': name, 'median_us': st['median'], 'p99_us': st['p99'],
               'floor_calls': fdesc,
               'floor_median_us': None if fst is None else fst['median'],
               'floor_p99_us': None if fst is None else fst['p99']}
        row['overhead_us'] = st['median'] - (row['floor_median_us'] or 0.0)
        row['ratio_to_floor'] = (st['median'] / fst['median'] if fst else None)
        rows.append(row)
        log(f'  {name:58s} {st["median"]:8.1f} us (p99 {st["p99"]:7.1f}), floor '
            f'{row["floor_median_us"] or 0:5.1f} us')
    osc = next((r for r in rows if r['law'].startswith('osc (')), None)
    targets = []
    profiles = {}
    if osc is not None:
        passed = osc['median_us'] < OSC_TARGET_US
        targets.append({'section': 'compute', 'name': 'operational-space law with null space '
                        '(pose), median per cycle', 'target': f'< {OSC_TARGET_US:g} us',
                        'measured': osc['median_us'], 'unit': 'us', 'passed': passed,
                        'floor': f'{osc["floor_median_us"]:.2f} us (ratio '
                                 f'{osc["ratio_to_floor"]:.1f})'})
        profiles['osc'] = _profile_osc(robot, states)
    return {'reps': reps, 'timer_overhead_ns': stats(empty)['median'], 'laws': rows,
            'floors': {k: {'calls': d, **(s or {})} for k, (d, s) in floor_stats.items()},
            'targets': targets, 'profiles': profiles}


def _profile_osc(robot, states):
    """Where the OSC cycle goes: cProfile top functions and a split by stage."""
    from robot_control_py.laws.task_space import OperationalSpace
    from robot_control_py.laws.base import TaskReference
    law = OperationalSpace(robot)
    law.reset(states[0])
    d = law.dyn
    ref = TaskReference(d.p + 0.01, d.R.copy())
    k = [0]

    def cycle():
        k[0] += 1
        law.update(k[0] * 1e-3, states[k[0] % len(states)], ref)

    top = cprofile_top(cycle, 2000)
    # Stage split without the profiler (medians of the pieces, us).
    s = states[0]
    stages = {}

    def med(fn, reps=2000):
        ns = _time_calls(lambda i, st: fn(), states, reps)
        return round(float(np.median(ns)) * 1e-3, 2)

    stages['whole update'] = med(cycle)
    stages['TaskDynamics.update (Pinocchio pass)'] = med(lambda: d.update(s.q, s.dq))
    from robot_control_py.laws.checks import check_task_reference
    stages['input checks (shapes, one finiteness reduction, rotation)'] = med(
        lambda: check_task_reference(ref, (s.q, s.dq)))
    checked = check_task_reference(ref)
    stages['task servo (pose error via log3, PD)'] = med(
        lambda: law.task_acceleration(1e-3, checked))
    stages['posture acceleration a_0'] = med(law.posture_acceleration)
    x = np.ones(d.m)

    def lam():
        d._clear()
        return d.lambda_solve(x)
    stages['Lambda x: LLT(M), M^-1 J^T, J M^-1 J^T, LLT check and solve'] = med(lam)
    a0 = np.ones(d.n)
    stages['torque M (a_0 + M^-1 J^T F) + h + b dq (RNEA)'] = med(
        lambda: d.inverse_dynamics(a0, d.friction))
    return {'cprofile_top': top, 'stages_us': stages}
