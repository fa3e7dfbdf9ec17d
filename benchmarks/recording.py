"""Section 7: recording completeness of full launcher runs (issue 15).

``scripts/launch.py`` runs the joint_step scenario (sim, trajectory generator and one
controller, each its own process, writing the loop topics they publish to their taps; the
launcher's recorder takes the rest), once in real time and once in lockstep. From the run
folder, independently of what the launcher reports:

* /joint_states: the states of the scenario window (``results.json`` t_start .. t_end)
  recorded against the period grid (the sim publishes one state per period and its clock
  advances only with a published state), and the largest gap between recorded states;
* every other loop topic (wrench, /clock, references, the controller's commands and
  ControllerState, /sim/status): recorded against the span of the publisher's sequence
  numbers (``run.json`` ``sequence``: from DDS, or the taps' own numbering), and the
  largest gap between their stamps (read from the CDR bytes, nothing is deserialised).

Target: every loop message recorded (100.0 % on every loop topic) in both modes.
"""

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time

from common import fmt, markdown_table, ROOT, ros_environment

CONTROLLER = 'computed_torque_controller'
LOOP_TOPICS = ('/joint_states', '/ft_sensor/wrench', '/clock', '/joint_reference',
               '/task_reference', f'/{CONTROLLER}/commands', f'/{CONTROLLER}/controller_state',
               '/sim/status')


def _launch(run_dir, mode, duration, env, log, timeout=600.0):
    """Run the launcher; return (exit code, wall s). Ctrl-C / errors stop it (SIGINT, then
    SIGKILL): the launcher stops its children."""
    cmd = [sys.executable, os.path.join(ROOT, 'scripts', 'launch.py'), '--scenario',
           'joint_step', '--only-used', '--controller', CONTROLLER, '--duration',
           str(duration), '--no-plots', '--quiet', '--run-dir', run_dir]
    cmd += ['--lockstep'] if mode == 'lockstep' else []
    t0 = time.monotonic()
    with open(os.path.join(os.path.dirname(run_dir), f'{mode}.out'), 'w') as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        try:
            code = proc.wait(timeout=timeout)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    return code, time.monotonic() - t0


def _stamps(path, topics):
    """topic -> sorted stamps (s) of the recorded messages, read from the CDR bytes."""
    import numpy as np
    from mcap.reader import make_reader
    from robot_control_py.conversions import cdr_stamp
    out = {t: [] for t in topics}
    with open(path, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(topics)):
            if channel.topic != '/sim/status':          # its header is wall clock
                out[channel.topic].append(cdr_stamp(message.data))
    return {t: np.unique(v) for t, v in out.items()}


def measure(run_dir):
    """Completeness rows of one launcher run folder (see the module docstring)."""
    import numpy as np
    from robot_control_py import quality
    from robot_control_py.recording import read_topics
    res = json.load(open(os.path.join(run_dir, 'results.json')))
    seq = json.load(open(os.path.join(run_dir, 'run.json'))).get('sequence') or {}
    path = os.path.join(run_dir, 'recording.mcap')
    counts = read_topics(path)
    stamps = _stamps(path, [t for t in LOOP_TOPICS if t in counts])
    rows = []
    t0, t1 = res['t_start'], res['t_end']
    js = stamps.get('/joint_states')
    if js is not None and js.size > 1:
        # the sim's period: the median spacing of its states (1 ms unless set otherwise)
        c = quality.state_count(js, float(np.median(np.diff(js))), t0, t1)
        rows.append({'topic': '/joint_states', 'recorded': c.recorded, 'expected': c.expected,
                     'largest_gap_ms': 1e3 * c.largest_gap, 'how': 'period grid'})
    for topic in LOOP_TOPICS[1:]:
        s = seq.get(topic)
        if not s or not s.get('count'):
            continue
        c = quality.sequence_count(topic, s, stamps.get(topic))
        recorded = counts.get(topic, (None, 0))[1]
        rows.append({'topic': topic, 'recorded': recorded,
                     'expected': c.expected if c.exact else None,
                     'largest_gap_ms': 1e3 * c.largest_gap, 'how': 'sequence numbers'})
    for r in rows:
        r['complete'] = r['expected'] is not None and r['recorded'] == r['expected']
    return {'rows': rows, 't_start': t0, 't_end': t1,
            'sim_seconds': t1 - t0, 'real_time': res.get('real_time')}


def run(quick, log, domain_id=None):
    """Both modes; returns the section's results (runs and targets)."""
    env, domain = ros_environment(domain_id)
    duration = 2.0 if quick else 5.0
    folder = tempfile.mkdtemp(prefix='benchmark_recording_')
    log(f'  joint_step, {CONTROLLER}, {duration:g} s of sim time per mode; ROS_DOMAIN_ID '
        f'{domain}; run folders in {folder}')
    runs = []
    for mode in ('realtime', 'lockstep'):
        run_dir = os.path.join(folder, mode)
        code, wall = _launch(run_dir, mode, duration, env, log)
        if code != 0:
            raise RuntimeError(f'the launcher exited with {code} ({mode}); see '
                               f'{os.path.join(folder, mode + ".out")}')
        r = measure(run_dir)
        r.update(mode=mode, wall_s=wall, run_dir=run_dir)
        lost = [x for x in r['rows'] if not x['complete']]
        log(f'  [{mode}] {wall:.0f} s wall for {r["sim_seconds"]:.2f} s of sim time: '
            + ('every loop message recorded' if not lost else
               'LOST: ' + ', '.join(f'{x["topic"]} {x["recorded"]}/{x["expected"]}'
                                    for x in lost)))
        runs.append(r)
    targets = [{'section': 'recording', 'name': f'recording complete, {r["mode"]} launcher '
                f'run (every loop topic)', 'target': '100 % of every loop topic',
                'measured': 100.0 * min((x['recorded'] / x['expected'] for x in r['rows']
                                         if x['expected']), default=math.nan),
                'unit': '%', 'floor': '-',
                'passed': all(x['complete'] for x in r['rows'])} for r in runs]
    return {'runs': runs, 'duration_s': duration, 'targets': targets}


def markdown(section, title, machine_line=()):
    """The report's lines for this section."""
    lines = ['', f'## {title}', '',
             '`scripts/launch.py --scenario joint_step --only-used --controller '
             f'{CONTROLLER} --duration {section["duration_s"]:g}`, in real time and with '
             '`--lockstep` (sim, generator and controller in their own processes, the '
             'recorder in the launcher). Expected: /joint_states on the period grid of the '
             'scenario window; the other topics from the publishers\' sequence numbers '
             '(first to last received). Largest gap: between consecutive recorded stamps.']
    lines += list(machine_line) + ['']
    head = ['mode', 'topic', 'recorded', 'expected', 'recorded %', 'largest gap ms']
    rows = []
    for r in section['runs']:
        for x in r['rows']:
            pct = (f'{100.0 * x["recorded"] / x["expected"]:.1f} %' if x['expected']
                   else 'n/a')
            rows.append([f'{r["mode"]} ({fmt(r["wall_s"])} s wall)', x['topic'],
                         f'{x["recorded"]:,}', '-' if x['expected'] is None
                         else f'{x["expected"]:,}', pct, fmt(x['largest_gap_ms'])])
    lines.append(markdown_table(head, rows))
    return lines
