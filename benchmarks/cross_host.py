"""Section 6: the closed loop at 1 kHz across a network link (two hosts) vs loopback.

Two network namespaces joined by a veth pair stand for two machines
(``robot_control_py.launcher.netns``; needs root and ``ip``, else the section is skipped
with the reason). The sim (``sim_node``, 1 kHz, 1 ms step) always runs in namespace ``a``;
joint_pid_controller runs

* ``veth``: in namespace ``b``, so every state and every command crosses the link, as
  between two hosts;
* ``loopback``: in namespace ``a`` beside the sim (UDP over that namespace's loopback),

one after the other in the same run (two rounds, interleaved; one with ``--quick``), with
the same settings: ``ROS_AUTOMATIC_DISCOVERY_RANGE
=SUBNET`` and UDPv4-only Fast DDS in both (its shared-memory transport would carry the
samples around the link: /dev/shm is not namespaced), so the difference between the two
rows is the link. Nothing reads the loop topics: ``netns_status.py`` in namespace ``a``
records /sim/status, whose latency windows are the sim's own timing of the round trip
state published -> command echoing its stamp received (the measure of section 2's run
"without a reader on the loop topics"), and the veth's packet counters. The floor, also
per setup: section 2's bare rclpy echo (``echo_node.py``) in the controller's place,
pinged at 1 kHz from namespace ``a`` (``netns_pingpong.py``).
"""

import json
import math
import os
import sys
import time

import numpy as np

from common import CpuMeter, stats
from robot_control_py import names
from robot_control_py.launcher import netns
from robot_control_py.launcher.supervisor import Children
from ros_loops import _controller_cmd, _sim_cmd

HERE = os.path.dirname(os.path.abspath(__file__))
OBSERVER = os.path.join(HERE, 'netns_status.py')
CONTROLLER = names.JOINT_PID
SETUPS = ('veth', 'loopback')


def domain_for(domain_id):
    """A domain Fast DDS accepts (0-232; the namespaces are private networks anyway)."""
    d = int(domain_id)
    return d if 0 <= d <= 232 else d % 233


def run(args, env, domain, log_dir, log=print):
    """Both setups in one pair of namespaces; return the section's results (dict)."""
    reason = netns.unavailable()
    if reason is not None:
        log(f'  skipped: network namespaces cannot be created here ({reason})')
        return {'skipped': reason}
    secs = args.realtime_seconds or (3.0 if args.quick else 10.0)
    domain = domain_for(domain)
    ns_env = netns.ros_env(env, domain)
    hosts = netns.TwoHosts(tag=os.getpid())
    hosts.open()
    log(f'  namespaces {hosts.a} ({hosts.address[hosts.a]}) and {hosts.b} '
        f'({hosts.address[hosts.b]}), ROS_DOMAIN_ID {domain}, SUBNET discovery, UDPv4 only')
    out = {'controller': CONTROLLER, 'window_s': secs, 'domain': domain,
           'transport': 'UDPv4', 'runs': []}
    rounds = 1 if args.quick else 2
    out['rounds'] = rounds
    try:
        for k in range(rounds):                  # interleaved: the machine's load drifts
            for where in SETUPS:
                log(f'  [{where}{f", round {k + 1}" if rounds > 1 else ""}]')
                r = one(hosts, where, ns_env, log_dir, secs, tag=f'{where}{k}')
                r['round'] = k + 1
                lat = r.get('sim_latency_ms', {})
                log(f'  -> {r["achieved_rate_hz"]:.1f} periods/s, latency p50 '
                    f'{lat.get("p50", math.nan):.3f} ms p99 {lat.get("p99", math.nan):.3f} '
                    f'ms (timed by the sim), commands in time '
                    f'{100 * r.get("commands_in_time", math.nan):.1f} %, '
                    f'{r["link"]["datagrams_per_s"]:.0f} datagrams/s on the veth')
                out['runs'].append(r)
        out['floor'] = []
        for where in SETUPS:
            log(f'  [floor: a bare rclpy echo pinged at 1 kHz, {where}]')
            f = floor(hosts, where, ns_env, log_dir, min(secs, 5.0))
            log(f'  -> {f["answers_per_s"]:.0f} answers/s, round trip p50 '
                f'{f["round_trip_ms"]["median"]:.3f} ms p99 {f["round_trip_ms"]["p99"]:.3f} ms')
            out['floor'].append(f)
    finally:
        hosts.close()
    summary = {}
    for where in SETUPS:
        lat = [r['sim_latency_ms'] for r in out['runs']
               if r['where'] == where and 'sim_latency_ms' in r]
        if lat:
            summary[where] = {k: float(np.median([x[k] for x in lat])) for k in ('p50', 'p99')}
    out['latency_ms'] = summary
    if len(summary) == 2:
        out['link_adds_ms'] = {k: summary['veth'][k] - summary['loopback'][k]
                               for k in ('p50', 'p99')}
    return out


def one(hosts, where, env, log_dir, secs, tag=None, timeout=150.0):
    """One setup: start the sim, the controller and the observer, wait, stop; analyse."""
    tag = tag or where
    children = Children(log_dir)
    path = os.path.join(log_dir, f'cross_host_{tag}.json')
    ctl_ns = hosts.b if where == 'veth' else hosts.a
    result = {'where': where, 'controller_namespace': ctl_ns}
    try:
        sim = children.start(f'sim_{tag}', hosts.command(hosts.a, _sim_cmd(False)), env)
        ctl = children.start(f'{CONTROLLER}_{tag}',
                             hosts.command(ctl_ns, _controller_cmd(CONTROLLER)), env)
        obs = children.start(f'status_{tag}', hosts.command(hosts.a, [
            sys.executable, OBSERVER, '--controller', CONTROLLER, '--window', str(secs),
            '--veth', hosts.veth[hosts.a], '--out', path]), env)
        cpu, deadline = None, time.monotonic() + timeout
        while obs.poll() is None:
            dead = [c for c in (sim, ctl) if c.poll() is not None]
            if dead:
                raise RuntimeError(dead[0].death())
            if time.monotonic() > deadline:
                raise RuntimeError(f'the observer did not finish within {timeout:g} s:\n'
                                   f'{obs.tail()}')
            if cpu is None and os.path.exists(path + '.window'):
                cpu = CpuMeter({'sim': sim.pid, CONTROLLER: ctl.pid})
            time.sleep(0.1)
        result['cpu_share'] = cpu.shares() if cpu is not None else {}
    finally:
        result['exit_codes'] = children.stop()
    with open(path) as f:
        data = json.load(f)
    if 'error' in data:
        raise RuntimeError(f'{where}: observer: {data["error"]}')
    result.update(analyse(data))
    return result


def floor(hosts, where, env, log_dir, secs, timeout=120.0):
    """The bare rclpy floor: ``echo_node.py`` in the controller's place, pinged at 1 kHz
    from namespace ``a`` (``netns_pingpong.py``); return its round trips."""
    children = Children(log_dir)
    path = os.path.join(log_dir, f'cross_host_floor_{where}.json')
    echo_ns = hosts.b if where == 'veth' else hosts.a
    try:
        echo = children.start(f'echo_{where}', hosts.command(echo_ns, [
            sys.executable, os.path.join(HERE, 'echo_node.py')]), env)
        pinger = children.start(f'pinger_{where}', hosts.command(hosts.a, [
            sys.executable, os.path.join(HERE, 'netns_pingpong.py'), '--window', str(secs),
            '--out', path]), env)
        deadline = time.monotonic() + timeout
        while pinger.poll() is None:
            if echo.poll() is not None:
                raise RuntimeError(echo.death())
            if time.monotonic() > deadline:
                raise RuntimeError(f'the pinger did not finish within {timeout:g} s:\n'
                                   f'{pinger.tail()}')
            time.sleep(0.1)
    finally:
        codes = children.stop()
    with open(path) as f:
        data = json.load(f)
    if 'error' in data:
        raise RuntimeError(f'{where} floor: pinger: {data["error"]}')
    data.update(where=where, exit_codes=codes)
    return data


def analyse(data):
    """Rate, the sim's latency windows and the link's traffic from the observer's JSON."""
    window = data['status']
    out = {}
    if len(window) >= 2:
        a, b = window[0], window[-1]
        wall = (b['wall_ns'] - a['wall_ns']) * 1e-9
        out['achieved_rate_hz'] = (b['steps'] - a['steps']) / wall
        out['sim_seconds_per_wall_second'] = (b['sim_time'] - a['sim_time']) / wall
        out['overruns'] = int(b['overruns'] - a['overruns'])
        out['rejected_commands'] = int(b['rejected_commands'] - a['rejected_commands'])
    else:
        out['achieved_rate_hz'] = 0.0
    out['sim_status_achieved_rate'] = stats([m['achieved_rate'] for m in window
                                             if m['achieved_rate'] > 0])
    out['holding_fraction'] = float(np.mean([m['holding'] for m in window])) if window else None
    # Every status message repeats the last closed window (about 1 s): keep each once.
    timed, seen = [], set()
    for m in window:
        key = (m['latency_p50'], m['latency_p99'], m['latency_max'], m['commands_in_time'])
        if math.isfinite(m['latency_p50']) and key not in seen:
            seen.add(key)
            timed.append(m)
    if timed:
        out['sim_latency_ms'] = {
            'windows': len(timed),
            'p50': 1e3 * float(np.median([m['latency_p50'] for m in timed])),
            'p99': 1e3 * float(np.median([m['latency_p99'] for m in timed])),
            'p99_worst_window': 1e3 * max(m['latency_p99'] for m in timed),
            'max': 1e3 * max(m['latency_max'] for m in timed)}
        out['commands_in_time'] = float(np.median([m['commands_in_time'] for m in timed]))
    out['sim_status_message'] = window[-1]['message'] if window else ''
    wall = (data['wall_ns'][1] - data['wall_ns'][0]) * 1e-9
    c0, c1 = data['veth_before'], data['veth_after']
    d = {k: c1[k] - c0[k] for k in c0}
    out['link'] = {'datagrams_per_s': (d['tx_packets'] + d['rx_packets']) / wall,
                   'out_per_s': d['tx_packets'] / wall, 'in_per_s': d['rx_packets'] / wall,
                   'kbytes_per_s': (d['tx_bytes'] + d['rx_bytes']) / wall / 1e3}
    out['duration_s'] = wall
    return out
