"""Reads /sim/status for a window and writes it as JSON (run inside a network namespace).

The benchmark process stays in the host's namespace, which sees no DDS traffic of the
namespaces, so ``cross_host.py`` starts this in the sim's namespace. It waits until the sim
names ``--controller`` as active, lets the loop run ``--warmup`` seconds, then records every
/sim/status for ``--window`` seconds (wall time), with the veth end's packet and byte
counters (``--veth``) at both ends of the window, and writes ``--out`` (and an empty
``<out>.window`` when the window starts). Stopped by SIGINT.
"""

import argparse
import json
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile

from robot_control_py import names
from robot_control_py.ros_env import apply_localhost_only, try_shutdown
from robot_interfaces_msgs.msg import SimStatus

FIELDS = ('sim_time', 'steps', 'active_controller', 'holding', 'target_rate',
          'achieved_rate', 'real_time_factor', 'commands_in_time', 'latency_p50',
          'latency_p99', 'latency_max', 'overruns', 'rejected_commands', 'message')


def counters(dev):
    """The veth end's statistics (``{}`` without ``--veth``)."""
    if not dev:
        return {}
    out = {}
    for key in ('rx_packets', 'tx_packets', 'rx_bytes', 'tx_bytes'):
        with open(f'/sys/class/net/{dev}/statistics/{key}') as f:
            out[key] = int(f.read())
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--controller', required=True)
    p.add_argument('--window', type=float, default=10.0)
    p.add_argument('--warmup', type=float, default=1.0)
    p.add_argument('--timeout', type=float, default=90.0)
    p.add_argument('--veth', default='')
    p.add_argument('--out', required=True)
    args = p.parse_args(argv)
    apply_localhost_only()            # keeps the SUBNET its namespace's environment sets
    rclpy.init()
    node = rclpy.create_node('cross_host_status')
    status = []
    node.create_subscription(SimStatus, names.SIM_STATUS,
                             lambda m: status.append((time.time_ns(), m)), QoSProfile(depth=100))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    out = {}

    def spin_for(seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)

    try:
        deadline = time.monotonic() + args.timeout
        while not (status and status[-1][1].active_controller == args.controller):
            if time.monotonic() > deadline:
                raise RuntimeError(f'/sim/status did not name {args.controller} within '
                                   f'{args.timeout:g} s')
            ex.spin_once(timeout_sec=0.05)
        spin_for(args.warmup)
        open(args.out + '.window', 'w').close()            # the window starts (CPU meter)
        n0, c0, w0 = len(status), counters(args.veth), time.time_ns()
        spin_for(args.window)
        out = {'wall_ns': [w0, time.time_ns()], 'veth_before': c0,
               'veth_after': counters(args.veth),
               'status': [dict({k: getattr(m, k) for k in FIELDS}, wall_ns=t)
                          for t, m in status[n0:]]}
    except KeyboardInterrupt:
        out = {'error': 'interrupted'}
    except Exception as exc:                               # noqa: B902 - reported in JSON
        out = {'error': f'{type(exc).__name__}: {exc}'}
    finally:
        with open(args.out, 'w') as f:
            json.dump(out, f)
        node.destroy_node()
        try_shutdown()
    return 1 if 'error' in out else 0


if __name__ == '__main__':
    sys.exit(main())
