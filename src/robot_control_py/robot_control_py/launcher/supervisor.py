"""Child processes: start, die with the parent, watch, stop, log tails (no ROS here).

Each child runs in its own session and process group (a Ctrl-C in the terminal reaches only
the parent, which then stops the children in order), with its output in
``<log_dir>/<name>.log``, starts with the default handling of SIGINT and SIGTERM (also when
the parent was started with them ignored, as a shell's background job is), and gets SIGINT
when the parent dies (Linux ``PR_SET_PDEATHSIG``), so no child outlives it. Used by the
launcher and the benchmarks.
"""

import os
import shlex
import signal
import subprocess
import sys
import time

_PR_SET_PDEATHSIG = 1


class ChildDied(RuntimeError):
    """A child exited while it was meant to run (the message names it and its log tail)."""


def _in_child():
    """In the child, before exec: default SIGINT / SIGTERM, SIGINT when the parent dies."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)      # an ignored signal would stay ignored in exec
    try:
        import ctypes
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, int(signal.SIGINT))
    except Exception:                                      # noqa: B902 - best effort
        pass


class Child:
    """One process, in its own process group, output to a log file."""

    def __init__(self, name, cmd, env, log_path):
        self.name, self.cmd, self.log_path = name, cmd, log_path
        self._log = open(log_path, 'wb')
        self._log.write(('$ ' + ' '.join(shlex.quote(c) for c in cmd) + '\n').encode())
        self._log.flush()
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True,
                                     preexec_fn=_in_child if sys.platform.startswith(
                                         'linux') else None)
        self.pid = self.proc.pid

    def poll(self):
        return self.proc.poll()

    def signal(self, sig):
        """Send ``sig`` to the child's process group (if it still runs)."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.pid, sig)
            except ProcessLookupError:
                pass

    def close(self):
        self._log.close()

    def tail(self, lines=15):
        """The last ``lines`` lines of the child's log."""
        try:
            with open(self.log_path, 'rb') as f:
                text = f.read()[-20000:].decode(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])

    def death(self):
        """What :class:`ChildDied` says about this (exited) child."""
        code = self.poll()
        how = f'signal {-code}' if code < 0 else f'exit code {code}'
        return (f'{self.name} (pid {self.pid}) died ({how}); last lines of '
                f'{os.path.relpath(self.log_path)}:\n{self.tail()}')


class Children:
    """The processes one parent started: start, watch, stop (each by its own PID).

    Parameters
    ----------
    log_dir : str
        Folder of the children's logs (``<name>.log``).
    """

    def __init__(self, log_dir):
        self.log_dir = log_dir
        self.children = []
        self.expected_exit = False

    def start(self, name, cmd, env):
        """Start ``cmd`` as child ``name``; return the :class:`Child`."""
        child = Child(name, cmd, env, os.path.join(self.log_dir, name + '.log'))
        self.children.append(child)
        return child

    def dead(self):
        """The first child that has exited (None while all run)."""
        for c in self.children:
            if c.poll() is not None:
                return c
        return None

    def check_alive(self):
        """Raise :class:`ChildDied` if a child exited before :meth:`stop`."""
        dead = self.dead()
        if dead is not None and not self.expected_exit:
            raise ChildDied(dead.death())

    def stop(self, timeout=8.0, term_timeout=3.0):
        """SIGINT every child, then SIGTERM, then SIGKILL; return {name: exit code}."""
        self.expected_exit = True
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, term_timeout),
                          (signal.SIGKILL, 2.0)):
            alive = [c for c in self.children if c.poll() is None]
            if not alive:
                break
            for c in alive:
                c.signal(sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(c.poll() is None for c in alive):
                time.sleep(0.02)
        codes = {}
        for c in self.children:
            try:
                codes[c.name] = c.proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                codes[c.name] = None
            c.close()
        return codes
