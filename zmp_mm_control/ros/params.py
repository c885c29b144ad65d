"""Declared ROS parameters: a spec per parameter, validated at start and on every change.

``dataclass_specs`` turns a core config dataclass (``core/parameters.py``: unit, description and
bounds beside each default) into specs, so that a default is written once.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node

from ..core.parameters import Param, field_params, is_number

Check = Callable[[object], 'str | None']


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
    check: Check | None = None
    read_only: bool = False


MODES = ('lockstep', 'realtime')


def mode_spec(description: str) -> ParameterSpec:
    """The ``mode`` parameter every node of the graph declares (one default: lockstep)."""
    return ParameterSpec('mode', MODES[0], description, one_of(*MODES), read_only=True)


REALTIME_PERIOD = 0.004   # [s sim time] the realtime controller's and observer's period


def realtime_period_spec() -> ParameterSpec:
    """``realtime_period``: in realtime a node answers a state at most this often (the plant
    steps at dt on the newest command). 250 Hz keeps the controller, the observer and the plant
    inside two cores; in-process the paper run at 4 ms + 2 ms latency tracks within 0.31 mm."""
    return ParameterSpec('realtime_period', REALTIME_PERIOD,
                         '[s sim time] realtime: answer a state at most this often',
                         in_range(0.0, 0.02), read_only=True)


def positive(v) -> str | None:
    """A check: a finite number > 0."""
    return None if is_number(v) and v > 0 else 'must be a finite number > 0'


def non_negative(v) -> str | None:
    """A check: a finite number >= 0."""
    return None if is_number(v) and v >= 0 else 'must be a finite number >= 0'


def finite(v) -> str | None:
    """A check: a finite number."""
    return None if is_number(v) else 'must be a finite number'


def is_bool(v) -> str | None:
    """A check: a boolean."""
    return None if isinstance(v, bool) else 'must be a boolean'


def one_of(*options) -> Check:
    """A check: one of `options`."""
    def check(v):
        return None if v in options else f'must be one of {list(options)}'
    return check


def in_range(lo: float, hi: float) -> Check:
    """A check: a finite number within [lo, hi]."""
    def check(v):
        return None if is_number(v) and lo <= v <= hi else f'must be within [{lo}, {hi}]'
    return check


def _ros_default(f, value: Any) -> Any:
    """The default as a ROS parameter value: tuples as float lists, a float field's int as a
    float (else rclpy declares an INTEGER and refuses 0.5 later)."""
    if isinstance(value, tuple):
        return [float(v) for v in value]
    if f.type in ('float', float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def dataclass_specs(cls: type, table: Mapping[str, Param | None] | None = None, *,
                    check: Callable[[str], Check] | None = None) -> list[ParameterSpec]:
    """One spec per field of config dataclass `cls` (metadata from the field or `table`).

    The default is the dataclass's; the description is the Param's text with unit and range;
    the check is the Param's, then ``check(field name)`` when given (e.g. the class's own
    ``validate``). A table entry None keeps a field out of the ROS parameters.
    """
    defaults = cls()
    by_name = {f.name: f for f in fields(cls)}
    specs = []
    for name, meta in field_params(cls, table).items():
        if meta is None:
            continue
        default = _ros_default(by_name[name], getattr(defaults, name))
        extra = check(name) if check is not None else None

        def full_check(v, meta=meta, default=default, extra=extra):
            return meta.check(v, default) or (extra(v) if extra is not None else None)
        specs.append(ParameterSpec(meta.ros_name or name, default, meta.text(), full_check,
                                   read_only=meta.read_only))
    return specs


def dataclass_values(cls: type, values: Mapping[str, Any],
                     table: Mapping[str, Param | None] | None = None, **fixed: Any) -> Any:
    """An instance of `cls` from declared parameter values by ROS name (lists back to tuples,
    ints of float fields to floats); fields that are no parameter keep their default unless
    given in `fixed`."""
    by_name = {f.name: f for f in fields(cls)}
    kwargs = dict(fixed)
    for name, meta in field_params(cls, table).items():
        if meta is None or name in kwargs:
            continue
        key = meta.ros_name or name
        if key not in values:
            continue
        v = values[key]
        if isinstance(getattr(cls(), name), tuple):
            v = tuple(float(x) for x in v)
        elif by_name[name].type in ('float', float) and is_number(v):
            v = float(v)
        kwargs[name] = v
    return cls(**kwargs)


def declare_parameters(node: Node, specs: list[ParameterSpec],
                       on_change: Callable[[dict], None] | None = None) -> dict:
    """Declare `specs` on `node`, validate the start values, and validate every later change.

    Returns the validated values by name. A bad start value raises ParameterError (the node's
    main() turns it into a clear message and a non-zero exit). A bad change is refused with a
    reason naming the parameter; accepted changes are passed to `on_change` as {name: value}.
    """
    by_name = {s.name: s for s in specs}
    if len(by_name) != len(specs):
        names = [s.name for s in specs]
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f'parameters declared twice: {twice}')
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
