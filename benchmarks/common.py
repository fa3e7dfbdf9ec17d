"""Shared helpers of the benchmarks: statistics, machine facts, ROS environment, profiles.

Child processes are started and stopped by the launcher's supervisor
(``robot_control_py.launcher.supervisor.Children``).

Nothing here asserts anything about time: the benchmarks measure and report, the tests
(``test/``) check behaviour.
"""

import collections
import datetime
import importlib.metadata
import os
import platform
import random
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCES = [os.path.join(ROOT, 'src', p) for p in ('robot_control_py', 'robot_sim_py')]
for _p in reversed(SOURCES):
    if _p not in sys.path:
        sys.path.insert(0, _p)


# ---------------------------------------------------------------- statistics

def stats(values, scale=1.0):
    """Median, p1, p99, mean, min, max and count of ``values`` (times ``scale``).

    Parameters
    ----------
    values : array_like
    scale : float
        Unit conversion applied to every statistic (e.g. 1e-3 for ns -> us).

    Returns
    -------
    dict
        Keys ``median``, ``p1``, ``p99``, ``mean``, ``min``, ``max``, ``n``; NaN when empty.
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        nan = float('nan')
        return {'median': nan, 'p1': nan, 'p99': nan, 'mean': nan, 'min': nan, 'max': nan,
                'n': 0}
    p1, p50, p99 = np.percentile(v, [1, 50, 99])
    return {'median': float(p50 * scale), 'p1': float(p1 * scale), 'p99': float(p99 * scale),
            'mean': float(v.mean() * scale), 'min': float(v.min() * scale),
            'max': float(v.max() * scale), 'n': int(v.size)}


def markdown_table(header, rows):
    """A markdown table (one string): ``header`` and ``rows`` of cells ('|' escaped)."""
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    lines += ['| ' + ' | '.join(str(c).replace('|', '\\|') for c in r) + ' |' for r in rows]
    return '\n'.join(lines)


def fmt(x, digits=3):
    """Compact number for tables ('-' for None/NaN)."""
    if x is None:
        return '-'
    if isinstance(x, bool):
        return 'yes' if x else 'no'
    if isinstance(x, (int, np.integer)):
        return f'{int(x):,}'
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    if x != x:
        return '-'
    if x == 0:
        return '0'
    if abs(x) >= 1000:
        return f'{x:,.0f}'
    return f'{x:.{digits}g}'


# ---------------------------------------------------------------- machine facts

def _version(*dists):
    for d in dists:
        try:
            return importlib.metadata.version(d)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def cpu_model():
    """CPU model name from /proc/cpuinfo (platform.processor() as a fallback)."""
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.lower().startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown'


def git_revision():
    """``<short hash>[+dirty]`` of the checkout, or None."""
    try:
        rev = subprocess.run(['git', '-C', ROOT, 'rev-parse', '--short', 'HEAD'],
                             capture_output=True, text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(['git', '-C', ROOT, 'status', '--porcelain', '-uno'],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return rev + ('+dirty' if dirty else '') if rev else None
    except (OSError, subprocess.SubprocessError):
        return None


def machine_facts():
    """What the numbers depend on: CPU, cores, load, versions, date."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    return {
        'cpu_model': cpu_model(),
        'logical_cpus': os.cpu_count(),
        'usable_cpus': affinity,
        'load_average_start': [round(x, 2) for x in os.getloadavg()],
        'kernel': platform.release(),
        'python': platform.python_version(),
        'numpy': np.__version__,
        'pinocchio': _version('pin', 'pinocchio'),
        'mujoco': _version('mujoco'),
        'rclpy': _version('ros-jazzy-rclpy', 'rclpy'),
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
        'git': git_revision(),
    }


def cold_calls(gaps=(0.0, 1e-4, 1e-3), reps=300):
    """Cost of one Pinocchio call right after a pause, against the same call warm.

    ``computeGeneralizedGravity`` on the panda, timed as the first call after sleeping
    ``gap`` s and after busy-waiting ``gap`` s, and as the call right after that one (warm).
    A 1 kHz loop sleeps between its periods, so its code runs like the first call.

    Returns
    -------
    dict
        ``{'gaps_ms': [...], 'after_sleep_us': [...], 'after_spin_us': [...],
        'warm_us': float}``, medians of ``reps`` tries.
    """
    import pinocchio as pin
    from robot_control_py.model import load_robot
    robot = load_robot('panda')
    model, data, q = robot.model, robot.model.createData(), robot.home

    def call():
        pin.computeGeneralizedGravity(model, data, q)

    out = {'gaps_ms': [g * 1e3 for g in gaps], 'after_sleep_us': [], 'after_spin_us': []}
    warm = []
    for gap in gaps:
        for mode in ('sleep', 'spin'):
            first = []
            for _ in range(reps):
                if mode == 'sleep':
                    time.sleep(gap)
                else:
                    end = time.perf_counter() + gap
                    while time.perf_counter() < end:
                        pass
                a = time.perf_counter()
                call()
                b = time.perf_counter()
                call()
                warm.append(time.perf_counter() - b)
                first.append(b - a)
            out[f'after_{mode}_us'].append(float(np.median(first)) * 1e6)
    out['warm_us'] = float(np.median(warm)) * 1e6
    return out


def _cpu_times():
    with open('/proc/stat') as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)       # idle + iowait
    steal = fields[7] if len(fields) > 7 else 0
    return sum(fields[:8]), idle, steal


def machine_busy(interval=1.0):
    """How busy the whole machine is right now (before a section starts its work).

    Returns
    -------
    dict
        ``busy``: fraction of all CPUs not idle over ``interval`` s (every process, this
        one included, which is idle while it waits here); ``steal``: fraction stolen by the
        hypervisor; ``load_average``: the 1, 5 and 15 min load averages.
    """
    try:
        t0, i0, s0 = _cpu_times()
        time.sleep(interval)
        t1, i1, s1 = _cpu_times()
    except (OSError, ValueError, IndexError):
        return {'busy': None, 'steal': None,
                'load_average': [round(x, 2) for x in os.getloadavg()]}
    dt = max(t1 - t0, 1)
    return {'busy': round(1.0 - (i1 - i0) / dt, 3), 'steal': round((s1 - s0) / dt, 3),
            'load_average': [round(x, 2) for x in os.getloadavg()]}


class OtherWork:
    """Share of the machine used by other processes while a section runs.

    All CPUs' busy time from /proc/stat minus this process's own CPU time and that of its
    children (``os.times``: children count once they were waited for, which ``Children.stop``
    of the launcher's supervisor does), as a fraction of the CPUs x wall time.
    """

    def __init__(self):
        self.t0 = time.monotonic()
        self.own0 = sum(os.times()[:4])
        try:
            self.total0, self.idle0, _ = _cpu_times()
        except (OSError, ValueError, IndexError):
            self.total0 = None

    def fraction(self):
        if self.total0 is None:
            return None
        try:
            total, idle, _ = _cpu_times()
        except (OSError, ValueError, IndexError):
            return None
        tick = os.sysconf('SC_CLK_TCK')
        busy = ((total - self.total0) - (idle - self.idle0)) / tick
        own = sum(os.times()[:4]) - self.own0
        capacity = (time.monotonic() - self.t0) * (os.cpu_count() or 1)
        return round(max(0.0, busy - own) / capacity, 3) if capacity > 0 else None


def wait_until_quiet(limit, timeout, log=print):
    """Wait up to ``timeout`` s until the machine is less than ``limit`` busy."""
    deadline = time.monotonic() + timeout
    state = machine_busy()
    while state['busy'] is not None and state['busy'] > limit and \
            time.monotonic() < deadline:
        log(f'  machine {100 * state["busy"]:.0f} % busy (other work): waiting for it to '
            f'drop below {100 * limit:.0f} % ...')
        time.sleep(4.0)
        state = machine_busy()
    return state


# ---------------------------------------------------------------- ROS environment

def ros_environment(domain_id=None):
    """Environment for ROS processes: localhost-only discovery and the benchmark's domain.

    Parameters
    ----------
    domain_id : int, optional
        ROS_DOMAIN_ID; default: the environment's, else a random one in 101-200.

    Returns
    -------
    env : dict
    domain_id : int
    """
    from robot_control_py.launcher.commands import child_env
    if domain_id is None:
        domain_id = int(os.environ.get('ROS_DOMAIN_ID')
                        or random.SystemRandom().randint(101, 200))
    return child_env(domain_id), domain_id


def installed_executable(node):
    """The installed executable of ``node`` (``<venv>/lib/<package>/<executable>``, what
    ``ros2 run`` starts; see ``robot_control_py.registry``), or raise."""
    from robot_control_py import registry
    entry = registry.node(node)
    if not entry.is_installed():
        raise RuntimeError(f'{entry.installed_path()} is not installed: run scripts/setup.sh '
                           f'first')
    return entry.installed_path()


def stale_installs(modules):
    """Installed modules that differ from the source tree (scripts/setup.sh refreshes them).

    Parameters
    ----------
    modules : iterable of str
        Paths like 'robot_sim_py/sim_node.py'.
    """
    import sysconfig
    site = sysconfig.get_paths()['purelib']
    stale = []
    for rel in modules:
        pkg = rel.split('/')[0]
        src = os.path.join(ROOT, 'src', pkg, rel)
        dst = os.path.join(site, rel)
        try:
            with open(src, 'rb') as a, open(dst, 'rb') as b:
                if a.read() != b.read():
                    stale.append(rel)
        except OSError:
            stale.append(rel)
    return stale


# ---------------------------------------------------------------- CPU of processes

def cpu_seconds(pid):
    """User + system CPU time of process ``pid`` (all its threads), s; None if gone."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


class CpuMeter:
    """CPU share (fraction of one core) of some processes over a window."""

    def __init__(self, pids):
        self.pids = dict(pids)
        self.t0 = time.monotonic()
        self.c0 = {k: cpu_seconds(p) for k, p in self.pids.items()}

    def shares(self):
        dt = time.monotonic() - self.t0
        out = {}
        for k, p in self.pids.items():
            c1 = cpu_seconds(p)
            if c1 is None or self.c0[k] is None or dt <= 0:
                out[k] = None
            else:
                out[k] = round((c1 - self.c0[k]) / dt, 3)
        return out


# ---------------------------------------------------------------- profiles

def py_spy():
    """Path of py-spy (``.venv/bin/py-spy`` or on PATH), or None."""
    local = os.path.join(os.path.dirname(sys.executable), 'py-spy')
    return local if os.access(local, os.X_OK) else shutil.which('py-spy')


def start_py_spy(pid, duration, rate=250, subprocesses=False):
    """Start ``py-spy record`` on ``pid`` for ``duration`` s (raw collapsed stacks).

    Returns
    -------
    (Popen, path) or None
        None when py-spy is not installed.
    """
    exe = py_spy()
    if exe is None:
        return None
    fd, path = tempfile.mkstemp(prefix='pyspy_', suffix='.txt')
    os.close(fd)
    cmd = [exe, 'record', '--pid', str(pid), '--duration', str(int(max(1, duration))),
           '--rate', str(rate), '--format', 'raw', '--output', path, '--nonblocking']
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    return proc, path


def finish_py_spy(handle, timeout=30.0):
    """Wait for a ``start_py_spy`` recording and summarise it (``summarise_stacks``)."""
    if handle is None:
        return {'available': False,
                'note': 'py-spy not installed (.venv/bin/pip install py-spy to get profiles)'}
    proc, path = handle
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    try:
        with open(path) as f:
            text = f.read()
    finally:
        os.unlink(path)
    if not text.strip():
        return {'available': False,
                'note': f'py-spy recorded nothing: {err.decode(errors="replace")[-300:]}'}
    return summarise_stacks(text)


def _frame_name(frame):
    """'function (file:line)' -> 'function (module/file.py)'."""
    name, _, where = frame.partition(' (')
    where = where.rstrip(')')
    path = where.rsplit(':', 1)[0]
    parts = path.replace('\\', '/').split('/')
    short = '/'.join(parts[-2:]) if len(parts) > 1 else path
    return f'{name} ({short})'


#: Source-line fragments that mean the innermost frame is blocked in a C call (rcl_wait,
#: a lock, a sleep): py-spy attributes that time to the calling Python line.
WAITING_CALLS = ('.wait(', 'sleep(', '.acquire(', 'waiter.acquire', 'select(', '.join(')
_line_cache = {}


def _is_waiting(frame):
    """True when the Python line of ``frame`` ('func (path:line)') is a blocking call."""
    where = frame.rpartition(' (')[2].rstrip(')')
    path, _, line = where.rpartition(':')
    key = (path, line)
    if key not in _line_cache:
        text = ''
        try:
            import linecache
            text = linecache.getline(path, int(line))
        except (ValueError, OSError):
            pass
        _line_cache[key] = any(k in text for k in WAITING_CALLS)
    return _line_cache[key]


CATEGORIES = (
    ('rclpy executor', ('rclpy/executors.py', 'rclpy/waitable', 'rclpy/wait',
                        'rclpy/task.py', 'rclpy/guard', 'rclpy/timer.py')),
    ('rclpy publish / take / messages', ('rclpy/publisher.py', 'rclpy/subscription.py',
                                         '_joint_state.py', '_joint_command.py',
                                         '_controller_state.py', '_wrench_stamped.py',
                                         'msg/_', 'rclpy/')),
    ('SimCore / MuJoCo step', ('sim_core.py',)),
    ('sim node loop', ('sim_node.py',)),
    ('control law', ('/laws/',)),
    ('controller node', ('controller_base.py', '_controller.py', 'metrics.py')),
    ('numpy', ('numpy/',)),
    ('threading / locks', ('threading.py',)),
)


def _category(frame):
    if _is_waiting(frame):
        return 'waiting (blocked)'
    for label, keys in CATEGORIES:
        if any(k in frame for k in keys):
            return label
    return 'other'


def summarise_stacks(text, top=10):
    """Summarise py-spy raw (collapsed) stacks: self and inclusive shares.

    Parameters
    ----------
    text : str
        Lines ``frame;frame;...;frame count`` (outermost first).
    top : int
        Functions to list.

    Returns
    -------
    dict
        ``samples``; ``self`` and ``inclusive``: [(function, percent)]; ``categories``:
        {category: percent of samples, by the innermost frame; 'waiting (blocked)' for a
        thread blocked in a wait (rcl_wait, a condition, a sleep), which py-spy cannot always
        tell from running}. ``self`` lists busy frames only.
    """
    self_counts = collections.Counter()
    incl = collections.Counter()
    cats = collections.Counter()
    total = 0
    for line in text.splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        frames = [f for f in stack.split(';') if f and not f.startswith('process ')
                  and not f.startswith('thread ')]
        if not frames:
            continue
        total += n
        named = [_frame_name(f) for f in frames]
        cat = _category(frames[-1])
        if cat != 'waiting (blocked)':
            self_counts[named[-1]] += n
        for f in set(named):
            incl[f] += n
        cats[cat] += n
    if total == 0:
        return {'available': False, 'note': 'no samples'}

    def pct(counter):
        return [(k, round(100.0 * v / total, 1)) for k, v in counter.most_common(top)]

    return {'available': True, 'samples': total, 'self': pct(self_counts),
            'inclusive': pct(incl),
            'categories': {k: round(100.0 * v / total, 1) for k, v in cats.most_common()}}


def cprofile_top(fn, calls, top=8):
    """cProfile ``fn()`` called ``calls`` times; top functions by own time, us per call.

    Returns
    -------
    list of (function, us per outer call, percent of the total)
    """
    import cProfile
    import pstats
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(calls):
        fn()
    prof.disable()
    st = pstats.Stats(prof)
    total = st.total_tt
    rows = []
    for (file, line, func), (_, _, tt, _, _) in st.stats.items():
        short = '/'.join(file.replace('\\', '/').split('/')[-2:])
        rows.append((f'{func} ({short}:{line})', tt))
    rows.sort(key=lambda r: -r[1])
    return [(name, round(tt / calls * 1e6, 2), round(100.0 * tt / total, 1))
            for name, tt in rows[:top]]
