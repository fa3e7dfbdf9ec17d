"""The sim's contact model and its exact contact force (SimCore.contact, peak_contact_force).

The panda's contact sphere (radius 1 cm, centred on the EE point) against a table, a wall or a
tilted plane. Forces are the ones the end effector applies to the surface, world frame. The
laws used to press are pure (exact model), so what is checked is the sim's contact: the
normal force equals the force-torque reading, Coulomb friction sticks inside the cone and
slides on it, and sliding does not make the end effector hop (MuJoCo's own convex friction
does: docs/sim.md, contact model).
"""

import numpy as np
import pytest

from robot_control_py.laws.base import TaskReference
from robot_control_py.laws.force import ForceControl
from robot_control_py.laws.impedance import CartesianSpringDamper
from robot_control_py.model import Dynamics, load_robot, surface_plane
from robot_sim_py.sim_core import ContactForce, SimCore

pytestmark = pytest.mark.sim

ROBOT = load_robot('panda')
HOME = Dynamics(ROBOT).ee_pose(ROBOT.home)
RADIUS = ROBOT.spec.contact_radius
#: Table height with the sphere resting on it at home.
TABLE = float(HOME.translation[2] - RADIUS)
K = np.array([1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0])


def _press(sim, law, reference, steps):
    """Run the law; return the ContactForce after every step and the EE positions."""
    state = sim.state()
    law.reset(state)
    contacts, positions = [], []
    for _ in range(steps):
        ref = reference(state.t) if callable(reference) else reference
        sim.step(law.update(state.t, state, ref, sim.wrench_world()))
        state = sim.state()
        contacts.append(sim.contact())
        positions.append(sim.ee_position())
    return contacts, np.array(positions)


def test_surface_plane_gives_the_normal_and_a_point_of_each_surface():
    n, p = surface_plane('table', 0.3)
    np.testing.assert_allclose(n, [0, 0, 1])
    np.testing.assert_allclose(p, [0, 0, 0.3])
    n, p = surface_plane('wall', 0.6)
    np.testing.assert_allclose(n, [-1, 0, 0])
    np.testing.assert_allclose(p, [0.6, 0, 0])           # the plane x = 0.6
    n, p = surface_plane('plane', 0.2, [0.0, 3.0, 4.0])
    np.testing.assert_allclose(n, [0, 0.6, 0.8])
    assert n.dot(p) == pytest.approx(0.2)
    assert surface_plane('none') == (None, None)
    with pytest.raises(ValueError, match='surface_normal'):
        surface_plane('plane', 0.0, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='surface must be one of'):
        SimCore('panda', surface='floor')


def test_no_surface_means_no_contact():
    sim = SimCore('panda')
    sim.step(sim.hold_torque())
    c = sim.contact()
    assert isinstance(c, ContactForce)
    assert not c.in_contact and c.normal == 0.0 and c.point is None
    assert sim.peak_contact_force() == 0.0
    assert sim.surface_normal is None


def test_the_contact_force_is_the_sensor_reading_of_a_press():
    """ForceControl presses with 10 N on a frictionless table: the exact contact force is
    [0, 0, -10] (what the EE applies), equals the exact F/T reading, and the contact point is
    the sphere's bottom under the EE point."""
    sim = SimCore('panda', surface='table', surface_offset=TABLE)
    law = ForceControl(ROBOT, k_fp=0.3, k_fi=10.0)
    ref = TaskReference(position=HOME.translation, rotation=HOME.rotation,
                        wrench=[0, 0, -10.0, 0, 0, 0])
    contacts, _ = _press(sim, law, ref, 1000)
    c = contacts[-1]
    assert c.in_contact
    assert c.normal == pytest.approx(10.0, abs=0.05)
    np.testing.assert_allclose(c.force, sim.wrench_world(exact=True)[:3], atol=1e-9)
    np.testing.assert_allclose(c.friction, 0.0, atol=1e-12)
    np.testing.assert_allclose(c.point[:2], sim.ee_position()[:2], atol=1e-5)
    assert c.point[2] == pytest.approx(TABLE, abs=1e-4)
    # A firm contact: 10 N press the sphere less than 0.1 mm into the table.
    assert 0.0 < TABLE + RADIUS - sim.ee_position()[2] < 1e-4


def test_the_peak_covers_every_substep_of_a_period():
    """The sphere 0.1 mm above the table, pushed down with 20 N: 30 periods of one MuJoCo
    step and one period of 30 steps see the same steps; the long period's peak is the
    largest per-step force (the touchdown transient), above its last step's force, and the
    next quiet period's peak forgets it."""
    def push(sim):
        q = sim.state().q
        return sim.dyn.gravity(q) + sim.dyn.jacobian(q).T @ np.array([0, 0, -20.0, 0, 0, 0])
    one = SimCore('panda', surface='table', surface_offset=TABLE - 0.0001)
    tau = push(one)
    normals, forces = [], []
    for _ in range(30):
        one.step(tau)
        normals.append(one.contact().normal)
        forces.append(np.linalg.norm(one.contact().force))
        assert one.peak_contact_force() == pytest.approx(forces[-1])
    sim = SimCore('panda', surface='table', surface_offset=TABLE - 0.0001)
    sim.step(tau, substeps=30)
    c = sim.contact()
    assert normals[0] == 0.0 and max(normals) > 0.0          # it touched down in the period
    assert c.normal == pytest.approx(normals[-1], rel=1e-9)
    assert c.peak_normal == pytest.approx(max(normals), rel=1e-9)
    assert sim.peak_contact_force() == pytest.approx(max(forces), rel=1e-9)
    assert c.peak_normal > c.normal
    sim.reset(time=1.0)
    sim.step(sim.hold_torque(), substeps=10)
    assert sim.peak_contact_force() == 0.0


@pytest.mark.parametrize('mu', [0.3, 0.6])
def test_friction_sticks_inside_the_cone(mu):
    """A spring-damper pressing 10 N and pulling sideways with 2 N (< mu 10 N): the contact
    sticks, the friction reads the 2 N pull, and the EE does not creep (< 5 um in 2 s)."""
    sim = SimCore('panda', surface='table', surface_offset=TABLE, surface_friction=mu)
    law = CartesianSpringDamper(ROBOT, K)
    ref = TaskReference(position=HOME.translation + [2.0 / K[0], 0.0, -10.0 / K[2]],
                        rotation=HOME.rotation)
    contacts, p = _press(sim, law, ref, 2500)
    assert np.linalg.norm(p[-1] - p[500]) < 5e-6
    c = contacts[-1]
    assert c.friction[0] == pytest.approx(2.0, abs=0.05)
    assert c.normal == pytest.approx(10.0, abs=0.1)
    assert np.linalg.norm(c.friction) < mu * c.normal


@pytest.mark.parametrize('mu', [0.3, 0.6])
def test_friction_slides_on_the_cone_without_hopping(mu):
    """The same press dragged along y at 5 cm/s: Coulomb friction |f_t| = mu f_n opposes the
    motion (the EE drags the surface along +y), and the contact is never lost. (With MuJoCo's
    own friction cone the contact is lost most of the time here.)"""
    sim = SimCore('panda', surface='table', surface_offset=TABLE, surface_friction=mu)
    law = CartesianSpringDamper(ROBOT, K)
    v = 0.05

    def reference(t):
        return TaskReference(position=HOME.translation + [0.0, v * t, -10.0 / K[2]],
                             rotation=HOME.rotation, twist=np.r_[0.0, v, 0.0, 0, 0, 0])
    contacts, _ = _press(sim, law, reference, 1500)
    sliding = contacts[500:]
    assert all(c.in_contact for c in sliding)
    ratio = np.array([np.linalg.norm(c.friction) / c.normal for c in sliding])
    np.testing.assert_allclose(ratio, mu, rtol=0.02)
    assert all(c.friction[1] > 0.0 for c in sliding)


def test_mujoco_friction_makes_a_sliding_press_hop():
    """The root cause kept as an option (friction_model='mujoco', MuJoCo's pyramidal cone):
    the same 5 cm/s drag at mu = 0.3 loses the contact most of the time and spikes far above
    the 10 N press (docs/sim.md, contact model)."""
    sim = SimCore('panda', surface='table', surface_offset=TABLE, surface_friction=0.3,
                  friction_model='mujoco')
    law = CartesianSpringDamper(ROBOT, K)

    def reference(t):
        return TaskReference(position=HOME.translation + [0.0, 0.05 * t, -10.0 / K[2]],
                             rotation=HOME.rotation, twist=np.r_[0.0, 0.05, 0.0, 0, 0, 0])
    contacts, _ = _press(sim, law, reference, 1500)
    lost = np.mean([not c.in_contact for c in contacts[500:]])
    assert lost > 0.3
    assert max(c.normal for c in contacts[500:]) > 20.0


@pytest.mark.parametrize('surface, normal', [
    ('wall', [-1.0, 0.0, 0.0]),
    ('plane', [-0.34202014, 0.0, 0.93969262]),
], ids=['wall', 'tilted-plane'])
def test_a_press_on_a_wall_or_a_tilted_plane_is_along_its_normal(surface, normal):
    """ForceControl pushing 8 N along -n, the surface 2 mm from the sphere at home: the
    contact force is -8 n (the EE applies it against the normal) and the contact point lies
    on the plane."""
    n_given = np.asarray(normal)
    gap = HOME.translation - (RADIUS + 0.002) * n_given
    offset = float(gap[0]) if surface == 'wall' else float(n_given.dot(gap))
    normal = None if surface == 'wall' else normal
    sim = SimCore('panda', surface=surface, surface_offset=offset, surface_normal=normal,
                  surface_friction=0.3)
    n = sim.surface_normal
    law = ForceControl(ROBOT, k_fp=0.3, k_fi=10.0)
    ref = TaskReference(position=HOME.translation, rotation=HOME.rotation,
                        wrench=np.r_[-8.0 * n, 0, 0, 0])
    contacts, _ = _press(sim, law, ref, 2000)
    c = contacts[-1]
    assert c.normal == pytest.approx(8.0, abs=0.1)
    np.testing.assert_allclose(c.force, -8.0 * n, atol=0.15)
    assert n.dot(c.point) == pytest.approx(n.dot(sim.surface_point), abs=2e-4)
