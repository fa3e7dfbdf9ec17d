"""Integration tests written with the suite's harness, robot_control_py.testing.

This file is the example of docs/testing.md, word for word. It needs the harness's pytest
plugin: ``pytest_plugins = ['robot_control_py.testing']`` in the top-level conftest.py.
"""

import numpy as np
import pytest

from robot_control_py import names
from robot_control_py.testing import joint_tolerances

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])      # the panda's, rad
TARGET = HOME + np.array([0.1, -0.05, 0.05, 0.1, 0.0, 0.05, 0.1])


@pytest.mark.sim_rig(controllers=[names.COMPUTED_TORQUE], generator=True)
def test_computed_torque_follows_a_trajectory_goal(sim_rig):
    rig = sim_rig               # the sim (lockstep), computed torque (active), the generator
    rig.run_for(0.05)           # 50 ms of sim time: holding home
    np.testing.assert_allclose(rig.q, HOME, atol=1e-6)

    goal = rig.follow_joint_trajectory(             # FollowJointTrajectory, one point
        [(0.5, TARGET)], goal_tolerance=joint_tolerances(rig.joint_names, 1e-3),
        goal_time_tolerance=0.5)
    assert goal.succeeded, goal.error_string
    assert len(goal.feedback) >= 10                 # 20 Hz of sim time over 0.5 s
    assert np.abs(rig.q - TARGET).max() < 1e-3

    state = rig.controller_state(names.COMPUTED_TORQUE)    # its ~/controller_state
    assert state.active and state.rejected_inputs == 0
    assert state.saturation_fraction == 0.0


def test_joint_pid_settles_on_a_step_reference(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID])   # no generator: we send references
    rig.run_for(0.01)
    target = rig.q + 0.1
    rig.send_joint_reference(target)                       # one /joint_reference set-point
    assert rig.run_until(lambda: np.abs(rig.q - target).max() < 1e-3, timeout=2.0)
    assert rig.controller_state(names.JOINT_PID).error_max >= 0.1 - 1e-9
