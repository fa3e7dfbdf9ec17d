#!/usr/bin/env python3
"""Launcher real-time factor in lockstep, and the lockstep loops against the bare echo.

One run measures, one after the other on the same machine (ratios in one run are what
means something on a shared VM):

* ``scripts/launch.py --lockstep`` of a scenario (default joint_step) with the full set of
  nodes (sim, generator, all five controllers, recorder) as separate processes, and with
  ``--one-process``: the real-time factor = sim seconds / wall seconds of the recorded
  ``/joint_states`` from 0.2 s into the scenario to its end (their stamps against the
  recorder's receive times in recording.mcap), median over ``--repeat`` runs;
* the lockstep loop of ``ros_loops``: sim + joint_pid_controller across two processes and in
  one process (single and events executors), in cycles per second;
* the bare rclpy echo (``echo_node.py``) in the same arrangements: the floor.

Prints one table and writes ``--json`` if given. Run ``scripts/setup.sh`` first (the
launcher's children are the installed executables).

    .venv/bin/python benchmarks/launcher_rtf.py --repeat 3
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)


class CpuSampler:
    """CPU s of the launcher and of each child it names in run.json, sampled every
    ``period`` s of wall time (``time.time_ns``, the recorder's clock) while it runs."""

    def __init__(self, proc, run_dir, period=0.2):
        self.proc, self.run_dir, self.period = proc, run_dir, period
        self.pids = {'launcher': proc.pid}
        self.samples = []               # (wall ns, {name: cpu s})

    def run(self):
        import time
        from common import cpu_seconds
        info = os.path.join(self.run_dir, 'run.json')
        while self.proc.poll() is None:
            if len(self.pids) == 1 and os.path.exists(info):
                try:
                    with open(info) as f:
                        children = json.load(f).get('children', {})
                    self.pids.update({k: v['pid'] for k, v in children.items()})
                except (OSError, ValueError):
                    pass                # being written: next time
            now = time.time_ns()
            cpu = {k: cpu_seconds(p) for k, p in self.pids.items()}
            self.samples.append((now, {k: v for k, v in cpu.items() if v is not None}))
            time.sleep(self.period)

    def per_period(self, w0, w1, periods):
        """ms of CPU per period of each process between wall ns ``w0`` and ``w1``
        (interpolated between samples), or {} without samples around the window."""
        import numpy as np
        if periods <= 0 or len(self.samples) < 2:
            return {}
        out = {}
        for name in self.pids:
            pts = [(t, c[name]) for t, c in self.samples if name in c]
            if len(pts) < 2 or pts[0][0] > w0 or pts[-1][0] < w1:
                continue
            t, c = np.array(pts, dtype=float).T
            out[name] = 1e3 * float(np.interp(w1, t, c) - np.interp(w0, t, c)) / periods
        return out


def launcher_rtf(scenario, one_process, duration=None, executor=None, launch=None,
                 extra=()):
    """One lockstep launcher run; return (real-time factor, wall s, sim s, CPU), CPU being
    ms of CPU per period of each process (``CpuSampler.per_period``) in the same window."""
    import threading
    run_dir = tempfile.mkdtemp(prefix='rtf_')
    cmd = [sys.executable, launch or os.path.join(ROOT, 'scripts', 'launch.py'), '--scenario',
           scenario, '--lockstep', '--no-plots', '--quiet', '--run-dir', run_dir, *extra]
    cmd += ['--one-process'] if one_process else []
    cmd += ['--duration', str(duration)] if duration else []
    cmd += ['--executor', executor] if executor else []
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sampler = CpuSampler(proc, run_dir)
    thread = threading.Thread(target=sampler.run, daemon=True)
    thread.start()
    output = proc.communicate()[0]
    thread.join()
    if proc.returncode != 0:
        raise RuntimeError(f'launcher failed:\n{output[-2000:]}')
    with open(os.path.join(run_dir, 'results.json')) as f:
        res = json.load(f)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        from mcap.reader import make_reader
    from robot_control_py.conversions import cdr_stamp
    stamps, wall = [], []
    with open(os.path.join(run_dir, 'recording.mcap'), 'rb') as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(topics=['/joint_states']):
            t = cdr_stamp(message.data)
            # from 0.2 s into the scenario (start-up and the hand-over excluded) to its end
            if res['t_start'] + 0.2 <= t <= res['t_end'] + 1e-9:
                stamps.append(t)
                wall.append(message.log_time)
    sim_s, wall_s = max(stamps) - min(stamps), (max(wall) - min(wall)) * 1e-9
    cpu = sampler.per_period(min(wall), max(wall), len(stamps) - 1)
    return sim_s / wall_s, wall_s, sim_s, cpu


def loops(duration=5.0):
    """ros_loops' lockstep cycles/s and the echo floor, in one rclpy context."""
    import rclpy
    from rclpy.context import Context
    import ros_loops
    from common import ros_environment
    from robot_control_py.ros_env import apply_localhost_only
    env, _ = ros_environment(None)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    log_dir = tempfile.mkdtemp(prefix='rtf_logs_')
    out = {}
    quiet = lambda *a: None       # noqa: E731
    out['one_single'] = ros_loops.lockstep_one_process(duration, 'single', log=quiet)
    out['one_events'] = ros_loops.lockstep_one_process(duration, 'events', log=quiet)
    ctx = Context()
    apply_localhost_only()
    rclpy.init(context=ctx)
    try:
        out['cross'] = ros_loops.lockstep_cross(ctx, env, log_dir, duration=duration,
                                                profile=False, log=quiet)
        for where, kind in (('cross', 'single'), ('one', 'single'), ('one', 'events')):
            out[f'echo_{where}_{kind}'] = ros_loops.pingpong(ctx, env, log_dir, where,
                                                             'lockstep', duration, kind,
                                                             log=quiet)
    finally:
        rclpy.try_shutdown(context=ctx)
    return out


#: Issue 15 item 2: the full launcher in lockstep, separate processes / one process.
RTF_TARGET = {'processes': 1.0, 'one_process': 2.0}
SCENARIOS = ('joint_step', 'cartesian_line', 'chalkboard')
#: Runs per scenario and mode in the report (the median is reported): single runs of the
#: same code vary by up to 1.7x within minutes on the 2-core VM.
REPEAT = 3


def run(quick, log, domain_id=None):
    """Benchmark section 8: the full launcher in lockstep for each of ``SCENARIOS``, as
    separate processes and with ``--one-process``; returns the runs and the targets."""
    from common import ros_environment
    env, domain = ros_environment(domain_id)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    duration, repeat = (1.5, 1) if quick else (3.0, REPEAT)
    log(f'  {", ".join(SCENARIOS)}: {duration:g} s of sim time each, all five controllers, '
        f'the generator and the recorder, median of {repeat} run(s); ROS_DOMAIN_ID {domain}')
    runs = []
    for scenario in SCENARIOS:
        for mode in ('processes', 'one_process'):
            tries = sorted((launcher_rtf(scenario, mode == 'one_process', duration)
                            for _ in range(repeat)), key=lambda t: t[0])
            rtf, wall, sim, cpu = tries[len(tries) // 2]
            log(f'  [{scenario}, {mode}] real-time factor {rtf:.2f} ({sim:.2f} s of sim time '
                f'in {wall:.1f} s of wall time; runs '
                f'{", ".join(f"{t[0]:.2f}" for t in tries)}); CPU ms per period: '
                + ', '.join(f'{k} {v:.3f}' for k, v in cpu.items()))
            runs.append({'scenario': scenario, 'mode': mode, 'rtf': rtf, 'wall_s': wall,
                         'sim_s': sim, 'rtf_runs': [t[0] for t in tries],
                         'cpu_ms_per_period': cpu})
    import period_cost
    cost = period_cost.run(quick, log, domain_id)
    targets = [{'section': 'launcher', 'name': f'launcher lockstep joint_step, '
                f'{r["mode"].replace("_", " ")}: real-time factor',
                'target': f'>= {RTF_TARGET[r["mode"]]:g}', 'measured': r['rtf'], 'unit': '',
                'floor': '-', 'passed': r['rtf'] >= RTF_TARGET[r['mode']]}
               for r in runs if r['scenario'] == 'joint_step']
    return {'runs': runs, 'duration_s': duration, 'targets': targets, 'period_cost': cost}


def markdown(section, title, machine_line=()):
    """The report's lines for section 8."""
    from common import fmt, markdown_table
    lines = ['', f'## {title}', '',
             f'`scripts/launch.py --scenario S --lockstep --duration '
             f'{section["duration_s"]:g}` with every node (sim, generator, all five '
             'controllers; each writes the loop topics it publishes to its tap, the '
             "launcher's recorder takes the rest), as separate processes and with "
             '`--one-process`. Real-time factor: sim seconds over wall seconds (publish '
             'times) of the recorded /joint_states, from 0.2 s into the scenario to its '
             'end (start-up and the hand-over excluded); the median of the runs (sim and '
             'wall s of that run). Targets (joint_step): 1.0 in separate processes, 2.0 '
             'in one process.']
    lines += list(machine_line) + ['']
    lines.append(markdown_table(
        ['scenario', 'mode', 'real-time factor', 'runs', 'sim s', 'wall s'],
        [[r['scenario'], r['mode'].replace('_', ' '), fmt(r['rtf']),
          ', '.join(fmt(x) for x in r.get('rtf_runs', [r['rtf']])), fmt(r['sim_s']),
          fmt(r['wall_s'])] for r in section['runs']]))
    cpu_rows = [r for r in section['runs'] if r.get('cpu_ms_per_period')]
    if cpu_rows:
        lines += ['', 'CPU per period of the median run (ms of user + system CPU, all '
                  'threads, from /proc, over the same window; the launcher holds the '
                  'recorder, and in one process every node). Steadier than the real-time '
                  'factor from run to run: compare passes by it.', '']
        from robot_control_py import names
        procs = ['launcher', names.SIM_NODE, names.TRAJECTORY, *names.CONTROLLERS]
        lines.append(markdown_table(
            ['scenario', 'mode'] + procs + ['all'],
            [[r['scenario'], r['mode'].replace('_', ' ')]
             + [fmt(r['cpu_ms_per_period'][p]) if p in r['cpu_ms_per_period'] else '-'
                for p in procs] + [fmt(sum(r['cpu_ms_per_period'].values()))]
             for r in cpu_rows]))
        series = [(r, in_series(r['cpu_ms_per_period'])) for r in cpu_rows
                  if r['mode'] == 'processes']
        series = [(r, ms) for r, ms in series if ms]
        if series:
            lines += ['', 'In lockstep the sim and the active controller take turns: a '
                      'period is the sim\'s work, then the controller\'s (only what the '
                      'sim does after publishing the state overlaps). So their CPU per '
                      'period added up predicts the real-time factor of separate '
                      'processes: about 1 / (that sum in ms), the runs reading a few per '
                      'cent below it. A factor of 1.0 needs the two under about 0.9 ms of '
                      'CPU per period together, whatever the other processes cost.', '']
            lines.append(markdown_table(
                ['scenario', 'sim + active controller, ms per period', '1 / sum',
                 'real-time factor'],
                [[r['scenario'], fmt(ms), fmt(1.0 / ms), fmt(r['rtf'])]
                 for r, ms in series]))
    if section.get('period_cost'):
        import period_cost
        lines += period_cost.markdown(section['period_cost'])
    return lines


def in_series(cpu):
    """ms of CPU per period of the sim and the active controller (the one of the five
    that used most) of a separate-processes run's ``cpu_ms_per_period``; None without."""
    from robot_control_py import names
    ctl = [cpu[c] for c in names.CONTROLLERS if c in cpu]
    if names.SIM_NODE not in cpu or not ctl:
        return None
    return cpu[names.SIM_NODE] + max(ctl)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--scenario', default='joint_step')
    p.add_argument('--duration', type=float, default=None, help='sim s (default: scenario)')
    p.add_argument('--repeat', type=int, default=1, help='launcher runs per mode (median)')
    p.add_argument('--no-loops', action='store_true', help='only the launcher runs')
    p.add_argument('--json', help='write the figures here')
    p.add_argument('--launch', action='append', default=[], metavar='PATH',
                   help='another scripts/launch.py to measure beside this one (e.g. an older '
                        'checkout; its nodes run from its source tree), repeatable')
    args = p.parse_args(argv)
    fig = {}
    launchers = [None] + args.launch
    for label, one in (('processes', False), ('one_process', True)):
        # interleaved (this checkout, the others, this one again...): the VM's speed drifts
        runs_of = {launch: [] for launch in launchers}
        for _ in range(args.repeat):
            for launch in launchers:
                runs_of[launch].append(launcher_rtf(args.scenario, one, args.duration,
                                                    launch=launch,
                                                    extra=['--from-source'] if launch else ()))
        for launch in launchers:
            key = f'launcher_{label}' + (f' {launch}' if launch else '')
            runs = runs_of[launch]
            fig[key] = {'rtf': [r[0] for r in runs], 'wall_s': [r[1] for r in runs],
                        'rtf_median': statistics.median(r[0] for r in runs),
                        'cpu_ms_per_period': [r[3] for r in runs]}
            print(f'{key}: {args.scenario} lockstep, real-time factor '
                  f'{fig[key]["rtf_median"]:.2f} (runs: {", ".join(f"{r[0]:.2f}" for r in runs)})',
                  flush=True)
            for r in runs:
                series = in_series(r[3]) if not one else None
                print('  CPU ms per period: '
                      + ', '.join(f'{k} {v:.3f}' for k, v in r[3].items())
                      + (f'; sim + active controller {series:.3f} (1 / sum '
                         f'{1.0 / series:.2f})' if series else ''), flush=True)
    if not args.no_loops:
        lp = loops()
        fig['loops'] = lp
        cross, echo = lp['cross']['cycles_per_s'], lp['echo_cross_single']['answers_per_s']
        print(f'lockstep sim + joint_pid, two processes: {cross:,.0f} cycles/s; bare echo '
              f'{echo:,.0f}/s; ratio {cross / echo:.2f}')
        for kind in ('single', 'events'):
            one = lp[f'one_{kind}']['cycles_per_s']
            e = lp[f'echo_one_{kind}']['answers_per_s']
            print(f'lockstep one process ({kind} executor): {one:,.0f} cycles/s; bare echo '
                  f'{e:,.0f}/s; ratio {one / e:.2f}')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(fig, f, indent=2, default=str)
    return 0


if __name__ == '__main__':
    sys.exit(main())
