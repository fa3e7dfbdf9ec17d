"""ament layout in the venv prefix, and every executable starts a node that stops on SIGINT."""

import importlib.util
import os
import signal
import subprocess
import time

import pytest
import rclpy

from robot_control_py import names, registry
from robot_control_py.ros_env import localhost_only

from conftest import VENV

EXECUTABLES = [(e.package, e.executable, e.name) for e in registry.NODES]
MODULES = {e.executable: e.module for e in registry.NODES}


def _implemented(exe):
    return importlib.util.find_spec(MODULES[exe]) is not None


@pytest.mark.parametrize('pkg', [names.SIM_PACKAGE, names.CONTROL_PACKAGE,
                                 names.INTERFACES_PACKAGE, 'tf2_msgs', 'control_msgs'])
def test_ament_index_and_package_xml(pkg):
    share = os.path.join(VENV, 'share')
    assert os.path.isfile(os.path.join(share, 'ament_index', 'resource_index', 'packages', pkg))
    assert os.path.isfile(os.path.join(share, pkg, 'package.xml'))


@pytest.mark.ros
@pytest.mark.parametrize('pkg,exe,node', EXECUTABLES)
def test_executable_starts_a_node_and_stops_on_sigint(pkg, exe, node, executor):
    if not _implemented(exe):
        pytest.skip(f'{exe} is not implemented yet')
    path = os.path.join(VENV, 'lib', pkg, exe)
    assert os.access(path, os.X_OK), f'{path} missing: run scripts/setup.sh'
    proc = subprocess.Popen([path], env=localhost_only(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    probe = rclpy.create_node('packaging_probe', context=executor.context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + 30.0
        seen = False
        while time.monotonic() < deadline and proc.poll() is None:
            executor.spin_once(timeout_sec=0.1)
            if node in probe.get_node_names():
                seen = True
                break
        assert seen, f'node /{node} never appeared; exit code {proc.poll()}'
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, f'{exe} exited {proc.returncode} on SIGINT:\n{out}'
        assert 'Traceback' not in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.ros
def test_shutdown_is_quiet_when_sigint_got_there_first(ros_context, monkeypatch):
    """rclpy's SIGINT handler may shut the context down between try_shutdown's check and
    its call; rclpy then raises. The node mains' shutdown treats that as a normal exit, and
    any other failure still raises."""
    from robot_control_py import ros_env
    real = rclpy.try_shutdown

    def raced(context=None):
        real(context=context)                   # the signal handler's shutdown
        raise RuntimeError('failed to shutdown: rcl_shutdown already called')
    monkeypatch.setattr(rclpy, 'try_shutdown', raced)
    ros_env.try_shutdown(context=ros_context)
    assert not rclpy.ok(context=ros_context)

    def broken(context=None):
        raise RuntimeError('some other failure')
    other = rclpy.context.Context()
    rclpy.init(context=other)
    monkeypatch.setattr(rclpy, 'try_shutdown', broken)
    try:
        with pytest.raises(RuntimeError, match='other failure'):
            ros_env.try_shutdown(context=other)
    finally:
        real(context=other)
