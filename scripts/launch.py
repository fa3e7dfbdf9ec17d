#!/usr/bin/env python3
"""Run a scenario: sim, trajectory generator and controllers, then results, plots, recording.

Plain Python, no ros2 launch. By default every node is a separate process (the installed
executables, what ``ros2 run`` starts), with its output in ``<run-dir>/logs/<node>.log``;
``--one-process`` runs them all in this process with one executor. The launcher itself is a
node (``/run_launcher``) that records every topic, activates the controllers, starts the
scenario (``/trajectory_generator/load_scenario``), switches controllers (the tour) and
pushes the arm (``/sim/apply_wrench``) at the scenario's times, and shows progress. At the
end it prints a results table per controller (tracking RMS and max error, overshoot, 2 %
settling time, steady-state error, saturation time, loop rate) and writes, into the run
folder: results.md, results.json, PNG plots, recording.mcap (every topic, ros2 profile,
readable with mcap-ros2-support), the node logs and run.json (settings, commands, PIDs).

Exit status: 0 when the run completed or was stopped by Ctrl-C (SIGINT) or SIGTERM (also as
a background job), 1 when something failed (a node died, a service refused, the sim
stalled), 2 for bad arguments. Every process it started is stopped (SIGINT, then SIGTERM
and SIGKILL after a timeout).

Examples::

    .venv/bin/python scripts/launch.py --scenario joint_step
    .venv/bin/python scripts/launch.py --scenario tour --lockstep
    .venv/bin/python scripts/launch.py --scenario chalkboard --one-process --duration 5
    .venv/bin/python scripts/launch.py --scenario joint_via_points \\
        --controller joint_pid_controller -p joint_pid_controller:natural_frequency:=30

The launcher itself is the package ``robot_control_py.launcher`` of this source tree; see
docs/launcher.md.
"""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCES = [os.path.join(ROOT, 'src', p) for p in ('robot_control_py', 'robot_sim_py')]
# The launcher and --from-source children use the source tree (what this checkout holds).
for _p in reversed(SOURCES):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from robot_control_py.launcher import run  # noqa: E402


def main(argv=None, out=sys.stdout):
    """Command-line entry point; returns the exit status (run folders under ``runs/``)."""
    return run.main(argv, out, runs_dir=os.path.join(ROOT, 'runs'))


if __name__ == '__main__':
    sys.exit(main())
