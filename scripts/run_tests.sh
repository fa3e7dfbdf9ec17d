#!/usr/bin/env bash
# Set up (or refresh) .venv, then run the whole test suite: pure numpy tests first,
# then MuJoCo closed-loop tests, then ROS integration tests, then flake8.
# Extra arguments go to pytest (e.g. -k computed_torque, -x).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$root/.venv/bin/python" -m pytest "$@"
