"""How a node process runs: the executor it spins in and main().

Environment switches (read here and in ``profiling.py``, ``nodes/composed.py``):
``ZMP_EXECUTOR`` (lean | single | events, default lean), ``ZMP_QOS_EVENTS=1`` (keep rclpy's QoS
event handlers), ``ZMP_TIMING_DIR``, ``ZMP_PROFILE`` (profiling.py), ``ZMP_COMPOSED_EXECUTOR``
(the composed process's executor), ``ZMP_RT_PRIORITY`` (``scheduling.py``).
"""
from __future__ import annotations

import gc
import os
import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ..scheduling import apply_rt_priority
from .lean_executor import LeanExecutor
from .params import ParameterError
from .profiling import attach_timing, spin_profiled
from .qos_events import drop_qos_event_handlers, restore_qos_event_handlers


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
        return LeanExecutor(context=context)
    raise ValueError(f"executor {kind!r}: one of 'lean', 'single', 'events'")


def default_executor():
    """The executor a node process spins in: make_executor() (env ZMP_EXECUTOR)."""
    return make_executor()


def freeze_heap() -> None:
    """Before the loop: collect once, then move every object into the collector's permanent
    generation. A full (gen 2) collection of a node's ~43 000 objects took 16 ms, a stall that
    with the rest of a tick passed the realtime watchdog; after this one takes microseconds
    (only what the loop itself creates is ever scanned)."""
    gc.collect()
    gc.freeze()


def run_node(make_node: Callable[[], Node], executor_factory=None, args=None) -> int:
    """main() as ros2/demos: spin, stop on SIGINT/SIGTERM, destroy, shut down.

    Returns the exit code: 0 on a clean stop, 2 on a refused parameter (message on stderr).
    """
    apply_rt_priority()      # before the middleware's threads: they inherit it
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
        freeze_heap()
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
