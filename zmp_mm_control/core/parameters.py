"""What a configuration field is: unit, description, bounds; written once, next to its default.

A config dataclass gives each field ``field(default=..., metadata=param(...))`` (or, for a
dataclass whose file does not carry the metadata, a ``{field name: Param}`` table beside it).
``ros/params.py`` turns these into declared ROS parameters, the node-only parameters of a node
are a dataclass of the same kind, and ``test/core/test_parameter_sources.py`` checks the
dataclasses, the declared parameters and ``config/*.yaml`` against each other.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

META_KEY = 'param'


@dataclass(frozen=True)
class Param:
    """Unit, description and the accepted values of one field.

    ``minimum`` / ``maximum`` bound a number (``exclusive_minimum``: strictly above it),
    ``choices`` lists the accepted strings, ``integer`` asks for an int. ``ros_name`` is the
    ROS parameter's name when it differs from the field's (e.g. ``friction.coulomb``).
    """
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    choices: tuple[str, ...] | None = None
    integer: bool = False
    read_only: bool = False
    ros_name: str | None = None

    def text(self) -> str:
        """The description with its unit and range, as a ROS parameter descriptor shows it."""
        return f'{self.description} [{self.unit}]{self.range_text()}'

    def range_text(self) -> str:
        if self.choices is not None:
            return f', one of {list(self.choices)}'
        lo = '' if self.minimum is None else \
            f"{'>' if self.exclusive_minimum else '>='} {self.minimum:g}"
        hi = '' if self.maximum is None else f'<= {self.maximum:g}'
        return f", {' and '.join(s for s in (lo, hi) if s)}" if lo or hi else ''

    def check(self, value: Any, default: Any) -> str | None:
        """None when `value` is acceptable for a field whose default is `default`, else why."""
        if isinstance(default, bool):
            return None if isinstance(value, bool) else 'must be a boolean'
        if isinstance(default, str):
            if not isinstance(value, str):
                return 'must be a string'
            if self.choices is not None and value not in self.choices:
                return f'must be one of {list(self.choices)}'
            return None
        if isinstance(default, (tuple, list)):
            if isinstance(value, str) or not hasattr(value, '__len__') \
                    or len(value) != len(default) or not all(is_number(v) for v in value):
                return f'must be {len(default)} finite numbers'
            return None
        if self.integer or isinstance(default, int):
            if not isinstance(value, int) or isinstance(value, bool):
                return f'must be an integer{self.range_text()}'
        elif not is_number(value):
            return f'must be a finite number{self.range_text()}'
        if self.minimum is not None and (value < self.minimum or
                                         (self.exclusive_minimum and value == self.minimum)):
            return f'must be{self.range_text()[1:]}'
        if self.maximum is not None and value > self.maximum:
            return f'must be{self.range_text()[1:]}'
        return None


def param(unit: str, description: str, **kwargs: Any) -> dict[str, Param]:
    """Field metadata: ``field(default=..., metadata=param('m/s', 'what it is', minimum=0))``."""
    return {META_KEY: Param(unit, description, **kwargs)}


def is_number(v: Any) -> bool:
    """A finite int or float, not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def field_params(cls: type, table: Mapping[str, Param | None] | None = None
                 ) -> dict[str, Param | None]:
    """{field name: Param} of dataclass `cls`, from its field metadata or else from `table`
    (where None marks a field that is no parameter).

    Raises ValueError naming a field that has neither, or a table entry that is no field.
    """
    out: dict[str, Param | None] = {}
    table = table or {}
    names = [f.name for f in fields(cls)]
    for f in fields(cls):
        if META_KEY in f.metadata:
            out[f.name] = f.metadata[META_KEY]
        elif f.name in table:
            out[f.name] = table[f.name]
        else:
            raise ValueError(f'{cls.__name__}.{f.name} has no unit and description '
                             '(field metadata or its Param table)')
    extra = sorted(set(table) - set(names))
    if extra:
        raise ValueError(f'{cls.__name__} has no fields {extra} (its Param table names them)')
    return out
