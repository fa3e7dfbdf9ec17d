"""The contact scenarios and the scenario format's contact keys (pure, no sim)."""

import numpy as np
import pytest

from robot_control_py.model import load_robot, surface_plane
from robot_control_py.trajectory.scenario import (check_environment, load_scenario,
                                                  parse_scenario)
from robot_control_py.trajectory.validation import TrajectoryError

RADIUS = load_robot('panda').spec.contact_radius


def test_check_environment_fills_in_and_checks_the_contact_keys():
    env = check_environment({'surface': 'plane', 'surface_offset': 0.1,
                             'surface_normal': [0.0, 0.0, 2.0], 'surface_friction': 0.4})
    np.testing.assert_allclose(env['surface_normal'], [0, 0, 1])
    assert env['surface_offset'] == 0.1 and env['surface_friction'] == 0.4
    env = check_environment({})
    assert env == {'surface': 'none', 'surface_normal': None, 'surface_offset': 0.0,
                   'surface_friction': 0.0}
    for bad, match in (({'surface': 'plane'}, 'needs surface_normal'),
                       ({'surface_normal': [0, 0, 0]}, 'must not be zero'),
                       ({'surface_normal': [0, 1]}, '3 values'),
                       ({'surface_friction': -0.1}, '>= 0')):
        with pytest.raises(TrajectoryError, match=match):
            check_environment(bad)
    with pytest.raises(TrajectoryError, match='surface_normal'):
        parse_scenario({'name': 'x', 'robot': 'panda', 'kind': 'task',
                        'environment': {'surface': 'plane'},
                        'segments': [{'profile': 'hold', 'duration': 1.0}]})


@pytest.mark.parametrize('name, force', [('chalkboard', 10.0), ('wall_wipe', 8.0),
                                         ('tilted_plane', 8.0)])
def test_contact_scenarios_push_into_their_surface_from_5_mm_away(name, force):
    """Each contact scenario ends its free approach with the contact sphere 5 mm from the
    surface (the guarded approach's start), and its force segments push into the surface
    (F . n < 0) with the set force along the normal and nothing along the surface."""
    sc = load_scenario(name)
    env = check_environment(sc.environment)
    n, point = surface_plane(env['surface'], env['surface_offset'], env['surface_normal'])
    assert env['surface_friction'] > 0.0
    segments = sc.build()
    approach_end = segments[0].end_reference().position
    gap = n.dot(approach_end - point) - RADIUS
    assert gap == pytest.approx(0.005, abs=1e-6)
    in_contact = [s for s in segments if not s.end_reference().motion_axes[:3].all()]
    pressing = [s for s in in_contact if np.any(s.end_reference().wrench)]
    assert len(pressing) >= 2
    for seg in pressing:
        F = seg.end_reference().wrench[:3]
        assert F.dot(n) == pytest.approx(-force, abs=1e-6)
        np.testing.assert_allclose(F - F.dot(n) * n, 0.0, atol=1e-6)
    # the force is released (ramped to zero) before the axis goes back to motion control
    assert not np.any(in_contact[-1].end_reference().wrench)
    # the last segment is free motion away from the surface
    last = segments[-1].end_reference()
    assert last.motion_axes.all()
    assert n.dot(last.position - point) > RADIUS + 0.02
