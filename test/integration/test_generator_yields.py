"""The trajectory generator yields when idle: a set-point published by hand is the reference.

The harness (robot_control_py.testing.SimRig): the lockstep sim, joint_pid_controller and the
generator with ``sync_to_states`` on one executor, the controller syncing each state to the
generator's set-points (``reference_sync_period``). After start-up the generator streams the
hold of the measured state for ``yield_after`` s, then stops (and says so on
/trajectory_generator/stream); the controller keeps its last reference and no longer waits
for set-points, so the lockstep sim runs on. A set-point published by hand is then the
controller's reference and the arm goes there, and nothing overrides it; a goal resumes the
stream at once and the controller follows it.
"""

import numpy as np
import pytest

from robot_control_py import names
from robot_control_py.model import load_robot
from robot_control_py.testing import SimRig

pytestmark = pytest.mark.ros

HOME = load_robot('panda').home.copy()
YIELD_AFTER = 0.05


def test_a_hand_published_set_point_works_once_the_generator_is_idle():
    with SimRig(controllers=[names.JOINT_PID], generator=True,
                params={names.TRAJECTORY: {'yield_after': YIELD_AFTER}}) as rig:
        pid, gen = rig.controllers[names.JOINT_PID], rig.generator
        assert pid.sync.period > 0.0            # lockstep: each state waits for its set-point
        rig.run_for(0.2)
        assert not gen.stream.streaming         # idle after the hold of the start-up state
        assert pid.sync.window[1] < rig.sim_time()      # the controller knows it
        n_ref = len(rig.joint_references)
        target = HOME + np.array([0.15, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
        rig.send_joint_reference(target)
        rig.run_for(1.5)                        # the lockstep sim did not wait for set-points
        refs = rig.joint_references[n_ref:]
        assert len(refs) == 1                   # the hand one: the generator published none
        state = rig.controller_state(names.JOINT_PID)
        np.testing.assert_array_equal(state.reference, target)
        assert np.abs(rig.q - target).max() < 2e-3, np.abs(rig.q - target).max()
        # A goal resumes the stream at once; the controller follows it to its end.
        back = HOME.copy()
        assert rig.joint_goal([(0.5, back)]).accepted
        rig.run_for(0.3)
        assert gen.stream.streaming and len(rig.joint_references) > n_ref + 100
        rig.run_for(1.5)
        np.testing.assert_allclose(rig.controller_state(names.JOINT_PID).reference, back,
                                   atol=1e-12)
        assert np.abs(rig.q - back).max() < 2e-3
        assert not gen.stream.streaming         # and it yielded again after the goal
