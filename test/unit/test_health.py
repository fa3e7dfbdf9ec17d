"""health: the levels /diagnostics gives the sim and the controllers (pure, no ROS)."""

import math
from dataclasses import replace

import pytest

from robot_control_py import health
from robot_control_py.health import (ControllerSnapshot, CycleTimes, ERROR, OK, SimSnapshot,
                                     WARN, controller_checks, sim_checks)

RUNNING = SimSnapshot(wall=10.0, sim_time=5.0, periods=5000, target_rate=1000.0,
                      active='joint_pid_controller', latency=(2e-4, 5e-4, 1e-3, 1.0))


def later(s, seconds=1.0, periods=1000, **changes):
    """``s`` one period later: ``periods`` more periods in ``seconds`` of wall time."""
    return replace(s, wall=s.wall + seconds, sim_time=s.sim_time + periods / s.target_rate,
                   periods=s.periods + periods, **changes)


def levels(checks):
    return {c.name.split(': ')[1]: c.level for c in checks}


def test_a_healthy_sim_is_ok_with_its_rate_and_latency():
    checks = sim_checks(later(RUNNING), RUNNING, 'sim', 'panda')
    assert [c.name for c in checks] == ['sim: loop', 'sim: commands', 'sim: safety']
    assert levels(checks) == {'loop': OK, 'commands': OK, 'safety': OK}
    assert all(c.hardware_id == 'panda' for c in checks)
    loop, commands, _ = checks
    assert dict(loop.values)['achieved rate (Hz)'] == '1000'
    assert dict(loop.values)['real-time factor'] == '1'
    assert dict(commands.values)['latency p99 (ms)'] == '0.500'
    assert "commands from 'joint_pid_controller'" in commands.message


def test_the_first_period_judges_no_rate():
    checks = sim_checks(RUNNING, None)
    assert levels(checks)['loop'] == OK and 'starting' in checks[0].message


@pytest.mark.parametrize('periods, level', [(1000, OK), (901, OK), (899, WARN), (0, WARN)])
def test_a_real_time_loop_below_90_percent_of_its_rate_warns(periods, level):
    checks = sim_checks(later(RUNNING, periods=periods), RUNNING)
    assert levels(checks)['loop'] == level
    if level == WARN:
        assert f'loop rate {periods:.1f} Hz is below 90 %' in checks[0].message


def test_lockstep_and_paused_loops_are_not_judged_on_their_rate():
    lock = replace(RUNNING, lockstep=True)
    checks = sim_checks(later(lock, periods=250), lock)
    assert levels(checks)['loop'] == OK and 'lockstep: 250.0 Hz' in checks[0].message
    paused = replace(RUNNING, paused=True)
    assert levels(sim_checks(later(paused, periods=0), paused))['loop'] == OK
    # the period in which it was resumed: no judgement either
    assert levels(sim_checks(later(paused, periods=300, paused=False), paused))['loop'] == OK


def test_overruns_warn():
    checks = sim_checks(later(RUNNING, overruns=2), RUNNING)
    assert levels(checks)['loop'] == WARN and '2 overrun(s)' in checks[0].message


def test_rejected_commands_in_the_last_period_warn_then_clear():
    bad = later(RUNNING, rejected=3, last_rejection='rejected command: 9e9 is beyond')
    checks = sim_checks(bad, RUNNING)
    assert levels(checks) == {'loop': OK, 'commands': WARN, 'safety': OK}
    assert '3 rejected command(s) in the last period: rejected command: 9e9' in \
        checks[1].message
    assert levels(sim_checks(later(bad), bad))['commands'] == OK     # none since: OK


def test_watchdog_holds_warn_and_an_idle_hold_does_not():
    tripped = later(RUNNING, watchdog_holds=1, holding=True,
                    hold_reason="watchdog: no valid command for more than 0.02 s")
    checks = sim_checks(tripped, RUNNING)
    assert levels(checks)['commands'] == WARN
    assert '1 watchdog safe hold(s)' in checks[1].message and 'no valid command' in \
        checks[1].message
    # still holding on the watchdog a period later: still WARN
    assert levels(sim_checks(later(tripped), tripped))['commands'] == WARN
    idle = replace(RUNNING, active='', holding=True, hold_reason='waiting for a command')
    checks = sim_checks(later(idle), idle)
    assert levels(checks)['commands'] == OK and 'no active controller' in checks[1].message


def test_a_second_writer_on_the_command_topic_warns():
    held = later(RUNNING, foreign=('/a', '/b'))
    checks = sim_checks(held, RUNNING)
    assert levels(checks)['commands'] == WARN and '2 publishers' in checks[1].message


def test_a_protective_stop_is_an_error_until_cleared_then_a_warning_once():
    stopped = later(RUNNING, stopped=True, stops=1, holding=True,
                    stop_text='panda_joint4 at 3.1 rad/s beyond 2.61 rad/s')
    checks = sim_checks(stopped, RUNNING)
    assert levels(checks) == {'loop': OK, 'commands': OK, 'safety': ERROR}
    assert checks[2].message == 'protective stop: panda_joint4 at 3.1 rad/s beyond 2.61 rad/s'
    assert dict(checks[2].values)['protective stops'] == '1'
    assert levels(sim_checks(later(stopped), stopped))['safety'] == ERROR   # latched
    cleared = later(stopped, stopped=False, holding=False, stop_text='')
    assert levels(sim_checks(cleared, stopped))['safety'] == OK      # the stop was before
    # stopped and cleared within one period
    blip = later(RUNNING, stops=1)
    checks = sim_checks(blip, RUNNING)
    assert levels(checks)['safety'] == WARN and 'cleared' in checks[2].message


def test_divergence_and_a_second_sim_are_errors():
    diverged = later(RUNNING, diverged=True, stopped=True, problem='simulation diverged',
                     stop_text='simulation diverged')
    checks = sim_checks(diverged, RUNNING)
    assert levels(checks)['loop'] == ERROR and levels(checks)['safety'] == ERROR
    other = later(RUNNING, problem='another sim runs on this ROS_DOMAIN_ID')
    checks = sim_checks(other, RUNNING)
    assert levels(checks)['loop'] == ERROR and 'another sim' in checks[0].message


def test_the_worst_problem_comes_first_in_the_message():
    both = later(RUNNING, rejected=1, watchdog_holds=1, last_rejection='x')
    message = sim_checks(both, RUNNING)[1].message
    assert message.index('rejected') < message.index('watchdog')


# ---------------------------------------------------------------- controllers

ACTIVE = ControllerSnapshot(wall=10.0, active=True, commanding=True, law='pd_gravity',
                            command_mode='effort', answered=5000, loop_rate=1000.0,
                            nominal_rate=1000.0, compute=(1000, 2e-4, 8e-4))


def advanced(s, answered=1000, **changes):
    return replace(s, wall=s.wall + 1.0, answered=s.answered + answered, **changes)


def level(now, before):
    [check] = controller_checks(now, before, 'joint_pid_controller', 'panda')
    assert check.name == 'joint_pid_controller: control' and check.hardware_id == 'panda'
    return check.level, check.message


def test_an_active_controller_answering_every_state_is_ok():
    lvl, msg = level(advanced(ACTIVE), ACTIVE)
    assert lvl == OK and msg == 'active: pd_gravity (effort) at 1000.0 Hz'
    inactive = replace(ACTIVE, active=False, commanding=False)
    assert level(advanced(inactive, 0), inactive) == (OK, 'inactive')


def test_rejected_inputs_warn_for_one_period():
    bad = advanced(ACTIVE, rejected=2, last_rejection='3 positions, expected 7')
    lvl, msg = level(bad, ACTIVE)
    assert lvl == WARN and msg == '2 rejected input(s) in the last period: 3 positions, ' \
        'expected 7'
    assert level(advanced(bad), bad)[0] == OK
    # inactive controllers count their rejections too
    idle = replace(ACTIVE, active=False, commanding=False)
    assert level(advanced(idle, 0, rejected=1), idle)[0] == WARN


def test_a_protective_stop_is_an_error_for_the_active_controller_only():
    stopped = advanced(ACTIVE, sim_stopped=True)
    lvl, msg = level(stopped, ACTIVE)
    assert lvl == ERROR and msg.startswith('protective stop')
    idle = replace(ACTIVE, active=False, commanding=False)
    assert level(advanced(idle, 0, sim_stopped=True), idle)[0] == OK
    # the error outranks a warning in the same period
    lvl, msg = level(advanced(ACTIVE, sim_stopped=True, rejected=1), ACTIVE)
    assert lvl == ERROR and 'rejected' in msg


def test_holds_warn():
    assert level(advanced(ACTIVE, holds=1), ACTIVE)[0] == WARN
    lvl, msg = level(advanced(ACTIVE, holding='the measured wrench is missing'), ACTIVE)
    assert lvl == WARN and 'holding: the measured wrench is missing' in msg


@pytest.mark.parametrize('rate, lvl', [(1000.0, OK), (901.0, OK), (899.0, WARN)])
def test_a_controller_dropping_states_warns(rate, lvl):
    assert level(advanced(ACTIVE, loop_rate=rate), ACTIVE)[0] == lvl


def test_no_state_answered_warns_unless_the_sim_is_paused_or_stopped():
    lvl, msg = level(advanced(ACTIVE, 0), ACTIVE)
    assert lvl == WARN and 'no state answered' in msg
    assert level(advanced(ACTIVE, 0, sim_paused=True), ACTIVE)[0] == OK
    # just activated: not judged yet
    fresh = replace(ACTIVE, commanding=False)
    assert level(advanced(fresh, 0, commanding=True), fresh)[0] == OK


def test_a_cycle_longer_than_the_state_period_warns():
    slow = advanced(ACTIVE, compute=(1000, 1.2e-3, 3e-3))
    lvl, msg = level(slow, ACTIVE)
    assert lvl == WARN and 'a cycle takes 1.200 ms (median), longer than a state period ' \
        '(1.000 ms)' in msg
    # in lockstep the sim waits for the answer: not judged
    assert level(advanced(ACTIVE, compute=(1000, 1.2e-3, 3e-3), sim_lockstep=True),
                 ACTIVE)[0] == OK
    # a slow maximum alone is no warning (scheduling noise)
    assert level(advanced(ACTIVE, compute=(1000, 2e-4, 5e-3)), ACTIVE)[0] == OK


def test_cycle_times_give_the_periods_count_median_and_max():
    times = CycleTimes()
    for dt in (1e-4, 3e-4, 2e-4, 9e-4):
        times.add(dt)
    count, median, worst = times.take()
    assert (count, worst) == (4, 9e-4) and median == pytest.approx(2.5e-4)
    count, median, worst = times.take()
    assert count == 0 and math.isnan(median) and math.isnan(worst)
    assert times.total == 4


def test_levels_are_the_diagnostic_msgs_ones():
    assert (health.OK, health.WARN, health.ERROR, health.STALE) == (0, 1, 2, 3)
