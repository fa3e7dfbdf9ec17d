"""The end of a run: results table on stdout, results.md, results.json, the plots and
index.html; with them how far the numbers can be trusted (:func:`run_quality`)."""

import glob
import os
import sys


def run_mode(args):
    """'separate processes, lockstep' and the like, for the title and results.json."""
    return ('one process' if args.one_process else 'separate processes') + (
        ', lockstep' if args.lockstep else ', real time')


def _window(run, data):
    """Sim-time window (s) of the results: the scenario's, else what was recorded."""
    t0 = run.t_start if run.t_start is not None else (data.t[0] if data.t.size else 0.0)
    t1 = run.t_end if run.t_end is not None else (data.t[-1] if data.t.size else t0)
    return t0, t1


def _write_markdown(path, title, run, results, notes, quality):
    from robot_control_py import results as res
    with open(path, 'w') as f:
        f.write(f'# Results: {title}\n\n{run.plan.scenario.description}\n\n')
        f.write(res.format_table(results, markdown=True))
        f.write('\n' + ''.join(f'- {n}\n' for n in quality['table_lines'] + notes))
        for head, key in (('Real time', 'realtime_lines'), ('Recording', 'recording_lines')):
            if quality[key]:
                f.write(f'\n## {head}\n\n' + ''.join(f'- {n}\n' for n in quality[key]))
        if quality['warning_lines']:
            f.write('\n## Warnings in logs/ (count per message)\n\n'
                    + ''.join(f'- `{n}`\n' for n in quality['warning_lines']))
        if run.failure:
            f.write(f'\nFailure: {run.failure}\n')


def _log_lines(run_dir):
    for path in sorted(glob.glob(os.path.join(run_dir, 'logs', '*.log'))):
        with open(path, errors='replace') as f:
            yield from f


def run_quality(run, data, t0, t1):
    """What the report says about the run's data: recording completeness (the states of
    the window ``[t0, t1]`` s, every recorded topic with sequence numbers), real time and
    the nodes' warnings.

    Returns
    -------
    dict
        ``counts`` (list of StreamCount), ``realtime`` (RealTime), ``warnings`` (entries
        of :func:`quality.warning_summary`); the text: ``table_lines`` (under the table),
        ``recording_lines``, ``realtime_lines``, ``warning_lines``.
    """
    from robot_control_py import quality as q
    counts = q.recording_counts(data, run.info.get('sequence'), t0, t1)
    incomplete = [c for c in counts if not c.complete]
    lines = [c.line() for c in counts[:1]]
    if incomplete:
        lines += [c.line() for c in incomplete if c is not counts[0]]
    else:
        exact = [c for c in counts[1:] if c.exact]
        if exact:
            lines[-1] += f'; every message of the other {len(exact)} topics with one publisher'
    if run.unrecorded:
        lines.append(f'recording: short of the scenario end on {", ".join(run.unrecorded)}')
    lines += [f'recording: {p}' for p in run.tap_problems]
    realtime = q.realtime_verdict(data.status_t, data.status, t0, t1,
                                  lockstep=bool(run.args.lockstep), load=q.machine_load())
    warnings = q.warning_summary(_log_lines(run.run_dir))
    table = list(lines[:1]) + ([f'recording INCOMPLETE: {len(incomplete)} topic(s) lost '
                                f'messages; the numbers above come from what was recorded']
                               if incomplete or run.unrecorded or run.tap_problems
                               else [])
    table += list(realtime.lines[:1])
    return {'counts': counts, 'realtime': realtime, 'warnings': warnings,
            'table_lines': table, 'recording_lines': lines,
            'realtime_lines': list(realtime.lines), 'warning_lines': q.summary_lines(warnings)}


def finish(run, log, recording, kinematics, effort_limit, out=sys.stdout):
    """Results table, results.md/json and plots from the run's log; returns the results."""
    from robot_control_py import results as res
    plan = run.plan
    data = log.data()
    t0, t1 = _window(run, data)
    windows = res.active_windows(data, t0, t1)
    results = res.evaluate(data, plan.scenario.kind, effort_limit, kinematics, t0, t1,
                           windows, run.pushes)
    table = res.format_table(results) if results else (
        'no controller was active long enough to measure anything\n')
    notes = res.notes(results, plan.scenario.kind) if results else []
    mode = run_mode(run.args)
    title = (f'{plan.scenario.name} on {plan.robot}, {mode}, {t1 - t0:.2f} s of sim time'
             + ('' if run.failure is None else ' (INCOMPLETE: the run failed)'))
    quality = run_quality(run, data, t0, t1)
    below = quality['table_lines'] + notes + quality['realtime_lines'][1:]
    out.write(f'\n{title}\n{table}' + ''.join(f'  {n}\n' for n in below))
    if quality['warning_lines']:
        out.write('  warnings in logs/ (count per message):\n'
                  + ''.join(f'    {n}\n' for n in quality['warning_lines']))
    _write_markdown(os.path.join(run.run_dir, 'results.md'), title, run, results, notes,
                    quality)
    counts = {} if recording is None else dict(recording.counts)
    with open(os.path.join(run.run_dir, 'results.json'), 'w') as f:
        f.write(res.to_json(results, scenario=plan.scenario.name, robot=plan.robot,
                            kind=plan.scenario.kind, mode=mode, t_start=t0, t_end=t1,
                            failure=run.failure, events=data.events,
                            active_events=data.active_events, recorded_messages=counts,
                            recording=[c.to_dict() for c in quality['counts']],
                            unrecorded=list(run.unrecorded),
                            tap_problems=list(run.tap_problems),
                            real_time=_asdict(quality['realtime']),
                            warnings=[dict(zip(('count', 'level', 'node', 'message'), w))
                                      for w in quality['warnings']]))
    paths = []
    if not run.args.no_plots and data.t.size:
        from robot_control_py import plots
        from robot_control_py.recording import clip
        paths = plots.make_plots(clip(data, t0 - 0.5, t1), run.run_dir, plan.scenario.kind,
                                 effort_limit, kinematics, t0, windows)
    from robot_control_py.launcher.html import write_index
    write_index(os.path.join(run.run_dir, 'index.html'), title, run, results, notes, quality,
                paths)
    return results


def _asdict(obj):
    from dataclasses import asdict
    return asdict(obj)


def report(run, log, recording, complete, out=sys.stdout):
    """:func:`finish` for the run's robot; unless the run was ``complete`` (not failed, not
    interrupted) a failure here is only noted."""
    try:
        from robot_control_py.model import load_robot
        from robot_control_py.results import Kinematics
        robot = load_robot(run.plan.robot)
        finish(run, log, recording, Kinematics(robot), robot.effort_limit, out)
    except Exception as err:        # results are a bonus when the run failed
        if complete:
            raise
        run.say(f'(no results: {type(err).__name__}: {err})')
