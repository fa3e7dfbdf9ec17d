"""Sections 2 and 3: closed loops through ROS (rclpy + Fast DDS), real time and lockstep.

Section 2 (real time, 1 kHz): the sim (``sim_node``, ``state_rate`` 1000, 1 ms step) and a
controller (``joint_pid_controller``, its default law ``pd_gravity``) run as separate
processes, the installed executables that ``ros2 run`` starts; a monitor node in this
process subscribes to /joint_states, /joint_commands and /sim/status and takes each
message's DDS timestamps (``source_timestamp``: when the writer published it,
``received_timestamp``: when the monitor got it; one system clock):

* achieved rate: states per second received in the window, the sim's own /sim/status
  ``achieved_rate``, and sim seconds per wall second times the state rate;
* periods on time: gaps between consecutive state publications (source timestamps, i.e.
  the sim side) within half a period of the 1 ms period;
* commands in time: the command answering state k reached the monitor before the sim
  published state k+1 (so the sim could apply it in the next period);
* state-to-command latency: command received (monitor) minus the state's publication
  (sim); the monitor is a third reader on the same DDS path as the sim, so this is the
  round trip sim -> controller -> sim up to the difference of the two readers.

Section 3 (lockstep): the sim steps only when the command for its last state arrives, so
control cycles per second are the whole round trip's throughput: in one process (sim and
controller nodes in one executor, like ``scripts/launch.py --one-process``) and across
processes (rate from the steps and wall stamps of /sim/status).
"""

import math
import os
import sys
import threading
import time

import numpy as np

from common import CpuMeter, finish_py_spy, installed_executable, start_py_spy, stats
from robot_control_py import names, registry
from robot_control_py.conversions import cdr_stamp_ns, set_stamp, stamp_nanoseconds
from robot_control_py.launcher.supervisor import Children
from robot_control_py.ros_env import apply_localhost_only

RATE = 1000.0
PERIOD_NS = 1_000_000
REALTIME_TARGET_HZ = 990.0
LATENCY_TARGET_MS = 2.0
LOCKSTEP_ONE_TARGET = 3000.0
LOCKSTEP_CROSS_TARGET = 1500.0


class Monitor:
    """The measuring node: records stamps and DDS timestamps of the loop's topics.

    The loop topics are taken raw (serialised) with their message info; only the stamp is
    decoded, so the monitor costs the machine as little as an rclpy reader can.
    """

    def __init__(self, context, loop_topics=True, controller=names.JOINT_PID):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import JointState
        from robot_interfaces_msgs.msg import JointCommand, SimStatus

        self.node = rclpy.create_node('benchmark_monitor', context=context)
        self.states, self.commands, self.status = [], [], []
        qos = QoSProfile(depth=1000)
        if loop_topics:
            self.node.create_subscription(JointState, names.JOINT_STATES, self._on_state, qos,
                                          raw=True)
            self.node.create_subscription(JointCommand, names.command_topic(controller),
                                          self._on_command, qos, raw=True)
        self.node.create_subscription(SimStatus, names.SIM_STATUS, self._on_status, qos)
        # (rclpy's EventsExecutor would cost less, but it fails on raw callbacks with
        # message info: 'SystemError: null argument to internal routine', rclpy 7.1.)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _on_state(self, data, info):
        self.states.append((cdr_stamp_ns(data), info['source_timestamp'],
                            info['received_timestamp']))

    def _on_command(self, data, info):
        self.commands.append((cdr_stamp_ns(data), info['source_timestamp'],
                              info['received_timestamp']))

    def _on_status(self, msg):
        self.status.append((time.time_ns(), msg))

    def spin_for(self, seconds, check=None):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
            if check is not None:
                check()

    def spin_until(self, predicate, timeout, check=None, what='condition'):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            self.executor.spin_once(timeout_sec=0.02)
            if check is not None:
                check()
        raise RuntimeError(f'timed out after {timeout:g} s waiting for {what}')

    def last_status(self):
        return self.status[-1][1] if self.status else None

    def destroy(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()


def _running(monitor, controller):
    def ok():
        s = monitor.last_status()
        return s is not None and s.active_controller == controller and not s.holding
    return ok


def _sim_cmd(lockstep):
    return [installed_executable(names.SIM_NODE), '--ros-args',
            '-p', 'robot:=panda', '-p', 'timestep:=0.001', '-p', f'state_rate:={RATE}',
            '-p', f'lockstep:={"true" if lockstep else "false"}']


def _controller_cmd(controller):
    return [installed_executable(controller), '--ros-args',
            '-p', 'active:=true', '-p', 'activation_timeout:=60.0']


def _profile_pids(monitor, pids, seconds, check):
    """py-spy both processes at once while the loop runs (after the measurement)."""
    handles = {name: start_py_spy(pid, seconds) for name, pid in pids.items()}
    if all(h is None for h in handles.values()):
        return {name: finish_py_spy(None) for name in pids}
    monitor.spin_for(seconds + 0.5, check)
    return {name: finish_py_spy(h, timeout=seconds + 20) for name, h in handles.items()}


def realtime(context, env, log_dir, controller='joint_pid_controller', duration=15.0,
             profile=True, log=print):
    """Section 2 for one controller; return its results (dict)."""
    children = Children(log_dir)
    monitor = Monitor(context, controller=controller)
    try:
        sim = children.start('sim_rt', _sim_cmd(False), env)
        ctl = children.start(f'{controller}_rt', _controller_cmd(controller), env)
        log(f'  started sim (pid {sim.pid}) and {controller} (pid {ctl.pid}); waiting for '
            f'the controller to take over')
        monitor.spin_until(_running(monitor, controller), 90.0, children.check_alive,
                           f'/sim/status to show {controller} commanding')
        monitor.spin_for(1.0, children.check_alive)              # warm-up
        s0, c0, st0 = len(monitor.states), len(monitor.commands), len(monitor.status)
        w0 = time.time_ns()
        cpu = CpuMeter({'sim': sim.pid, controller: ctl.pid, 'monitor': os.getpid()})
        log(f'  measuring {duration:g} s ...')
        monitor.spin_for(duration, children.check_alive)
        w1 = time.time_ns()
        shares = cpu.shares()
        s1, c1, st1 = len(monitor.states), len(monitor.commands), len(monitor.status)
        result = _analyse_realtime(monitor.states[s0:s1], monitor.commands[c0:c1],
                                   monitor.status[st0:st1], (w1 - w0) * 1e-9)
        result['controller'] = controller
        result['duration_s'] = (w1 - w0) * 1e-9
        result['cpu_share'] = shares
        last = monitor.last_status()
        result['sim_status_message'] = last.message if last is not None else ''
        missed = (result['achieved_rate_hz'] < REALTIME_TARGET_HZ
                  or result['latency_ms']['p99'] >= LATENCY_TARGET_MS)
        if profile and missed:
            log('  target missed: profiling the sim and the controller (py-spy, 5 s) ...')
            result['profiles'] = _profile_pids(monitor, {'sim': sim.pid, controller: ctl.pid},
                                               5.0, children.check_alive)
    finally:
        result_codes = children.stop()
        monitor.destroy()
    result['exit_codes'] = result_codes
    return result


def realtime_unmonitored(context, env, log_dir, controller='joint_pid_controller',
                         duration=10.0, log=print):
    """Section 2 without a reader on the loop topics: everything from /sim/status.

    The monitor costs the two-core machine about 0.3-0.4 core at 1 kHz; this run shows the
    loop without that load. The rate, the latency (the sim times each state's publication
    to the command echoing its stamp) and the in-time fraction come from the sim's status
    windows. ``controller=None`` runs the sim alone (safe hold): its own capacity at 1 kHz.
    """
    children = Children(log_dir)
    monitor = Monitor(context, loop_topics=False)
    result = {'controller': controller}
    try:
        sim = children.start('sim_rt_unmonitored', _sim_cmd(False), env)
        pids = {'sim': sim.pid, 'monitor': os.getpid()}
        if controller is not None:
            ctl = children.start(f'{controller}_rt_unmonitored', _controller_cmd(controller),
                                 env)
            pids[controller] = ctl.pid
            monitor.spin_until(_running(monitor, controller), 90.0, children.check_alive,
                               f'/sim/status to show {controller} commanding')
        else:
            monitor.spin_until(lambda: monitor.last_status() is not None, 60.0,
                               children.check_alive, '/sim/status')
        monitor.spin_for(1.0, children.check_alive)
        st0 = len(monitor.status)
        cpu = CpuMeter(pids)
        log(f'  measuring {duration:g} s without a reader on the loop topics'
            + (' (sim alone) ...' if controller is None else ' ...'))
        monitor.spin_for(duration, children.check_alive)
        result['cpu_share'] = cpu.shares()
        window = monitor.status[st0:]
        if len(window) >= 2:
            (t_a, a), (t_b, b) = window[0], window[-1]
            result['achieved_rate_hz'] = (b.steps - a.steps) / ((t_b - t_a) * 1e-9)
            result['sim_seconds_per_wall_second'] = (b.sim_time - a.sim_time) / (
                (t_b - t_a) * 1e-9)
        else:
            result['achieved_rate_hz'] = 0.0
        rates = [m.achieved_rate for _, m in window if m.achieved_rate > 0]
        result['sim_status_achieved_rate'] = stats(rates)
        result['sim_status_message'] = window[-1][1].message if window else ''
        # The sim's own latency windows (about 1 s each): state published -> its command.
        # Every status message repeats the last closed window: keep each window once.
        timed, seen = [], set()
        for _, m in window:
            key = (m.latency_p50, m.latency_p99, m.latency_max, m.commands_in_time)
            if math.isfinite(m.latency_p50) and key not in seen:
                seen.add(key)
                timed.append(m)
        if timed:
            result['sim_latency_ms'] = {
                'windows': len(timed),
                'p50': 1e3 * float(np.median([m.latency_p50 for m in timed])),
                'p99': 1e3 * float(np.median([m.latency_p99 for m in timed])),
                'p99_worst_window': 1e3 * max(m.latency_p99 for m in timed),
                'max': 1e3 * max(m.latency_max for m in timed)}
            result['commands_in_time'] = float(np.median([m.commands_in_time for m in timed]))
        if window:
            result['overruns'] = int(window[-1][1].overruns - window[0][1].overruns)
        result['duration_s'] = duration
    finally:
        result['exit_codes'] = children.stop()
        monitor.destroy()
    return result


def _analyse_realtime(states, commands, status, duration):
    S = np.array(states, dtype=np.int64).reshape(-1, 3)
    C = np.array(commands, dtype=np.int64).reshape(-1, 3)
    # Unique states in stamp order (a state is never published twice in real time).
    _, first = np.unique(S[:, 0], return_index=True)
    S = S[np.sort(first)]
    S = S[np.argsort(S[:, 0], kind='stable')]
    out = {'states': int(len(S)), 'commands': int(len(C))}
    out['achieved_rate_hz'] = len(S) / duration if duration > 0 else 0.0
    if len(S) > 1:
        sim_s = (S[-1, 0] - S[0, 0]) * 1e-9
        wall_s = (S[-1, 1] - S[0, 1]) * 1e-9
        out['sim_seconds_per_wall_second'] = sim_s / wall_s if wall_s > 0 else 0.0
        gaps = np.diff(S[:, 1]) * 1e-6                         # ms, sim side
        out['publish_gap_ms'] = stats(gaps)
        on_time = (gaps >= 0.5) & (gaps <= 1.5)
        out['periods_on_time'] = float(on_time.mean())
        out['stamp_gaps_over_one_period'] = int(np.count_nonzero(np.diff(S[:, 0]) > PERIOD_NS))
        rx = np.diff(S[:, 2]) * 1e-6
        out['receive_gap_ms'] = stats(rx)
    rates = [m.achieved_rate for _, m in status if m.achieved_rate > 0]
    out['sim_status_achieved_rate_hz'] = stats(rates)['median'] if rates else None
    # Latency: command received - state published, matched by stamp.
    src = {int(k): (int(a), int(b)) for k, a, b in S}
    lat, resp, deliver = [], [], []
    answered = {}
    for stamp, c_src, c_rx in C:
        s = src.get(int(stamp))
        if s is None:
            continue
        if int(stamp) in answered:
            continue                                           # zero-order-hold re-sends
        answered[int(stamp)] = c_rx
        lat.append(c_rx - s[0])
        resp.append(c_src - s[0])
        deliver.append(c_rx - c_src)
    out['latency_ms'] = stats(lat, 1e-6)
    out['controller_response_ms'] = stats(resp, 1e-6)
    out['command_delivery_ms'] = stats(deliver, 1e-6)
    out['states_without_command'] = int(len(S) - len(answered))
    if len(S) > 1:
        nxt = S[1:, 1]
        got = np.array([answered.get(int(k), np.iinfo(np.int64).max) for k in S[:-1, 0]])
        out['commands_in_time'] = float(np.mean(got < nxt))
    return out


def lockstep_cross(context, env, log_dir, controller='joint_pid_controller', duration=8.0,
                   profile=True, log=print):
    """Section 3 across processes; return the results (dict)."""
    children = Children(log_dir)
    monitor = Monitor(context, loop_topics=False)
    result = {'controller': controller}
    try:
        sim = children.start('sim_lockstep', _sim_cmd(True), env)
        ctl = children.start(f'{controller}_lockstep', _controller_cmd(controller), env)
        log(f'  started sim (pid {sim.pid}, lockstep) and {controller} (pid {ctl.pid})')
        monitor.spin_until(_running(monitor, controller), 90.0, children.check_alive,
                           f'/sim/status to show {controller} commanding')
        monitor.spin_for(1.5, children.check_alive)
        st0 = len(monitor.status)
        cpu = CpuMeter({'sim': sim.pid, controller: ctl.pid, 'monitor': os.getpid()})
        log(f'  measuring {duration:g} s ...')
        monitor.spin_for(duration, children.check_alive)
        result['cpu_share'] = cpu.shares()
        window = monitor.status[st0:]
        if len(window) >= 2:
            (t_a, a), (t_b, b) = window[0], window[-1]
            result['cycles_per_s'] = (b.steps - a.steps) / ((t_b - t_a) * 1e-9)
            result['sim_time_advanced_s'] = b.sim_time - a.sim_time
        else:
            result['cycles_per_s'] = 0.0
        rates = [m.achieved_rate for _, m in window if m.achieved_rate > 0]
        result['sim_status_achieved_rate'] = stats(rates)
        result['duration_s'] = duration
        if profile and result['cycles_per_s'] < LOCKSTEP_CROSS_TARGET:
            log('  target missed: profiling the sim and the controller (py-spy, 5 s) ...')
            result['profiles'] = _profile_pids(monitor, {'sim': sim.pid, controller: ctl.pid},
                                               5.0, children.check_alive)
    finally:
        result['exit_codes'] = children.stop()
        monitor.destroy()
    return result


def lockstep_one_process(duration=5.0, executor_kind='single', profile=False, log=print,
                         controller='joint_pid_controller'):
    """Section 3 in one process: SimNode and the controller node in one executor."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from robot_sim_py.sim_node import SimNode

    from rclpy.logging import LoggingSeverity, set_logger_level
    for name in ('sim', controller):
        set_logger_level(name, LoggingSeverity.WARN)          # keep the progress output
    ctx = Context()
    apply_localhost_only()
    rclpy.init(context=ctx)
    nodes = []
    result = {'executor': executor_kind, 'controller': controller}
    try:
        if executor_kind == 'events':
            from rclpy.experimental import EventsExecutor
            ex = EventsExecutor(context=ctx)
        else:
            from rclpy.executors import SingleThreadedExecutor
            ex = SingleThreadedExecutor(context=ctx)
        sim = SimNode(context=ctx, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('state_rate', value=RATE),
            Parameter('timestep', value=0.001)])
        cls = registry.node(controller).load()
        ctl = cls(context=ctx, parameter_overrides=[Parameter('active', value=True)])
        nodes = [sim, ctl]
        for n in nodes:
            ex.add_node(n)

        def spin_for(seconds):
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.02)

        deadline = time.monotonic() + 30.0
        while not ctl.commanding and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
        if not ctl.commanding:
            raise RuntimeError('the in-process controller did not take over within 30 s')
        spin_for(1.0)
        steps0, w0 = sim.core.steps, time.monotonic()
        cpu = CpuMeter({'process': os.getpid()})
        spin_for(duration)
        steps1, w1 = sim.core.steps, time.monotonic()
        result['cpu_share'] = cpu.shares()
        result['cycles_per_s'] = (steps1 - steps0) / (w1 - w0)
        result['duration_s'] = w1 - w0
        log(f'  one process, {executor_kind} executor: {result["cycles_per_s"]:,.0f} cycles/s')
        if profile:
            handle = start_py_spy(os.getpid(), 4.0)
            if handle is not None:
                spin_for(4.5)
            result['profiles'] = {'one process': finish_py_spy(handle, timeout=30.0)}
    finally:
        for n in nodes:
            try:
                ex.remove_node(n)
            except Exception:                                  # noqa: B902 - teardown
                pass
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return result


# ---------------------------------------------------------------- the bare rclpy floor

class Pinger:
    """Sends JointState pings and times the echoed JointCommand pongs (by stamp).

    ``lockstep``: the next ping goes out from the pong callback (a lockstep round trip).
    Otherwise ``run_realtime`` sends pings at ``RATE`` from a thread with absolute deadlines,
    as the sim's real-time loop does.
    """

    def __init__(self, context, lockstep):
        import rclpy
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import JointState

        from robot_interfaces_msgs.msg import JointCommand
        from echo_node import PING, PONG
        self.node = rclpy.create_node('bench_pinger', context=context)
        qos = QoSProfile(depth=10)
        self.pub = self.node.create_publisher(JointState, PING, qos)
        self.node.create_subscription(JointCommand, PONG, self._on_pong, qos)
        self.lockstep = lockstep
        self.msg = JointState()
        self.msg.name = [f'panda_joint{i}' for i in range(1, 8)]
        self.msg.position = self.msg.velocity = self.msg.effort = [0.0] * 7
        self.k = 0
        self.sent = {}
        self.rtt = []
        self.lock = threading.Lock()

    def ping(self):
        self.k += 1
        set_stamp(self.msg.header.stamp, self.k)
        with self.lock:
            self.sent[self.k] = time.monotonic()
        self.pub.publish(self.msg)

    def _on_pong(self, msg):
        now = time.monotonic()
        k = stamp_nanoseconds(msg.header.stamp)
        with self.lock:
            t0 = self.sent.pop(k, None)
        if t0 is not None:
            self.rtt.append(now - t0)
        if self.lockstep and k == self.k:
            self.ping()

    def run_realtime(self, stop):
        """Ping at RATE until ``stop`` (an Event) is set; return the pings sent."""
        period, start, k = 1.0 / RATE, time.monotonic(), 0
        while not stop.is_set():
            self.ping()
            k += 1
            delay = start + k * period - time.monotonic()
            if delay > 0.0:
                stop.wait(delay)
            elif delay < -5 * period:
                start, k = time.monotonic(), 0
        return self.k

    def destroy(self):
        self.node.destroy_node()


def _spin(ex, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)


def pingpong(context, env, log_dir, where='cross', mode='lockstep', duration=5.0,
             executor_kind='single', log=print):
    """The rclpy/DDS floor: a bare echo answering pings, no work per message.

    where : 'one' (pinger and echo in one executor) or 'cross' (echo in a child process)
    mode : 'lockstep' (cycles per second of serial round trips) or 'realtime' (pings at
        1 kHz; round-trip latency)
    """
    import rclpy
    from rclpy.context import Context
    from echo_node import Echo
    own = None
    if where == 'one':
        own = Context()
        apply_localhost_only()
        rclpy.init(context=own)
        context = own
    if executor_kind == 'events':
        from rclpy.experimental import EventsExecutor
        ex = EventsExecutor(context=context)
    else:
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=context)
    children = Children(log_dir)
    pinger = Pinger(context, mode == 'lockstep')
    echo = None
    result = {'where': where, 'mode': mode, 'executor': executor_kind}
    try:
        ex.add_node(pinger.node)
        if where == 'one':
            echo = Echo(context)
            ex.add_node(echo.node)
        else:
            script = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'echo_node.py')
            child = children.start('bench_echo', [sys.executable, script], env)
            result['pids'] = {'pinger': os.getpid(), 'echo': child.pid}
        deadline = time.monotonic() + 60.0
        while pinger.pub.get_subscription_count() == 0 or not pinger.rtt:
            if time.monotonic() > deadline:
                raise RuntimeError('the echo did not answer within 60 s')
            if where == 'cross':
                children.check_alive()
            if not pinger.rtt and (pinger.k == 0 or time.monotonic() - pinger.sent.get(
                    pinger.k, time.monotonic()) > 0.2):
                pinger.ping()
            ex.spin_once(timeout_sec=0.02)
        _spin(ex, 0.5)
        pinger.rtt.clear()
        cpu = CpuMeter(result.get('pids', {'process': os.getpid()}))
        t0, k0 = time.monotonic(), pinger.k
        if mode == 'lockstep':
            pinger.ping()
            _spin(ex, duration)
        else:
            stop = threading.Event()
            thread = threading.Thread(target=pinger.run_realtime, args=(stop,), daemon=True)
            thread.start()
            _spin(ex, duration)
            stop.set()
            thread.join(timeout=2.0)
        wall = time.monotonic() - t0
        result['cpu_share'] = cpu.shares()
        result['duration_s'] = wall
        result['pings_per_s'] = (pinger.k - k0) / wall
        result['answers_per_s'] = len(pinger.rtt) / wall
        result['round_trip_ms'] = stats(pinger.rtt, 1e3)
        log(f'  bare rclpy echo, {where} process(es), {mode}, {executor_kind}: '
            f'{result["answers_per_s"]:,.0f} answers/s, round trip p50 '
            f'{result["round_trip_ms"]["median"]:.3f} ms p99 '
            f'{result["round_trip_ms"]["p99"]:.3f} ms')
    finally:
        for n in (pinger.node, echo.node if echo else None):
            if n is not None:
                try:
                    ex.remove_node(n)
                except Exception:                              # noqa: B902 - teardown
                    pass
        pinger.destroy()
        if echo is not None:
            echo.node.destroy_node()
        result['exit_codes'] = children.stop()
        if own is not None:
            rclpy.try_shutdown(context=own)
    return result
