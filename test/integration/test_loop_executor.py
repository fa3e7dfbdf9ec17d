"""LoopExecutor (``robot_control_py.executor``) behaves as rclpy's SingleThreadedExecutor.

Every behaviour test runs on both executors: what it asserts is rclpy's semantics, and the
LoopExecutor must keep them (subscriptions with and without message info, raw ones, timers,
services and clients, guard conditions, coroutine callbacks, tasks, entities created and
destroyed in callbacks, an exception in a callback, shutdown). Then what it does
differently: one wait set for many messages. Last, the closed loop: a lockstep sim,
controller and generator (action goal included) give bit-identical states on both.
"""

import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import QoSProfile
from std_msgs.msg import Int32
from std_srvs.srv import SetBool

from robot_control_py import names
from robot_control_py.executor import LoopExecutor
from robot_control_py.testing import SimRig

EXECUTORS = {'single': SingleThreadedExecutor, 'loop': LoopExecutor}


@pytest.fixture(params=sorted(EXECUTORS))
def ex(request, ros_context):
    executor = EXECUTORS[request.param](context=ros_context)
    nodes = []

    def make_node(name):
        nodes.append(rclpy.create_node(name, context=ros_context))
        executor.add_node(nodes[-1])
        return nodes[-1]
    executor.make_node = make_node
    try:
        yield executor
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def spin_until(executor, predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def test_subscriptions_timers_services_clients_and_guards(ex):
    """Each kind of entity gets its callback: a plain subscription in publish order, one
    with message info, a raw one (serialised bytes), a timer, a service answered through a
    client's future, a guard condition."""
    pub_node, node = ex.make_node('lx_pub'), ex.make_node('lx_sub')
    got = {'plain': [], 'info': [], 'raw': [], 'timer': 0, 'guard': 0}
    qos = QoSProfile(depth=100)
    node.create_subscription(Int32, 'lx_topic', lambda m: got['plain'].append(m.data), qos)
    node.create_subscription(Int32, 'lx_topic', lambda m, info: got['info'].append(
        (m.data, info['source_timestamp'] > 0)), qos)
    node.create_subscription(Int32, 'lx_topic', lambda b: got['raw'].append(b), qos, raw=True)
    node.create_timer(0.01, lambda: got.__setitem__('timer', got['timer'] + 1))
    gc = node.create_guard_condition(lambda: got.__setitem__('guard', got['guard'] + 1))
    node.create_service(SetBool, 'lx_srv', lambda req, res: setattr(
        res, 'message', f'got {req.data}') or setattr(res, 'success', True) or res)
    client = pub_node.create_client(SetBool, 'lx_srv')
    pub = pub_node.create_publisher(Int32, 'lx_topic', qos)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 3 and
                      client.service_is_ready())
    for i in range(20):
        pub.publish(Int32(data=i))
    gc.trigger()
    future = client.call_async(SetBool.Request(data=True))
    assert spin_until(ex, lambda: len(got['raw']) == 20 and future.done() and
                      got['timer'] >= 3 and got['guard'] == 1)
    assert got['plain'] == list(range(20))
    assert got['info'] == [(i, True) for i in range(20)]
    assert all(isinstance(b, bytes) for b in got['raw'])
    assert future.result().success and future.result().message == 'got True'
    assert got['guard'] == 1


def test_entities_made_and_destroyed_in_callbacks(ex):
    """A subscription that destroys itself in its callback is not called again; one made in
    a callback gets the messages after it; a timer cancelled in its callback stops."""
    pub_node, node = ex.make_node('lx_pub2'), ex.make_node('lx_sub2')
    seen = {'first': [], 'second': [], 'ticks': 0}
    qos = QoSProfile(depth=100)

    def second(msg):
        seen['second'].append(msg.data)

    def first(msg):
        seen['first'].append(msg.data)
        node.destroy_subscription(sub)
        node.create_subscription(Int32, 'lx_topic2', second, qos)

    def tick():
        seen['ticks'] += 1
        timer.cancel()
    sub = node.create_subscription(Int32, 'lx_topic2', first, qos)
    timer = node.create_timer(0.005, tick)
    pub = pub_node.create_publisher(Int32, 'lx_topic2', qos)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 1)
    pub.publish(Int32(data=1))
    assert spin_until(ex, lambda: seen['first'] and pub.get_subscription_count() == 1)
    for i in range(2, 6):
        pub.publish(Int32(data=i))
    assert spin_until(ex, lambda: len(seen['second']) == 4)
    spin_until(ex, lambda: False, timeout=0.1)
    assert seen['first'] == [1] and seen['second'] == [2, 3, 4, 5]
    assert seen['ticks'] == 1


def test_coroutine_callbacks_and_tasks(ex):
    """An ``async def`` subscription callback that awaits a service call completes (rclpy's
    pattern for calls inside callbacks), and ``create_task`` runs a coroutine to its
    result."""
    server, node = ex.make_node('lx_server'), ex.make_node('lx_async')
    server.create_service(SetBool, 'lx_srv3', lambda req, res: setattr(
        res, 'success', req.data) or res)
    # (the client in a group of its own: in the node's default, mutually exclusive group its
    # response would wait for the callback that awaits it)
    client = node.create_client(SetBool, 'lx_srv3', callback_group=ReentrantCallbackGroup())
    answers = []

    async def on_msg(msg):
        response = await client.call_async(SetBool.Request(data=msg.data > 0))
        answers.append((msg.data, response.success))
    node.create_subscription(Int32, 'lx_topic3', on_msg, 10)
    pub = server.create_publisher(Int32, 'lx_topic3', 10)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 1 and
                      client.service_is_ready())
    pub.publish(Int32(data=5))
    assert spin_until(ex, lambda: answers)
    pub.publish(Int32(data=-1))
    assert spin_until(ex, lambda: len(answers) == 2)
    assert answers == [(5, True), (-1, False)]

    async def work(x):
        response = await client.call_async(SetBool.Request(data=True))
        return x * 2 if response.success else None
    task = ex.create_task(work, 21)
    ex.spin_until_future_complete(task, timeout_sec=10.0)
    assert task.result() == 42


def test_an_exception_in_a_callback_leaves_spin_once(ex):
    """The exception of a callback comes out of ``spin_once``, and the executor goes on."""
    node = ex.make_node('lx_raise')
    calls = []

    def boom():
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError('boom')
    node.create_timer(0.005, boom)
    with pytest.raises(RuntimeError, match='boom'):
        for _ in range(100):
            ex.spin_once(timeout_sec=0.05)
    assert spin_until(ex, lambda: len(calls) >= 3)


def test_shutdown_from_another_thread_ends_spin(ex):
    """``shutdown()`` from another thread ends a blocked ``spin()``."""
    ex.make_node('lx_idle')
    thread = threading.Thread(target=ex.spin)
    thread.start()
    time.sleep(0.2)
    ex.shutdown()
    thread.join(timeout=5.0)
    assert not thread.is_alive()


def test_a_context_shut_down_under_spin_raises_external_shutdown():
    """A context shut down under ``spin()`` ends it with ExternalShutdownException, on
    both executors."""
    from rclpy.context import Context
    for kind in EXECUTORS.values():
        ctx = Context()
        rclpy.init(context=ctx)
        executor = kind(context=ctx)
        node = rclpy.create_node('lx_ctx', context=ctx)
        executor.add_node(node)
        outcome = []

        def spin():
            try:
                executor.spin()
                outcome.append('returned')
            except ExternalShutdownException:
                outcome.append('external')
        thread = threading.Thread(target=spin)
        thread.start()
        time.sleep(0.2)
        rclpy.try_shutdown(context=ctx)
        thread.join(timeout=5.0)
        assert not thread.is_alive() and outcome == ['external'], (kind.__name__, outcome)


def test_one_wait_set_for_many_messages(ros_context):
    """What LoopExecutor does differently: 200 messages, one wait set (rclpy's builds one
    per wait); a new entity makes a new one."""
    executor = LoopExecutor(context=ros_context)
    node = rclpy.create_node('lx_cache', context=ros_context)
    executor.add_node(node)
    try:
        got = []
        node.create_subscription(Int32, 'lx_topic4', lambda m: got.append(m.data), 300)
        pub = node.create_publisher(Int32, 'lx_topic4', 300)
        assert spin_until(executor, lambda: pub.get_subscription_count() == 1)
        executor.spin_once(timeout_sec=0.01)
        cache = executor._cache
        for i in range(200):
            pub.publish(Int32(data=i))
            executor.spin_once(timeout_sec=1.0)
        assert spin_until(executor, lambda: len(got) == 200)
        assert got == list(range(200)) and executor._cache is cache
        node.create_subscription(Int32, 'lx_topic5', lambda m: None, 10)
        executor.spin_once(timeout_sec=0.05)
        assert executor._cache is not cache
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()


def _lockstep_run(executor):
    """Sim + computed torque + generator in lockstep: a FollowJointTrajectory goal (an
    action: waitables and tasks) and 0.3 s after it; the states as an array."""
    rig = SimRig(controllers=[names.COMPUTED_TORQUE], generator=True, executor=executor)
    try:
        rig.run_for(0.01)
        q0 = np.array(rig.states[0].position)
        # Paused, the goal is accepted before its start (0.1 s of sim time) in both runs.
        assert rig.call(SetBool, names.SRV_PAUSE, SetBool.Request(data=True)).success
        assert rig.sim_time() < 0.09
        goal = rig.send_trajectory_goal([(0.2, q0 + 0.1)], stamp=0.1)
        rig.spin_until(lambda: goal.accepted, what='the goal accepted')
        assert rig.call(SetBool, names.SRV_PAUSE, SetBool.Request(data=False)).success
        assert goal.wait().succeeded, goal.error_string
        rig.run_until_time(0.5)
        return {s.header.stamp.sec * 10 ** 9 + s.header.stamp.nanosec:
                (*s.position, *s.velocity, *s.effort) for s in rig.states}
    finally:
        rig.close()


def test_lockstep_runs_are_bit_identical_on_both_executors():
    """The same lockstep run (generator, action goal, controller, sim) on LoopExecutor and on
    SingleThreadedExecutor gives the same states, bit for bit, over the same stamps."""
    a, b = _lockstep_run('loop'), _lockstep_run('single')
    stamps = [k * 1_000_000 for k in range(501)]
    assert all(k in a and k in b for k in stamps)
    assert [a[k] for k in stamps] == [b[k] for k in stamps]
    moved = np.subtract(a[stamps[-1]][:7], a[0][:7])
    assert np.abs(moved - 0.1).max() < 0.01             # the goal was followed
