"""/sim/reset brings the sim, the controllers and the generator to one consistent state.

The story (docs/sim.md, docs/trajectory.md): sim time goes on (the reset state is stamped
one period after the last state); /sim/status counts ``resets`` and gives
``last_reset_time``; the generator drops its goal (an action goal ends ABORTED) and holds
the reset state; the active controller activates again and holds the reset state instead
of pulling the arm back to the set-point streamed before the reset.
"""

import numpy as np
import pytest

from robot_control_py import names
from robot_control_py.cycle import AHEAD_SPAN
from robot_control_py.model import load_robot
from robot_control_py.testing import SimRig
from robot_interfaces_msgs.srv import ResetSim
from conftest import stamp

pytestmark = pytest.mark.ros

HOME = load_robot('panda').home.copy()
#: Where the goal goes (a motion of every joint by 0.25-0.4 rad in 1.5 s).
AWAY = HOME + np.array([0.4, 0.3, -0.3, 0.35, 0.3, -0.3, 0.4])


@pytest.mark.parametrize('controller', [names.JOINT_PID, names.TASK_SPACE])
def test_reset_mid_motion_holds_the_reset_state(controller):
    with SimRig(controllers=[controller], generator=True) as rig:
        rig.run_for(0.05)
        goal = rig.send_trajectory_goal([(1.5, AWAY)])
        rig.run_for(0.7)
        moved = np.abs(rig.q - HOME).max()
        assert moved > 0.1, moved                     # well on the way to AWAY
        res = rig.call(ResetSim, names.SRV_RESET, ResetSim.Request(configuration='home'))
        assert res.success, res.message
        rig.run_until(goal.done, timeout=0.5)
        assert goal.done and not goal.succeeded
        assert 'reset' in goal.error_string, goal.error_string
        rig.run_for(1.0)
        status = rig.status[-1]
        assert status.resets == 1
        all_stamps = np.array([stamp(m) for m in rig.states])
        assert np.all(np.diff(all_stamps) >= 0)                 # sim time never goes back
        # A lockstep sim says a state again when nobody answered it for 0.5 s (load).
        first = np.concatenate(([True], np.diff(all_stamps) > 0))
        states = [m for m, keep in zip(rig.states, first) if keep]
        all_stamps = all_stamps[first]
        k = int(np.flatnonzero(np.isclose(all_stamps, status.last_reset_time,
                                          rtol=0, atol=1e-9))[0])
        # The reset state is one period after the last state before it.
        assert all_stamps[k] - all_stamps[k - 1] == pytest.approx(1e-3, abs=1e-9)
        after = states[k:]
        stamps = all_stamps[k:]
        # The arm stays at the reset state (the old goal would pull it 0.3-0.4 rad away).
        q = np.array([m.position for m in after])
        assert np.abs(q - HOME).max() < 2e-3, np.abs(q - HOME).max()
        # The generator holds it: every set-point after the reset is HOME at rest. (The one
        # for the reset state went out a period ahead, from the old goal: its last copy, the
        # one the controller takes, is the hold.)
        last = {}
        for m in rig.joint_references:
            if stamp(m) >= stamps[0] - 1e-9:
                last[round(stamp(m) * 1e9)] = m
        refs = list(last.values())
        assert len(refs) > 100
        np.testing.assert_allclose([m.points[0].positions for m in refs],
                                   np.tile(HOME, (len(refs), 1)), atol=1e-12)
        assert rig.controllers[controller].commanding
        assert rig.generator.get_parameter('scenario').value == ''


def test_reset_while_the_generator_paces_by_the_clock():
    """With /clock every 50 periods (the launcher's lockstep) the generator leaves
    /joint_states once its joint trajectory runs. A reset then has it wait for the reset
    state (subscribing again), hold it, and go back to the clock's pace; a switch of the
    active controller gets the set-points ahead again. The arm holds the reset state, and
    every set-point after the reset is the hold."""
    params = {names.SIM_NODE: {'clock_divider': 50}}
    with SimRig(controllers=[names.JOINT_PID, names.COMPUTED_TORQUE], generator=True,
                params=params) as rig:
        gen = rig.generator
        rig.run_for(0.2)
        assert gen.clock_paced
        assert rig.joint_goal([(1.5, AWAY)]).accepted
        rig.run_for(0.7)
        assert gen.clock_paced
        assert np.abs(rig.q - HOME).max() > 0.1
        res = rig.call(ResetSim, names.SRV_RESET, ResetSim.Request(configuration='home'))
        assert res.success, res.message
        rig.run_for(0.5)
        assert rig.status[-1].resets == 1
        reset_t = rig.status[-1].last_reset_time
        rig.run_for(0.3)
        assert gen.clock_paced                       # the hold is a joint trajectory again
        # A switch while the clock paces: the new controller takes over at once.
        rig.activate(names.COMPUTED_TORQUE)
        rig.run_for(0.3)
        assert rig.controllers[names.COMPUTED_TORQUE].commanding
        after = [m for m in rig.states if stamp(m) >= reset_t - 1e-9]
        q = np.array([m.position for m in after])
        assert len(after) > 900 and np.abs(q - HOME).max() < 2e-3, np.abs(q - HOME).max()
        # The set-points published ahead before the reset are stamped in the AHEAD_SPAN
        # after it, which the controllers ignore; every one after it is the hold.
        last = {}
        for m in rig.joint_references:
            if stamp(m) >= reset_t + AHEAD_SPAN - 1e-9:
                last[round(stamp(m) * 1e9)] = m
        assert len(last) > 100              # (it yields 0.5 s after the reset)
        np.testing.assert_allclose([m.points[0].positions for m in last.values()],
                                   np.tile(HOME, (len(last), 1)), atol=1e-12)
