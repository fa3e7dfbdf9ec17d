"""SyncSchedule: which set-points a lockstep state calls for, and the one published ahead."""

from robot_control_py.nodes.setpoint_stream import SyncSchedule

MS = 1_000_000
TOL = 1000


def _run(stamps, period_ns=2 * MS):
    sched = SyncSchedule(TOL)
    return [sched.at_state(ns, period_ns) for ns in stamps]


def test_on_a_regular_grid_each_set_point_goes_out_at_the_due_state_before_its_own():
    # 1 kHz states, 500 Hz set-points: every other state is due.
    got = _run([k * MS for k in range(8)])
    assert got[0] == (True, True, None)             # first: its own, the gap is not known yet
    assert got[1] == (False, False, None)
    assert got[2] == (True, True, 4 * MS)           # two equal gaps: the next one ahead
    for k in (4, 6):
        assert got[k] == (True, False, (k + 2) * MS)    # its own went out at k - 2
        assert got[k + 1] == (False, False, None)


def test_the_lead_lands_on_the_state_grid_and_tolerates_rounding():
    # 3 ms states, 4 ms set-points: due at 0, 6, 12 (the first state at least 4 ms on).
    got = _run([0, 3 * MS, 6 * MS + 1, 9 * MS + 1, 12 * MS - 2, 15 * MS], 4 * MS)
    assert [g[0] for g in got] == [True, False, True, False, True, False]
    assert got[2] == (True, True, 12 * MS + 3)     # two of the last gap (3 ms + 1 ns)
    assert got[4] == (True, False, 18 * MS - 8)     # 5 ns off the lead: the same state


def test_off_the_grid_a_state_gets_its_own_set_point_at_once():
    # gaps of 1, 1, 5, 1, 1 ms: the 5 ms state is not the one the lead was for.
    got = _run([0, MS, 2 * MS, 7 * MS, 8 * MS, 9 * MS, 10 * MS])
    assert got[2] == (True, True, 4 * MS)
    assert got[3] == (True, True, None)             # irregular: no lead
    assert got[4] == (False, False, None)
    assert got[5] == (True, True, 11 * MS)          # regular again (1, 1)


def test_a_stamp_that_goes_back_or_a_restart_is_due_with_its_own_set_point():
    sched = SyncSchedule(TOL)
    for k in range(5):
        sched.at_state(k * MS, 2 * MS)
    assert sched.lead_ns == 6 * MS
    assert sched.at_state(0, 2 * MS) == (True, True, None)      # a sim reset
    assert sched.at_state(0, 2 * MS, restart=True) == (True, True, None)     # again
    sched.forget()
    assert sched.at_state(MS, 2 * MS) == (True, True, None)


def test_a_restart_between_due_states_publishes_the_state_and_the_lead_again():
    sched = SyncSchedule(TOL)
    for k in range(5):
        sched.at_state(k * MS, 2 * MS)              # due at 4 ms, the lead is 6 ms
    assert sched.at_state(5 * MS, 2 * MS, restart=True) == (True, True, 6 * MS)
    assert sched.at_state(5 * MS, 2 * MS, restart=True) == (True, True, 6 * MS)
    assert sched.at_state(6 * MS, 2 * MS) == (True, False, 8 * MS)     # the phase is kept
    # At a due state the restart publishes its own set-point and a new lead.
    assert sched.at_state(7 * MS, 2 * MS) == (False, False, None)
    assert sched.at_state(8 * MS, 2 * MS, restart=True) == (True, True, 10 * MS)
