"""Lockstep is reproducible end to end: two launcher runs, the same results and states.

``scripts/launch.py --lockstep`` runs the sim, the trajectory generator (``sync_to_states``),
the controller and the launcher's recorder as separate processes. Everything that reaches
the loop comes by message and is waited for (the generator's set-point of each state it
covers, the state's own wrench), the scenario is planned at the sim's first state before the
controller makes it step, and the controller hands over from that state; so two runs of a
scenario give the same recorded ``/joint_states`` to the bit and the same results table,
whatever the machine's load did to their wall-clock timing. Checked for a joint scenario
(joint_step: the step at 1 s) and a contact scenario (chalkboard through the touchdown on
the table, whose force peak differed between runs before: 707 N against 1,411 N).
"""

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LAUNCH = os.path.join(ROOT, 'scripts', 'launch.py')

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def run(run_dir, scenario, duration, extra=()):
    cmd = [sys.executable, LAUNCH, '--scenario', scenario, '--lockstep', '--only-used',
           '--duration', str(duration), '--no-plots', '--quiet', '--run-dir', str(run_dir),
           *extra]
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stdout
    with open(os.path.join(run_dir, 'results.json')) as f:
        return json.load(f)


def recorded(run_dir, t_end):
    """Stamp (ns) -> (positions, velocities, efforts) of every /joint_states up to t_end,
    and the recorded wrenches the same way (a state said again is the same message)."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages
    out = {'/joint_states': {}, '/ft_sensor/wrench': {}}
    for m in read_ros2_messages(os.path.join(run_dir, 'recording.mcap'), topics=list(out)):
        msg, stamp = m.ros_msg, m.ros_msg.header.stamp
        ns = stamp.sec * 10 ** 9 + stamp.nanosec
        if ns > t_end * 1e9 + 1:
            continue
        if m.channel.topic == '/joint_states':
            value = (tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))
        else:
            f, t = msg.wrench.force, msg.wrench.torque
            value = (f.x, f.y, f.z, t.x, t.y, t.z)
        assert out[m.channel.topic].setdefault(ns, value) == value
    return out


@pytest.mark.parametrize('scenario, duration', [('joint_step', 1.5), ('chalkboard', 4.5)])
def test_two_lockstep_runs_give_the_same_states_and_results(tmp_path, scenario, duration):
    a = run(tmp_path / 'a', scenario, duration)
    b = run(tmp_path / 'b', scenario, duration)
    assert a['t_start'] == b['t_start'] == 0.0          # planned at the sim's first state
    assert a['t_end'] == b['t_end'] == duration
    assert a['controllers'] == b['controllers']        # the results table, every number
    ra, rb = recorded(tmp_path / 'a', duration), recorded(tmp_path / 'b', duration)
    states = ra['/joint_states']
    # every period from t = 0 to the end was recorded, in both runs, with the same numbers
    assert sorted(states) == [k * 1_000_000 for k in range(round(duration * 1000) + 1)]
    assert rb['/joint_states'] == states
    assert rb['/ft_sensor/wrench'] == ra['/ft_sensor/wrench']
    q = np.array([states[k][0] for k in sorted(states)])
    assert np.abs(q[-1] - q[0]).max() > 0.05          # the runs did something
    if scenario == 'chalkboard':
        fz = np.array([w[2] for w in ra['/ft_sensor/wrench'].values()])
        assert np.abs(fz).max() > 5.0 and np.isfinite(fz).all()    # it touched the table


def clock_paced(run_dir):
    with open(os.path.join(run_dir, 'logs', 'trajectory_generator.log')) as f:
        return 'pacing the set-points on /clock' in f.read()


@pytest.mark.parametrize('scenario, duration', [('joint_step', 1.5), ('chalkboard', 4.5)])
def test_set_points_paced_by_the_clock_or_by_the_states_give_the_same_run(
        tmp_path, scenario, duration):
    """The generator paces a joint or a task trajectory by /clock (every 50 periods, the
    launcher's clock_divider); with /clock every period (no pacing by the clock: under 4
    set-point periods apart) the states pace it. The same set-points reach the controller at
    the same states either way: the same states and wrenches to the bit, the same table."""
    a = run(tmp_path / 'a', scenario, duration)
    b = run(tmp_path / 'b', scenario, duration, ['-p', 'sim:clock_divider:=1'])
    assert clock_paced(tmp_path / 'a') and not clock_paced(tmp_path / 'b')
    assert a['controllers'] == b['controllers']
    ra, rb = recorded(tmp_path / 'a', duration), recorded(tmp_path / 'b', duration)
    assert len(ra['/joint_states']) == round(duration * 1000) + 1
    assert rb['/joint_states'] == ra['/joint_states']
    assert rb['/ft_sensor/wrench'] == ra['/ft_sensor/wrench']
    if scenario == 'chalkboard':
        fz = np.array([w[2] for w in ra['/ft_sensor/wrench'].values()])
        assert np.abs(fz).max() > 5.0               # it touched the table
