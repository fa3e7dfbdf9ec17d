"""Force control and hybrid motion-force control in closed loop with MuJoCo (SimCore, 1 kHz).

The panda's contact sphere starts resting on a frictionless table (z = its bottom) at home;
the measured wrench is the sim's F/T reading in world axes at the EE point
(``SimCore.wrench_world``: the wrench the EE applies to the environment), and the contact
force checked is the exact one (no sensor noise). Pressing down with 10 N is
``F_d = [0, 0, -10, 0, 0, 0]``.
"""

import numpy as np
import pytest

from robot_control_py.laws.base import TaskReference
from robot_control_py.laws.force import ForceControl, HybridMotionForce
from robot_control_py.model import Dynamics, load_robot
from robot_control_py.trajectory.profiles import CartesianLine
from robot_sim_py.sim_core import SimCore

pytestmark = pytest.mark.sim

DT = 1e-3
F_D = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
#: Chalkboard selection: x, y and the orientation are moved, z is pushed.
AXES = np.array([True, True, False, True, True, True])


def _table():
    robot = load_robot('panda')
    pose = Dynamics(robot).ee_pose(robot.home)
    sim = SimCore('panda', timestep=DT, surface='table',
                  surface_offset=pose.translation[2] - robot.spec.contact_radius)
    return sim, pose


def _run(sim, law, reference, steps):
    """Closed loop; ``reference`` is a TaskReference or a function of t. Returns the exact
    contact wrench after each step, the task errors and the EE positions."""
    state = sim.state()
    law.reset(state)
    wrenches, errors, positions = [], [], []
    for _ in range(steps):
        ref = reference(state.t) if callable(reference) else reference
        tau = law.update(state.t, state, ref, sim.wrench_world())
        sim.step(tau)
        state = sim.state()
        wrenches.append(sim.wrench_world(exact=True))
        errors.append(law.error.copy())
        positions.append(sim.ee_position())
    return np.array(wrenches), np.array(errors), np.array(positions)


@pytest.mark.parametrize('task', ['pose', 'position'])
def test_force_regulation_reaches_the_set_force(task):
    """MR 11.5 PI force control: the normal force settles at 10 N within 2 % (the last
    0.3 s of 1.5 s), no tangential force appears and the EE stays on the spot."""
    sim, pose = _table()
    law = ForceControl(sim.robot, task=task, k_fp=0.3, k_fi=10.0)
    ref = TaskReference(position=pose.translation, rotation=pose.rotation, wrench=F_D)
    wrenches, _, positions = _run(sim, law, ref, 1500)
    tail = wrenches[-300:]
    assert np.abs(tail[:, 2] - F_D[2]).max() <= 0.02 * abs(F_D[2])
    assert np.abs(tail[:, :2]).max() < 1e-6
    assert np.linalg.norm(positions[-1, :2] - pose.translation[:2]) < 1e-3


def test_force_regulation_without_pushing_gives_no_force():
    """The same law with F_d = 0 leaves the table alone: a law that always pushed would fail."""
    sim, pose = _table()
    law = ForceControl(sim.robot, k_fp=0.3, k_fi=10.0)
    ref = TaskReference(position=pose.translation, rotation=pose.rotation)
    wrenches, _, _ = _run(sim, law, ref, 500)
    assert np.abs(wrenches).max() < 1e-3


@pytest.mark.parametrize('k_fi, ok', [(0.0, False), (10.0, True)])
def test_the_force_integral_removes_the_error_of_a_wrong_model(k_fi, ok):
    """With a controller model 20 % too heavy the hybrid law's feedforward and proportional
    terms leave a large force error; the integral (MR 11.5) brings it within 2 %."""
    sim, pose = _table()
    wrong = load_robot('panda', mass_scale=1.2)
    law = HybridMotionForce(wrong, natural_frequency=20.0, k_fp=0.3, k_fi=k_fi)
    ref = TaskReference(position=pose.translation, rotation=pose.rotation, wrench=F_D,
                        motion_axes=AXES)
    wrenches, _, _ = _run(sim, law, ref, 1500)
    error = np.abs(wrenches[-300:, 2] - F_D[2]).max() / abs(F_D[2])
    assert (error <= 0.02) == ok, error


@pytest.mark.parametrize('constraint', [None, [0.0, 0.0, 1.0]],
                         ids=['from-motion-axes', 'from-surface-normal'])
def test_chalkboard_tracks_the_line_while_holding_the_force(constraint):
    """MR 11.6, the chalkboard: slide 0.16 m along a line on the table (quintic, 2 s) while
    pressing with 10 N. The line is tracked within 0.1 mm and 1 mrad, the normal force stays
    within 2 % throughout the motion (10 % is the brief's bound) and within 2 % at rest."""
    sim, pose = _table()
    law = HybridMotionForce(sim.robot, natural_frequency=20.0, k_fp=0.3, k_fi=10.0,
                            constraint=constraint)
    p0, R0 = pose.translation, pose.rotation
    p1 = p0 + np.array([0.15, 0.05, 0.0])
    line = CartesianLine(p0, R0, p1, R0, duration=2.0, t0=0.5, wrench=F_D, motion_axes=AXES)

    def reference(t):
        return line.sample(min(max(t, line.t0), line.t_end))

    wrenches, errors, positions = _run(sim, law, reference, 3000)
    moving = slice(300, 2500)
    assert np.abs(errors[moving, :2]).max() < 1e-4                      # along the line
    assert np.abs(errors[moving, 3:]).max() < 1e-3
    assert np.abs(wrenches[moving, 2] - F_D[2]).max() <= 0.02 * abs(F_D[2])
    assert np.abs(wrenches[-300:, 2] - F_D[2]).max() <= 0.02 * abs(F_D[2])
    # It did slide all the way, staying on the table.
    np.testing.assert_allclose(positions[-1, :2], p1[:2], atol=1e-4)
    assert abs(positions[-1, 2] - p0[2]) < 1e-4
    # Deviation from the straight line p0 -> p1 in the table plane.
    d = (p1 - p0)[:2] / np.linalg.norm((p1 - p0)[:2])
    rel = positions[:, :2] - p0[:2]
    assert np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]).max() < 1e-4


def test_chalkboard_without_the_force_axis_does_not_press():
    """All axes motion-controlled (no natural constraint): the hybrid law is plain motion
    control and the desired wrench is ignored, so the table feels (almost) nothing."""
    sim, pose = _table()
    law = HybridMotionForce(sim.robot, natural_frequency=20.0, k_fp=0.3, k_fi=10.0)
    ref = TaskReference(position=pose.translation, rotation=pose.rotation, wrench=F_D)
    wrenches, _, _ = _run(sim, law, ref, 500)
    assert np.abs(wrenches[-100:, 2]).max() < 0.1
