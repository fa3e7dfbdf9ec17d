"""Touchdown, friction and lift-off in closed loop: ContactTransitions around every contact law.

The shipped contact scenarios (chalkboard, wall_wipe, tilted_plane) are built with
``load_scenario(...).build()`` and run on ``SimCore`` through the no-ROS loop
(``robot_sim_py.direct_loop.run``). The force checked is the sim's exact contact force at
every MuJoCo step (``SimCore.contact``; one control period is one step), never a decimated
recording. "Contact lost" means a zero normal force between the first and the last step in
contact; "chatter" is contact loss or a force standard deviation above 1 % of the set force.
"""

import functools

import numpy as np
import pytest

from robot_control_py.laws.contact import (APPROACH, CONTACT, ContactTransitions, FREE,
                                           RELEASE)
from robot_control_py.laws.force import ForceControl, HybridMotionForce
from robot_control_py.laws.impedance import CartesianImpedance, CartesianSpringDamper
from robot_control_py.trajectory.profiles import MultiSegment
from robot_control_py.trajectory.scenario import check_environment, load_scenario
from robot_sim_py import direct_loop
from robot_sim_py.sim_core import SimCore

pytestmark = pytest.mark.sim

K_IMP = [800.0, 800.0, 800.0, 40.0, 40.0, 40.0]      # the impedance node's default stiffness
LAWS = {
    'hybrid': lambda r, n: HybridMotionForce(r, natural_frequency=20.0, k_fp=0.3, k_fi=10.0,
                                             constraint=n),
    'force': lambda r, n: ForceControl(r, k_fp=0.3, k_fi=10.0),
    'impedance': lambda r, n: CartesianImpedance(r, K_IMP),
    'spring-damper': lambda r, n: CartesianSpringDamper(r, K_IMP),
}


@functools.lru_cache(maxsize=None)
def run_scenario(scenario, law_name, mu, natural_constraint=False, segments=None):
    """One ``Run``, shared by the tests that look at it (each takes seconds)."""
    return Run(scenario, law_name, mu, natural_constraint, segments)


class Run:
    """One scenario run: the law, the trajectory and what happened at every MuJoCo step.

    ``segments``: run only up to the end of that many segments.
    """

    def __init__(self, scenario, law_name, mu, natural_constraint=False, segments=None):
        sc = load_scenario(scenario)
        env = check_environment(sc.environment)
        self.sim = sim = SimCore('panda', surface=env['surface'],
                                 surface_offset=env['surface_offset'],
                                 surface_normal=env['surface_normal'], surface_friction=mu)
        normal = env['surface_normal'] if natural_constraint else None
        self.law = ContactTransitions(LAWS[law_name](sim.robot, normal))
        self.traj = traj = MultiSegment(sc.build())
        self.t, self.normal, self.phase, self.refs = [], [], [], []

        def on_step(k, state, u):
            # The contact of the step before this one (the reference the law just used).
            if k > 0:
                self._record()
            self.refs.append(self.law.reference)

        start = 0.0
        if law_name == 'force':
            # ForceControl cannot move: the hybrid law brings the tool to the approach point.
            pre = HybridMotionForce(sim.robot, natural_frequency=20.0)
            start = traj.segments[1].t0
            direct_loop.run(sim, pre, traj.reference, start)
        end = traj.t_end if segments is None else traj.segments[segments - 1].t_end
        self.res = direct_loop.run(sim, self.law, traj.reference, end - start,
                                   on_step=on_step)
        self._record()
        self.t, self.normal = np.array(self.t), np.array(self.normal)
        on = np.flatnonzero(self.normal > 0.0)
        self.first, self.last = on[0], on[-1]

    def _record(self):
        c = self.sim.contact()
        self.t.append(self.sim.t)
        self.normal.append(c.peak_normal)
        self.phase.append(self.law.phase)

    def phases(self):
        return [p for _, p in self.law.transitions]

    def time_of(self, phase):
        return next(t for t, p in self.law.transitions if p == phase)

    def during(self, segment, settle=0.2):
        """Mask of the steps (contact records) in ``segment`` (index), after ``settle`` s."""
        seg = self.traj.segments[segment]
        return (self.t >= seg.t0 + settle) & (self.t < seg.t_end)

    def moving(self, segment, settle=0.2):
        """Mask of the recorded samples (``res.t``) in ``segment``, after ``settle`` s."""
        seg = self.traj.segments[segment]
        return (self.res.t >= seg.t0 + settle) & (self.res.t < seg.t_end)


def _check_transitions(run, set_force):
    """Peak <= 1.5 set force, no contact loss once in contact, no push at hand-back."""
    assert run.phases() == [APPROACH, CONTACT, RELEASE, FREE]
    assert run.normal.max() <= 1.5 * set_force
    assert run.sim.stops == 0                   # the contact-force reflex never trips
    assert run.normal[run.first:run.last + 1].min() > 0.0            # never lost in between
    # Hand-back: the force ramps out without a spike and nothing presses afterwards.
    t_release, t_free = run.time_of(RELEASE), run.time_of(FREE)
    released = run.t >= t_release
    assert run.normal[released].max() <= run.normal[run.t < t_release][-1] + 0.01 * set_force
    assert run.normal[run.t >= t_free].max() < 0.05 * set_force


@pytest.mark.parametrize('law', sorted(LAWS))
def test_chalkboard_touches_down_and_lifts_off_cleanly(law):
    """The chalkboard (10 N, chalk mu = 0.3) with every force, hybrid and impedance law: a
    guarded approach at 5 mm/s, the force ramped in and out, z handed back at the measured
    position: peak normal force <= 15 N, the contact never lost while pressing, and after
    hand-back no force on the table."""
    run = run_scenario('chalkboard', law, 0.3)
    _check_transitions(run, 10.0)
    # Touchdown happens in the press segment, within the 5 mm approach at 5 mm/s (+ lag).
    t_touch = run.t[run.first]
    seg = run.traj.segments[1]
    assert seg.t0 < t_touch < seg.t0 + 0.005 / 0.005 + 0.3
    if law != 'force':
        # Motion laws: the z set-point at and after hand-back is not below the contact.
        k_free = np.searchsorted(run.res.t, run.time_of(FREE))
        z_contact = run.sim.surface_point[2] + run.sim.robot.spec.contact_radius
        assert min(r.position[2] for r in run.refs[k_free:]) >= z_contact - 1e-4


@pytest.mark.parametrize('mu', [0.3, 0.6])
def test_hybrid_chalkboard_with_friction_holds_the_force_and_the_line(mu):
    """MR 11.6 with chalk (mu = 0.3) and a rougher board (0.6): while drawing, the normal
    force stays within 10 % of 10 N, the line is tracked within 1 mm RMS and the orientation
    within 5 mrad (the friction compensation feeds the measured friction forward)."""
    run = run_scenario('chalkboard', 'hybrid', mu)
    draw = run.during(2)
    assert np.abs(run.normal[draw] - 10.0).max() <= 1.0
    err = run.res.task_error(run.sim.robot)
    moving = run.moving(2, 0.2)
    assert np.sqrt((err[moving, :2] ** 2).sum(axis=1).mean()) <= 1e-3
    assert np.abs(err[moving, 3:]).max() <= 5e-3
    _check_transitions(run, 10.0)


@pytest.mark.parametrize('mu', [0.3, 0.6])
@pytest.mark.parametrize('law', ['impedance', 'spring-damper'])
def test_an_impedance_press_on_a_surface_with_friction_holds_a_steady_force(law, mu):
    """The chalkboard's press segment (touchdown and hold, 10 N) with the Cartesian impedance
    laws on a surface with friction: once both force ramps are done (the scenario's 1.5 s and
    the transition's 0.5 s after touchdown), the force is within 5 % of 10 N to the end of
    the hold, and there is no chatter (no contact loss, std below 1 % of 10 N)."""
    run = run_scenario('chalkboard', law, mu) if mu == 0.3 else run_scenario(
        'chalkboard', law, mu, segments=2)
    seg = run.traj.segments[1]
    settled = max(seg.t0 + 1.5, run.time_of(CONTACT) + run.law.force_ramp_in)
    hold = (run.t >= settled) & (run.t < seg.t_end)
    f = run.normal[hold]
    assert f.size >= 300
    assert np.abs(f - 10.0).max() <= 0.5
    assert f.min() > 0.0 and f.std() < 0.1


def test_hybrid_wipes_a_wall():
    """wall_wipe: touch the wall (normal -x) at 5 mm/s, wipe a figure eight in y-z with 8 N
    (mu = 0.3), back away. Peak <= 12 N, never lost, no push at hand-back; while wiping the
    force stays within 15 % of 8 N: the arm's inertia couples the vertical friction into the
    normal force at this pose (a sliding contact's normal force is f_n / (1 - mu c.e) with
    |c| up to 1.5, docs/sim.md), which the force loop holds to this."""
    run = run_scenario('wall_wipe', 'hybrid', 0.3)
    _check_transitions(run, 8.0)
    wipe = run.during(2, settle=0.3)
    assert np.abs(run.normal[wipe] - 8.0).max() <= 1.2
    err = run.res.task_error(run.sim.robot)
    moving = run.moving(2, 0.3)
    assert np.sqrt((err[moving, 1:3] ** 2).sum(axis=1).mean()) <= 2e-3      # in the wall


def test_hybrid_draws_on_a_tilted_plane_with_the_natural_constraint_of_its_normal():
    """tilted_plane (20 degrees, mu = 0.3): the hybrid law's constraint is the plane's normal
    (constraint_from_normal), switched on in contact by ContactTransitions. Peak <= 12 N,
    never lost, no push at hand-back; while drawing the force along the normal stays within
    5 % of 8 N and the line in the plane within 1 mm RMS."""
    run = run_scenario('tilted_plane', 'hybrid', 0.3, natural_constraint=True)
    _check_transitions(run, 8.0)
    draw = run.during(2)
    assert np.abs(run.normal[draw] - 8.0).max() <= 0.4
    err = run.res.task_error(run.sim.robot)
    moving = run.moving(2, 0.2)
    n = run.sim.surface_normal
    tangential = err[moving, :3] - np.outer(err[moving, :3] @ n, n)
    assert np.sqrt((tangential ** 2).sum(axis=1).mean()) <= 1e-3
    assert run.law.inner.constraint is None                 # motion control after lift-off
