"""LoopExecutor: a SingleThreadedExecutor with a fraction of its cost per message.

rclpy 7.1's SingleThreadedExecutor, on every wait, filters every entity of every node,
builds a new wait set and makes a Task per ready callback, whose end triggers the
executor's guard condition: the next wait then returns at once with nothing to do and
builds everything again. On a node with 20 entities that is 0.3-0.8 ms of Python per
message here (docs/benchmarks.md), more than the node's own work.

``LoopExecutor`` keeps the wait set and the entity lists until an entity or a node is
added or removed (rclpy calls ``wake()`` then), and calls plain callbacks directly. It
falls back to the SingleThreadedExecutor's own spin (same results, its cost) while a task
is pending (``create_task``, a coroutine callback, an action goal) and for waitables'
handlers, so coroutines and futures keep rclpy's semantics.
"""

import collections
import inspect

from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor, \
    TimeoutObject
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities


def _is_coroutine(callback):
    return inspect.iscoroutinefunction(callback) or inspect.iscoroutinefunction(
        getattr(callback, '__call__', None))


class _WaitCache:
    """The entities of the executor's nodes, in rclpy's order, and one wait set for them.

    Attributes
    ----------
    key : tuple
        Identity of every entity (the executor builds a new cache when it changes).
    entities : dict
        Kind (``KINDS``) -> list of ``(entity, node)``, in node order.
    by_pointer : dict
        Kind -> ``{handle pointer: (entity, node)}``, to map what a wait found.
    waitables : list of (Waitable, Node)
    ids : set of int
        ``id`` of every entity and waitable.
    coroutine : set of int
        ``id`` of the entities whose callback is a coroutine function.
    """

    KINDS = ('timers', 'subscriptions', 'guards', 'clients', 'services')

    def __init__(self, executor, nodes, key):
        self.key = key
        self.executor = executor
        count = NumberOfEntities()
        self.entities = {kind: [] for kind in self.KINDS}
        self.waitables = []
        for node in nodes:
            for kind in self.KINDS:
                for entity in list(getattr(node, kind)):
                    try:
                        entity.handle.pointer
                    except InvalidHandle:
                        continue
                    self.entities[kind].append((entity, node))
            for waitable in list(node.waitables):
                self.waitables.append((waitable, node))
                count += waitable.get_num_entities()
        self.nodes = list(nodes)
        self.ids = {id(e) for kind in self.KINDS for e, _ in self.entities[kind]}
        self.ids.update(id(w) for w, _ in self.waitables)
        self.own_guards = [executor._guard, executor._sigint_gc]
        count.num_subscriptions += len(self.entities['subscriptions'])
        count.num_timers += len(self.entities['timers'])
        count.num_clients += len(self.entities['clients'])
        count.num_services += len(self.entities['services'])
        count.num_guard_conditions += len(self.entities['guards']) + len(self.own_guards)
        # entered for the duration of each wait (an entity destroyed meanwhile stays valid)
        self.handles = {kind: [e.handle for e, _ in self.entities[kind]] for kind in self.KINDS}
        self.handles['guards'] += [gc.handle for gc in self.own_guards]
        self.by_pointer = {kind: {e.handle.pointer: (e, n) for e, n in self.entities[kind]}
                           for kind in self.KINDS}
        self.coroutine = {id(e) for kind in self.KINDS for e, _ in self.entities[kind]
                          if _is_coroutine(getattr(e, 'callback', None))}
        self.wait_set = _rclpy.WaitSet(
            count.num_subscriptions, count.num_guard_conditions, count.num_timers,
            count.num_clients, count.num_services, count.num_events,
            executor._context.handle)
        self._plan()

    def _plan(self):
        """What each wait does, bound once: the handles to enter, the adds, the kinds."""
        ws = self.wait_set
        add = {'subscriptions': ws.add_subscription, 'clients': ws.add_client,
               'services': ws.add_service, 'timers': ws.add_timer,
               'guards': ws.add_guard_condition}
        handles = self.handles
        self._enter = [h for kind in self.KINDS for h in handles[kind]]
        self._adds = [(add[kind], h) for kind in ('subscriptions', 'clients', 'services',
                                                  'timers', 'guards') for h in handles[kind]]
        names = dict(zip(self.KINDS, ('timer', 'subscription', 'guard_condition', 'client',
                                      'service')))
        self._found = [(kind, names[kind], self.by_pointer[kind]) for kind in self.KINDS
                       if handles[kind]]
        self._one_node = len(self.nodes) <= 1

    def wait(self, timeout_nsec):
        """Wait; return the ready ``(kind, entity, node)`` in rclpy's order."""
        ws, entered = self.wait_set, []
        ready = []
        context = self.executor._context
        try:
            for handle in self._enter:
                handle.__enter__()
                entered.append(handle)
            waitables = []
            for waitable, node in self.waitables:
                try:
                    waitable.__enter__()
                except InvalidHandle:
                    continue
                entered.append(waitable)
                waitables.append((waitable, node))
            context.handle.__enter__()
            entered.append(context.handle)
            ws.clear_entities()
            for add, handle in self._adds:
                add(handle)
            for waitable, _ in waitables:
                waitable.add_to_wait_set(ws)
            ws.wait(timeout_nsec)
            ex = self.executor
            if ex._is_shutdown:
                return []
            if not context.ok():
                raise ExternalShutdownException()
            for waitable, node in waitables:
                if waitable.is_ready(ws) and waitable.callback_group.can_execute(waitable):
                    ready.append(('waitable', waitable, node))
            found = [(kind, table, ws.get_ready_entities(name))
                     for kind, name, table in self._found]
        finally:
            for handle in reversed(entered):
                handle.__exit__(None, None, None)
        # per node, like rclpy: timers, subscriptions, guards, clients, services
        if self._one_node:
            for kind, table, pointers in found:
                for pointer in pointers:
                    item = table.get(pointer)
                    if item is not None:
                        ready.append((kind, item[0], item[1]))
            return ready
        order = {}
        for kind, table, pointers in found:
            for pointer in pointers:
                item = table.get(pointer)
                if item is not None:
                    order.setdefault(id(item[1]), []).append((kind, item[0], item[1]))
        for node in self.nodes:
            ready.extend(order.pop(id(node), ()))
        return ready


class LoopExecutor(SingleThreadedExecutor):
    """A SingleThreadedExecutor that keeps its wait set (see the module docstring).

    Drop-in: ``spin``, ``spin_once``, ``spin_until_future_complete``, ``create_task`` and
    ``shutdown`` behave as the SingleThreadedExecutor's; an exception in a callback leaves
    ``spin_once`` as it does there.
    """

    def __init__(self, *, context=None):
        super().__init__(context=context)
        self._dirty = True
        self._cache = None
        self._ready = collections.deque()

    # rclpy calls wake() when a node's entities change, add/remove_node trigger the guard
    def wake(self):
        self._dirty = True
        super().wake()

    def add_node(self, node):
        self._dirty = True
        return super().add_node(node)

    def remove_node(self, node):
        self._dirty = True
        super().remove_node(node)

    def shutdown(self, timeout_sec=None):
        done = super().shutdown(timeout_sec)
        self._cache = None
        self._ready.clear()
        return done

    def _key(self, nodes):
        return tuple((id(n), tuple(map(id, n.subscriptions)), tuple(map(id, n.timers)),
                      tuple(map(id, n.clients)), tuple(map(id, n.services)),
                      tuple(map(id, n.guards)), tuple(map(id, n.waitables)))
                     for n in nodes)

    def _refresh(self):
        self._dirty = False
        nodes = self.get_nodes()
        key = self._key(nodes)
        if self._cache is None or self._cache.key != key:
            self._cache = _WaitCache(self, nodes, key)
            # ready entities that are gone are not run (a destroyed one raises InvalidHandle)
            ids = self._cache.ids
            self._ready = collections.deque(r for r in self._ready if id(r[1]) in ids)

    def _pending_tasks(self):
        if not self._tasks:
            return False
        with self._tasks_lock:
            self._tasks = [t for t in self._tasks if not t[0].done()]
            return bool(self._tasks)

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False):
        if self._is_shutdown:
            return
        if not self._ready and self._pending_tasks():
            # Tasks (coroutines, futures' callbacks, action goals): rclpy's own spin.
            return super()._spin_once_impl(timeout_sec, wait_condition)
        if not self._ready:
            if wait_condition():
                return
            if self._dirty or self._cache is None:
                self._refresh()
            timeout = timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) \
                else timeout_sec
            self._ready.extend(self._cache.wait(timeout_sec_to_nsec(timeout)))
            if self._dirty:
                self._refresh()         # an entity went while we waited: drop the stale
        while self._ready:
            kind, entity, node = self._ready.popleft()
            if self._execute(kind, entity, node):
                return

    def _execute(self, kind, entity, node):
        """Run one ready entity's callback; False if there was nothing to do."""
        if kind == 'waitable' or id(entity) in self._cache.coroutine:
            take = {'waitable': self._take_waitable, 'timers': self._take_timer,
                    'subscriptions': self._take_subscription, 'clients': self._take_client,
                    'services': self._take_service,
                    'guards': self._take_guard_condition}[kind]
            handler = self._make_handler(entity, node, take)
            handler()
            if handler.exception() is not None:
                raise handler.exception()
            handler.result()
            return True
        group = entity.callback_group
        if not group.beginning_execution(entity):
            return False                # (a busy group: it stays ready for the next wait)
        try:
            with self._work_tracker:
                return self._run(kind, entity)
        finally:
            group.ending_execution(entity)

    def _run(self, kind, entity):
        if kind == 'guards':
            entity._executor_triggered = False
            if entity.callback is not None:
                entity.callback()
            return True
        try:
            with entity.handle:
                if kind == 'subscriptions':
                    msg_info = entity.handle.take_message(entity.msg_type, entity.raw)
                    if msg_info is None:
                        return False
                    args = ((msg_info[0],) if entity._callback_type is
                            Subscription.CallbackType.MessageOnly else msg_info)
                elif kind == 'timers':
                    if not entity.handle.is_timer_ready():
                        return False
                    entity.handle.call_timer()
                    args = ()
                elif kind == 'services':
                    request, header = entity.handle.service_take_request(
                        entity.srv_type.Request)
                    if header is None:
                        return False
                    args = (request, entity.srv_type.Response())
                else:
                    header, response = entity.handle.take_response(entity.srv_type.Response)
                    if header is None:
                        return False
        except InvalidHandle:
            return False                # destroyed since the wait
        if kind == 'clients':
            try:
                future = entity.get_pending_request(header.request_id.sequence_number)
            except KeyError:
                return False            # the request was cancelled
            future._set_executor(self)
            future.set_result(response)
            return True
        result = entity.callback(*args)
        if kind == 'services':
            entity.send_response(result, header)
        return True
