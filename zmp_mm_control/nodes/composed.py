r"""composed: every node of a run in ONE process, spun by one executor (same topics, same results).

    python -m zmp_mm_control.nodes.composed [--executor lean|single|events] \\
        --node plant --ros-args --params-file config/plant.yaml -p scenario:=paper \\
        --node zmp_observer --ros-args --params-file config/zmp_observer.yaml \\
        --node trajectory_generator --ros-args --params-file config/trajectory_generator.yaml \\
        --node controller --ros-args --params-file config/controller.yaml -p use_zmp:=true

The argv protocol: ``--node NAME`` starts the arguments of one node (an executable name:
``plant``, ``zmp_observer``, ``trajectory_generator``, ``controller``, ``recorder``); what follows
up to the next ``--node`` is that node's own ``--ros-args`` block, exactly what its separate
process would get (``--params-file``, ``-p``, ``-r``). Arguments before the first ``--node``
are process-wide ``--ros-args`` (e.g. ``--log-level``) and apply to every node.
``zmp_mm_control.graph`` builds this command from the same ``node_specs`` as separate processes.

How per-node parameters work in one process (rclpy 7.1.6): each node is constructed with
``cli_args=<its segment>`` (rcl node-local arguments). rcl reads ``--params-file`` and ``-p``
from node-local arguments as it does from the process's own, and applies only the sections that
match the node's name (``plant:``, ``controller:``, ``/**:``), so two nodes can each get their
own file and ``-p`` values without seeing each other's; ``-r`` remaps are per node too. The
global arguments (``rclpy.init(args=...)``) still apply to every node, so a ``-p`` or
``-r __node:=`` there would hit them all: give those per node.

Lockstep works unchanged in one executor: the plant steps inside its command callback and
publishes t_{k+1}; the executor then runs the other nodes' callbacks for it. The plant is
constructed last so that every subscriber exists when it publishes its first state.

SIGINT / SIGTERM (rclpy's handlers) end the spin; then every node is closed (the recorder closes
its bag, the plant its world) in reverse construction order and the process exits 0. A refused
parameter exits 2 naming it; unknown node names or a bad protocol exit 2 as well.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys

NODE_CLASSES = {
    'plant': ('zmp_mm_control.nodes.plant', 'PlantNode'),
    'zmp_observer': ('zmp_mm_control.nodes.zmp_observer', 'ZmpObserverNode'),
    'trajectory_generator': ('zmp_mm_control.nodes.trajectory_generator',
                             'TrajectoryGenerator'),
    'controller': ('zmp_mm_control.nodes.controller', 'ControllerNode'),
    'recorder': ('zmp_mm_control.nodes.recorder', 'Recorder'),
}
# Construction order: subscribers before the plant publishes its first state.
BUILD_ORDER = ('recorder', 'zmp_observer', 'trajectory_generator', 'controller', 'plant')


class ProtocolError(ValueError):
    """The command line is not ``[global args] (--node NAME [--ros-args ...])+``."""


def split_argv(argv: list[str]) -> tuple[list[str], list[str], list[tuple[str, list[str]]]]:
    """(options, global ros args, [(node, its args)]) of the argv protocol above."""
    options, global_args, nodes = [], [], []
    current = None
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == '--node':
            if i + 1 >= len(argv):
                raise ProtocolError('--node needs a node name')
            name = argv[i + 1]
            if name not in NODE_CLASSES:
                raise ProtocolError(f'unknown node {name!r}; known: {list(NODE_CLASSES)}')
            if any(n == name for n, _ in nodes):
                raise ProtocolError(f'node {name!r} given twice')
            current = (name, [])
            nodes.append(current)
            i += 2
            continue
        if current is not None:
            current[1].append(a)
        elif a.startswith('--executor') or (options and options[-1] == '--executor'
                                            and not a.startswith('-')):
            options.append(a)
        else:
            global_args.append(a)
        i += 1
    if not nodes:
        raise ProtocolError('no --node given')
    for _name, args in nodes:   # a bare trailing --ros-args (ProcessGraph adds one): drop it
        if args and args[-1] == '--ros-args':
            args.pop()
    return options, global_args, nodes


def make_executor(kind: str, context=None):
    """'lean' (``lean_executor.LeanExecutor``, the default), 'single' (rclpy's
    SingleThreadedExecutor) or 'events' (the experimental EventsExecutor); docs/speed.md."""
    from ..ros.common import make_executor as make
    return make(kind, context)


def build_nodes(nodes: list[tuple[str, list[str]]], context=None) -> list:
    """Construct the nodes (BUILD_ORDER) with their own cli_args; on a failure the nodes built
    so far are closed and destroyed and the exception propagates."""
    import importlib
    built = []
    order = sorted(nodes, key=lambda nv: BUILD_ORDER.index(nv[0]))
    try:
        for name, args in order:
            module, cls = NODE_CLASSES[name]
            node_cls = getattr(importlib.import_module(module), cls)
            built.append(node_cls(cli_args=args or None, context=context))
    except BaseException:
        destroy_nodes(built)
        raise
    return built


def destroy_nodes(built: list) -> None:
    from ..ros.common import restore_qos_event_handlers
    for node in reversed(built):
        close = getattr(node, 'close', None)
        try:
            if callable(close):
                close()
        finally:
            restore_qos_event_handlers(node)
            node.destroy_node()


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='python -m zmp_mm_control.nodes.composed',
                                 description=__doc__.split('\n\n')[0],
                                 epilog=__doc__.split('\n\n', 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--executor', choices=('lean', 'single', 'events'),
                    default=os.environ.get('ZMP_COMPOSED_EXECUTOR', 'lean'),
                    help='the one executor: lean (one prebuilt wait set, default), single '
                         '(SingleThreadedExecutor) or events (rclpy.experimental.'
                         'EventsExecutor); env ZMP_COMPOSED_EXECUTOR')
    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ('-h', '--help'):
        parser().print_help()
        return 0
    try:
        options, global_args, nodes = split_argv(argv)
    except ProtocolError as exc:
        print(f'[composed] error: {exc}', file=sys.stderr, flush=True)
        return 2
    opts = parser().parse_args(options)

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    from ..ros.common import ParameterError, attach_timing, drop_qos_event_handlers, spin_profiled
    from ..ros.runtime import freeze_heap
    from ..ros.time_source import share_time_source
    from ..scheduling import apply_rt_priority

    apply_rt_priority()      # before the middleware's threads: they inherit it
    rclpy.init(args=['composed', *global_args])
    built, timings = [], []
    code = 0
    executor = None
    try:
        built = build_nodes(nodes)
        share_time_source(built)        # before the handlers go: it destroys subscriptions
        if os.environ.get('ZMP_QOS_EVENTS', '0') != '1':
            for node in built:
                drop_qos_event_handlers(node)
        timings = [t for t in (attach_timing(n) for n in built) if t is not None]
        executor = make_executor(opts.executor)
        for node in built:
            executor.add_node(node)
        names = ', '.join(n.get_name() for n in built)
        built[0].get_logger().info(f'composed: {names} in one process, {opts.executor} '
                                   'executor')
        freeze_heap()
        spin_profiled(executor)
    except (ParameterError, ParameterException, TypeError) as exc:
        print(f'[ERROR] {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # A second signal must not cut the closing (of a bag) short.
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if executor is not None:
            try:
                executor.shutdown(timeout_sec=0.5)
            except Exception:   # noqa: BLE001 -- closing goes on
                pass
        for timing in timings:
            timing.dump()
        destroy_nodes(built)
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:    # SIGINT before rclpy's handlers are in place: nothing to close
        sys.exit(0)
