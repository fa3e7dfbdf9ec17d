#!/usr/bin/env python3
"""Demo: the seeds' joint step response under computed-torque control, with every node.

A thin wrapper of ``scripts/launch.py``: starts the sim, the trajectory generator and the
five controllers as separate processes, runs the ``joint_step`` scenario with the
computed-torque controller active (hold 1 s, step joints 1, 4, 7 by 0.2 rad, hold, step
back) in lockstep (the sim waits for every command: the result does not depend on how
busy the machine is), then prints the results table and writes plots and a recording into
``runs/<timestamp>_joint_step/``. With the default gains (w_n = 20 rad/s, zeta = 1) the
error of each step is critically damped: no overshoot and a 2 % settling time of
5.83 / w_n = 0.29 s. Arguments are passed on to the launcher and override the demo's
defaults, e.g.::

    ./scripts/run_demo.sh --real-time
    ./scripts/run_demo.sh --scenario tour
    ./scripts/run_demo.sh --controller joint_pid_controller --one-process

See ``scripts/launch.py --help`` and docs/launcher.md.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import launch  # noqa: E402

DEFAULTS = {'--scenario': 'joint_step', '--controller': 'computed_torque_controller'}


def demo_args(argv):
    """The demo's defaults followed by the user's arguments (the user's win)."""
    given = {a.split('=', 1)[0] for a in argv}
    out = []
    for flag, value in DEFAULTS.items():
        if flag not in given and not (flag == '--controller' and '--scenario' in given):
            out += [flag, value]
    if not given & {'--lockstep', '--real-time'}:
        out.append('--lockstep')
    return out + list(argv)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if '-h' in argv or '--help' in argv:
        print(__doc__)
    return launch.main(demo_args(argv))


if __name__ == '__main__':
    sys.exit(main())
