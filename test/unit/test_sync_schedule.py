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
    # Two gaps of the state period (3 ms + 1 ns, rounding of 3 ms) ahead.
    assert got[2] == (True, True, 12 * MS + 1)
    # 3 ns off the lead: the same state; its lead stays on the grid of the first one
    # (6 ms + 1 ns + k 6 ms), not 12 ms - 2 ns + 6 ms - 6 ns.
    assert got[4] == (True, False, 18 * MS + 1)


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


def test_the_leads_keep_to_one_grid_whatever_the_rounding_of_the_states():
    # 1 kHz states whose stamps are rounded from a float time (+-1 ns): 500 Hz leads stay on
    # base + k * 2 ms exactly, so set-points published without the states (clock pacing)
    # land on the same stamps.
    jitter = [0, 0, 1, 0, -1, 0, 0, 1, 1, 0, -1, 0, 0, 0, 1, 0]
    got = _run([k * MS + j for k, j in enumerate(jitter)])
    leads = [lead for due, _, lead in got if due and lead is not None]
    # The grid starts at the first regular due state (2 ms + 1 ns), its step is 2 ms.
    assert len(leads) == 7
    assert leads == [2 * MS + 1 + k * 2 * MS for k in range(1, 8)]


def test_resume_after_clock_pacing_publishes_nothing_twice():
    sched = SyncSchedule(TOL)
    for k in range(5):
        sched.at_state(k * MS, 2 * MS)              # due at 4 ms, the lead is 6 ms
    assert sched.grid == (2 * MS, 2 * MS)
    assert sched.grid_for(2 * MS) == sched.grid and sched.grid_for(4 * MS) is None
    # The clock published 8 .. 30 ms; the first state of the new subscription is 17 ms.
    sched.resume(30 * MS)
    for k in range(17, 30):
        assert sched.at_state(k * MS, 2 * MS) == (False, False, None), k
    assert sched.at_state(30 * MS, 2 * MS) == (True, False, 32 * MS)
    assert sched.at_state(31 * MS, 2 * MS) == (False, False, None)
    assert sched.at_state(32 * MS, 2 * MS) == (True, False, 34 * MS)
    # A sim reset while resuming: due at once, with its own set-point.
    sched.resume(40 * MS)
    assert sched.at_state(0, 2 * MS, restart=True)[:2] == (True, True)
