"""The launcher's progress line: in place on a terminal, else one line per second."""

import shutil
import sys
import time


class Progress:
    """One status line: in place on a terminal, else one line per second."""

    def __init__(self, quiet=False, stream=sys.stdout):
        self.quiet = quiet
        self.stream = stream
        self.tty = stream.isatty()
        self._last = 0.0
        self._width = 0

    def show(self, text, force=False):
        if self.quiet:
            return
        now = time.monotonic()
        if not force and now - self._last < (0.2 if self.tty else 1.0):
            return
        self._last = now
        if self.tty:
            text = text[:max(20, shutil.get_terminal_size().columns - 1)]
            self.stream.write('\r' + text.ljust(self._width))
            self._width = len(text)
        else:
            self.stream.write(text + '\n')
        self.stream.flush()

    def say(self, text):
        """A line of its own (always shown)."""
        self.end()
        self.stream.write(text + '\n')
        self.stream.flush()

    def end(self):
        if self.tty and self._width and not self.quiet:
            self.stream.write('\n')
            self.stream.flush()
        self._width = 0


def status_line(plan, t, active, log):
    """``[scenario] t / duration  controller RTF`` for scenario time ``t`` (s), with the
    tracking error ``|e|`` when the launcher takes the controller's states over DDS (not
    from its tap)."""
    err = log.latest['error'].get(active)
    rtf = log.latest['rtf']
    return (f'[{plan.scenario.name}] t {max(t, 0.0):6.2f} / {plan.duration:.2f} s  '
            f'{active or "-":28s}' + ('' if err is None else f' |e| {err:9.2e}')
            + f'  RTF {rtf:5.2f}')
