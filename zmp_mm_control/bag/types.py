"""Message type facts a rosbag2 bag stores: full definitions, RIHS01 hashes, QoS as YAML.

Everything here follows what rosbag2 (Jazzy) writes, so that a bag of this package is the same
bag `ros2 bag record` would have made:

- :func:`message_definition` is rosbag2's ``LocalMessageDefinitionSource::get_full_text``: the
  root ``.msg`` text, then every dependency once, depth first, each dependency list in sorted
  order, each preceded by 80 ``=`` and ``MSG: pkg/Type``.
- :func:`type_hash` is the ``RIHS01_...`` hash rosidl generated for the type (from the
  ``share/<pkg>/msg/<Type>.json`` type description next to the ``.msg``).
- :func:`qos_to_dict` / :func:`qos_profiles_yaml` are rosbag2's version-9 QoS encoding (policies by
  name, times as ``sec`` / ``nsec``), as a YAML list in ``metadata.yaml`` and as a YAML string in
  the MCAP channel metadata ``offered_qos_profiles``.

No rclpy import at module level: the writer and the reader work without a ROS context.
"""
from __future__ import annotations

import importlib
import json
import os
import re
import sys
from functools import cache
from pathlib import Path

DELIMITER = '=' * 80 + '\n'

# rosbag2_cpp local_message_definition_source.cpp: field types of a .msg definition.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'})
_ROS_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$')


class UnknownMessageType(LookupError):
    """A message type whose definition is not installed (no ``share/<pkg>/msg/<Type>.msg``)."""

    def __init__(self, type_name: str, searched: list[str]):
        self.type_name = type_name
        self.searched = searched
        super().__init__(f"message type '{type_name}': no definition found "
                         f"(searched {', '.join(searched) or 'no share directory'})")


def split_type(type_name: str) -> tuple[str, str, str]:
    """``'std_msgs/msg/Header'`` or ``'std_msgs/Header'`` -> ``('std_msgs', 'msg', 'Header')``."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f"message type '{type_name}' is not of the form pkg/msg/Type")
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type`` (``rosidl_runtime_py``'s ``get_message``).

    ``rosidl_runtime_py`` is not among the PyPI ROS wheels this package pins, so the lookup is
    done here the same way: import ``pkg.msg`` and take ``Type``. Raises
    :class:`UnknownMessageType` when the type's Python package is not installed.
    """
    package, namespace, name = split_type(type_name)
    try:
        module = importlib.import_module(f'{package}.{namespace}')
        cls = getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise UnknownMessageType(type_name,
                                 [f'python module {package}.{namespace} ({exc})']) from None
    if not hasattr(cls, '_TYPE_SUPPORT') and not hasattr(type(cls), '_TYPE_SUPPORT'):
        raise UnknownMessageType(type_name, [f'{package}.{namespace}.{name} is no message'])
    return cls


def full_type_name(type_name: str) -> str:
    """The ``pkg/msg/Type`` form rosbag2 stores as topic type and schema name."""
    return '/'.join(split_type(type_name))


def _share_dirs(package: str) -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
    return [Path(p) / 'share' / package for p in prefixes]


@cache
def _interface_file(type_name: str, extension: str) -> Path:
    package, namespace, name = split_type(type_name)
    searched = []
    for share in _share_dirs(package):
        candidate = share / namespace / f'{name}{extension}'
        searched.append(str(candidate))
        if candidate.is_file():
            return candidate
    raise UnknownMessageType(type_name, searched)


def msg_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, as rosbag2 finds them (sorted, unique)."""
    deps = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@cache
def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of a type, byte for byte as rosbag2 writes it.

    Raises :class:`UnknownMessageType` when a ``.msg`` of the type or of a dependency is missing.
    """
    return definition_from_text(type_name, None)


def definition_from_text(type_name: str, root_text: str | None) -> str:
    """:func:`message_definition` of a type whose own ``.msg`` text is `root_text` (a type that
    is not installed, e.g. tf2_msgs/msg/TFMessage) and whose dependencies are installed;
    ``root_text=None`` reads it from the share directory too."""
    seen: set[str] = set()

    def append(dep_type: str, depth: int, text: str | None = None) -> str:
        if depth <= 0:
            raise RecursionError(f'definition of {type_name} nests too deep')
        if text is None:
            text = _interface_file(dep_type, '.msg').read_text(encoding='utf-8')
        package = split_type(dep_type)[0]
        result = text
        for dep in msg_dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return result

    return append(type_name, 50, root_text)


@cache
def type_hash(type_name: str) -> str:
    """The ``RIHS01_<sha256>`` type description hash of a type, or ``''`` if not installed."""
    try:
        path = _interface_file(type_name, '.json')
    except UnknownMessageType:
        return ''
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return ''
    wanted = full_type_name(type_name)
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == wanted:
            return entry.get('hash_string', '')
    return ''


# --- QoS ---------------------------------------------------------------------------------------

# rmw/qos_string_conversions.c names, by the rmw enum values rclpy uses.
HISTORY_NAMES = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY_NAMES = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                     4: 'best_available'}
DURABILITY_NAMES = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                    4: 'best_available'}
LIVELINESS_NAMES = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                    5: 'best_available'}
INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE: {sec: 9223372036, nsec: 854775807}


def _time_dict(nanoseconds: int) -> dict:
    return {'sec': nanoseconds // 10**9, 'nsec': nanoseconds % 10**9}


def qos_to_dict(profile) -> dict:
    """An rclpy ``QoSProfile`` (e.g. a publisher's offered QoS) as rosbag2 v9 stores it."""
    return {
        'history': HISTORY_NAMES.get(int(profile.history), 'unknown'),
        'depth': int(profile.depth),
        'reliability': RELIABILITY_NAMES.get(int(profile.reliability), 'unknown'),
        'durability': DURABILITY_NAMES.get(int(profile.durability), 'unknown'),
        'deadline': _time_dict(profile.deadline.nanoseconds),
        'lifespan': _time_dict(profile.lifespan.nanoseconds),
        'liveliness': LIVELINESS_NAMES.get(int(profile.liveliness), 'unknown'),
        'liveliness_lease_duration': _time_dict(profile.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def default_qos_dict(reliable: bool = True, transient_local: bool = False,
                     depth: int = 10) -> dict:
    """A QoS dict for a publisher whose offer is not known (rosbag2 layout)."""
    infinite = _time_dict(INFINITE_NS)
    return {'history': 'keep_last', 'depth': depth,
            'reliability': 'reliable' if reliable else 'best_effort',
            'durability': 'transient_local' if transient_local else 'volatile',
            'deadline': dict(infinite), 'lifespan': dict(infinite), 'liveliness': 'automatic',
            'liveliness_lease_duration': dict(infinite),
            'avoid_ros_namespace_conventions': False}


def _yaml_scalar(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if value is None:
        return '~'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if text == '':
        return '""'
    if re.fullmatch(r'[A-Za-z0-9_./:+-]+', text) and not re.fullmatch(
            r'(?i)(true|false|yes|no|on|off|null|~|[-+]?[0-9][0-9_.e+-]*)', text):
        return text
    return json.dumps(text)  # a double-quoted YAML scalar


def yaml_lines(value, indent: int = 0) -> list[str]:
    """Block YAML the way yaml-cpp (rosbag2) emits it: sequences indented under their key."""
    pad = ' ' * indent
    lines: list[str] = []
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, (dict, list)) and item:
                lines.append(f'{pad}{key}:')
                lines += yaml_lines(item, indent + 2)
            elif isinstance(item, list):
                lines.append(f'{pad}{key}: []')
            elif isinstance(item, dict):
                lines.append(f'{pad}{key}: {{}}')
            else:
                lines.append(f'{pad}{key}: {_yaml_scalar(item)}')
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, (dict, list)) and item:
                sub = yaml_lines(item, indent + 2)
                lines.append(f'{pad}- {sub[0].lstrip()}')
                lines += sub[1:]
            else:
                lines.append(f'{pad}- {_yaml_scalar(item)}')
    else:
        lines.append(pad + _yaml_scalar(value))
    return lines


def qos_profiles_yaml(profiles: list[dict]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (rosbag2: ``YAML::Dump``)."""
    if not profiles:
        return '[]'
    return '\n'.join(yaml_lines(list(profiles)))


def qos_from_dicts(profiles: list[dict], depth: int = 100):
    """The rclpy ``QoSProfile`` a player offers for recorded offers (rosbag2's adaptation).

    All recorded publishers agree on reliability and durability: offer that; else the rosbag2
    default (reliable, volatile). History is keep_last with `depth`, or 1 for transient_local
    (a latched topic republishes its last message only).
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable, transient_local = True, False
    if profiles:
        rel = {p.get('reliability') for p in profiles}
        dur = {p.get('durability') for p in profiles}
        if len(rel) == 1 and len(dur) == 1:
            reliable = rel.pop() != 'best_effort'
            transient_local = dur.pop() == 'transient_local'
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                    else DurabilityPolicy.VOLATILE))
