"""scripts/launch.py end to end: runs, outputs, a dying child, Ctrl-C, a background job.

Each test starts the launcher as a subprocess (on this session's ROS_DOMAIN_ID, localhost
only) with the joint_step scenario in lockstep: hold 1 s, then joints 1, 4 and 7 step by
0.2 rad, so the largest joint error of the run is the step itself, 0.2 sqrt(3) rad (the
joints have not moved yet at the first state after the step). Under computed torque with
the controller's exact model and its default gains (kp = w^2, kd = 2 w, w = 20 rad/s) each
joint error obeys e'' + 2 w e' + w^2 e = 0 (seed 002, Modern Robotics 11.4.1): critically
damped, e = e0 (1 + w t) exp(-w t), so no overshoot and a 2 % settling time where
(1 + w t) exp(-w t) = 0.02, w t = 5.834, i.e. 0.292 s (plus about one 1 ms sample of delay).
Run `scripts/setup.sh` first so that the installed executables are current (else the
launcher runs the source tree).
"""

import json
import math
import os
import signal
import subprocess
import sys
import time
import warnings

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LAUNCH = os.path.join(ROOT, 'scripts', 'launch.py')
STEP_NORM = 0.2 * math.sqrt(3)
W_N = 20.0
SETTLING = 5.834 / W_N      # (1 + x) exp(-x) = 0.02

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def launch(run_dir, *extra, duration=1.8):
    cmd = [sys.executable, LAUNCH, '--scenario', 'joint_step', '--lockstep', '--only-used',
           '--controller', 'computed_torque_controller', '--duration', str(duration),
           '--run-dir', str(run_dir), *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, cwd=ROOT)


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def alive(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().split(')')[-1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


def child_pids(run_dir):
    with open(os.path.join(run_dir, 'run.json')) as f:
        return {name: c['pid'] for name, c in json.load(f)['children'].items()}


def started(run_dir, out_path):
    """True once the launcher has started the scenario (it says so on stdout)."""
    return os.path.exists(out_path) and 'scenario joint_step' in open(out_path).read()


def finish(proc, timeout):
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        raise AssertionError(f'launcher did not exit within {timeout} s:\n{out}')
    return proc.returncode, out


def check_outputs(run_dir, out):
    from robot_control_py.recording import read_topics
    files = set(os.listdir(run_dir))
    assert {'results.md', 'results.json', 'recording.mcap', 'run.json', 'joints.png',
            'error.png', 'efforts.png', 'index.html'} <= files, files
    page = open(os.path.join(run_dir, 'index.html')).read()
    for png in (f for f in files if f.endswith('.png')):
        assert f'<img src="{png}"' in page, png
    res = json.load(open(os.path.join(run_dir, 'results.json')))
    [c] = res['controllers']
    assert c['controller'] == 'computed_torque_controller' and c['steps'] == 1
    assert c['max'] == pytest.approx(STEP_NORM, rel=0.02)
    assert 0.0 < c['rms'] < c['max'] and c['samples'] > 1000
    assert c['overshoot'] < 0.5
    assert c['settling_time'] == pytest.approx(SETTLING, rel=0.05)
    assert abs(c['steady_state_error']) < 1e-4
    assert c['loop_rate'] > 0.0
    assert 'computed_torque_controller' in open(os.path.join(run_dir, 'results.md')).read()
    assert 'computed_torque_controller' in out and 'overshoot' in out
    # lockstep: every state of the window recorded, and the run says so
    [states] = [r for r in res['recording'] if r['topic'] == '/joint_states']
    assert states['missing'] == 0 and states['recorded'] >= 1800
    assert f'recording: {states["recorded"]:,} of {states["recorded"]:,} /joint_states' in out
    assert res['real_time']['ok'] and 'real time NOT kept' not in out
    topics = read_topics(os.path.join(run_dir, 'recording.mcap'))
    for t in ('/joint_states', '/joint_reference', '/computed_torque_controller/commands',
              '/clock', '/computed_torque_controller/controller_state', '/sim/status',
              '/active_controller', '/tf', '/tf_static', '/robot_description',
              '/diagnostics'):
        assert topics.get(t, (None, 0))[1] > 0, (t, topics)
    # what Foxglove needs to draw the robot from the recording: the latched description
    # and static transforms (recorded although published before the recorder subscribed),
    # /tf at 100 Hz of sim time over the run (joint_step lasts 1.8 s)
    assert topics['/tf'][0] == 'tf2_msgs/msg/TFMessage'
    assert topics['/diagnostics'][0] == 'diagnostic_msgs/msg/DiagnosticArray'
    assert topics['/robot_description'][1] == 1 and topics['/tf_static'][1] == 1
    assert topics['/tf'][1] >= 150
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages
    first = next(iter(read_ros2_messages(os.path.join(run_dir, 'recording.mcap'),
                                         topics=['/joint_states'])))
    assert len(first.ros_msg.position) == 7 and first.ros_msg.name[0] == 'panda_joint1'
    from robot_control_py.model import urdf_text
    recorded = {m.channel.topic: m.ros_msg for m in read_ros2_messages(
        os.path.join(run_dir, 'recording.mcap'), topics=['/robot_description', '/tf_static'])}
    assert recorded['/robot_description'].data == urdf_text('panda')
    assert len(recorded['/tf_static'].transforms) == 7


@pytest.mark.parametrize('mode', [[], ['--one-process']], ids=['processes', 'one_process'])
def test_joint_step_run_writes_results_plots_and_recording(tmp_path, mode):
    run_dir = tmp_path / 'run'
    code, out = finish(launch(run_dir, *mode), timeout=120)
    assert code == 0, out
    check_outputs(str(run_dir), out)
    if not mode:
        for pid in child_pids(run_dir).values():
            assert not alive(pid)


def interrupt_run(tmp_path, act, *extra, preexec_fn=None):
    """Start a 60 s joint_step run, call ``act(proc, child pids)`` once the scenario runs,
    wait for the launcher to exit; return (exit code, output, child pids, run folder)."""
    run_dir, out_path = tmp_path / 'run', tmp_path / 'out.txt'
    with open(out_path, 'w') as out_file:
        proc = subprocess.Popen(
            [sys.executable, LAUNCH, '--scenario', 'joint_step', '--lockstep', '--only-used',
             '--duration', '60', '--run-dir', str(run_dir), '--no-plots', *extra],
            stdout=out_file, stderr=subprocess.STDOUT, cwd=ROOT, preexec_fn=preexec_fn)
        try:
            wait_for(lambda: started(run_dir, out_path), 60, 'the scenario to start')
            pids = child_pids(run_dir)
            act(proc, pids)
            code = proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
    return code, open(out_path).read(), pids, run_dir


def test_a_dying_child_stops_the_run(tmp_path):
    t_kill = []

    def kill_generator(proc, pids):
        os.kill(pids['trajectory_generator'], signal.SIGKILL)
        t_kill.append(time.monotonic())
    code, out, pids, run_dir = interrupt_run(tmp_path, kill_generator)
    assert code == 1, out
    assert time.monotonic() - t_kill[0] < 20
    assert 'trajectory_generator' in out and 'died (signal 9)' in out
    for pid in pids.values():
        assert not alive(pid), (pid, out)
    run = json.load(open(run_dir / 'run.json'))
    assert run['exit_code'] == 1 and 'trajectory_generator' in run['failure']


def test_ctrl_c_stops_everything_cleanly(tmp_path):
    code, out, pids, run_dir = interrupt_run(
        tmp_path, lambda proc, pids: proc.send_signal(signal.SIGINT))
    assert code == 0, out
    assert 'Traceback' not in out and 'interrupted' in out
    for pid in pids.values():
        assert not alive(pid), (pid, out)
    # what was recorded until then is a valid file
    from robot_control_py.recording import read_topics
    assert read_topics(str(run_dir / 'recording.mcap'))['/joint_states'][1] > 0


def _ignore_sigint():
    """What a shell does to a background job (``cmd &`` without job control)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize('sig, said', [(signal.SIGINT, 'interrupted (Ctrl-C)'),
                                       (signal.SIGTERM, 'terminated (SIGTERM)')],
                         ids=['sigint', 'sigterm'])
def test_a_background_launcher_stops_on_sigint_and_sigterm(tmp_path, sig, said):
    code, out, pids, run_dir = interrupt_run(
        tmp_path, lambda proc, pids: proc.send_signal(sig), '--no-record',
        preexec_fn=_ignore_sigint)
    assert code == 0, out
    assert 'Traceback' not in out and said in out
    assert set(pids) == {'sim', 'trajectory_generator', 'joint_pid_controller'}
    for pid in pids.values():
        assert not alive(pid), (pid, out)
    run = json.load(open(run_dir / 'run.json'))
    assert run['exit_code'] == 0 and run['interrupted'] == said
