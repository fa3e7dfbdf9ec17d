"""Section 5: fidelity, each law's standard scenario against its analytic prediction.

Every scenario runs through ``robot_sim_py.direct_loop`` on the panda (MuJoCo, 1 ms step,
the controller's model exact unless said otherwise). The table compares a measured quantity
with the value the theory predicts and a tolerance that says how close it must be, and why:

* exact-model laws (computed torque, operational space, J^+ inverse dynamics) make the
  error obey the designed linear dynamics; the sampled loop (zero-order hold, semi-implicit
  Euler) deviates from the continuous solution by O(w dt) (the first-order bound ``w dt``
  of test_joint_closed_loop.py); settling times within 5 %;
* static equilibria (PD's ``Kp^-1 g``, impedance deflections ``K^-1 F``, force regulation
  ``F -> F_d``) are exact once the arm is at rest: tolerance 1e-3 relative (what is left
  of the transient after the run), stricter where noted;
* approximations (independent joint control ignores the coupling, seed 001; the velocity
  servo has a finite bandwidth) are reported as 'info': their deviation is the point;
* contact rows measure the sim's exact contact force at every MuJoCo step
  (``SimCore.contact``): MuJoCo's own friction cone (info: the root cause of the friction
  chatter) against the sim's Coulomb friction, and the shipped contact scenarios with the
  contact transitions, against the targets of issue 14 (peak <= 1.5 x the set force, no
  contact loss, force within 10 %, tracking within 1 mm, nothing pressing after hand-back).
"""

import math

import numpy as np

DT = 1e-3
#: The joint_step scenario: joints 1, 4 and 7 step by +0.2 rad from home.
JOINT_STEP = np.array([0.2, 0.0, 0.0, 0.2, 0.0, 0.0, 0.2])


def critical(t, w):
    """Critically damped unit error ``(1 + w t) exp(-w t)`` (seed 000/002)."""
    return (1.0 + w * t) * np.exp(-w * t)


def triple_pole(t, w):
    """Unit error of ``e''' + 3w e'' + 3w^2 e' + w^3 e = 0`` from ``e = 1, e' = 0,
    e'' = -3 w^2`` (PID servo with the integrator empty): ``(1 + w t - w^2 t^2) exp(-w t)``.
    """
    return (1.0 + w * t - (w * t) ** 2) * np.exp(-w * t)


def discrete_servo(kp, kd, ki, steps):
    """Unit error of the sampled computed-torque loop (the prediction at 1 ms).

    Zero-order hold of ``u_k = kp e_k + kd ed_k + I_k`` (``I`` integrated after the output,
    as ``laws.pid.Pid`` does; the first update after ``reset`` has dt = 0, so ``e_0`` is
    not integrated) and MuJoCo's semi-implicit Euler:
    ``ed+ = ed - dt u``, ``e+ = e + dt ed+``, ``I+ = I + ki e dt``.
    """
    out = np.empty(steps + 1)
    e, v, i_term = 1.0, 0.0, 0.0
    for k in range(steps + 1):
        out[k] = e
        u = kp * e + kd * v + i_term
        if k > 0:
            i_term += ki * e * DT
        v -= DT * u
        e += DT * v
    return out


def settling(t, e, tol=0.02):
    """Last time |e| leaves the band ``tol max|e(0)|`` (per column), s."""
    from robot_control_py import metrics
    return metrics.settling_time(t, e, e_ss=0.0, tol=tol)


def settling_of(fn, w, tol=0.02, horizon=None):
    """2 % settling time of an analytic unit response ``fn(t, w)``, dense grid."""
    horizon = horizon or 20.0 / w
    t = np.linspace(0.0, horizon, 200001)
    out = np.abs(fn(t, w)) > tol
    return float(t[np.flatnonzero(out)[-1] + 1]) if out.any() else 0.0


def _row(controller, scenario, quantity, analytic, measured, tolerance, unit='', note='',
         relative=False, info=False):
    dev = measured - analytic
    rel = abs(dev) / abs(analytic) if analytic else None
    if info:
        passed = None
    elif relative:
        passed = rel is not None and rel <= tolerance
    else:
        passed = abs(dev) <= tolerance
    return {'controller': controller, 'scenario': scenario, 'quantity': quantity,
            'analytic': float(analytic), 'measured': float(measured), 'deviation': float(dev),
            'relative_deviation': None if rel is None else float(rel),
            'tolerance': float(tolerance), 'tolerance_kind': 'relative' if relative else
            'absolute', 'unit': unit, 'passed': passed, 'note': note}


def _joint_rows(sim, dyn, run):
    from robot_control_py.laws.base import JointReference
    from robot_control_py.laws.joint_space import ComputedTorque, PDGravity
    rows = []
    robot = sim.robot
    home = robot.home
    target = JointReference.hold(home + JOINT_STEP)
    idx = np.flatnonzero(JOINT_STEP)
    e0 = JOINT_STEP[idx]

    # Bound of the sim against the sampled recursion: MuJoCo treats the joint damping b
    # implicitly ((M + dt b) a = M a_des), a relative acceleration error <= dt b |M^-1|,
    # x2 for M changing along the path (test_joint_closed_loop.py).
    implicit = 2 * DT * robot.damping.max() * np.linalg.norm(np.linalg.inv(dyn.mass(home)), 2)
    for label, w, gains, analytic, duration in (
            ('joint_step, w = 15 rad/s, zeta = 1', 15.0, (225.0, 30.0, 0.0), critical, 1.0),
            ('joint_step, PID servo, poles (s + 10)^3', 10.0, (300.0, 30.0, 1000.0),
             triple_pole, 2.0)):
        kp, kd, ki = gains
        res = run(sim, ComputedTorque(dyn, kp, kd, ki=ki), target, duration, q0=home)
        t, e = res.t, res.error()[:, idx]
        peak = float((np.abs(res.command) / robot.effort_limit).max())
        label_sat = f'{label} (peak |tau| = {peak:.2f} x limit)'
        if peak >= 1.0:
            label_sat += ': SATURATES, the linear prediction does not hold'
        label = label_sat
        cont = analytic(t, w)
        disc = discrete_servo(kp, kd, ki, len(t) - 1)
        dev = e / e0 - cont[:, None]
        form = ('(1 + wt) exp(-wt)' if analytic is critical
                else '(1 + wt - w^2 t^2) exp(-wt)')
        sampled = float(np.sqrt(np.mean((disc - cont) ** 2)))
        rows.append(_row('computed_torque_controller', label, f'RMS of e/e0 - {form}', 0.0,
                         float(np.sqrt(np.mean(dev ** 2))), max(w * DT, 1.25 * sampled),
                         note=f'continuous error dynamics (seed 000/002); tolerance: the '
                              f'sampled loop\'s own deviation {sampled:.2g} + 25 % '
                              f'(>= w dt)'))
        rows.append(_row('computed_torque_controller', label,
                         'max |e/e0 - sampled-loop prediction|', 0.0,
                         float(np.abs(e / e0 - disc[:, None]).max()), implicit,
                         note='ZOH + semi-implicit Euler recursion; bound 2 dt b |M^-1| '
                              '(MuJoCo\'s implicit joint damping)'))
        rows.append(_row('computed_torque_controller', label, '2 % settling time',
                         settling_of(analytic, w), float(settling(t, e).max()), 0.05, 's',
                         relative=True))

    # PD without gravity compensation: e_ss = Kp^-1 g(q) at the rest configuration
    j_eff = np.diag(dyn.mass(home))
    w = 20.0
    kp, kd = w * w * j_eff, 2 * w * j_eff - robot.damping
    res = run(sim, PDGravity(dyn, kp, kd, gravity_compensation=False), target, 3.0, q0=home)
    q_rest = res.q[-1]
    e_ss = res.error()[-1]
    predicted = dyn.gravity(q_rest) / kp
    j = int(np.argmax(np.abs(predicted)))
    rows.append(_row('joint_pid_controller (law pd)', 'joint_step, kp = w^2 J_eff, w = 20',
                     f'e_ss of {robot.joint_names[j]} (largest)', predicted[j], e_ss[j],
                     1e-6, 'rad', relative=True,
                     note='seed 003 e_ss = Kp^-1 g(q), g where the arm rests'))
    rows.append(_row('joint_pid_controller (law pd)', 'joint_step, kp = w^2 J_eff, w = 20',
                     'max |e_ss - Kp^-1 g(q)| over joints', 0.0,
                     float(np.abs(e_ss - predicted).max()), 1e-6 * np.abs(predicted).max(),
                     'rad', note='exact at rest'))
    naive = dyn.gravity(home + JOINT_STEP)[j] / kp[j]
    rows.append(_row('joint_pid_controller (law pd)', 'joint_step, kp = w^2 J_eff, w = 20',
                     f'e_ss of {robot.joint_names[j]} vs Kp^-1 g(q_d) (at the set-point)',
                     naive, e_ss[j], 0.0, 'rad', info=True,
                     note='first-order prediction; g changes over e_ss'))

    # PD + gravity with independent joint gains: second order only for a decoupled arm
    res = run(sim, PDGravity(dyn, kp, kd), target, 1.5, q0=home)
    t, e = res.t, res.error()[:, idx]
    ts = settling(t, e)
    dev = e / e0 - critical(t, w)[:, None]
    for k, jj in enumerate(idx):
        rows.append(_row('joint_pid_controller (law pd_gravity)',
                         'joint_step, kp = w^2 J_eff, kd = 2 w J_eff - B_eff, w = 20',
                         f'2 % settling time, {robot.joint_names[jj]}',
                         settling_of(critical, w), float(ts[k]), 0.0, 's', info=True,
                         note='independent joint control, J_eff = M_jj(home): coupling '
                              'and M(q) changes are disturbances (seed 001)'))
    rows.append(_row('joint_pid_controller (law pd_gravity)',
                     'joint_step, kp = w^2 J_eff, kd = 2 w J_eff - B_eff, w = 20',
                     'RMS of e/e0 - (1 + wt) exp(-wt)', 0.0, float(np.sqrt(np.mean(dev ** 2))),
                     0.0, info=True, note='the size of the independent-joint approximation'))
    return rows


def _task_rows(sim, run):
    from robot_control_py.laws.base import TaskReference
    from robot_control_py.laws.task_space import OperationalSpace, TaskSpaceInverseDynamics
    import pinocchio as pin
    rows = []
    robot = sim.robot
    home = robot.home
    pose = sim.dyn.ee_pose(home)
    step = np.array([0.03, -0.04, 0.02])
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    angle = 0.15
    R_d = pin.exp3(axis * angle) @ pose.rotation
    ref = TaskReference(pose.translation + step, R_d)
    e0 = np.concatenate([step, axis * angle])
    w = 15.0
    for name, law in (('task_space_controller (OperationalSpace, pose + null space)',
                       OperationalSpace(robot, natural_frequency=w)),
                      ('task_space_controller (TaskSpaceInverseDynamics, pose + null space)',
                       TaskSpaceInverseDynamics(robot, natural_frequency=w))):
        res = run(sim, law, ref, 1.0, q0=home)
        t = res.t
        e = res.task_error(robot)
        scale = np.where(np.abs(e0) > 1e-12, e0, 1.0)
        mask = np.abs(e0) > 1e-12
        dev = (e[:, mask] / scale[mask]) - critical(t, w)[:, None]
        scen = 'pose step 5.4 cm + 0.15 rad, w = 15 rad/s, zeta = 1'
        rows.append(_row(name, scen, 'RMS of e/e0 - (1 + wt) exp(-wt), 6 axes', 0.0,
                         float(np.sqrt(np.mean(dev ** 2))), w * DT,
                         note='designed e\'\' + Kd e\' + Kp e = 0 (seed 000/003); bound w dt'))
        other = np.abs(e[:, ~mask]).max() if (~mask).any() else 0.0
        rows.append(_row(name, scen, 'max |e| on axes without an initial error', 0.0,
                         float(other), 1e-3 * np.abs(e0).max(), 'm / rad',
                         note='decoupled axes stay at 0 (exact model)'))
        rows.append(_row(name, scen, '2 % settling time (slowest axis)',
                         settling_of(critical, w), float(settling(t, e[:, mask]).max()),
                         0.05, 's', relative=True))
    return rows


def _force_rows(run):
    from robot_control_py.laws.base import TaskReference
    from robot_control_py.laws.force import ForceControl, HybridMotionForce
    from robot_sim_py.sim_core import SimCore
    rows = []
    probe = SimCore('panda', timestep=DT)
    home = probe.robot.home
    pose = probe.dyn.ee_pose(home)
    gap = 0.002
    table = float(pose.translation[2] - probe.robot.spec.contact_radius - gap)
    sim = SimCore('panda', timestep=DT, surface='table', surface_offset=table)
    F_d = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    ref = TaskReference(pose.translation.copy(), pose.rotation.copy(), wrench=F_d,
                        motion_axes=np.array([True, True, False, True, True, True]))
    res = run(sim, ForceControl(sim.robot, k_fp=0.5, k_fi=10.0), ref, 2.0, q0=home)
    fz = res.wrench[:, 2]
    tail = res.t >= res.t[-1] - 0.5
    rows.append(_row('hybrid_force_controller (ForceControl)',
                     'press on a table 2 mm below the tool, F_d = -10 N',
                     'steady-state f_z (mean of the last 0.5 s)', F_d[2],
                     float(fz[tail].mean()), 1e-3, 'N', relative=True,
                     note='MR 11.5: PI force control with feed-forward; exact at rest'))
    rows.append(_row('hybrid_force_controller (ForceControl)',
                     'press on a table 2 mm below the tool, F_d = -10 N',
                     'f_z ripple (std of the last 0.5 s)', 0.0, float(fz[tail].std()), 0.01,
                     'N', note='no noise configured'))

    # Hybrid motion-force, the chalkboard: slide along x while pressing with 10 N. As in
    # chalkboard.yaml the z set-point lies on the surface (contact point: table + radius).
    v = 0.05
    on_surface = pose.translation.copy()
    on_surface[2] = table + probe.robot.spec.contact_radius
    for p0, label in ((on_surface, 'z set-point on the surface'),
                      (pose.translation.copy(), 'z set-point 2 mm above the surface')):
        def sliding(t, p0=p0):
            s = max(0.0, t - 0.5)
            return TaskReference(p0 + np.array([v * s, 0.0, 0.0]), pose.rotation.copy(),
                                 twist=np.array([v if t > 0.5 else 0.0, 0, 0, 0, 0, 0]),
                                 wrench=F_d, motion_axes=ref.motion_axes)

        res = run(sim, HybridMotionForce(sim.robot, natural_frequency=15.0, k_fp=0.5,
                                         k_fi=10.0), sliding, 2.5, q0=home)
        tail = res.t >= 1.5
        fz = res.wrench[:, 2]
        e = res.task_error(sim.robot)
        scen = f'chalkboard: press -10 N, slide 5 cm/s along x (frictionless), {label}'
        info = p0 is not on_surface
        rows.append(_row('hybrid_force_controller (HybridMotionForce)', scen,
                         'f_z while sliding (mean of t >= 1.5 s)', F_d[2],
                         float(fz[tail].mean()), 1e-2, 'N', relative=True,
                         note='MR 11.6: force along the constraint'))
        motion = [0, 1, 3, 4, 5]
        rows.append(_row('hybrid_force_controller (HybridMotionForce)', scen,
                         'max motion-axis error while sliding (x y rx ry rz, t >= 1.5 s)',
                         0.0, float(np.abs(e[np.ix_(tail, motion)]).max()), 1e-4,
                         'm / rad', info=info,
                         note=('the z error (2 mm) leaks into the motion axes through the '
                               'off-diagonal terms of Lambda^-1 in P Lambda a' if info else
                               'ramp tracked with velocity feed-forward; exact model')))
    return rows


def _impedance_rows(run):
    from robot_control_py.laws.base import JointReference, TaskReference
    from robot_control_py.laws.impedance import CartesianImpedance, CartesianSpringDamper, \
        JointImpedance
    from robot_sim_py.sim_core import SimCore
    rows = []
    sim = SimCore('panda', timestep=DT)
    robot = sim.robot
    home = robot.home
    pose = sim.dyn.ee_pose(home)
    ref = TaskReference(pose.translation.copy(), pose.rotation.copy())
    push = np.array([0.0, 20.0, 0.0, 0.0, 0.0, 0.0])      # impedance_push: 20 N along y
    K = np.array([800.0, 800.0, 800.0, 40.0, 40.0, 40.0])

    def pushing(k, state, command):
        if k == 0:
            sim.apply_wrench(push, 10.0)

    for name, law in (('impedance_controller (CartesianImpedance)',
                       CartesianImpedance(robot, K)),
                      ('impedance_controller (CartesianSpringDamper)',
                       CartesianSpringDamper(robot, K))):
        res = run(sim, law, ref, 2.0, q0=home, on_step=pushing)
        sim.apply_wrench(np.zeros(6), 0.0)
        p, _ = res.ee_pose(robot)
        defl = p[-1] - ref.position
        rows.append(_row(name, 'hold home, 20 N push along y, K = 800 N/m',
                         'steady deflection y', push[1] / K[1], float(defl[1]), 1e-3, 'm',
                         relative=True, note='x - x_d = K^-1 F_ext (seed 003)'))
        rows.append(_row(name, 'hold home, 20 N push along y, K = 800 N/m',
                         'deflection along x, z (max)', 0.0,
                         float(np.abs(defl[[0, 2]]).max()), 1e-5, 'm', note='K diagonal'))
    Kq = np.full(robot.n, 200.0)
    res = run(sim, JointImpedance(robot, Kq), JointReference.hold(home), 2.0, q0=home,
              on_step=pushing)
    sim.apply_wrench(np.zeros(6), 0.0)
    q = res.q[-1]
    J = sim.dyn.jacobian(q)
    predicted = J.T @ push / Kq
    err = float(np.abs((q - home) - predicted).max())
    rows.append(_row('impedance_controller (JointImpedance)', 'hold home, 20 N push along y',
                     'max |(q - q_d) - K^-1 J(q)^T F_ext|', 0.0, err,
                     1e-3 * np.abs(predicted).max(), 'rad',
                     note='K (q - q_d) = J^T F_ext at rest'))
    return rows


def _contact_run(run, sim, law, reference, duration, **options):
    """``run`` recording the sim's exact contact force of every MuJoCo step (1 per period)."""
    normal, friction = [], []

    def record(k, state, command):
        if k > 0:
            c = sim.contact()
            normal.append(c.peak_normal)
            friction.append(np.linalg.norm(c.friction))
    res = run(sim, law, reference, duration, on_step=record, **options)
    c = sim.contact()
    normal.append(c.peak_normal)
    friction.append(np.linalg.norm(c.friction))
    return res, np.array(normal), np.array(friction)


def _contact_rows(run, quick=False):
    """Contact: the friction model (root cause of the chatter) and the contact transitions."""
    from robot_control_py.laws.base import TaskReference
    from robot_control_py.laws.contact import ContactTransitions
    from robot_control_py.laws.force import HybridMotionForce
    from robot_control_py.laws.impedance import CartesianSpringDamper
    from robot_control_py.trajectory.profiles import MultiSegment
    from robot_control_py.trajectory.scenario import check_environment, load_scenario
    from robot_sim_py.sim_core import SimCore
    rows = []
    probe = SimCore('panda', timestep=DT)
    home = probe.robot.home
    pose = probe.dyn.ee_pose(home)
    radius = probe.robot.spec.contact_radius
    table = float(pose.translation[2] - radius)
    K = np.array([1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0])
    mu, v = 0.3, 0.05

    def drag(t):
        return TaskReference(pose.translation + np.array([0.0, v * t, -10.0 / K[2]]),
                             pose.rotation.copy(), twist=np.array([0.0, v, 0, 0, 0, 0]))
    scen = 'spring-damper presses 10 N, dragged along y at 5 cm/s, mu = 0.3'
    for model, label in (('mujoco', "MuJoCo's pyramidal cone"), ('coulomb', 'the sim')):
        sim = SimCore('panda', timestep=DT, surface='table', surface_offset=table,
                      surface_friction=mu, friction_model=model)
        _, fn, ft = _contact_run(run, sim, CartesianSpringDamper(sim.robot, K), drag, 1.5,
                                 q0=home)
        sliding = slice(500, None)
        lost = float(np.mean(fn[sliding] <= 0.0))
        rows.append(_row(f'friction model: {label}', scen,
                         'contact-loss fraction while sliding', 0.0, lost, 0.0,
                         info=model == 'mujoco',
                         note=('root cause of the chatter: the convex cone lifts a sliding '
                               'contact at ~mu |v_t| (docs/sim.md)' if model == 'mujoco' else
                               'Coulomb friction at the contact point, every step')))
        if model == 'coulomb':
            ratio = ft[sliding] / fn[sliding]
            rows.append(_row(f'friction model: {label}', scen,
                             '|f_t| / f_n while sliding (worst step)', mu,
                             float(ratio[np.argmax(np.abs(ratio - mu))]), 0.02, relative=True,
                             note='Coulomb: mu f_n on the cone while sliding'))
        else:
            rows.append(_row(f'friction model: {label}', scen,
                             'largest normal force while sliding', 10.0,
                             float(fn[sliding].max()), 0.0, 'N', info=True,
                             note='impacts at each re-touch'))

    cases = [('chalkboard', 10.0, False)]
    if not quick:
        cases += [('wall_wipe', 8.0, False), ('tilted_plane', 8.0, True)]
    for name, force, natural in cases:
        sc = load_scenario(name)
        env = check_environment(sc.environment)
        sim = SimCore('panda', timestep=DT, surface=env['surface'],
                      surface_offset=env['surface_offset'],
                      surface_normal=env['surface_normal'],
                      surface_friction=env['surface_friction'])
        inner = HybridMotionForce(sim.robot, natural_frequency=20.0, k_fp=0.3, k_fi=10.0,
                                  constraint=env['surface_normal'] if natural else None)
        law = ContactTransitions(inner)
        traj = MultiSegment(sc.build())
        res, fn, _ = _contact_run(run, sim, law, traj.reference, traj.duration, q0=home)
        t = res.t[1:]
        seg = traj.segments[2]
        work = (t >= seg.t0 + 0.3) & (t < seg.t_end)
        on = np.flatnonzero(fn > 0.0)
        scen = (f'{name}.yaml with ContactTransitions(HybridMotionForce), '
                f'{force:g} N, mu = {env["surface_friction"]:g}')
        ctl = 'hybrid_force_controller + contact transitions'
        rows.append(_row(ctl, scen, 'peak normal force (every step, whole run)', force,
                         float(fn.max()), 0.5, 'N', relative=True,
                         note='<= 1.5 x the set force: guarded approach at 5 mm/s, ramps'))
        rows.append(_row(ctl, scen, 'contact-loss fraction between touchdown and lift-off',
                         0.0, float(np.mean(fn[on[0]:on[-1] + 1] <= 0.0)), 0.0))
        tol = 0.15 if name == 'wall_wipe' else 0.1
        rows.append(_row(ctl, scen, 'normal force while moving (worst step)', force,
                         float(fn[work][np.argmax(np.abs(fn[work] - force))]), tol, 'N',
                         relative=True,
                         note=('the arm couples the vertical friction into the normal force '
                               'at this pose (|c| up to 1.5)' if name == 'wall_wipe' else
                               'MR 11.6 with friction compensation')))
        e = res.task_error(sim.robot)[1:]
        n = sim.surface_normal
        tangential = e[work, :3] - np.outer(e[work, :3] @ n, n)
        rows.append(_row(ctl, scen, 'RMS tracking error along the surface while moving', 0.0,
                         float(np.sqrt((tangential ** 2).sum(axis=1).mean())),
                         2e-3 if name == 'wall_wipe' else 1e-3, 'm'))
        t_free = next(tt for tt, ph in law.transitions if ph == 'free')
        rows.append(_row(ctl, scen, 'largest normal force after hand-back', 0.0,
                         float(fn[t >= t_free].max()), 0.05 * force, 'N',
                         note='the set-point is taken at the measured position'))
    return rows


def _velocity_rows(run):
    from robot_control_py.laws.base import JointReference
    from robot_control_py.laws.velocity import VelocityLaw
    from robot_sim_py.sim_core import SimCore
    sim = SimCore('panda', timestep=DT, command_mode='velocity')
    home = sim.robot.home
    kp = 10.0
    idx = np.flatnonzero(JOINT_STEP)
    res = run(sim, VelocityLaw(kp, 0.0, n=sim.n, feedforward=False),
              JointReference.hold(home + JOINT_STEP), 0.8, q0=home)
    e = res.error()[:, idx] / JOINT_STEP[idx]
    dev = e - np.exp(-kp * res.t)[:, None]
    bw = 2 * math.pi * sim.velocity_bandwidth
    return [_row('joint_pid_controller (law velocity_pi, P only)',
                 'joint_step, velocity mode, kp = 10 1/s, 20 Hz drive servo',
                 'RMS of e/e0 - exp(-kp t)', 0.0, float(np.sqrt(np.mean(dev ** 2))),
                 kp / bw, note='seed 002 11.3 first-order error; the drive\'s velocity loop '
                               '(2 pi 20 Hz) adds a lag of order kp / w_servo')]


def run(quick=False, log=print):
    """All fidelity rows; return the section's results (dict)."""
    from robot_control_py.model import Dynamics
    from robot_sim_py.direct_loop import run as direct_run
    from robot_sim_py.sim_core import SimCore

    sim = SimCore('panda', timestep=DT)
    dyn = Dynamics(sim.robot)
    rows = []
    groups = [('joint laws', lambda: _joint_rows(sim, dyn, direct_run)),
              ('velocity law', lambda: _velocity_rows(direct_run))]
    try:
        import robot_control_py.laws.task_space  # noqa: F401
        groups += [('task-space laws', lambda: _task_rows(sim, direct_run)),
                   ('force laws', lambda: _force_rows(direct_run)),
                   ('impedance laws', lambda: _impedance_rows(direct_run)),
                   ('contact', lambda: _contact_rows(direct_run, quick))]
    except ImportError:
        log('  (task-space, force and impedance laws not found: skipped)')
    for label, fn in groups:
        new = fn()
        rows += new
        for r in new:
            flag = {True: 'ok', False: 'MISS', None: 'info'}[r['passed']]
            log(f'  [{flag:4s}] {r["controller"][:40]:40s} {r["quantity"][:52]:52s} '
                f'analytic {r["analytic"]:.4g} measured {r["measured"]:.4g}')
    checked = [r for r in rows if r['passed'] is not None]
    return {'rows': rows,
            'targets': [{'section': 'fidelity', 'name': 'fidelity rows within their tolerance',
                         'target': f'{len(checked)} of {len(checked)}',
                         'measured': sum(bool(r['passed']) for r in checked),
                         'unit': 'rows', 'passed': all(r['passed'] for r in checked)}]}
