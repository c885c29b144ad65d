"""A goal as users write it (scenario files, the command line): waypoints and limits.

Plain data, no ROS: ``goal_spec_from_dict`` reads a scenario's ``goal:`` section and names
what is wrong in a ``GoalSpecError``. The CLI turns a GoalSpec into a message
(cli/send_goal.py); the in-process loop plans it directly.
"""
from __future__ import annotations

from dataclasses import dataclass, field

LIMIT_NAMES = ('linear_velocity', 'linear_acceleration', 'linear_jerk',
               'angular_velocity', 'angular_acceleration', 'angular_jerk')


class GoalSpecError(ValueError):
    """A scenario or command line that does not describe a goal; the message says why."""


@dataclass
class WaypointSpec:
    position: tuple                     # [m]
    orientation: tuple | None = None    # [x, y, z, w]; None: keep the previous one
    stop: bool = True
    time_from_start: float | None = None  # [s]


@dataclass
class GoalSpec:
    waypoints: list = field(default_factory=list)
    limits: dict = field(default_factory=dict)
    relative: bool = False
    # the generator's stability check (its parameter stability.check) for this goal; None:
    # leave the generator's setting
    stability_check: bool | None = None


def _floats(value, n_allowed, what) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) not in n_allowed:
        raise GoalSpecError(f'{what}: expected a list of {" or ".join(map(str, n_allowed))} '
                            f'numbers, got {value!r}')
    try:
        return tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise GoalSpecError(f'{what}: not numbers: {value!r}') from None


def goal_spec_from_dict(goal: dict, source: str = 'scenario') -> GoalSpec:
    """The ``goal:`` section of a scenario (docs/scenarios.md)."""
    if not isinstance(goal, dict):
        raise GoalSpecError(f"{source}: 'goal' must be a mapping")
    unknown = set(goal) - {'waypoints', 'limits', 'relative', 'stability_check'}
    if unknown:
        raise GoalSpecError(f"{source}: unknown keys in 'goal': {sorted(unknown)}")
    spec = GoalSpec(relative=bool(goal.get('relative', False)))
    check = goal.get('stability_check')
    if check is not None and not isinstance(check, bool):
        raise GoalSpecError(f"{source}: 'goal.stability_check' must be true or false, "
                            f'got {check!r}')
    spec.stability_check = check
    limits = goal.get('limits') or {}
    if not isinstance(limits, dict):
        raise GoalSpecError(f"{source}: 'goal.limits' must be a mapping")
    for name, value in limits.items():
        if name not in LIMIT_NAMES:
            raise GoalSpecError(f"{source}: unknown limit '{name}' (known: {list(LIMIT_NAMES)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise GoalSpecError(f"{source}: limit '{name}' = {value!r} is not a number")
        spec.limits[name] = float(value)
    wps = goal.get('waypoints')
    if not isinstance(wps, list) or not wps:
        raise GoalSpecError(f"{source}: 'goal.waypoints' must be a non-empty list")
    for i, wp in enumerate(wps):
        if not isinstance(wp, dict) or 'position' not in wp:
            raise GoalSpecError(f'{source}: waypoint {i} needs a position')
        unknown = set(wp) - {'position', 'orientation', 'stop', 'time_from_start'}
        if unknown:
            raise GoalSpecError(f'{source}: waypoint {i}: unknown keys {sorted(unknown)}')
        t = wp.get('time_from_start')
        spec.waypoints.append(WaypointSpec(
            position=_floats(wp['position'], (3,), f'{source}: waypoint {i} position'),
            orientation=(None if wp.get('orientation') is None else
                         _floats(wp['orientation'], (4,), f'{source}: waypoint {i} orientation')),
            stop=bool(wp.get('stop', True)),
            time_from_start=None if t is None else float(t)))
    return spec
