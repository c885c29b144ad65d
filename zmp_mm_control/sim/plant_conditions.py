"""A scenario's ``plant:`` section: the true robot's model errors, initial pose, disturbances.

One parser for the plant node and the in-process runner (``sim/scenario.py``), so that a
scenario means the same in both. No rclpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..paths import scenario_path
from .disturbances import Disturbances
from .model_errors import ModelErrors

PLANT_SECTION_KEYS = ('model_errors', 'initial_arm_positions', 'initial_base_pose',
                      'disturbances')


@dataclass(frozen=True)
class PlantConditions:
    """What a scenario's ``plant:`` section sets (None: not given)."""
    model_errors: ModelErrors | None = None
    model_errors_label: str | None = None     # 'default', 'none', 'scenario'
    initial_arm_positions: tuple | None = None   # (7,) [rad]
    initial_base_pose: tuple | None = None       # (x [m], y [m], yaw [rad])
    disturbances: Disturbances = Disturbances()  # pushes and payloads (none: empty)


def _numbers(value, n: int, what: str) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ValueError(f'{what} must be a list of {n} numbers, got {value!r}')
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ValueError(f'{what} must be {n} finite numbers, got {value!r}')
        out.append(float(x))
    return tuple(out)


def plant_conditions(scenario: dict, source: str = 'scenario') -> PlantConditions:
    """The ``plant:`` section of a parsed scenario (other top-level sections are ignored)."""
    if not isinstance(scenario, dict):
        raise ValueError(f'{source}: not a YAML mapping')
    section = scenario.get('plant')
    if section is None:
        return PlantConditions()
    if not isinstance(section, dict):
        raise ValueError(f"{source}: 'plant' must be a mapping")
    unknown = set(section) - set(PLANT_SECTION_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown keys in 'plant': {sorted(unknown)} "
                         f'(known: {list(PLANT_SECTION_KEYS)})')
    errors = label = None
    if 'model_errors' in section:
        raw = section['model_errors']
        if raw in ('default', 'none'):
            label = raw
        elif isinstance(raw, dict):
            label = 'scenario'
        else:
            raise ValueError(f"{source}: plant.model_errors must be 'default', 'none' or a "
                             f'mapping, got {raw!r}')
        try:
            errors = ModelErrors.from_dict(raw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f'{source}: plant.{exc}') from None
    arm = base = None
    if 'initial_arm_positions' in section:
        arm = _numbers(section['initial_arm_positions'], 7,
                       f'{source}: plant.initial_arm_positions [rad]')
    if 'initial_base_pose' in section:
        base = _numbers(section['initial_base_pose'], 3,
                        f'{source}: plant.initial_base_pose [x m, y m, yaw rad]')
    disturbances = Disturbances.parse(section.get('disturbances'), source)
    return PlantConditions(errors, label, arm, base, disturbances)


def load_plant_conditions(name_or_path: str) -> PlantConditions:
    path = scenario_path(name_or_path)
    try:
        data = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: not valid YAML: {exc}') from None
    return plant_conditions(data, str(path))
