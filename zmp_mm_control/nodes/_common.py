"""Small pieces every node shares: QoS profiles, stamps, parameters, the main() runner."""
from __future__ import annotations

import math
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

# docs/conventions.md, "QoS"
STATE_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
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


def run_node(make_node: Callable[[], Node], executor_factory=None, args=None) -> int:
    """main() as ros2/demos: spin, stop on SIGINT/SIGTERM, destroy, shut down.

    Returns the exit code: 0 on a clean stop, 2 on a refused parameter (message on stderr).
    """
    rclpy.init(args=args if args is not None else sys.argv)
    # rclpy's own handlers (SignalHandlerOptions.ALL) turn SIGINT and SIGTERM into a context
    # shutdown: spin() then raises ExternalShutdownException and cleanup below runs.
    node = None
    code = 0
    try:
        node = make_node()
        if executor_factory is None:
            rclpy.spin(node)
        else:
            executor = executor_factory()
            executor.add_node(node)
            executor.spin()
    except ParameterError as exc:
        print(f'[ERROR] {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
