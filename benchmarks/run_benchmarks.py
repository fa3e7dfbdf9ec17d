#!/usr/bin/env python3
"""Benchmarks and the fidelity report: writes reports/benchmark.json and reports/benchmark.md.

Eight measurements (see docs/benchmarks.md for what each means and the latest numbers):

1. ``compute``: law compute per control cycle on the panda (median, p99) against the floor
   of the Pinocchio calls each law makes;
2. ``realtime``: the closed loop at 1 kHz through ROS, sim and controller in separate
   processes: achieved rate, periods on time, state-to-command latency;
3. ``lockstep``: lockstep throughput (control cycles per second) in one process and across
   processes;
4. ``direct``: the same laws and MuJoCo with no ROS in between (robot_sim_py.direct_loop);
5. ``fidelity``: each controller's standard scenario against the analytic prediction;
6. ``cross_host``: the 1 kHz loop with sim and controller on two hosts (two network
   namespaces joined by a veth pair) against the same loop over loopback: the
   state-to-command round trip the link adds (needs root and ``ip``; skipped otherwise).
7. ``recording``: recording completeness of a real-time and a lockstep launcher run
   (recorded / expected per loop topic, largest gap; ``benchmarks/recording.py``).
8. ``launcher``: the full launcher (every node) in lockstep, separate processes and one
   process, per scenario: the real-time factor (``benchmarks/launcher_rtf.py``), and the
   Python of one period without the messaging (``benchmarks/period_cost.py``).

This is not a test: it measures and reports (medians and ratios from one run; the machine
is a noisy shared VM). Where a target is missed it profiles (cProfile for the pure parts,
py-spy for the ROS processes when installed: ``.venv/bin/pip install py-spy``) and the
report says what bounds the rest.

Every ROS process it starts uses localhost-only discovery and the benchmark's own
ROS_DOMAIN_ID (``--domain-id``; default: $ROS_DOMAIN_ID, else random in 101-200), and is
stopped by its PID (SIGINT, then SIGKILL after a timeout), also on Ctrl-C and errors. The
ROS sections start the installed executables: run ``scripts/setup.sh`` first.

Usage::

    .venv/bin/python benchmarks/run_benchmarks.py            # everything, about 5 minutes
    .venv/bin/python benchmarks/run_benchmarks.py --quick    # short runs (smoke test)
    .venv/bin/python benchmarks/run_benchmarks.py --only compute --only fidelity
"""

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402  (puts the source tree on sys.path)
from common import cold_calls, fmt, machine_busy, machine_facts, OtherWork, \
    ros_environment, stale_installs, wait_until_quiet  # noqa: E402
from common import markdown_table as _table  # noqa: E402
from direct import target_row  # noqa: E402
from robot_control_py.ros_env import apply_localhost_only  # noqa: E402

SECTIONS = ('compute', 'realtime', 'lockstep', 'direct', 'fidelity', 'cross_host',
            'recording', 'launcher')
#: Execution order: the pure measurements first, the ROS processes after.
RUN_ORDER = ('compute', 'direct', 'fidelity', 'realtime', 'lockstep', 'cross_host',
             'recording', 'launcher')
TITLES = {
    'compute': '1. Compute per control cycle (panda, no ROS)',
    'realtime': '2. Closed loop in real time at 1 kHz (separate processes)',
    'lockstep': '3. Lockstep throughput',
    'direct': '4. Direct loop: laws + MuJoCo, no ROS',
    'fidelity': '5. Fidelity: measured response vs analytic prediction',
    'cross_host': '6. Two hosts: the loop across a network link vs loopback',
    'recording': '7. Recording completeness of launcher runs',
    'launcher': '8. The full launcher in lockstep: real-time factor',
}


class Terminated(Exception):
    """SIGTERM: stop like Ctrl-C."""


def _on_sigterm(signum, frame):
    raise Terminated()


def parser():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--quick', action='store_true', help='short runs (a smoke test)')
    p.add_argument('--only', action='append', choices=SECTIONS, metavar='SECTION',
                   help=f'run only this section (repeatable): {", ".join(SECTIONS)}')
    p.add_argument('--out', default=os.path.join(common.ROOT, 'reports'),
                   help='folder of benchmark.json and benchmark.md (default: reports/)')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID for every ROS process (default: $ROS_DOMAIN_ID, else '
                        'random in 101-200)')
    p.add_argument('--no-profile', action='store_true',
                   help='do not profile missed targets')
    p.add_argument('--realtime-seconds', type=float, default=None,
                   help='measurement window of section 2 (default 15, --quick 3)')
    p.add_argument('--from-json', metavar='PATH', default=None,
                   help='only rewrite benchmark.md from an earlier benchmark.json')
    p.add_argument('--wait-quiet', type=float, default=0.0, metavar='SECONDS',
                   help='before each section wait up to SECONDS for the machine to be less '
                        'than 25 %% busy with other work (default: do not wait)')
    return p


# ---------------------------------------------------------------- sections

def run_ros_sections(which, args, log):
    """Sections 2 and 3 (they share the monitor's rclpy context)."""
    import rclpy
    from rclpy.context import Context
    import ros_loops

    env, domain = ros_environment(args.domain_id)
    # This process's nodes (the monitor, the one-process loop) use the same settings.
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    stale = stale_installs(['robot_sim_py/sim_node.py', 'robot_sim_py/sim_core.py',
                            'robot_control_py/nodes/controller_base.py',
                            'robot_control_py/nodes/joint_pid_controller.py',
                            'robot_control_py/nodes/computed_torque_controller.py',
                            'robot_control_py/laws/joint_space.py',
                            'robot_control_py/laws/pid.py'])
    if stale:
        log(f'  WARNING: the installed copies of {", ".join(stale)} differ from the source '
            f'tree; run scripts/setup.sh to benchmark this checkout')
    log_dir = tempfile.mkdtemp(prefix='benchmark_logs_')
    log(f'  ROS_DOMAIN_ID {domain}, localhost-only discovery; node logs in {log_dir}')
    out = {}
    ctx = Context()
    apply_localhost_only()
    rclpy.init(context=ctx)
    profile = not args.no_profile
    try:
        if 'realtime' in which:
            secs = args.realtime_seconds or (3.0 if args.quick else 15.0)
            runs = []
            controllers = ['joint_pid_controller'] + ([] if args.quick
                                                      else ['computed_torque_controller'])
            for c in controllers:
                log(f'  [{c}]')
                r = ros_loops.realtime(ctx, env, log_dir, c, secs, profile=profile, log=log)
                log(f'  -> {r["achieved_rate_hz"]:.1f} Hz, periods on time '
                    f'{100 * r.get("periods_on_time", 0):.1f} %, latency p50 '
                    f'{r["latency_ms"]["median"]:.3f} ms p99 {r["latency_ms"]["p99"]:.3f} ms')
                runs.append(r)
            log('  [joint_pid_controller, no reader on the loop topics]')
            quiet = ros_loops.realtime_unmonitored(ctx, env, log_dir, 'joint_pid_controller',
                                                   secs, log=log)
            lat = quiet.get('sim_latency_ms', {})
            log(f'  -> {quiet["achieved_rate_hz"]:.1f} Hz from /sim/status, latency p50 '
                f'{lat.get("p50", math.nan):.3f} ms p99 {lat.get("p99", math.nan):.3f} ms '
                f'(timed by the sim)')
            log('  [the sim alone, safe hold, no reader on the loop topics]')
            alone = ros_loops.realtime_unmonitored(ctx, env, log_dir, None,
                                                   min(secs, 8.0), log=log)
            log(f'  -> {alone["achieved_rate_hz"]:.1f} Hz from /sim/status')
            log('  [floor: a bare rclpy echo in a child process, pinged at 1 kHz]')
            floor_rt = ros_loops.pingpong(ctx, env, log_dir, 'cross', 'realtime', secs,
                                          log=log)
            # The targets come from the run without a third reader on the loop topics (the
            # monitor's reader takes about 0.4 of the two cores); its latency is timed by
            # the sim itself from the echoed stamps.
            p99 = quiet.get('sim_latency_ms', {}).get('p99', math.inf)
            targets = [
                {'section': 'realtime', 'name': 'achieved rate at 1 kHz (joint_pid_controller, '
                 'no reader on the loop topics)',
                 'target': f'>= {ros_loops.REALTIME_TARGET_HZ:g} Hz',
                 'measured': quiet['achieved_rate_hz'], 'unit': 'Hz',
                 'floor': f'{fmt(floor_rt["answers_per_s"])} answers/s',
                 'passed': quiet['achieved_rate_hz'] >= ros_loops.REALTIME_TARGET_HZ},
                {'section': 'realtime', 'name': 'state-to-command latency p99 '
                 '(joint_pid_controller, timed by the sim)',
                 'target': f'< {ros_loops.LATENCY_TARGET_MS:g} ms',
                 'measured': p99, 'unit': 'ms',
                 'floor': f'round trip p99 {fmt(floor_rt["round_trip_ms"]["p99"])} ms',
                 'passed': p99 < ros_loops.LATENCY_TARGET_MS}]
            out['realtime'] = {'runs': runs, 'unmonitored': quiet, 'sim_alone': alone,
                               'floor': floor_rt,
                               'targets': targets, 'stale_installs': stale}
        if 'lockstep' in which:
            secs = 2.0 if args.quick else 5.0
            one = []
            for kind in ('single', 'events'):
                r = ros_loops.lockstep_one_process(secs, kind, log=log)
                one.append(r)
            best_single = one[0]
            if profile and best_single['cycles_per_s'] < ros_loops.LOCKSTEP_ONE_TARGET:
                log('  one-process target missed: profiling it (py-spy, 4 s) ...')
                prof = ros_loops.lockstep_one_process(1.0, 'single', profile=True,
                                                      log=lambda *a: None)
                best_single['profiles'] = prof.get('profiles', {})
            log('  [across processes]')
            cross = ros_loops.lockstep_cross(ctx, env, log_dir, 'joint_pid_controller',
                                             3.0 if args.quick else 8.0, profile=profile,
                                             log=log)
            log(f'  -> across processes: {cross["cycles_per_s"]:,.0f} cycles/s')
            log('  [floor: a bare rclpy echo, lockstep round trips]')
            floors = {(w, k): ros_loops.pingpong(ctx, env, log_dir, w, 'lockstep', secs, k,
                                                 log=log)
                      for w, k in (('one', 'single'), ('one', 'events'), ('cross', 'single'))}
            targets = [
                {'section': 'lockstep', 'name': 'lockstep, one process (SingleThreadedExecutor)',
                 'target': f'>= {ros_loops.LOCKSTEP_ONE_TARGET:,.0f} cycles/s',
                 'measured': one[0]['cycles_per_s'], 'unit': 'cycles/s',
                 'floor': f'{fmt(floors["one", "single"]["answers_per_s"])} cycles/s',
                 'passed': one[0]['cycles_per_s'] >= ros_loops.LOCKSTEP_ONE_TARGET},
                {'section': 'lockstep', 'name': 'lockstep, across processes',
                 'target': f'>= {ros_loops.LOCKSTEP_CROSS_TARGET:,.0f} cycles/s',
                 'measured': cross['cycles_per_s'], 'unit': 'cycles/s',
                 'floor': f'{fmt(floors["cross", "single"]["answers_per_s"])} cycles/s',
                 'passed': cross['cycles_per_s'] >= ros_loops.LOCKSTEP_CROSS_TARGET}]
            # Issue 15: the loops against the bare echo on the same arrangement, same run.
            for label, got, floor in (
                    ('across processes', cross, floors['cross', 'single']),
                    ('one process (events executor)', one[1], floors['one', 'events'])):
                ratio = got['cycles_per_s'] / floor['answers_per_s']
                targets.append({'section': 'lockstep', 'name': f'lockstep {label} / bare '
                                'echo, same arrangement', 'target': '>= 0.8 of the echo',
                                'measured': ratio, 'unit': '',
                                'floor': f'{fmt(floor["answers_per_s"])} cycles/s',
                                'passed': ratio >= 0.8})
            out['lockstep'] = {'one_process': one, 'cross_process': cross,
                               'floors': [floors[k] for k in sorted(floors)],
                               'stale_installs': stale, 'targets': targets}
    finally:
        rclpy.try_shutdown(context=ctx)
    return out


def run_cross_host(args, log):
    """Section 6 (its processes run in network namespaces of its own)."""
    import cross_host
    env, domain = ros_environment(args.domain_id)
    log_dir = tempfile.mkdtemp(prefix='benchmark_logs_')
    log(f'  node logs in {log_dir}')
    return cross_host.run(args, env, domain, log_dir, log=log)


def run_sections(args, log):
    which = args.only or list(SECTIONS)
    results, errors = {}, {}
    for name in RUN_ORDER:
        if name not in which or name in results:
            continue
        log(f'\n== {TITLES[name]}')
        if args.wait_quiet > 0:
            before = wait_until_quiet(0.25, args.wait_quiet, log)
        else:
            before = machine_busy(0.5)
        log(f'  machine before the section: {100 * (before["busy"] or 0):.0f} % busy, steal '
            f'{100 * (before["steal"] or 0):.0f} %, load average {before["load_average"]}')
        t0 = time.monotonic()
        other = OtherWork()
        try:
            if name == 'compute':
                import compute
                results[name] = compute.run(args.quick, log)
            elif name == 'direct':
                import direct
                results[name] = direct.run(args.quick, log)
            elif name == 'fidelity':
                import fidelity
                results[name] = fidelity.run(args.quick, log)
            elif name == 'cross_host':
                results[name] = run_cross_host(args, log)
            elif name == 'recording':
                import recording
                results[name] = recording.run(args.quick, log, args.domain_id)
            elif name == 'launcher':
                import launcher_rtf
                results[name] = launcher_rtf.run(args.quick, log, args.domain_id)
            else:
                ros = [s for s in ('realtime', 'lockstep') if s in which]
                results.update(run_ros_sections(ros, args, log))
        except (KeyboardInterrupt, Terminated):
            raise
        except Exception as exc:                               # noqa: B902 - report it
            errors[name] = f'{type(exc).__name__}: {exc}'
            log(f'  FAILED: {errors[name]}')
            traceback.print_exc()
        after = [round(x, 2) for x in os.getloadavg()]
        during = other.fraction()
        for key in ([name] if name in results else []) + (
                [s for s in ('realtime', 'lockstep') if s in results]
                if name in ('realtime', 'lockstep') else []):
            results[key].setdefault('machine_before', before)
            results[key].setdefault('load_average_after', after)
            results[key].setdefault('other_work_during', during)
        log(f'  ({time.monotonic() - t0:.1f} s; other processes used '
            f'{"-" if during is None else f"{100 * during:.0f} %"} of the machine meanwhile; '
            f'load average after {after})')
    return results, errors


# ---------------------------------------------------------------- report

def all_targets(results):
    out = []
    for name in SECTIONS:
        out += results.get(name, {}).get('targets', [])
    return out


def _profile_md(title, prof):
    if not prof:
        return ''
    if not prof.get('available', True):
        return f'*{title}*: {prof.get("note", "no profile")}\n'
    lines = [f'*{title}* ({prof["samples"]} py-spy samples of the active threads):', '']
    cats = ', '.join(f'{k} {v:g} %' for k, v in prof['categories'].items())
    lines.append(f'- by innermost frame: {cats}')
    lines.append('- top own time: ' + '; '.join(f'`{f}` {p:g} %' for f, p in prof['self'][:6]))
    lines.append('- top inclusive: ' + '; '.join(f'`{f}` {p:g} %'
                                                 for f, p in prof['inclusive'][:8]))
    return '\n'.join(lines) + '\n'


def bounds_text(results, machine):
    """What bounds each missed target, from the measured numbers and profiles."""
    out = []
    cores = machine['usable_cpus']
    comp = results.get('compute')
    if comp and any(not t['passed'] for t in comp['targets']):
        osc = next(r for r in comp['laws'] if r['law'].startswith('osc ('))
        prof = comp['profiles'].get('osc', {})
        stages = prof.get('stages_us', {})
        parts = '; '.join(f'{k} {v:g} us' for k, v in stages.items())
        out.append(
            f'- **Operational-space law** ({fmt(osc["median_us"])} us, target < 30 us): the '
            f'Pinocchio floor is {fmt(osc["floor_median_us"])} us, so '
            f'{fmt(osc["overhead_us"])} us is Python and numpy in the law '
            f'(laws/task_space.py, laws/kinematics.py; not this benchmark\'s code). Stage '
            f'medians: {parts}. cProfile, share of own time: '
            + '; '.join(f'`{f}` {p:g} %' for f, _, p in prof.get('cprofile_top', [])[:6])
            + '. Each call into numpy, eigenpy or Pinocchio on these 6x7 arrays costs about '
              '0.3-1 us here, whatever its arithmetic, and a cycle makes about 45 of them '
              '(shape and finiteness checks, model pass, two Cholesky factorisations, servo, '
              'RNEA), so the cycle is bounded by the number of calls.')
    direct = results.get('direct')
    if direct and any(not t['passed'] for t in direct['targets']):
        pid = target_row(direct['rows'])
        prof = direct['profiles'].get('direct_pid', {})
        out.append(
            f'- **Direct loop, joint PID** ({fmt(pid["cycles_per_s"])} cycles/s, target '
            f'20,000, i.e. 50 us per cycle): per cycle the law takes {fmt(pid["law_us"])} us, '
            f'SimCore.step {fmt(pid["sim_step_us"])} us (bare mj_step '
            f'{fmt(prof.get("mj_step_us"))} us, SimCore.step alone '
            f'{fmt(prof.get("simcore_step_us"))} us) and the loop with its recording '
            f'{fmt(pid["loop_us"])} us. cProfile, share of own time: '
            + '; '.join(f'`{f}` {p:g} %' for f, _, p in prof.get('cprofile_top', [])[:8])
            + '.')
    rt = results.get('realtime')
    if rt and any(not t['passed'] for t in rt['targets']):
        r = rt['runs'][0]
        cpu = r.get('cpu_share', {})
        cpu_text = ', '.join(f'{k} {100 * v:.0f} %' for k, v in cpu.items() if v is not None)
        q = rt.get('unmonitored') or {}
        out.append(
            f'- **Real time at 1 kHz** ({fmt(q.get("achieved_rate_hz"))} Hz, latency p99 '
            f'{fmt(q.get("sim_latency_ms", {}).get("p99"))} ms timed by the sim without a '
            f'reader; with the monitor reading the loop topics {fmt(r["achieved_rate_hz"])} '
            f'Hz, p99 {fmt(r["latency_ms"]["p99"])} ms). With the monitor, CPU use in the '
            f'window (one core = 100 %): {cpu_text}, on {cores} usable cores with load average '
            f'{machine["load_average_start"]} at the start (other work on the machine '
            f'competes for the same cores). Controller response (state published -> command '
            f'published) p50 {fmt(r["controller_response_ms"]["median"])} ms, p99 '
            f'{fmt(r["controller_response_ms"]["p99"])} ms; command delivery p50 '
            f'{fmt(r["command_delivery_ms"]["median"])} ms, p99 '
            f'{fmt(r["command_delivery_ms"]["p99"])} ms. Bounded by rclpy and the VM: each '
            f'message costs the Python executor tens of microseconds in every process '
            f'(see the profiles), three Python processes share two cores, every period '
            f'starts with cold caches (see "Cold calls" above), and this VM stalls a plain '
            f'Python sleep loop for 10-125 ms a few times a second '
            f'(shared/notes/ros-wheel-stack.md). The sim runs the periods a stall missed '
            f'back to back (up to its max_catch_up, 0.1 s), which keeps the rate; the '
            f'latency of the states published during and right after a stall is the '
            f'stall. When the machine is short of CPU the controller\'s '
            f'subscription queue (depth 10) overflows and states go unanswered '
            f'({fmt(r["states_without_command"])} of {fmt(r["states"])} here).'
            + (f' Without the monitor\'s reader (about '
               f'{100 * (cpu.get("monitor") or 0):.0f} % of a core) the sim ran '
               f'{fmt(rt["unmonitored"]["achieved_rate_hz"])} periods/s.'
               if rt.get('unmonitored') else '')
            + (f' The sim alone (no controller, no reader) ran '
               f'{fmt(rt["sim_alone"]["achieved_rate_hz"])} periods/s using '
               f'{100 * (rt["sim_alone"]["cpu_share"].get("sim") or 0):.0f} % of a core, '
               f'about {fmt(_cpu_per_period_us(rt["sim_alone"]))} us of CPU per period '
               f'for one step and three publishes' + _warm_step_text(results) + '.'
               if rt.get('sim_alone') else '')
            + _floor_text([rt['floor']] if rt.get('floor') else [], 'pinged at 1 kHz'))
    ls = results.get('lockstep')
    if ls and any(not t['passed'] for t in ls['targets']):
        one = ls['one_process'][0]
        cross = ls['cross_process']
        cpu = cross.get('cpu_share', {})
        cpu_text = ', '.join(f'{k} {100 * v:.0f} %' for k, v in cpu.items() if v is not None)
        out.append(
            f'- **Lockstep** (one process {fmt(one["cycles_per_s"])} cycles/s, across '
            f'processes {fmt(cross["cycles_per_s"])} cycles/s): every cycle is a full round '
            f'trip (publish state -> take in the controller -> law -> publish command -> take '
            f'in the sim -> step), serialised, so the cycle time is the sum of the rclpy '
            f'publish/take/executor costs in both nodes plus the law and the step; the direct '
            f'loop shows the law and the step alone. CPU use across processes: {cpu_text}.'
            + ''.join(f' With rclpy\'s EventsExecutor (C++, experimental in Jazzy) the same '
                      f'two nodes in one process ran {fmt(r["cycles_per_s"])} cycles/s: the '
                      f'SingleThreadedExecutor rebuilds its wait set in Python on every '
                      f'spin (see the profile).'
                      for r in ls['one_process'] if r['executor'] == 'events')
            + _floor_text(ls.get('floors', []), 'lockstep')
            + _compute_bound_text(ls.get('floors', []), results))
    return '\n'.join(out)


def _compute_bound_text(floors, results):
    """The most a lockstep loop can reach against each echo, given the work per cycle that
    the echo skips (the direct loop's cycle: the step with its checks and the law)."""
    pid = target_row(results.get('direct', {}).get('rows', []))
    floors = [f for f in floors if f['mode'] == 'lockstep' and f.get('answers_per_s')]
    if pid is None or not pid.get('cycles_per_s') or not floors:
        return ''
    work = 1e6 / pid['cycles_per_s']
    parts, needs = [], []
    for f in floors:
        trip = 1e6 / f['answers_per_s']
        where = 'in one process' if f['where'] == 'one' else 'across processes'
        parts.append(f'{where} with the {f["executor"]} executor {trip / (trip + work):.2f}')
        needs.append(f'{fmt(trip / 4)} us {where} ({f["executor"]})')
    return (f' **Bound from the work per cycle:** a lockstep cycle is the echo\'s round '
            f'trip plus the work the echo skips, the step with its safety checks and the law '
            f'(the direct loop\'s cycle, {fmt(work)} us in this run), less what of it overlaps '
            f'in the other process (across processes the controller measures its cycle after '
            f'sending the command, and the sim publishes before its bookkeeping). With all '
            f'of it in series the loop reaches round trip / (round trip + work) of the echo: '
            + '; '.join(parts)
            + '. A ratio of 0.8 then needs that work under a quarter of the echo\'s round '
              'trip: ' + ', '.join(needs) + '; in one process nothing overlaps.')


def _warm_step_text(results):
    pid = target_row(results.get('direct', {}).get('rows', []))
    return ('' if pid is None else
            f' (back to back, in the direct loop, SimCore.step takes {fmt(pid["sim_step_us"])}'
            f' us)')


def _cpu_per_period_us(run):
    rate, share = run.get('achieved_rate_hz'), run.get('cpu_share', {}).get('sim')
    return 1e6 * share / rate if rate and share else None


def _floor_text(floors, what):
    """One sentence on the bare rclpy echo runs of a section (the ROS floor)."""
    if not floors:
        return ''
    parts = []
    for f in floors:
        where = 'in one process' if f['where'] == 'one' else 'across processes'
        rate = (f'{fmt(f["answers_per_s"])} round trips/s' if f['mode'] == 'lockstep' else
                f'{fmt(f["answers_per_s"])} answers/s to {fmt(f["pings_per_s"])} pings/s')
        parts.append(f'{where} with the {f["executor"]} executor {rate} (round trip p50 '
                     f'{fmt(f["round_trip_ms"]["median"])} ms, p99 '
                     f'{fmt(f["round_trip_ms"]["p99"])} ms)')
    return (f' **Floor** (what rclpy and DDS do here with no work per message): a bare '
            f'rclpy echo reached, {what}, ' + '; '.join(parts) + '.')


def _machine_line(section):
    out = []
    if section.get('stale_installs'):
        out = ['', '**Note:** the installed copies of '
               + ', '.join(f'`{m}`' for m in section['stale_installs'])
               + ' differed from the source tree during this run (scripts/setup.sh refreshes '
                 'them): the processes ran the installed code.']
    b = section.get('machine_before')
    if not b:
        return out
    busy = '-' if b['busy'] is None else f'{100 * b["busy"]:.0f} %'
    steal = '-' if b['steal'] is None else f'{100 * b["steal"]:.0f} %'
    during = section.get('other_work_during')
    during = '-' if during is None else f'{100 * during:.0f} %'
    return out + ['', f'Machine: {busy} busy just before this section, steal {steal}; other '
                      f'processes used {during} of the machine (all CPUs) during it; load '
                      f'average {b["load_average"]} before, '
                      f'{section.get("load_average_after")} after.']


def _cold_text(machine):
    c = machine.get('cold_calls')
    if not c:
        return []
    i = c['gaps_ms'].index(1.0) if 1.0 in c['gaps_ms'] else -1
    return ['', f'Cold calls: one `computeGeneralizedGravity` on the panda takes '
                f'{fmt(c["warm_us"])} us warm, {fmt(c["after_sleep_us"][i])} us right after '
                f'a {c["gaps_ms"][i]:g} ms sleep and {fmt(c["after_spin_us"][i])} us after '
                f'{c["gaps_ms"][i]:g} ms of busy-waiting (medians; after sleeps of '
                + ', '.join(f'{g:g}' for g in c['gaps_ms']) + ' ms: '
                + ', '.join(fmt(x) for x in c['after_sleep_us']) + ' us). Code that last ran '
                'a millisecond ago finds its caches cold here (busy-waiting does not reliably '
                'keep them: the host shares the cores), so each period of a 1 kHz loop costs '
                'several times its back-to-back (warm) microbenchmark.']


def write_markdown(path, report):
    m = report['machine']
    res = report['results']
    lines = ['# Benchmark report', '',
             f'Written by `benchmarks/run_benchmarks.py{" --quick" if report["quick"] else ""}'
             f'` on {m["date"]} (git {m["git"]}).', '',
             f'Machine: {m["cpu_model"]}, {m["usable_cpus"]} usable of {m["logical_cpus"]} '
             f'logical CPUs, load average {m["load_average_start"]} at the start and '
             f'{m.get("load_average_end")} at the end; Linux {m["kernel"]}; Python '
             f'{m["python"]}, numpy {m["numpy"]}, pinocchio {m["pinocchio"]}, mujoco '
             f'{m["mujoco"]}, rclpy {m["rclpy"]} ({m["rmw"]}). Medians and p99 from one run '
             f'on a shared VM: read ratios, not absolute numbers.'] + _cold_text(m) + [
             '', '## Targets', '']
    rows = []
    for t in report['targets']:
        rows.append([t['name'], t['target'], f'{fmt(t["measured"])} {t["unit"]}',
                     t.get('floor', '-'), 'pass' if t['passed'] else '**miss**'])
    lines.append(_table(['measurement', 'target', 'measured', 'floor (same run)', ''], rows))
    lines += ['', 'Floors: the Pinocchio calls a law makes (section 1); for the ROS sections '
              'a bare rclpy echo (`benchmarks/echo_node.py`: one subscription, one publisher, '
              'the same message types and QoS, no work per message) answering pings, which '
              'is the best rclpy and DDS do on this machine.']
    if report['errors']:
        lines += ['', 'Sections that failed: ' + '; '.join(
            f'{k}: {v}' for k, v in report['errors'].items())]
    bounds = bounds_text(res, m)
    if bounds:
        lines += ['', '## What bounds the missed targets', '', bounds]

    comp = res.get('compute')
    if comp:
        lines += ['', f'## {TITLES["compute"]}', '',
                  f'One `update` call at a time, {comp["reps"]} calls over 256 random states '
                  f'near home, in blocks of 200 interleaved with the other laws; timer '
                  f'overhead {comp["timer_overhead_ns"]:.0f} ns. Floor: the Pinocchio calls '
                  f'the law needs, timed the same way.'] + _machine_line(comp) + ['']
        rows = [[r['law'], fmt(r['median_us']), fmt(r['p99_us']), r['floor_calls'],
                 fmt(r['floor_median_us']), fmt(r['overhead_us']), fmt(r['ratio_to_floor'])]
                for r in comp['laws']]
        lines.append(_table(['law', 'median us', 'p99 us', 'floor: Pinocchio calls',
                             'floor median us', 'law - floor us', 'ratio'], rows))
        prof = comp['profiles'].get('osc')
        if prof:
            lines += ['', 'Operational-space law, stage medians (us): ' + '; '.join(
                f'{k} {v:g}' for k, v in prof['stages_us'].items()) + '.', '',
                'cProfile, share of own time (cProfile inflates small calls): ' + '; '.join(
                    f'`{f}` {p:g} %' for f, _, p in prof['cprofile_top']) + '.']

    rt = res.get('realtime')
    if rt:
        lines += ['', f'## {TITLES["realtime"]}', '',
                  'Installed `sim_node` (state_rate 1000, timestep 1 ms) and controller '
                  'processes; a monitor node in the benchmark process takes DDS source '
                  '(publication) and reception timestamps. Periods on time: gaps between '
                  'state publications within 0.5-1.5 ms. Commands in time: the command for '
                  'state k arrived before state k+1 was published. Latency: command received '
                  '- state published.'] + _machine_line(rt) + ['']
        rows = []
        for r in rt['runs']:
            lat = r['latency_ms']
            rows.append([r['controller'], fmt(r['duration_s']), fmt(r['achieved_rate_hz']),
                         fmt(r['sim_status_achieved_rate_hz']),
                         fmt(1000 * r.get('sim_seconds_per_wall_second', 0)),
                         f'{100 * r.get("periods_on_time", 0):.1f} %',
                         f'{100 * r.get("commands_in_time", 0):.1f} %',
                         fmt(lat['median']), fmt(lat['p99']), fmt(lat['max']),
                         fmt(r['controller_response_ms']['median']),
                         fmt(r['controller_response_ms']['p99']),
                         fmt(r['states_without_command']),
                         ', '.join(f'{k} {100 * v:.0f}%' for k, v in
                                   r.get('cpu_share', {}).items() if v is not None)])
        lines.append(_table(['controller', 'window s', 'states/s received',
                             '/sim/status achieved Hz', 'sim s per wall s x 1000',
                             'periods on time', 'commands in time', 'latency p50 ms',
                             'p99 ms', 'max ms', 'controller response p50 ms', 'p99 ms',
                             'states without command', 'CPU (1 core = 100 %)'], rows))
        q = rt.get('unmonitored')
        if q:
            lat = q.get('sim_latency_ms', {})
            lines += ['', f'**Without a reader on the loop topics** (the targets; everything '
                          f'from /sim/status, {q["controller"]}, {fmt(q["duration_s"])} s): '
                          f'{fmt(q["achieved_rate_hz"])} periods/s, /sim/status achieved_rate '
                          f'median {fmt(q["sim_status_achieved_rate"]["median"])} Hz; '
                          f'latency timed by the sim (state published -> its command received; '
                          f'medians of {fmt(lat.get("windows"))} one-second windows) p50 '
                          f'{fmt(lat.get("p50"))} ms, p99 {fmt(lat.get("p99"))} ms (worst '
                          f'window {fmt(lat.get("p99_worst_window"))} ms), max '
                          f'{fmt(lat.get("max"))} ms; commands in time '
                          f'{100 * q.get("commands_in_time", 0):.1f} %; '
                          f'{fmt(q.get("overruns"))} overrun(s); CPU '
                      + ', '.join(f'{k} {100 * v:.0f} %' for k, v in q['cpu_share'].items()
                                  if v is not None)
                      + f'; last status: "{q["sim_status_message"]}".']
        a = rt.get('sim_alone')
        if a:
            lines += ['', f'The sim alone (safe hold, no controller, no reader on the loop '
                          f'topics, {fmt(a["duration_s"])} s): {fmt(a["achieved_rate_hz"])} '
                          f'periods/s; CPU '
                      + ', '.join(f'{k} {100 * v:.0f} %' for k, v in a['cpu_share'].items()
                                  if v is not None)
                      + f'; last status: "{a["sim_status_message"]}".']
        for r in rt['runs']:
            for name, prof in r.get('profiles', {}).items():
                lines += ['', _profile_md(f'{r["controller"]} run, {name} process', prof)]
            if r.get('sim_status_message'):
                lines += ['', f'Last /sim/status message ({r["controller"]} run): '
                              f'"{r["sim_status_message"]}"']

    ls = res.get('lockstep')
    if ls:
        lines += ['', f'## {TITLES["lockstep"]}', '',
                  'The sim steps only when the command for its last state arrives '
                  '(joint_pid_controller, pd_gravity): control cycles per wall second.'] \
            + _machine_line(ls) + ['']
        rows = [[f'one process, {r["executor"]} executor', fmt(r['cycles_per_s']),
                 fmt(r['duration_s']),
                 ', '.join(f'{100 * v:.0f}%' for v in r.get('cpu_share', {}).values()
                           if v is not None)]
                for r in ls['one_process']]
        c = ls['cross_process']
        rows.append(['across processes (sim_node + joint_pid_controller)',
                     fmt(c['cycles_per_s']), fmt(c['duration_s']),
                     ', '.join(f'{k} {100 * v:.0f}%' for k, v in c.get('cpu_share', {}).items()
                               if v is not None)])
        lines.append(_table(['setup', 'cycles/s', 'window s', 'CPU'], rows))
        for r in ls['one_process']:
            for name, prof in r.get('profiles', {}).items():
                lines += ['', _profile_md(f'lockstep {name} ({r["executor"]} executor)', prof)]
        for name, prof in c.get('profiles', {}).items():
            lines += ['', _profile_md(f'lockstep across processes, {name} process', prof)]

    d = res.get('direct')
    if d:
        lines += ['', f'## {TITLES["direct"]}', '',
                  f'`robot_sim_py.direct_loop.run` on the panda (1 ms step), runs of '
                  f'{d["duration_s"]:g} s of sim time: median run, all runs together, best '
                  f'run; per-cycle split of the median run from the loop\'s own timers.'] \
            + _machine_line(d) + ['']
        rows = [[r['law'], 'yes' if r['record'] else 'no', fmt(r['cycles_per_s']),
                 fmt(r['cycles_per_s_overall']), fmt(r['cycles_per_s_max']),
                 fmt(r['law_us']), fmt(r['sim_step_us']), fmt(r['loop_us'])]
                for r in d['rows']]
        lines.append(_table(['law', 'recording', 'cycles/s (median run)', 'overall',
                             'best run', 'law us/cycle', 'sim step us/cycle',
                             'loop us/cycle'], rows))

    f = res.get('fidelity')
    if f:
        lines += ['', f'## {TITLES["fidelity"]}', '',
                  'Direct loop on the panda (1 ms), controller model exact. "info" rows show '
                  'an approximation\'s size (no tolerance applies).', '']
        rows = []
        for r in f['rows']:
            tol = (f'{fmt(100 * r["tolerance"])} %' if r['tolerance_kind'] == 'relative'
                   else fmt(r['tolerance'])) if r['passed'] is not None else '-'
            rows.append([r['controller'], r['scenario'], r['quantity'],
                         f'{r["analytic"]:.6g}', f'{r["measured"]:.6g}',
                         fmt(r['relative_deviation']) if r['relative_deviation'] is not None
                         else fmt(r['deviation']), tol,
                         {True: 'pass', False: '**miss**', None: 'info'}[r['passed']],
                         r['note']])
        lines.append(_table(['controller (law)', 'scenario', 'quantity', 'analytic',
                             'measured', 'deviation (rel.)', 'tolerance', '', 'basis'], rows))
    x = res.get('cross_host')
    if x:
        lines += ['', f'## {TITLES["cross_host"]}', '']
        if x.get('skipped'):
            lines.append(f'Skipped: network namespaces cannot be created here '
                         f'({x["skipped"]}).')
        else:
            lines += [f'The sim (1 kHz, 1 ms step) in one network namespace and '
                      f'{x["controller"]} either in a second namespace joined by a veth pair '
                      f'(two hosts: every state and command crosses the link) or beside the '
                      f'sim (loopback), one after the other, both with SUBNET discovery and '
                      f'UDPv4-only Fast DDS; nothing reads the loop topics. Latency: the '
                      f'sim\'s own timing, state published -> the command echoing its stamp '
                      f'received (medians of the one-second /sim/status windows); '
                      f'{fmt(x["window_s"])} s each.'] + _machine_line(x) + ['']
            rows = []
            for r in x['runs']:
                lat = r.get('sim_latency_ms', {})
                link = r['link']
                rows.append([r['where'] + (f' ({r["round"]})' if x.get('rounds', 1) > 1
                                           else ''), fmt(r['achieved_rate_hz']),
                             fmt(r['sim_status_achieved_rate']['median']),
                             fmt(lat.get('p50')), fmt(lat.get('p99')),
                             fmt(lat.get('p99_worst_window')), fmt(lat.get('max')),
                             f'{100 * r.get("commands_in_time", 0):.1f} %',
                             fmt(r.get('overruns')),
                             f'{fmt(link["out_per_s"])} / {fmt(link["in_per_s"])} '
                             f'({fmt(link["kbytes_per_s"])} kB/s)',
                             ', '.join(f'{k} {100 * v:.0f}%' for k, v in
                                       r.get('cpu_share', {}).items() if v is not None)])
            lines.append(_table(['setup', 'periods/s', '/sim/status achieved Hz',
                                 'latency p50 ms', 'p99 ms', 'worst window p99 ms', 'max ms',
                                 'commands in time', 'overruns',
                                 'veth datagrams/s out / in', 'CPU'], rows))
            adds = x.get('link_adds_ms')
            if adds:
                lat = x['latency_ms']
                lines += ['', f'The link adds {fmt(adds["p50"])} ms at p50 and '
                              f'{fmt(adds["p99"])} ms at p99 to the state-to-command round '
                              f'trip (veth {fmt(lat["veth"]["p50"])} / '
                              f'{fmt(lat["veth"]["p99"])} ms minus loopback '
                              f'{fmt(lat["loopback"]["p50"])} / {fmt(lat["loopback"]["p99"])} '
                              f'ms, medians over the rounds, same run).']
            fl = {f['where']: f for f in x.get('floor', [])}
            if fl:
                lines += ['', 'Floor, a bare rclpy echo (`benchmarks/echo_node.py`) in the '
                              'controller\'s place pinged at 1 kHz: ' + '; '.join(
                                  f'{w} round trip p50 {fmt(f["round_trip_ms"]["median"])} '
                                  f'ms, p99 {fmt(f["round_trip_ms"]["p99"])} ms, '
                                  f'{fmt(f["answers_per_s"])} answers/s'
                                  for w, f in fl.items()) + '.']
    rec = res.get('recording')
    if rec:
        import recording
        lines += recording.markdown(rec, TITLES['recording'], _machine_line(rec))
    lau = res.get('launcher')
    if lau:
        import launcher_rtf
        lines += launcher_rtf.markdown(lau, TITLES['launcher'], _machine_line(lau))
    with open(path, 'w') as fh:
        fh.write('\n'.join(lines) + '\n')


def print_summary(report):
    print('\n== Results')
    w = max([len(t['name']) for t in report['targets']] + [20])
    for t in report['targets']:
        flag = 'pass' if t['passed'] else 'MISS'
        print(f'  {t["name"]:{w}s}  target {t["target"]:>22s}  measured '
              f'{fmt(t["measured"]):>10s} {t["unit"]:9s} {flag}')
    if report['errors']:
        print('  failed sections: ' + ', '.join(report['errors']))


def main(argv=None):
    args = parser().parse_args(argv)
    if args.from_json:
        with open(args.from_json) as fh:
            report = json.load(fh)
        os.makedirs(args.out, exist_ok=True)
        mpath = os.path.join(args.out, 'benchmark.md')
        write_markdown(mpath, report)
        print(f'wrote {mpath} from {args.from_json}')
        return 0
    signal.signal(signal.SIGTERM, _on_sigterm)
    machine = machine_facts()
    machine['cold_calls'] = cold_calls(reps=100 if args.quick else 300)
    print(f'benchmarks on {machine["cpu_model"]} ({machine["usable_cpus"]} cores, load '
          f'{machine["load_average_start"]}), python {machine["python"]}, '
          f'{"quick" if args.quick else "full"} run', flush=True)

    def log(text):
        print(text, flush=True)

    t0 = time.monotonic()
    try:
        results, errors = run_sections(args, log)
    except (KeyboardInterrupt, Terminated):
        print('\ninterrupted: every started process was stopped; no report written')
        return 130
    machine['load_average_end'] = [round(x, 2) for x in os.getloadavg()]
    report = {'machine': machine, 'quick': args.quick, 'sections': args.only or list(SECTIONS),
              'wall_time_s': round(time.monotonic() - t0, 1), 'results': results,
              'errors': errors}
    report['targets'] = all_targets(results)
    os.makedirs(args.out, exist_ok=True)
    jpath = os.path.join(args.out, 'benchmark.json')
    mpath = os.path.join(args.out, 'benchmark.md')
    with open(jpath, 'w') as fh:
        json.dump(report, fh, indent=1, default=float)
        fh.write('\n')
    write_markdown(mpath, report)
    print_summary(report)
    print(f'\nwrote {jpath} and {mpath} ({report["wall_time_s"]:.0f} s)')
    return 1 if errors else 0


if __name__ == '__main__':
    sys.exit(main())
