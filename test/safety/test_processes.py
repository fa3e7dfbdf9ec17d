"""Issue 13, point 8: every executable's process conventions.

- SIGINT and SIGTERM stop every node with exit status 0 and no traceback, every time (the
  signal lands at a few moments after the node is up, repeatedly for the sim and the
  generator, whose publishers raced the shutdown before).
- A bad command line (a value of the wrong type, one out of range, a bad --ros-args
  option) gives exit status 1 and one line naming the node, no traceback.
- Every process that initialises rclpy applies the localhost-only default first (unless the
  user set ``ROS_AUTOMATIC_DISCOVERY_RANGE``): checked on the source of every module and
  script, and in a child process for ``ros_env.run``.
"""

import ast
import glob
import os
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType

from robot_control_py import names, registry
from robot_control_py.ros_env import localhost_only

from conftest import VENV

pytestmark = pytest.mark.ros

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

ENTRIES = {e.executable: e for e in registry.NODES}
#: The nodes whose publishers raced the shutdown (issue 13): signalled three times each.
REPEATED = (names.SIM_EXECUTABLE, registry.node(names.TRAJECTORY).executable)


def _path(entry):
    path = entry.installed_path(VENV)
    assert os.access(path, os.X_OK), f'{path} missing: run scripts/setup.sh'
    return path


def _wait_for_node(executor, proc, node, timeout=30.0):
    probe = rclpy.create_node('process_probe', context=executor.context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and proc.poll() is None:
            executor.spin_once(timeout_sec=0.1)
            if node in probe.get_node_names():
                return True
        return False
    finally:
        executor.remove_node(probe)
        probe.destroy_node()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('exe', sorted(ENTRIES))
def test_every_node_exits_0_on_sigint_and_sigterm(exe, sig, executor):
    entry = ENTRIES[exe]
    delays = (0.0, 0.3, 1.0) if exe in REPEATED else (0.0,)
    for delay in delays:
        proc = subprocess.Popen([_path(entry)], env=localhost_only(), stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        try:
            assert _wait_for_node(executor, proc, entry.name), \
                f'/{entry.name} never appeared; exit status {proc.poll()}'
            time.sleep(delay)
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 0, \
            f'{exe} exited {proc.returncode} on {sig.name} after {delay} s:\n{out}'
        assert 'Traceback' not in out, out


def _float_spec(entry):
    """A writable double parameter of the node (for the bad values)."""
    return next(s for s in entry.load().parameter_specs()
                if s.type == ParameterType.PARAMETER_DOUBLE and s.hi is not None)


@pytest.mark.parametrize('exe', sorted(ENTRIES))
def test_a_bad_command_line_is_one_line_and_exit_1(exe):
    entry = ENTRIES[exe]
    spec = _float_spec(entry)
    label = entry.name
    cases = [(['-p', f'{spec.name}:=not_a_number'], f"'{spec.name}'"),
             (['-p', f'{spec.name}:={float(spec.hi * 10 + 1)!r}'], 'out of range'),
             (['--log-level', 'nowhere'], 'bad command line')]
    for args, said in cases:
        proc = subprocess.run([_path(entry), '--ros-args', *args], env=localhost_only(),
                              capture_output=True, text=True, timeout=60)
        out = (proc.stdout + proc.stderr).strip()
        assert proc.returncode == 1, (args, out)
        assert 'Traceback' not in out, out
        ours = [line for line in out.splitlines() if line.startswith(f'[{label}]')]
        # rcl prints its own [ERROR] line before ours for a bad --ros-args option
        others = [line for line in out.splitlines()
                  if line and not line.startswith(('[ERROR] [', f'[{label}]'))]
        assert len(ours) == 1 and not others, out
        assert said in ours[0], (said, out)


# -- the network default ----------------------------------------------------------------

def _sources():
    roots = [os.path.join(ROOT, 'src', 'robot_control_py', 'robot_control_py'),
             os.path.join(ROOT, 'src', 'robot_sim_py', 'robot_sim_py'),
             os.path.join(ROOT, 'benchmarks'), os.path.join(ROOT, 'scripts')]
    for root in roots:
        yield from sorted(glob.glob(os.path.join(root, '**', '*.py'), recursive=True))


def _calls(node):
    """Dotted names of the calls in ``node``, in source order."""
    out = []
    for sub in ast.walk(node):
        if isinstance(sub, ast.Call):
            f = sub.func
            parts = []
            while isinstance(f, ast.Attribute):
                parts.append(f.attr)
                f = f.value
            if isinstance(f, ast.Name):
                parts.append(f.id)
            out.append(('.'.join(reversed(parts)), sub.lineno))
    return sorted(out, key=lambda c: c[1])


def test_every_rclpy_init_is_preceded_by_the_localhost_default():
    """In every function that calls ``rclpy.init``, ``apply_localhost_only()`` comes first
    (``ros_env.run`` is the one main of every node; the launcher, the test harness and the
    benchmarks call it themselves)."""
    inits, missing = 0, []
    for path in _sources():
        tree = ast.parse(open(path).read(), path)
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            calls = _calls(fn)
            for name, line in calls:
                if name != 'rclpy.init':
                    continue
                inits += 1
                before = [n for n, ln in calls if ln <= line]
                if 'apply_localhost_only' not in before:
                    missing.append(f'{os.path.relpath(path, ROOT)}:{line} ({fn.name})')
    assert inits >= 6, inits            # ros_env.run, launcher, harness, benchmarks
    assert not missing, 'rclpy.init without apply_localhost_only() first: ' + \
        ', '.join(missing)


RUN_PROBE = """
import os, sys
from robot_control_py import ros_env
seen = []
def factory():
    seen.append(os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'))
    raise ValueError('probe done')
code = ros_env.run(factory, args=[], name='probe')
print(seen[0], code)
"""


@pytest.mark.parametrize('user, expected', [(None, 'LOCALHOST'), ('OFF', 'OFF')])
def test_ros_env_run_applies_the_default_and_keeps_the_users_value(user, expected):
    """Unset: LOCALHOST; the user's value (OFF here: no discovery at all) is kept."""
    env = {k: v for k, v in os.environ.items() if k != names.DISCOVERY_ENV}
    if user is not None:
        env[names.DISCOVERY_ENV] = user
    proc = subprocess.run([sys.executable, '-c', RUN_PROBE], env=env, capture_output=True,
                          text=True, timeout=60, cwd=ROOT)
    assert proc.stdout.split() == [expected, '1'], proc.stdout + proc.stderr
    assert '[probe] cannot start: probe done' in proc.stderr
