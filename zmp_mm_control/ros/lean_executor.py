"""LeanExecutor: a single-threaded rclpy executor that waits on one prebuilt wait set.

rclpy's SingleThreadedExecutor (7.1.6) rebuilds its wait set from every entity of every node on
each wait (an ExitStack entry and a ``can_execute`` call per entity), wraps every callback in a
Task with two guard-condition triggers (each of which wakes the next wait at once) and yields
one callback per wait. In the lockstep loop that is the largest single cost of the node graph
(docs/speed.md). This executor keeps the entities' handles entered for as long as the set of
entities is unchanged, rebuilds only when a node is added or removed or an entity created or
destroyed (rclpy calls ``executor.wake()`` then), and after each wait runs every ready entity
directly: timers, then subscriptions (every message each holds), services, clients, waitables,
guard conditions.

Same semantics as the SingleThreadedExecutor for what the nodes of this package use: one
thread, callbacks run one at a time in the spinning thread, SIGINT / SIGTERM (rclpy's handlers)
end ``spin()`` with ExternalShutdownException, ``shutdown()`` ends it. Coroutine callbacks and
tasks (``create_task``) are run as rclpy Tasks. Callback groups are not consulted (with one
thread every group can always execute).
"""
from __future__ import annotations

import inspect
import time
from contextlib import ExitStack

from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.task import Task
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

MESSAGE_ONLY = Subscription.CallbackType.MessageOnly
# A signal that lands inside a pybind11 call's argument conversion comes out as a RuntimeError
# ("Unable to convert call argument"); rclpy's handler shuts the context down soon after
SHUTDOWN_GRACE = 0.5      # [s] wall time a RuntimeError waits for that shutdown


class LeanExecutor(Executor):
    def __init__(self, *, context=None) -> None:
        super().__init__(context=context)
        self._dirty = True
        self._stack: ExitStack | None = None
        self._wait_set = None

    # --- entity changes -> rebuild before the next wait ----------------------------------
    def add_node(self, node) -> bool:
        self._dirty = True
        return super().add_node(node)

    def remove_node(self, node) -> None:
        self._dirty = True
        super().remove_node(node)

    def wake(self) -> None:
        self._dirty = True
        super().wake()

    def _release(self) -> None:
        stack, self._stack, self._wait_set = self._stack, None, None
        self._dirty = True
        if stack is not None:
            stack.close()     # destructions deferred while we held the handles happen here

    def _rebuild(self) -> None:
        self._release()
        stack = ExitStack()
        subs, timers, services, clients, guards, waitables = [], [], [], [], [], []

        def enter(entity, handle, into):
            try:
                stack.enter_context(handle)
            except InvalidHandle:
                return
            into.append(entity)

        for node in self.get_nodes():
            for s in node.subscriptions:
                enter(s, s.handle, subs)
            for t in node.timers:
                enter(t, t.handle, timers)
            for s in node.services:
                enter(s, s.handle, services)
            for c in node.clients:
                enter(c, c.handle, clients)
            for g in node.guards:
                enter(g, g.handle, guards)
            for w in node.waitables:
                enter(w, w, waitables)
        own = [g for g in (self._guard, self._sigint_gc) if g is not None]
        for g in own:
            stack.enter_context(g.handle)
        stack.enter_context(self._context.handle)
        count = NumberOfEntities(len(subs), len(guards) + len(own), len(timers), len(clients),
                                 len(services))
        for w in waitables:
            count += w.get_num_entities()
        self._wait_set = _rclpy.WaitSet(
            count.num_subscriptions, count.num_guard_conditions, count.num_timers,
            count.num_clients, count.num_services, count.num_events, self._context.handle)
        self._subs = [(s.handle.pointer, s.handle, s) for s in subs]
        self._timers = [(t.handle.pointer, t.handle, t) for t in timers]
        self._services = [(s.handle.pointer, s.handle, s) for s in services]
        self._clients = [(c.handle.pointer, c.handle, c) for c in clients]
        self._guards = [(g.handle.pointer, g.handle, g) for g in guards]
        self._own_guards = [g.handle for g in own]
        self._waitables = waitables
        self._stack = stack
        self._dirty = False

    # --- spinning ------------------------------------------------------------------------
    def spin(self) -> None:
        try:
            while self._context.ok() and not self._is_shutdown:
                try:
                    self._run_once(-1)
                except RuntimeError as exc:
                    if self._shut_down_within(SHUTDOWN_GRACE):
                        raise ExternalShutdownException() from exc
                    raise
        finally:
            self._release()

    def _shut_down_within(self, seconds: float) -> bool:
        """Whether the context is (or within `seconds` becomes) shut down."""
        deadline = time.monotonic() + seconds
        while self._context.ok():
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
        return True

    def spin_once(self, timeout_sec: float | None = None) -> None:
        self._run_once(timeout_sec_to_nsec(timeout_sec))

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        done = super().shutdown(timeout_sec)
        self._release()
        return done

    def _run_once(self, timeout_ns: int) -> None:
        if self._dirty:
            if self._is_shutdown or self._guard is None:
                return
            self._rebuild()
        ws = self._wait_set
        ws.clear_entities()
        for _, handle, _ in self._subs:
            ws.add_subscription(handle)
        for _, handle, _ in self._timers:
            ws.add_timer(handle)
        for _, handle, _ in self._services:
            ws.add_service(handle)
        for _, handle, _ in self._clients:
            ws.add_client(handle)
        for _, handle, _ in self._guards:
            ws.add_guard_condition(handle)
        for handle in self._own_guards:
            ws.add_guard_condition(handle)
        for w in self._waitables:
            w.add_to_wait_set(ws)
        ws.wait(timeout_ns)
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()

        if self._timers:
            ready = ws.get_ready_entities('timer')
            if ready:
                for pointer, handle, timer in self._timers:
                    if pointer in ready:
                        try:
                            if not handle.is_timer_ready():
                                continue
                            handle.call_timer()
                        except InvalidHandle:
                            continue
                        self._call(timer.callback)
        ready = ws.get_ready_entities('subscription')
        if ready:
            for pointer, handle, sub in self._subs:
                if pointer not in ready:
                    continue
                msg_type, raw = sub.msg_type, sub.raw
                message_only = sub._callback_type is MESSAGE_ONLY
                while True:
                    try:
                        taken = handle.take_message(msg_type, raw)
                    except InvalidHandle:
                        break
                    if taken is None:
                        break
                    if message_only:
                        self._call(sub.callback, taken[0])
                    else:
                        self._call(sub.callback, *taken)
        if self._services:
            ready = ws.get_ready_entities('service')
            for pointer, handle, srv in self._services:
                if pointer in ready:
                    try:
                        request, header = handle.service_take_request(srv.srv_type.Request)
                    except InvalidHandle:
                        continue
                    if header is None:
                        continue
                    response = self._call(srv.callback, request, srv.srv_type.Response())
                    srv.send_response(response, header)
        if self._clients:
            ready = ws.get_ready_entities('client')
            for pointer, handle, client in self._clients:
                if pointer in ready:
                    try:
                        header, response = handle.take_response(client.srv_type.Response)
                    except InvalidHandle:
                        continue
                    if header is None:
                        continue
                    try:
                        future = client.get_pending_request(header.request_id.sequence_number)
                    except KeyError:
                        continue
                    future._set_executor(self)
                    future.set_result(response)
        for w in self._waitables:
            if w.is_ready(ws):
                data = w.take_data()
                for future in w._futures:
                    future._set_executor(self)
                self._run_task(Task(w.execute, (data,), executor=self))
        if self._guards:
            ready = ws.get_ready_entities('guard_condition')
            for pointer, _, gc in self._guards:
                if pointer in ready and gc.callback is not None:
                    self._call(gc.callback)
        if self._tasks:
            with self._tasks_lock:
                tasks, self._tasks = self._tasks, []
            for task, _, _ in tasks:
                self._run_task(task)

    def _call(self, callback, *args):
        result = callback(*args)
        if result is not None and inspect.isawaitable(result):    # an async def callback
            task = Task(_awaited, (result,), executor=self)
            self._run_task(task)
            return task.result() if task.done() else None
        return result

    def _run_task(self, task: Task) -> None:
        if not task.done():
            task()
        if not task.done():
            with self._tasks_lock:
                self._tasks.append((task, None, None))
        elif task.exception() is not None:
            raise task.exception()


async def _awaited(awaitable):
    return await awaitable
