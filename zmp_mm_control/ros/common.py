"""Small pieces every node shares: QoS profiles, stamps, parameters, the main() runner."""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from typing import Callable

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile,
                       QoSReliabilityPolicy)

# docs/conventions.md, "QoS". Depth 1000 = 1 s at 1 kHz: a reliable reader that misses samples
# (a recorder starved of CPU for a while) gets them re-sent from the writer's history; with 100
# (0.1 s) a loaded machine lost a few to a few hundred of 1500 in test_recorder.py
STATE_QOS = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE,
                       durability=QoSDurabilityPolicy.VOLATILE,
                       history=QoSHistoryPolicy.KEEP_LAST)
LATCHED_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
                         history=QoSHistoryPolicy.KEEP_LAST)
CLOCK_QOS = STATE_QOS


def stamp_to_ns(stamp: TimeMsg) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int) -> TimeMsg:
    return TimeMsg(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def seconds_to_ns(t: float) -> int:
    return int(round(t * 1e9))


class ParameterError(ValueError):
    """A parameter value that is refused; the message names the parameter."""


@dataclass(frozen=True)
class ParameterSpec:
    """A declared parameter: default, description with its unit, and a check.

    `check(value)` returns None when the value is acceptable, else the reason it is not.
    """
    name: str
    default: object
    description: str
    check: Callable[[object], str | None] | None = None
    read_only: bool = False


def positive(v) -> str | None:
    return None if _finite(v) and v > 0 else 'must be a finite number > 0'


def non_negative(v) -> str | None:
    return None if _finite(v) and v >= 0 else 'must be a finite number >= 0'


def finite(v) -> str | None:
    return None if _finite(v) else 'must be a finite number'


def one_of(*options) -> Callable[[object], str | None]:
    def check(v):
        return None if v in options else f'must be one of {list(options)}'
    return check


def in_range(lo: float, hi: float) -> Callable[[object], str | None]:
    def check(v):
        return None if _finite(v) and lo <= v <= hi else f'must be within [{lo}, {hi}]'
    return check


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def declare_parameters(node: Node, specs: list[ParameterSpec],
                       on_change: Callable[[dict], None] | None = None) -> dict:
    """Declare `specs` on `node`, validate the start values, and validate every later change.

    Returns the validated values by name. A bad start value raises ParameterError (the node's
    main() turns it into a clear message and a non-zero exit). A bad change is refused with a
    reason naming the parameter; accepted changes are passed to `on_change` as {name: value}.
    """
    by_name = {s.name: s for s in specs}
    values = {}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        value = node.declare_parameter(spec.name, spec.default, descriptor).value
        reason = spec.check(value) if spec.check else None
        if reason:
            raise ParameterError(f"parameter '{spec.name}' = {value!r} refused: {reason}")
        values[spec.name] = value

    def validate(params) -> SetParametersResult:
        changed = {}
        for param in params:
            spec = by_name.get(param.name)
            if spec is None:
                continue
            reason = spec.check(param.value) if spec.check else None
            if reason:
                msg = f"parameter '{param.name}' = {param.value!r} refused: {reason}"
                node.get_logger().error(msg)
                return SetParametersResult(successful=False, reason=msg)
            changed[param.name] = param.value
        if changed and on_change is not None:
            try:
                on_change(changed)
            except ParameterError as exc:
                node.get_logger().error(str(exc))
                return SetParametersResult(successful=False, reason=str(exc))
        values.update(changed)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(validate)
    return values


class CallbackTiming:
    """Per-tick callback time of one node, for bench/bench_loop.py (off unless asked for).

    Wraps every subscription callback of `node` with perf_counter and adds its duration to the
    tick of the message's stamp (``header.stamp``, or ``clock`` for /clock): in lockstep every
    callback a node runs for tick t_k carries stamp t_k, so a bucket is that node's whole work
    for the tick, in this process or in a composed one. ``dump()`` writes
    ``<dir>/<node>.npz`` (stamps [ns], per-tick callback time [us], per-callback counts, and
    per published topic the count and median / mean wall time of ``publish`` [us]).
    """

    def __init__(self, node: Node, directory: str):
        import time as _time
        self._perf = _time.perf_counter
        self.node = node
        self.directory = directory
        self.ticks: dict[int, float] = {}
        self.calls = 0
        self.publish_us: dict[str, list] = {}
        for sub in list(node.subscriptions):
            sub.callback = self._wrap(sub.callback)
        for pub in list(node.publishers):
            pub.publish = self._wrap_publish(pub.topic_name, pub.publish)

    def _wrap_publish(self, topic: str, publish):
        """publish() with its wall time kept per topic: across processes Fast DDS delivers
        inside the call, and on two cores the woken reader preempts the publisher there."""
        perf, times = self._perf, self.publish_us.setdefault(topic, [])

        def timed_publish(msg):
            t0 = perf()
            try:
                return publish(msg)
            finally:
                times.append((perf() - t0) * 1e6)
        return timed_publish

    def _wrap(self, callback):
        from .cdr import stamp_ns
        perf, ticks = self._perf, self.ticks

        def timed(msg):
            t0 = perf()
            try:
                return callback(msg)
            finally:
                dt = (perf() - t0) * 1e6
                if isinstance(msg, bytes):      # a raw subscription: the header's stamp
                    try:
                        key = stamp_ns(msg)
                    except Exception:  # noqa: BLE001 -- not a stamped message
                        key = -1
                else:
                    header = getattr(msg, 'header', None)
                    stamp = header.stamp if header is not None else getattr(msg, 'clock', None)
                    key = stamp.sec * 1_000_000_000 + stamp.nanosec if stamp is not None \
                        else -1
                ticks[key] = ticks.get(key, 0.0) + dt
                self.calls += 1
        return timed

    def dump(self) -> None:
        import os
        import numpy as np
        os.makedirs(self.directory, exist_ok=True)
        keys = sorted(k for k in self.ticks if k >= 0)
        topics = sorted(t for t, v in self.publish_us.items() if v)
        np.savez(os.path.join(self.directory, f'{self.node.get_name()}.npz'),
                 stamps=np.array(keys, dtype=np.int64),
                 us=np.array([self.ticks[k] for k in keys]), calls=np.array(self.calls),
                 publish_topics=np.array(topics, dtype=str),
                 publish_count=np.array([len(self.publish_us[t]) for t in topics]),
                 publish_median_us=np.array([np.median(self.publish_us[t]) for t in topics]),
                 publish_mean_us=np.array([np.mean(self.publish_us[t]) for t in topics]))


def attach_timing(node: Node) -> CallbackTiming | None:
    """A CallbackTiming on `node` when the environment names ZMP_TIMING_DIR, else None."""
    import os
    directory = os.environ.get('ZMP_TIMING_DIR')
    return CallbackTiming(node, directory) if directory else None


def spin_profiled(executor) -> None:
    """executor.spin(), under cProfile when ZMP_PROFILE names a file (written at the end;
    ``{pid}`` in the name is replaced by the process id)."""
    import os
    path = os.environ.get('ZMP_PROFILE')
    if not path:
        executor.spin()
        return
    import cProfile
    profile = cProfile.Profile()
    try:
        profile.runcall(executor.spin)
    finally:
        profile.dump_stats(path.replace('{pid}', str(os.getpid())))


def drop_qos_event_handlers(node: Node) -> int:
    """Remove the default QoS event handlers rclpy gives every publisher and subscription
    (incompatible QoS / type warnings): the SingleThreadedExecutor rebuilds its wait set from
    every waitable on every wait, two per endpoint, which was the largest single cost of the
    lockstep loop (docs/speed.md). Returns how many were removed. Only EventHandlers are
    touched; other waitables stay. The composed process and ``run_node`` (one node a process)
    call it unless ZMP_QOS_EVENTS=1 (keep rclpy's incompatible-QoS warnings, e.g. to debug a
    QoS mismatch). (It once exposed an arrival-order race in test_plant_node, fixed since:
    the test waits for /odom as well as /joint_states.)"""
    from rclpy.event_handler import EventHandler
    removed = [w for w in node.waitables if isinstance(w, EventHandler)]
    for waitable in removed:
        node.remove_waitable(waitable)    # its endpoint still owns and destroys it
    node._zmp_dropped_event_handlers = removed
    return len(removed)


def restore_qos_event_handlers(node: Node) -> None:
    """Put back what drop_qos_event_handlers took (before ``destroy_node()``, which removes
    every endpoint's handlers from the node's waitables and fails on a missing one)."""
    for waitable in getattr(node, '_zmp_dropped_event_handlers', ()):
        node.add_waitable(waitable)
    node._zmp_dropped_event_handlers = []


def make_executor(kind: str | None = None, context=None):
    """The executor nodes spin in (docs/speed.md): 'lean' (``lean_executor.LeanExecutor``, one
    prebuilt wait set; the default), 'single' (rclpy's SingleThreadedExecutor) or 'events'
    (rclpy.experimental.EventsExecutor). `kind` None: env ZMP_EXECUTOR, else 'lean'."""
    kind = kind or os.environ.get('ZMP_EXECUTOR') or 'lean'
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    if kind == 'lean':
        from .lean_executor import LeanExecutor
        return LeanExecutor(context=context)
    raise ValueError(f"executor {kind!r}: one of 'lean', 'single', 'events'")


def default_executor():
    """The executor a node process spins in: make_executor() (env ZMP_EXECUTOR)."""
    return make_executor()


def run_node(make_node: Callable[[], Node], executor_factory=None, args=None) -> int:
    """main() as ros2/demos: spin, stop on SIGINT/SIGTERM, destroy, shut down.

    Returns the exit code: 0 on a clean stop, 2 on a refused parameter (message on stderr).
    """
    rclpy.init(args=args if args is not None else sys.argv)
    # rclpy's own handlers (SignalHandlerOptions.ALL) turn SIGINT and SIGTERM into a context
    # shutdown: spin() then raises ExternalShutdownException and cleanup below runs.
    node = None
    timing = None
    code = 0
    try:
        node = make_node()
        if os.environ.get('ZMP_QOS_EVENTS', '0') != '1':     # ZMP_QOS_EVENTS=1 keeps them
            drop_qos_event_handlers(node)
        timing = attach_timing(node)
        executor = (executor_factory or default_executor)()
        executor.add_node(node)
        spin_profiled(executor)
    except ParameterError as exc:
        print(f'[ERROR] {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if timing is not None:
            timing.dump()
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            restore_qos_event_handlers(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
