#!/usr/bin/env python3
"""The Python of one lockstep period, without the messaging: a steady figure for code changes.

The sim node and a controller node are made in this process and brought to a lockstep
hand-over on rclpy's EventsExecutor; then nothing spins. The benchmark hands the sim's
/joint_states bytes to the controller's state callback and the controller's command bytes
to the sim's command callback, by hand, ``cycles`` times: each callback does all of its
work (the controller's law and checks, the sim's command checks, protective-stop
prediction, MuJoCo step and state and wrench bytes) and still publishes, but no wait, no
take and no delivery to another process is in the loop. So it times what the nodes' own
code costs per period, which the launcher's real-time factor (section 8) hides under
messaging and the host's speed of the hour. White-box: it calls the nodes' callbacks
(``SimNode._on_command``, ``LoopInputs._on_state``) and wraps their two publishers.

    .venv/bin/python benchmarks/period_cost.py [--cycles 3000] [--controller NAME]
"""

import argparse
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

#: Controllers that answer a lockstep state without a wrench (the force controllers also
#: wait for the wrench of the state's stamp).
CONTROLLERS = ('joint_pid_controller', 'computed_torque_controller', 'task_space_controller')
BLOCKS = 5


def measure(controller, cycles=3000, context=None):
    """``{'sim_us', 'controller_us', 'stepped'}``: medians over ``BLOCKS`` blocks of the
    per-period wall time of each callback (us) and the fraction of cycles the sim stepped
    (1.0: every command answered its state)."""
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from robot_control_py import registry
    from robot_sim_py.sim_node import SimNode
    ex = EventsExecutor(context=context)
    sim = SimNode(context=context, parameter_overrides=[
        Parameter('lockstep', value=True), Parameter('clock_divider', value=50)])
    ctl = registry.node(controller).load()(
        context=context, parameter_overrides=[Parameter('active', value=True)])
    try:
        for node in (sim, ctl):
            ex.add_node(node)
        deadline = time.monotonic() + 30.0
        while not ctl.commanding and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
        if not ctl.commanding:
            raise RuntimeError(f'{controller} did not take over within 30 s')
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        sim.stop()                      # its lockstep housekeeping thread
        last = {}
        for key, pub in (('state', sim._js_pub), ('command', ctl._cmd_pub)):
            def publish(data, key=key, send=pub.publish):
                last[key] = data
                send(data)
            pub.publish = publish
        with sim.lock:
            sim._publish_state()

        def block(n):
            t_sim = t_ctl = 0.0
            for _ in range(n):
                a = time.perf_counter()
                ctl.inputs._on_state(last['state'])
                b = time.perf_counter()
                sim._on_command(last['command'])
                t_ctl += b - a
                t_sim += time.perf_counter() - b
            return 1e6 * t_sim / n, 1e6 * t_ctl / n

        block(300)                      # warm
        steps0 = sim.core.steps
        n = max(cycles // BLOCKS, 1)
        runs = [block(n) for _ in range(BLOCKS)]
        return {'sim_us': statistics.median(r[0] for r in runs),
                'controller_us': statistics.median(r[1] for r in runs),
                'stepped': (sim.core.steps - steps0) / (n * BLOCKS)}
    finally:
        for node in (ctl, sim):
            try:
                ex.remove_node(node)
            except Exception:                              # noqa: B902 - teardown
                pass
            node.destroy_node()
        ex.shutdown()


def run(quick, log, domain_id=None):
    """Section 8's table: every controller of ``CONTROLLERS``; rclpy initialised here."""
    import rclpy
    from rclpy.context import Context
    from common import ros_environment
    from robot_control_py.ros_env import apply_localhost_only
    env, _ = ros_environment(domain_id)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    ctx = Context()
    apply_localhost_only()
    rclpy.init(context=ctx)
    out = {}
    try:
        for name in CONTROLLERS:
            out[name] = measure(name, 600 if quick else 3000, context=ctx)
            log(f'  [period cost] {name}: sim {out[name]["sim_us"]:.1f} us, controller '
                f'{out[name]["controller_us"]:.1f} us per period (stepped '
                f'{100 * out[name]["stepped"]:.0f} %)')
    finally:
        rclpy.try_shutdown(context=ctx)
    return out


def markdown(cost):
    """The report's lines for the period-cost table of section 8."""
    from common import fmt, markdown_table
    lines = ['', 'The Python of one lockstep period without the messaging '
             '(`benchmarks/period_cost.py`: the sim and the controller in one process, each '
             'callback handed the other\'s bytes by hand; no wait, take or delivery to '
             'another process; median of 5 blocks). It changes only with the nodes\' code '
             'and the host, so it is the figure to compare a change of the nodes by.', '']
    lines.append(markdown_table(
        ['controller', 'sim, us per period', 'controller, us per period', 'both',
         'cycles that stepped'],
        [[name, fmt(c['sim_us']), fmt(c['controller_us']),
          fmt(c['sim_us'] + c['controller_us']), f'{100 * c["stepped"]:.0f} %']
         for name, c in cost.items()]))
    return lines


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--cycles', type=int, default=3000)
    p.add_argument('--controller', action='append', choices=CONTROLLERS,
                   help='repeatable (default: all of them)')
    args = p.parse_args(argv)
    import rclpy
    from common import ros_environment
    from robot_control_py.ros_env import apply_localhost_only
    env, _ = ros_environment(None)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    apply_localhost_only()
    rclpy.init()
    try:
        for name in args.controller or CONTROLLERS:
            c = measure(name, args.cycles)
            print(f'{name}: sim {c["sim_us"]:.1f} us, controller {c["controller_us"]:.1f} us '
                  f'per period; {100 * c["stepped"]:.0f} % of the cycles stepped', flush=True)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
