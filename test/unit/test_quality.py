"""Run quality on synthetic data: state counts on the period grid, sequence counts, gaps and
the NaN rows that break plotted lines, the zero-order-hold staircase, the real-time verdict
and the warning summary (pure numpy, no ROS)."""

import math

import numpy as np
import pytest

from robot_control_py import quality as q
from robot_control_py.recording import SequenceTrack

P = 1e-3        # the sim's period, s


def grid(a, b):
    """States k P for k = a..b (stamps in s)."""
    return np.arange(a, b + 1) * P


# ---------------------------------------------------------------- counts

def test_a_complete_recording_counts_every_state_of_the_window():
    t = grid(1, 2000)                                   # 0.001 .. 2.000 s
    c = q.state_count(t, P, 0.5004, 1.5)                # grid points 0.501 .. 1.500
    assert (c.recorded, c.expected, c.missing) == (1000, 1000, 0)
    assert c.complete and c.fraction == 1.0
    assert c.largest_gap == pytest.approx(P)
    assert c.line() == ('recording: 1,000 of 1,000 /joint_states (100.0 %), '
                        'largest gap 1 ms')


def test_lost_states_a_late_start_and_a_lost_tail_are_counted_and_gapped():
    t = grid(1, 2000)
    lost = (t > 0.7005) & (t < 0.7125)                  # 0.701 .. 0.712: 12 states
    t = np.concatenate([t[~lost], [0.3, 0.3]])          # a repeated state counts once
    t = t[t < 1.9]                                      # the tail 1.900 .. 2.000 never came
    c = q.state_count(t, P, 0.0995, 2.0)                # grid points 0.100 .. 2.000: 1901
    assert c.expected == 1901
    assert c.recorded == 1901 - 12 - 101
    assert c.missing == 113
    assert c.fraction == pytest.approx(1788 / 1901)
    # the largest gap is the lost tail: from the last state, 1.899 s, to the window end
    assert c.largest_gap == pytest.approx(0.101)
    assert '1,788 of 1,901 /joint_states (94.1 %), largest gap 101 ms' in c.line()


def test_a_recording_that_starts_after_the_window_start_misses_the_states_before():
    c = q.state_count(grid(201, 1000), P, 0.1, 1.0)      # published from 0.100, recorded 0.201
    assert (c.recorded, c.expected) == (800, 901)
    assert c.largest_gap == pytest.approx(0.101)


def test_without_window_the_count_runs_from_the_first_to_the_last_state():
    t = np.delete(grid(10, 110), [5, 6, 50])
    c = q.state_count(t, P)
    assert (c.recorded, c.expected) == (98, 101)
    assert c.largest_gap == pytest.approx(3 * P)
    with pytest.raises(ValueError):
        q.state_count(t, 0.0)


def test_sequence_numbers_count_what_the_publisher_sent():
    track = SequenceTrack()
    for seq in [5, 6, 7, 9, 10, 14]:                    # 8, 11, 12, 13 lost
        track.add(seq)
    track.add(None)                                     # no number: not counted
    c = q.sequence_count('/x/commands', track, t=[0.0, 0.001, 0.002, 0.004])
    assert (c.recorded, c.expected, c.missing, c.exact) == (6, 10, 4, True)
    assert c.largest_gap == pytest.approx(0.002)
    # two publishers: numbers interleave, no count can be made
    both = SequenceTrack()
    for seq in [1, 1, 2, 2, 3]:
        both.add(seq)
    c = q.sequence_count('/rosout', both)
    assert not c.exact and c.missing == 0 and 'not countable' in c.line()
    assert q.sequence_count('/y', {'first': 3, 'last': 7, 'count': 5,
                                   'backwards': 0}).complete


# ---------------------------------------------------------------- gaps and drawing

def test_break_gaps_inserts_one_nan_row_per_gap():
    t = np.array([0.0, 0.001, 0.002, 0.010, 0.011, 0.050])
    y = np.arange(6.0)
    m = np.column_stack([y, -y])
    tb, yb, mb = q.break_gaps(t, y, m, max_gap=0.0015)
    assert tb.tolist() == pytest.approx([0.0, 0.001, 0.002, 0.006, 0.010, 0.011, 0.0305,
                                         0.050])
    assert np.isnan(yb).nonzero()[0].tolist() == [3, 6]
    assert np.isnan(mb).all(axis=1).nonzero()[0].tolist() == [3, 6]
    assert yb[~np.isnan(yb)].tolist() == y.tolist()
    tb, yb = q.break_gaps(t[:3], y[:3], max_gap=0.0015)       # no gap: unchanged
    assert tb.tolist() == t[:3].tolist() and yb.tolist() == y[:3].tolist()


def test_zoh_steps_hold_each_value_until_the_next_sample():
    x, y = q.zoh_steps(np.array([0.0, 0.002, 0.004]), np.array([1.0, 2.0, 3.0]), t_end=0.005)
    assert x.tolist() == [0.0, 0.002, 0.002, 0.004, 0.004, 0.005]
    assert y.tolist() == [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
    x, y = q.zoh_steps(np.array([0.0, 1.0]), np.array([[1.0, 10.0], [2.0, 20.0]]))
    assert x.tolist() == [0.0, 1.0, 1.0, 1.0] and y[:, 1].tolist() == [10, 10, 20, 20]


# ---------------------------------------------------------------- real time

def status(in_time, holding=None, overruns=None, stops=None):
    n = len(in_time)
    return {'commands_in_time': np.array(in_time, dtype=float),
            'holding': np.array(holding or [False] * n),
            'overruns': np.array(overruns or [0] * n),
            'protective_stops': np.array(stops or [0] * n),
            'latency_p99': np.full(n, 0.012)}


def test_a_run_that_kept_real_time_says_nothing():
    t = np.arange(1.0, 6.0)
    rt = q.realtime_verdict(t, status([0.97, 0.99, 0.95, 1.0, 0.96]), 0.0, 6.0)
    assert rt.ok and rt.lines == () and rt.holds == 0
    assert rt.in_time == pytest.approx(0.974)


def test_late_commands_and_safe_holds_give_numbers_cause_and_lockstep():
    t = np.array([1.0, 2.0, 2.25, 3.0, 3.5, 4.0, 5.0])
    hold = [False, False, True, False, True, True, False]   # two holds: 0.75 s and 1.5 s
    rt = q.realtime_verdict(t, status([0.8, 0.7, math.nan, 0.5, 0.6, 0.4, 0.9], hold,
                                      overruns=[0, 0, 1, 1, 3, 3, 3]), 0.5, 5.5,
                            load=(7.5, 2))
    assert not rt.ok
    assert rt.in_time == pytest.approx(0.65)
    assert (rt.holds, rt.overruns) == (2, 3)
    assert rt.hold_time == pytest.approx(0.75 + 1.5)
    text = '\n'.join(rt.lines)
    assert '65 % of the commands in time (below 90 %)' in text
    assert '2 safe hold(s), 2.25 s of sim time holding' in text
    assert 'latency p99 up to 12 ms' in text and '3 overrun(s)' in text
    assert 'load average 7.5 on 2 cores' in text and '--lockstep' in text


def test_the_window_limits_the_verdict_and_lockstep_has_no_real_time_to_keep():
    t = np.array([1.0, 2.0, 3.0])
    s = status([0.2, 0.95, 0.97])
    assert q.realtime_verdict(t, s, 1.5, 3.5).ok                  # the bad window is before
    assert not q.realtime_verdict(t, s, 0.0, 3.5).ok
    rt = q.realtime_verdict(t, s, 0.0, 3.5, lockstep=True)
    assert rt.ok and rt.lines == ()
    stopped = q.realtime_verdict(t, status([1.0] * 3, stops=[0, 1, 1]), lockstep=True)
    assert not stopped.ok and '1 protective stop(s)' in stopped.lines[0]


def test_a_hold_that_lasts_to_the_window_end_counts_to_the_end():
    rt = q.realtime_verdict(np.array([1.0, 2.0]), status([1.0, 1.0], [False, True]), 0.0,
                            4.5)
    assert rt.holds == 1 and rt.hold_time == pytest.approx(2.5)


def test_the_wait_for_the_first_command_is_no_hold_but_a_window_never_answered_is():
    # The window opens while the sim holds the arm for the controller's first command.
    rt = q.realtime_verdict(np.array([0.0, 0.001, 1.0]), status([1.0] * 3, [True, False,
                                                                            False]),
                            0.0, 2.0, lockstep=True)
    assert rt.ok and rt.holds == 0 and rt.hold_time == 0.0
    never = q.realtime_verdict(np.array([0.0, 1.0]), status([1.0] * 2, [True, True]), 0.0,
                               2.0, lockstep=True)
    assert not never.ok and never.holds == 1


# ---------------------------------------------------------------- warnings

def test_warnings_are_counted_per_message_whatever_their_numbers():
    lines = ['[INFO] [1.0] [sim]: ready',
             "[WARN] [1797472980.797] [sim]: safe hold: no command for more than 0.02 s",
             "[WARN] [1797472981.881] [sim]: safe hold: no command for more than 0.02 s",
             "[WARN] [1797472982.001] [sim]: safe hold: no command for more than 0.05 s",
             '[ERROR] [1797472983.5] [sim]: protective stop at t = 1.9400 s: panda_joint6',
             "[WARN] [1797472984.1] [joint_pid_controller]: late reference",
             'plain text']
    got = q.warning_summary(lines)
    assert got[0] == (3, 'WARN', 'sim', 'safe hold: no command for more than 0.02 s')
    assert (1, 'ERROR', 'sim', 'protective stop at t = 1.9400 s: panda_joint6') in got
    assert len(got) == 3
    assert q.summary_lines(got[:1]) == [
        '3 x WARN sim: safe hold: no command for more than 0.02 s']
    assert q.warning_summary(lines, limit=1) == got[:1]


def test_window_edges_on_a_states_stamp_count_it_in_whatever_the_rounding():
    t = grid(98, 3000)
    c = q.state_count(t, P, 0.648 + 1e-15, 2.648 - 1e-15)     # stamps 0.648 .. 2.648
    assert (c.recorded, c.expected) == (2001, 2001)
    c = q.state_count(t, P, 0.6479999999999, 2.6480000000001)
    assert (c.recorded, c.expected) == (2001, 2001)
