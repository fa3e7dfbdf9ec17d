"""A real-time launcher run records every message of the loop (issue 15): counts, no timing.

The shortest run of the shortest scenario (joint_step, 2 s, one controller), in real time,
so on this 2-core machine the recorder, the sim and the controller compete for the CPU.
Checked against what the publishers sent, read independently of the launcher's own
report:

* /joint_states: the sim publishes one state per control period and its clock advances
  only with a published state, so the stamps of the states it published from the first to
  the last recorded one are the grid ``t_first + k period``; the recording holds exactly
  that many, and the first and last bound the scenario window. In real time (no reset)
  the sim's k-th state has the DDS sequence number k and the stamp ``k period``, which
  ties the recorded stamps to the sim's own count;
* every loop topic with one publisher (wrench, references, commands, controller states,
  /clock): the recorded count equals the span of the publisher's sequence numbers;
* the active controller publishes one command and one ControllerState per cycle,
  numbered by ``cycles`` from each hand-over: the recorded states carry every cycle number
  once, and there is a command of the same stamp for each.
"""

import json
import os
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LAUNCH = os.path.join(ROOT, 'scripts', 'launch.py')
CONTROLLER = 'computed_torque_controller'

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def read(path, topic):
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages
    return [m.ros_msg for m in read_ros2_messages(path, topics=[topic])]


def stamp(msg):
    s = msg.header.stamp if hasattr(msg, 'header') else msg.clock
    return s.sec + 1e-9 * s.nanosec


@pytest.fixture(scope='module')
def realtime_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp('rt') / 'run'
    cmd = [sys.executable, LAUNCH, '--scenario', 'joint_step', '--only-used', '--controller',
           CONTROLLER, '--duration', '2', '--run-dir', str(run_dir)]
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          cwd=ROOT, timeout=180)
    assert proc.returncode == 0, proc.stdout
    return str(run_dir), proc.stdout


def test_every_published_state_of_the_window_is_recorded(realtime_run):
    run_dir, out = realtime_run
    path = os.path.join(run_dir, 'recording.mcap')
    res = json.load(open(os.path.join(run_dir, 'results.json')))
    status = read(path, '/sim/status')
    period = 1.0 / status[-1].target_rate
    t = np.array([stamp(m) for m in read(path, '/joint_states')])
    u = np.unique(t)
    expected = int(round((u[-1] - u[0]) / period)) + 1
    assert u.size == expected, (u.size, expected, np.diff(u).max())
    assert u[0] <= res['t_start'] and u[-1] >= res['t_end']
    assert np.diff(u).max() == pytest.approx(period)
    # tied to the sim's own numbering: state k has sequence number k and stamp k period
    seq = json.load(open(os.path.join(run_dir, 'run.json')))['sequence']['/joint_states']
    assert seq['count'] == t.size and seq['last'] - seq['first'] + 1 == t.size
    assert u[0] == pytest.approx(seq['first'] * period)
    assert u[-1] == pytest.approx(seq['last'] * period)
    # the launcher says so for the scenario's window
    eps = 1e-9                      # the window's edges are states' stamps
    n = int(np.sum((u >= res['t_start'] - eps) & (u <= res['t_end'] + eps)))
    assert n == int(np.floor((res['t_end'] - u[0]) / period + 1e-6)) - int(
        np.ceil((res['t_start'] - u[0]) / period - 1e-6)) + 1
    line = f'recording: {n:,} of {n:,} /joint_states (100.0 %)'
    assert line in out and line in open(os.path.join(run_dir, 'results.md')).read()
    assert res['recording'][0]['missing'] == 0 and res['unrecorded'] == []


def test_every_loop_message_with_one_publisher_is_recorded(realtime_run):
    run_dir, _ = realtime_run
    from robot_control_py.recording import read_topics
    counts = read_topics(os.path.join(run_dir, 'recording.mcap'))
    seq = json.load(open(os.path.join(run_dir, 'run.json')))['sequence']
    loop = ['/joint_states', '/ft_sensor/wrench', '/clock', '/joint_reference',
            '/task_reference', f'/{CONTROLLER}/commands', f'/{CONTROLLER}/controller_state',
            '/sim/status']
    for topic in loop:
        s = seq[topic]
        assert s['backwards'] == 0, topic            # one publisher
        assert counts[topic][1] == s['count'] == s['last'] - s['first'] + 1 > 0, (topic, s)


def test_every_control_cycle_has_its_command_and_its_state(realtime_run):
    run_dir, _ = realtime_run
    path = os.path.join(run_dir, 'recording.mcap')
    res = json.load(open(os.path.join(run_dir, 'results.json')))
    eps = 1e-9                      # the window's edges are states' stamps

    def in_window(m):
        return res['t_start'] - eps <= stamp(m) <= res['t_end'] + eps
    # The scenario's window: after t_end the launcher stops the run (a best-effort tail).
    active = [m for m in read(path, f'/{CONTROLLER}/controller_state') if m.active]
    states = [m for m in active if in_window(m)]
    cycles = [m.cycles for m in states]
    # cycles counts 1, 2, 3, ... from each hand-over (a second one, if the controller had
    # to ask the sim again, starts at 1 again): a lost state is a jump forward
    assert active[0].cycles == 1 and len(cycles) > 100, (active[0].cycles, len(cycles))
    jumps = [(a, b) for a, b in zip(cycles, cycles[1:]) if b != a + 1 and b != 1]
    assert not jumps, jumps
    # a command of the same stamp for each state of the window
    answered = [stamp(m) for m in states]
    commands = [stamp(c) for c in read(path, f'/{CONTROLLER}/commands') if in_window(c)]
    assert commands == answered, (len(commands), len(answered))


def test_the_index_page_shows_every_plot(realtime_run):
    run_dir, _ = realtime_run
    page = open(os.path.join(run_dir, 'index.html')).read()
    pngs = sorted(f for f in os.listdir(run_dir) if f.endswith('.png'))
    assert {'joints.png', 'error.png', 'efforts.png'} <= set(pngs)
    assert sorted(re.findall(r'<img src="([^"]+)"', page)) == pngs
    assert '<table>' in page and CONTROLLER in page
