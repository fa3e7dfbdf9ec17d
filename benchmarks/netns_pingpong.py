"""Pings ``echo_node.py`` at 1 kHz for a window and writes the round trips as JSON.

The bare rclpy floor of section 6, run inside a network namespace by ``cross_host.py``
(the echo runs in the other namespace, or in the same one for loopback): the pinger of
section 2's floor (``ros_loops.Pinger``, JointState pings at 1 kHz from a thread, the
echoed JointCommand matched by stamp). Waits until the echo answers, then measures
``--window`` seconds and writes ``--out``.
"""

import argparse
import json
import os
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from common import stats  # noqa: E402
from robot_control_py.ros_env import apply_localhost_only, try_shutdown  # noqa: E402
from ros_loops import Pinger  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--window', type=float, default=5.0)
    p.add_argument('--timeout', type=float, default=60.0)
    p.add_argument('--out', required=True)
    args = p.parse_args(argv)
    apply_localhost_only()            # keeps the SUBNET its namespace's environment sets
    rclpy.init()
    pinger = Pinger(None, lockstep=False)
    ex = SingleThreadedExecutor()
    ex.add_node(pinger.node)
    out = {}

    def spin_for(seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)

    try:
        deadline = time.monotonic() + args.timeout
        while not pinger.rtt:
            if time.monotonic() > deadline:
                raise RuntimeError(f'the echo did not answer within {args.timeout:g} s')
            if pinger.k == 0 or time.monotonic() - pinger.sent.get(
                    pinger.k, time.monotonic()) > 0.2:
                pinger.ping()
            ex.spin_once(timeout_sec=0.02)
        spin_for(0.5)
        pinger.rtt.clear()
        stop = threading.Event()
        thread = threading.Thread(target=pinger.run_realtime, args=(stop,), daemon=True)
        t0, k0 = time.monotonic(), pinger.k
        thread.start()
        spin_for(args.window)
        stop.set()
        thread.join(timeout=2.0)
        wall = time.monotonic() - t0
        out = {'duration_s': wall, 'pings_per_s': (pinger.k - k0) / wall,
               'answers_per_s': len(pinger.rtt) / wall,
               'round_trip_ms': stats(pinger.rtt, 1e3)}
    except KeyboardInterrupt:
        out = {'error': 'interrupted'}
    except Exception as exc:                               # noqa: B902 - reported in JSON
        out = {'error': f'{type(exc).__name__}: {exc}'}
    finally:
        with open(args.out, 'w') as f:
            json.dump(out, f, default=float)
        pinger.destroy()
        try_shutdown()
    return 1 if 'error' in out else 0


if __name__ == '__main__':
    sys.exit(main())
