#!/usr/bin/env bash
# Set up (or refresh) .venv, then run the main demo scenario.
# Extra arguments go to the launcher (see scripts/launch.py --help once it exists).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$root/.venv/bin/python" "$root/scripts/demo.py" "$@"
