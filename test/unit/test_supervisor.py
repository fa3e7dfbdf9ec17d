"""The launcher's child-process supervisor (also the benchmarks'): start, watch, stop."""

import os
import sys

import pytest

from robot_control_py.launcher.supervisor import ChildDied, Children

# Prints a line, then waits; with 'stubborn' it ignores SIGINT (the supervisor must escalate).
CHILD = '''
import signal, sys, time
if sys.argv[1] == 'stubborn':
    signal.signal(signal.SIGINT, signal.SIG_IGN)
print('ready', flush=True)
try:
    time.sleep(60)
except KeyboardInterrupt:
    sys.exit(0)
'''


def _wait_ready(child):
    import time
    deadline = time.monotonic() + 20.0
    while 'ready' not in child.tail():
        assert time.monotonic() < deadline, child.tail()
        time.sleep(0.02)


def test_stop_sends_sigint_then_sigterm_to_a_child_that_ignores_it(tmp_path):
    script = tmp_path / 'child.py'
    script.write_text(CHILD)
    children = Children(str(tmp_path))
    polite = children.start('polite', [sys.executable, str(script), 'polite'], dict(os.environ))
    stubborn = children.start('stubborn', [sys.executable, str(script), 'stubborn'],
                              dict(os.environ))
    try:
        for c in (polite, stubborn):
            _wait_ready(c)
        children.check_alive()                      # both run: no exception
        codes = children.stop(timeout=0.5, term_timeout=5.0)
    finally:
        for c in (polite, stubborn):
            if c.poll() is None:
                c.proc.kill()
                c.proc.wait()
    # SIGINT ends the polite one with its own exit code; the stubborn one dies of SIGTERM.
    assert codes == {'polite': 0, 'stubborn': -15}
    log = (tmp_path / 'polite.log').read_text().splitlines()
    assert log[0].startswith('$ ') and log[0].endswith(' polite') and log[1] == 'ready'


def test_a_child_that_exits_early_is_reported_with_its_log_tail(tmp_path):
    children = Children(str(tmp_path))
    child = children.start('quitter', [sys.executable, '-c', 'print("bye"); exit(3)'],
                           dict(os.environ))
    child.proc.wait(timeout=20)
    with pytest.raises(ChildDied, match=r'quitter \(pid \d+\) died \(exit code 3\)[^\n]*'
                                        r'quitter\.log:\n.*\nbye'):
        children.check_alive()
    assert children.stop() == {'quitter': 3}
    children.check_alive()                          # stopped on purpose: no exception
