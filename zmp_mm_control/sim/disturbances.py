"""Disturbances of the plant: pushes and payloads at given sim times (docs/disturbances.md).

A scenario's ``plant: disturbances:`` list, parsed once here for the plant node and the
in-process runner; ``World.schedule`` applies it. No rclpy. The controller is told nothing.

- ``Push``: a constant force ``impulse / duration`` [N] in odom axes at the tool frame's origin
  (``ee_link``, what ``/ground_truth/ee_pose`` reports) or the base_link origin, over the sim
  time window [time, time + duration).
- ``Payload``: from ``time`` on, a point mass rigidly held at ``offset`` in the tool frame (it
  replaces the one held before; mass 0: put down).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

PUSH_POINTS = ('tool', 'base')
MAX_IMPULSE = 500.0         # [N s] a sane bound: the whole robot (44 kg) at 11 m/s
MAX_PAYLOAD_MASS = 50.0     # [kg] above the robot's own mass is no payload any more
MAX_PAYLOAD_OFFSET = 1.0    # [m] from the tool frame's origin
PUSH_KEYS = ('time', 'impulse', 'at', 'duration')
PAYLOAD_KEYS = ('time', 'mass', 'offset')


def _finite(value) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value))


def _vector(value, what: str) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(map(_finite, value)):
        raise ValueError(f'{what} must be 3 finite numbers, got {value!r}')
    return tuple(float(x) for x in value)


def _norm(v) -> float:
    return math.sqrt(sum(x * x for x in v))


@dataclass(frozen=True)
class Push:
    """A force impulse [N s] (odom axes) at the tool or the base from `time` [s sim time],
    spread evenly over `duration` [s]."""
    time: float
    impulse: tuple
    at: str = 'tool'
    duration: float = 0.1

    def validate(self, what: str = 'push') -> None:
        if not (_finite(self.time) and self.time >= 0):
            raise ValueError(f'{what}.time must be a finite number >= 0 [s], got {self.time!r}')
        impulse = _vector(self.impulse, f'{what}.impulse [N s]')
        if _norm(impulse) > MAX_IMPULSE:
            raise ValueError(f'{what}.impulse {list(impulse)} has a magnitude of '
                             f'{_norm(impulse):.4g} N s, above {MAX_IMPULSE:g} N s')
        if self.at not in PUSH_POINTS:
            raise ValueError(f"{what}.at must be one of {list(PUSH_POINTS)}, got {self.at!r}")
        if not (_finite(self.duration) and self.duration > 0):
            raise ValueError(f'{what}.duration must be a finite number > 0 [s], got '
                             f'{self.duration!r}')

    @property
    def force(self) -> tuple:
        """The constant force [N] over the window, odom axes."""
        return tuple(j / self.duration for j in self.impulse)


@dataclass(frozen=True)
class Payload:
    """From `time` [s sim time]: `mass` [kg] held rigidly at `offset` [m] in the tool frame
    (mass 0: nothing held)."""
    time: float
    mass: float
    offset: tuple = (0.0, 0.0, 0.0)

    def validate(self, what: str = 'payload') -> None:
        if not (_finite(self.time) and self.time >= 0):
            raise ValueError(f'{what}.time must be a finite number >= 0 [s], got {self.time!r}')
        if not (_finite(self.mass) and 0 <= self.mass <= MAX_PAYLOAD_MASS):
            raise ValueError(f'{what}.mass must be a finite number in [0, '
                             f'{MAX_PAYLOAD_MASS:g}] [kg], got {self.mass!r}')
        offset = _vector(self.offset, f'{what}.offset [m]')
        if _norm(offset) > MAX_PAYLOAD_OFFSET:
            raise ValueError(f'{what}.offset {list(offset)} is {_norm(offset):.4g} m from the '
                             f'tool, above {MAX_PAYLOAD_OFFSET:g} m')


Event = Push | Payload


def _event(kind: str, body, what: str) -> Event:
    keys, cls = (PUSH_KEYS, Push) if kind == 'push' else (PAYLOAD_KEYS, Payload)
    if not isinstance(body, dict):
        raise ValueError(f'{what} must be a mapping of {list(keys)}, got {body!r}')
    unknown = set(body) - set(keys)
    if unknown:
        raise ValueError(f'{what}: unknown keys {sorted(map(str, unknown))} (known: '
                         f'{list(keys)})')
    required = ('time', 'impulse') if kind == 'push' else ('time', 'mass')
    missing = [k for k in required if k not in body]
    if missing:
        raise ValueError(f'{what}: missing {missing}')
    values = dict(body)
    for k in ('impulse', 'offset'):
        if k in values:
            values[k] = _vector(values[k], f'{what}.{k} [{"N s" if k == "impulse" else "m"}]')
    event = cls(**values)
    event.validate(what)
    # numbers as floats (YAML gives ints for '6'): equal events compare equal
    if isinstance(event, Push):
        return Push(float(event.time), event.impulse, event.at, float(event.duration))
    return Payload(float(event.time), float(event.mass), tuple(event.offset))


@dataclass(frozen=True)
class Disturbances:
    """The plant's timed disturbances, sorted by time (equal times: in the file's order)."""
    events: tuple = ()

    def __post_init__(self):
        for i, e in enumerate(self.events):
            if not isinstance(e, (Push, Payload)):
                raise ValueError(f'disturbances[{i}] is not a Push or Payload: {e!r}')
            e.validate(f'disturbances[{i}].{"push" if isinstance(e, Push) else "payload"}')
        object.__setattr__(self, 'events', tuple(sorted(self.events, key=lambda e: e.time)))

    def __bool__(self) -> bool:
        return bool(self.events)

    def __len__(self) -> int:
        return len(self.events)

    def __iter__(self):
        return iter(self.events)

    @classmethod
    def parse(cls, entries, source: str = 'scenario') -> Disturbances:
        """From a scenario's ``plant: disturbances:`` list of ``{push: {...}}`` and
        ``{payload: {...}}``; errors name `source`, the entry's index and the key."""
        where = f'{source}: plant.disturbances'
        if entries is None:
            return cls()
        if not isinstance(entries, (list, tuple)):
            raise ValueError(f'{where} must be a list of {{push: ...}} or {{payload: ...}}, '
                             f'got {entries!r}')
        events = []
        for i, entry in enumerate(entries):
            if not (isinstance(entry, dict) and len(entry) == 1
                    and next(iter(entry)) in ('push', 'payload')):
                raise ValueError(f"{where}[{i}] must be one of {{push: ...}} or "
                                 f"{{payload: ...}}, got {entry!r}")
            kind, body = next(iter(entry.items()))
            events.append(_event(kind, body, f'{where}[{i}].{kind}'))
        return cls(tuple(events))
