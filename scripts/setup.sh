#!/usr/bin/env bash
# Create or refresh the project's virtual environment at <repo>/.venv:
# pinned wheels, the rosidl interface builds (tf2_msgs, control_msgs, robot_interfaces_msgs)
# and the two ament_python packages, all installed into the venv prefix (the layout
# `ros2 run` expects).
# Idempotent: each step is skipped when its inputs have not changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamps="$venv/.stamps"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3

say() { printf '[setup] %s\n' "$*"; }
hash_of() { (cd "$root" && find "$@" -type f ! -path '*/__pycache__/*' ! -path '*/build/*' \
    ! -path '*.egg-info*' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1); }
fresh() { [ -f "$stamps/$1" ] && [ "$(cat "$stamps/$1")" = "$2" ]; }

if [ ! -x "$venv/bin/python" ]; then
    ver="$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null || true)"
    if [ "$ver" != "3.11" ]; then
        echo "[setup] need CPython 3.11 (the ROS 2 Jazzy wheels are cp311); found '$PYTHON' $ver." >&2
        echo "[setup] install python3.11 and python3.11-venv, or set PYTHON=/path/to/python3.11" >&2
        exit 1
    fi
    say "creating $venv"
    "$PYTHON" -m venv "$venv"
fi
mkdir -p "$stamps"
py="$venv/bin/python"
export PIP_DISABLE_PIP_VERSION_CHECK=1

h="$(hash_of requirements.txt constraints.txt)"
if ! fresh wheels "$h"; then
    say "installing pinned wheels (first time: a few minutes, about 1.2 GB)"
    # (pip's notes about index locations this machine doesn't have are noise: hidden)
    if ! "$py" -m pip install -q -r "$root/requirements.txt" -c "$root/constraints.txt" 2>&1 \
            | { grep -v "^WARNING: Location '" || true; }; then
        echo "[setup] pip install failed (see above)" >&2
        exit 1
    fi
    echo "$h" > "$stamps/wheels"
fi

# rosidl interface packages (C typesupport), built with cmake + ninja into the venv prefix.
# tf2_msgs and control_msgs are the Jazzy definitions, which are not on PyPI as wheels;
# they come first so that the project's own interfaces may use them.
build_interfaces() {
    local pkg="$1" h build log t0
    h="$(hash_of "src/$pkg" requirements.txt)"
    if fresh "$pkg" "$h" && [ -d "$venv/share/$pkg" ]; then
        return 0
    fi
    say "building $pkg into the venv prefix"
    t0=$SECONDS
    build="$root/build/$pkg"
    log="$root/build/$pkg.log"
    # files of the previous install (an interface taken out would linger in the prefix)
    if [ -f "$build/install_manifest.txt" ]; then
        xargs -d '\n' rm -f -- < "$build/install_manifest.txt"
    fi
    rm -rf "$build"
    mkdir -p "$root/build"
    if ! (export PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv"
          cmake -S "$root/src/$pkg" -B "$build" -G Ninja \
              -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF \
          && cmake --build "$build" && cmake --install "$build") > "$log" 2>&1; then
        tail -n 40 "$log" >&2
        echo "[setup] $pkg failed to build; full log: $log" >&2
        exit 1
    fi
    echo "$h" > "$stamps/$pkg"
    say "built $pkg in $((SECONDS - t0)) s"
}
for pkg in tf2_msgs control_msgs robot_interfaces_msgs; do
    build_interfaces "$pkg"
done

for pkg in robot_control_py robot_sim_py; do
    h="$(hash_of "src/$pkg")"
    if ! fresh "$pkg" "$h"; then
        say "installing $pkg"
        # Non-editable on purpose: an editable install skips data_files (ament index,
        # package.xml, lib/<pkg>/ wrappers) and `ros2 run` could not find the package.
        rm -rf "$root/src/$pkg/build" "$root/src/$pkg/"*.egg-info
        "$py" -m pip install -q --no-deps --no-build-isolation --force-reinstall "$root/src/$pkg"
        rm -rf "$root/src/$pkg/build" "$root/src/$pkg/"*.egg-info
        echo "$h" > "$stamps/$pkg"
    fi
done
say "ready: $venv"
