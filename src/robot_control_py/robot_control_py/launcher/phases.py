"""The phases of a run once the nodes are started: wait for the graph, then the scenario.

Each phase gets the :class:`~robot_control_py.launcher.run.Run` (its ``check`` raises when
a child died or a callback raised; its ``progress`` shows the line) and the
:class:`~robot_control_py.launcher.conductor.Conductor` (service calls and live values).
"""

import time

from robot_control_py import names
from robot_control_py.launcher.conductor import wait_until
from robot_control_py.launcher.plan import LaunchError
from robot_control_py.launcher.progress import status_line

#: s (wall clock) for the sim to announce a newly activated controller.
SWITCH_TIMEOUT = 10.0
#: s (wall clock) the recorder may take, after the scenario, to hold its end.
RECORD_WAIT = 10.0


def _graph_missing(plan, conductor):
    """What is not up yet: nodes, controllers' parameter services, topics, the first state."""
    from rcl_interfaces.srv import SetParameters
    missing = sorted(set(plan.nodes) - conductor.node_names())
    if not missing:
        clients = [conductor.client(SetParameters, f'/{n}/set_parameters')
                   for n in plan.nodes if n in names.CONTROLLERS]
        missing = [c.srv_name for c in clients if not c.service_is_ready()]
    if not missing:
        topics = [names.JOINT_STATES] + [f'/{c}/controller_state' for c in plan.nodes
                                         if c in names.CONTROLLERS]
        graph = {t for t, _ in conductor.node.get_topic_names_and_types()}
        missing = [t for t in topics if t not in graph]
    # sim time comes from /clock (the states are in the sim's tap)
    if not missing and conductor.recorder.received.get(names.CLOCK, 0) == 0:
        missing = [f'first {names.CLOCK} message']
    return missing


def wait_for_graph(run, conductor):
    """Wait until every node is up, its parameter service answers and states flow."""
    deadline = time.monotonic() + run.args.startup_timeout
    while True:
        run.check()
        missing = _graph_missing(run.plan, conductor)
        if not missing:
            return
        if time.monotonic() > deadline:
            raise LaunchError(f'not up after {run.args.startup_timeout:.0f} s: '
                              f'{", ".join(missing)}')
        run.progress.show(f'waiting for {", ".join(missing)[:100]}')
        time.sleep(0.1)


def _not_active(run, log, controller, timeout):
    return (f'the sim did not make {controller} active within {timeout:.0f} s (active: '
            f"{log.latest['active'] or 'none'}); see the logs in {run.run_dir}/logs")


def wait_active(run, log, controller, timeout=SWITCH_TIMEOUT):
    """Wait until the sim announces ``controller`` as the active one."""
    wait_until(lambda: log.latest['active'] == controller, time.monotonic() + timeout,
               lambda: _not_active(run, log, controller, timeout), run.check)


def wait_for_clock(run, log, timeout=10.0):
    """Wait until sim time has advanced past its start value (the sim is stepping)."""
    t0 = log.sim_time
    wait_until(lambda: log.sim_time > t0 + 0.01, time.monotonic() + timeout,
               lambda: f'sim time does not advance (stays at {log.sim_time:.3f} s) after '
                       f'activating {run.plan.controllers[0]}', run.check)


def run_scenario(run, conductor):
    """Activate the first controller, start the scenario and follow its schedule to the end."""
    plan, log = run.plan, conductor.log
    if run.args.lockstep:
        # The scenario first: nothing steps before a controller answers, so the generator
        # (sync_to_states) plans it at the sim's first state (t = 0) and every lockstep run
        # of a scenario starts at the same step (reproducible); then the controller.
        conductor.load_scenario(plan.scenario.path, check=run.check)
        run.t_start = conductor.t_request
    conductor.activate(plan.controllers[0], check=run.check)
    wait_active(run, log, plan.controllers[0])
    wait_for_clock(run, log)
    if not run.args.lockstep:
        conductor.load_scenario(plan.scenario.path, check=run.check)
        run.t_start = conductor.t_request   # sim time when the accepted request left
    run.say(f'scenario {plan.scenario.name} ({plan.scenario.kind}): {plan.duration:.2f} s'
            f', {" -> ".join(plan.controllers)}'
            f'{", lockstep" if run.args.lockstep else ""}')
    active = follow_schedule(run, conductor)
    run.t_end = run.t_start + plan.duration
    run.progress.show(status_line(plan, plan.duration, active, log), force=True)
    run.progress.end()
    wait_recorded(run, conductor, active)


def wait_recorded(run, conductor, active):
    """Before the nodes stop: wait until the recorder holds the loop's streams up to the
    scenario's end (what a busy machine delivers late comes from the publishers' history,
    which goes when they exit). The sim's streams and the active controller's: up to
    ``RECORD_WAIT`` s; the references (the generator may stop streaming): 0.5 s more.
    Sets ``run.unrecorded`` to the streams still short of the end."""
    streams = [names.JOINT_STATES, names.WRENCH, names.CLOCK]
    if active:
        streams += [f'/{active}/commands', f'/{active}/controller_state']
    thread = conductor.recording_thread
    topics = [t for t in streams if t in conductor.recorder.topics]
    short = thread.wait_for_stamps(run.t_end, topics, timeout=RECORD_WAIT)
    refs = [t for t in (names.JOINT_REFERENCE, names.TASK_REFERENCE)
            if t in conductor.recorder.topics]
    # best effort: in a task scenario /joint_reference carries only the few postures
    thread.wait_for_stamps(run.t_end, refs, timeout=1.0, stuck=0.5)
    run.unrecorded = short


class Schedule:
    """The scenario's timed events (switches, the push) and the answers still owed.

    Parameters
    ----------
    plan : Plan
    """

    def __init__(self, plan):
        self.active = plan.controllers[0]
        self.pending = [(plan.switch_times[k], 'switch', c)
                        for k, c in enumerate(plan.controllers) if k > 0]
        if plan.push is not None:
            self.pending.append((plan.push['time'], 'push', plan.push))
        self.pending.sort(key=lambda e: e[0])
        self.pushes = []            # futures of the sim's answers to pushes
        self.expect = None          # (controller, wall-clock deadline) of the last switch

    def fire_due(self, t, run, conductor):
        """Switch and push for every event due at scenario time ``t`` (s)."""
        log = conductor.log
        while self.pending and t >= self.pending[0][0]:
            _, what, arg = self.pending.pop(0)
            if what == 'switch':
                conductor.activate(arg, check=run.check)
                self.active = arg
                self.expect = (arg, time.monotonic() + SWITCH_TIMEOUT)
            else:
                self.pushes.append(conductor.push_async(arg))
                run.pushes.append((log.sim_time, log.sim_time + arg['duration']))

    def check_answers(self, run, log):
        """Raise LaunchError for a refused push or a switch the sim did not announce."""
        for fut in [f for f in self.pushes if f.done()]:
            self.pushes.remove(fut)
            resp = fut.result()
            if resp is None or not resp.success:
                raise LaunchError(f'the sim refused the push: '
                                  f'{getattr(resp, "message", "no answer")}')
        if self.expect is not None:
            if log.latest['active'] == self.expect[0]:
                self.expect = None
            elif time.monotonic() > self.expect[1]:
                raise LaunchError(_not_active(run, log, self.expect[0], SWITCH_TIMEOUT))


class StallWatch:
    """Raises LaunchError when sim time has not advanced for ``limit`` s of wall clock."""

    def __init__(self, sim_time, limit):
        self.limit = limit
        self.last, self.since = sim_time, time.monotonic()

    def check(self, sim_time):
        if sim_time > self.last:
            self.last, self.since = sim_time, time.monotonic()
        elif time.monotonic() - self.since > self.limit:
            raise LaunchError(f'sim time stalled at {sim_time:.3f} s for {self.limit:.0f} s')


def follow_schedule(run, conductor):
    """Run the scenario's schedule until ``plan.duration``; return the active controller."""
    plan, log = run.plan, conductor.log
    schedule = Schedule(plan)
    stall = StallWatch(log.sim_time, run.args.stall_timeout)
    while True:
        run.check()
        t = log.sim_time - run.t_start
        schedule.fire_due(t, run, conductor)
        schedule.check_answers(run, log)
        run.progress.show(status_line(plan, t, schedule.active, log))
        if t >= plan.duration:
            return schedule.active
        stall.check(log.sim_time)
        time.sleep(0.02)
