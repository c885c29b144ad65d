"""A recorded run as numpy arrays, one :class:`Series` per topic, on header stamps.

    from zmp_mm_control.analysis.arrays import load_run, match
    run = load_run('bags/2026-12-12_10-31-05_paper')      # the bag folder or its .mcap
    run.reference.position            # (N, 3) [m] odom; run.reference.t [s] sim time
    run.ee_ground_truth.position      # (M, 3) [m] odom
    i_ref, i_gt = match(run.reference, run.ee_ground_truth)   # equal stamps, exactly
    run.stability.value('margin')     # [m] by name, None if never published
    run.warnings                      # what the reader could not read, what was dropped

Time is the header stamp of each message (sim time) as int64 nanoseconds (``t_ns``) and as
float seconds (``t``); log times are not used (they are receive times). Within a topic the
samples are sorted by stamp and a repeated stamp keeps its first message only (in lockstep the
plant re-publishes the state it is waiting on with the same stamp): ``Series.duplicates`` counts
what was dropped. Alignment between topics is by exact stamp (:func:`match`, :func:`align`);
:func:`interpolate` exists for when it is asked for, never implicitly.

A topic that is not in the bag is ``None`` in :class:`Run` (``run.get(topic)``): the metrics and
figures that need it report it as unavailable. A truncated bag yields what is readable, with the
reader's warnings in ``run.warnings`` and ``run.truncated`` set.

Fields per message type (all float64 arrays, N samples; NaN where a message lacks a value):

===================================  ============================================================
PoseStamped                          ``position`` (N,3) [m], ``orientation`` (N,4) [x y z w]
PointStamped                         ``position`` (N,3) [m]
TwistStamped                         ``linear`` (N,3) [m/s], ``angular`` (N,3) [rad/s]
AccelStamped                         ``linear`` (N,3) [m/s^2], ``angular`` (N,3) [rad/s^2]
Odometry                             ``position``, ``orientation`` (pose in ``odom``), ``linear``,
                                     ``angular`` (twist in ``base_link``), ``yaw`` (N,) [rad]
MultiDOFJointTrajectory (1 point)    ``position``, ``orientation``, ``velocity`` [m/s],
                                     ``angular_velocity`` [rad/s], ``acceleration`` [m/s^2],
                                     ``angular_acceleration`` [rad/s^2], ``time_from_start`` [s]
PolygonStamped                       ``vertices``: object array of (M,3) [m] arrays
JointState                           ``position``/``velocity``/``effort`` (N,J) by ``names``;
                                     ``value(name, field)``
DiagnosticArray                      ``values``: object array of ``{key: str}`` (all statuses
                                     merged); ``status_value(key)``
===================================  ============================================================
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Topics the analysis reads (ARCHITECTURE.md, "Topics"); Run attribute name -> topic.
TOPICS = {
    'ee_ground_truth': '/ground_truth/ee_pose',
    'reference': '/reference',
    'ee_controller': '/controller/ee_pose',
    'cop': '/ground_truth/cop',
    'zmp': '/zmp',
    'zmp_classic': '/zmp/classic',
    'com': '/com',
    'support_polygon': '/support_polygon',
    'stability': '/stability',
    'odom': '/odom',
    'base_command': '/controller/base_command',
    'base_acceleration': '/controller/base_acceleration',
    'controller_status': '/controller/status',
    'plant_status': '/plant/status',
    'joint_states': '/joint_states',
    'trajectory_status': '/trajectory_status',
}

# What the metrics and figures read (the CLI loads only these: /joint_states, the controller's
# belief and status are not used, and reading them costs time on long runs).
ANALYSIS_TOPICS = tuple(TOPICS[k] for k in (
    'ee_ground_truth', 'reference', 'cop', 'zmp', 'zmp_classic', 'com', 'support_polygon',
    'stability', 'odom', 'base_command', 'plant_status', 'controller_status',
    'trajectory_status'))


@dataclass
class Series:
    """The samples of one topic on unique, increasing header stamps.

    Field arrays are reachable as attributes (``series.position``) or items
    (``series['position']``).
    """
    topic: str
    type: str
    t_ns: np.ndarray                       # (N,) int64 [ns] header stamps (sim time)
    fields: dict[str, np.ndarray]
    frame_id: str = ''
    child_frame_id: str = ''
    names: list[str] = field(default_factory=list)   # JointState: column names
    duplicates: int = 0                    # messages dropped for repeating a stamp
    stamps_from_log_time: bool = False     # True if the headers were unstamped

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def t(self) -> np.ndarray:
        """(N,) [s] header stamps."""
        return self.t_ns.astype(np.float64) * 1e-9

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]

    def __getattr__(self, name: str):
        fields_ = self.__dict__.get('fields')
        if fields_ is not None and name in fields_:
            return fields_[name]
        raise AttributeError(f"series '{self.__dict__.get('topic')}' has no field '{name}'"
                             + (f"; it has {sorted(fields_)}" if fields_ else ''))

    def take(self, index) -> Series:
        """A new series holding the samples ``index`` (indices or boolean mask)."""
        return Series(self.topic, self.type, self.t_ns[index],
                      {k: v[index] for k, v in self.fields.items()}, self.frame_id,
                      self.child_frame_id, list(self.names), 0, self.stamps_from_log_time)

    def value(self, name: str, field_name: str = 'position') -> np.ndarray | None:
        """JointState: the column of joint/entry ``name`` (NaN where absent), None if never."""
        if name not in self.names:
            return None
        return self.fields[field_name][:, self.names.index(name)]

    def status_value(self, key: str) -> list[str | None]:
        """DiagnosticArray: the value of ``key`` in each sample (None where absent)."""
        return [v.get(key) for v in self.fields['values']]


@dataclass
class Run:
    """One recorded run: a :class:`Series` per topic read, the reader's warnings."""
    path: Path
    name: str
    topics: dict[str, str]                 # every topic in the bag -> type
    series: dict[str, Series]
    warnings: list[str] = field(default_factory=list)
    truncated: bool = False
    messages: int = 0                      # messages read (before duplicate removal)
    scenario: str = ''                     # the recorder's custom_data 'scenario' ('' unknown)

    def get(self, topic: str) -> Series | None:
        s = self.series.get(topic)
        return s if s is not None and len(s) else None

    def __getattr__(self, name: str):
        topics = TOPICS
        if name in topics:
            return self.get(topics[name])
        raise AttributeError(name)

    @property
    def t0_ns(self) -> int:
        """[ns] the earliest stamp of the time series (latched polygon excluded); 0 if none."""
        firsts = [int(s.t_ns[0]) for topic, s in self.series.items()
                  if len(s) and topic != TOPICS['support_polygon']]
        return min(firsts) if firsts else 0

    @property
    def end_ns(self) -> int:
        lasts = [int(s.t_ns[-1]) for s in self.series.values() if len(s)]
        return max(lasts) if lasts else 0


# -- loading ---------------------------------------------------------------------------------
def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _xyz(v) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _quat(q) -> tuple[float, float, float, float]:
    return (q.x, q.y, q.z, q.w)


_NAN3 = (math.nan,) * 3
_NAN4 = (math.nan,) * 4


class _Collector:
    """Rows of one topic while reading; turned into a :class:`Series` at the end."""

    def __init__(self, topic: str, type_name: str):
        self.topic = topic
        self.type = type_name
        self.stamps: list[int] = []
        self.logs: list[int] = []
        self.rows: dict[str, list] = {}
        self.frame_id = ''
        self.child_frame_id = ''
        self.names: list[str] = []
        self.name_rows: list[tuple[list[str], tuple, tuple, tuple]] = []

    def add(self, log_ns: int, msg) -> None:
        t = self.type
        self.logs.append(log_ns)
        self.stamps.append(_stamp_ns(msg.header.stamp))
        if not self.frame_id:
            self.frame_id = msg.header.frame_id
        rows = self.rows
        if t == 'geometry_msgs/msg/PoseStamped':
            rows.setdefault('position', []).append(_xyz(msg.pose.position))
            rows.setdefault('orientation', []).append(_quat(msg.pose.orientation))
        elif t == 'geometry_msgs/msg/PointStamped':
            rows.setdefault('position', []).append(_xyz(msg.point))
        elif t == 'geometry_msgs/msg/TwistStamped':
            rows.setdefault('linear', []).append(_xyz(msg.twist.linear))
            rows.setdefault('angular', []).append(_xyz(msg.twist.angular))
        elif t == 'geometry_msgs/msg/AccelStamped':
            rows.setdefault('linear', []).append(_xyz(msg.accel.linear))
            rows.setdefault('angular', []).append(_xyz(msg.accel.angular))
        elif t == 'nav_msgs/msg/Odometry':
            self.child_frame_id = self.child_frame_id or msg.child_frame_id
            rows.setdefault('position', []).append(_xyz(msg.pose.pose.position))
            rows.setdefault('orientation', []).append(_quat(msg.pose.pose.orientation))
            rows.setdefault('linear', []).append(_xyz(msg.twist.twist.linear))
            rows.setdefault('angular', []).append(_xyz(msg.twist.twist.angular))
        elif t == 'trajectory_msgs/msg/MultiDOFJointTrajectory':
            point = msg.points[0] if msg.points else None
            tf = point.transforms[0] if point is not None and point.transforms else None
            vel = point.velocities[0] if point is not None and point.velocities else None
            acc = point.accelerations[0] if point is not None and point.accelerations else None
            rows.setdefault('position', []).append(_xyz(tf.translation) if tf else _NAN3)
            rows.setdefault('orientation', []).append(_quat(tf.rotation) if tf else _NAN4)
            rows.setdefault('velocity', []).append(_xyz(vel.linear) if vel else _NAN3)
            rows.setdefault('angular_velocity', []).append(_xyz(vel.angular) if vel else _NAN3)
            rows.setdefault('acceleration', []).append(_xyz(acc.linear) if acc else _NAN3)
            rows.setdefault('angular_acceleration', []).append(
                _xyz(acc.angular) if acc else _NAN3)
            tfs = point.time_from_start if point is not None else None
            rows.setdefault('time_from_start', []).append(
                tfs.sec + tfs.nanosec * 1e-9 if tfs is not None else math.nan)
        elif t == 'geometry_msgs/msg/PolygonStamped':
            rows.setdefault('vertices', []).append(
                np.array([_xyz(p) for p in msg.polygon.points], dtype=np.float64).reshape(-1, 3))
        elif t == 'sensor_msgs/msg/JointState':
            for n in msg.name:
                if n not in self.names:
                    self.names.append(n)
            self.name_rows.append((list(msg.name), tuple(msg.position), tuple(msg.velocity),
                                   tuple(msg.effort)))
        elif t == 'diagnostic_msgs/msg/DiagnosticArray':
            values: dict[str, str] = {}
            for status in msg.status:
                values.setdefault('name', status.name)
                for kv in status.values:
                    values[kv.key] = kv.value
            rows.setdefault('values', []).append(values)
        else:  # pragma: no cover - only known types are collected
            raise ValueError(f'unsupported type {t}')

    def series(self, warnings: list[str]) -> Series:
        n = len(self.stamps)
        stamps = np.asarray(self.stamps, dtype=np.int64)
        from_log = False
        if n > 1 and not stamps.any():
            stamps = np.asarray(self.logs, dtype=np.int64)
            from_log = True
            warnings.append(f"topic '{self.topic}': every header stamp is 0; its log times are "
                            f'used instead')
        fields_: dict[str, np.ndarray] = {}
        if self.type == 'sensor_msgs/msg/JointState':
            j = len(self.names)
            col = {name: i for i, name in enumerate(self.names)}
            for k, key in enumerate(('position', 'velocity', 'effort')):
                arr = np.full((n, j), np.nan)
                for r, row in enumerate(self.name_rows):
                    values = row[k + 1]
                    for name, v in zip(row[0], values, strict=False):
                        arr[r, col[name]] = v
                fields_[key] = arr
        else:
            for key, rows in self.rows.items():
                if key in ('vertices', 'values'):
                    arr = np.empty(n, dtype=object)
                    for i, v in enumerate(rows):
                        arr[i] = v
                    fields_[key] = arr
                else:
                    fields_[key] = np.asarray(rows, dtype=np.float64)
            if self.type == 'nav_msgs/msg/Odometry':
                fields_['yaw'] = yaw_from_quaternion(fields_['orientation'])
        order = np.argsort(stamps, kind='stable')
        stamps = stamps[order]
        keep = np.ones(n, dtype=bool)
        if n > 1:
            keep[1:] = stamps[1:] != stamps[:-1]
        index = order[keep]
        return Series(self.topic, self.type, stamps[keep],
                      {k: v[index] for k, v in fields_.items()}, self.frame_id,
                      self.child_frame_id, list(self.names), int(n - keep.sum()), from_log)


SUPPORTED_TYPES = frozenset({
    'geometry_msgs/msg/PoseStamped', 'geometry_msgs/msg/PointStamped',
    'geometry_msgs/msg/TwistStamped', 'geometry_msgs/msg/AccelStamped', 'nav_msgs/msg/Odometry',
    'trajectory_msgs/msg/MultiDOFJointTrajectory', 'geometry_msgs/msg/PolygonStamped',
    'sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray'})


def load_run(bag_path: str | Path, topics: Iterable[str] | None = None,
             name: str | None = None) -> Run:
    """Read a bag (folder or ``.mcap``) into a :class:`Run`.

    :param topics: topics to read (default: the analysis topics, :data:`TOPICS`); a topic of a
        type this module does not convert is skipped with a warning.
    :param name: the run's label (default: the bag folder's name).
    :raises FileNotFoundError: no bag there. :raises NotMcapError: not an MCAP file.
    """
    from zmp_mm_control.bag.reader import BagReader

    reader = BagReader(bag_path)
    available = reader.topics()
    wanted = list(TOPICS.values()) if topics is None else list(topics)
    warnings: list[str] = []
    read = []
    for topic in wanted:
        type_name = available.get(topic)
        if type_name is None:
            continue
        if type_name not in SUPPORTED_TYPES:
            warnings.append(f"topic '{topic}' has type '{type_name}', which the analysis does "
                            f'not convert; skipped')
            continue
        read.append(topic)
    collectors = {t: _Collector(t, available[t]) for t in read}
    count = 0
    for topic, log_ns, msg in reader.messages(read):
        collectors[topic].add(log_ns, msg)
        count += 1
    series = {t: c.series(warnings) for t, c in collectors.items() if c.stamps}
    repeated = duplicate_summary(series)
    if repeated:
        warnings.append(repeated)
    bag_dir = reader.bag_dir
    custom = (reader.bag_metadata or {}).get('custom_data') or {}
    return Run(path=bag_dir, name=name or bag_dir.name, topics=dict(available), series=series,
               warnings=list(reader.warnings) + warnings, truncated=reader.truncated,
               messages=count, scenario=str(custom.get('scenario', '') or ''))


def duplicate_summary(series: dict) -> str:
    """One line for every topic whose messages repeated a stamp ('' if none): in lockstep the
    plant re-publishes the state it waits on, and what answers it repeats too."""
    counts = [(t, s.duplicates) for t, s in series.items() if s.duplicates]
    if not counts:
        return ''
    total = sum(n for _, n in counts)
    listed = ', '.join(f'{t} {n}' for t, n in counts)
    return (f'{total} message(s) on {len(counts)} topic(s) repeated an earlier stamp (the '
            f'lockstep re-publication of a state); the first of each stamp is kept: {listed}')


# -- alignment -------------------------------------------------------------------------------
def match(a: Series, b: Series) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(ia, ib)`` with ``a.t_ns[ia] == b.t_ns[ib]``: the stamps both hold, in order."""
    _, ia, ib = np.intersect1d(a.t_ns, b.t_ns, assume_unique=True, return_indices=True)
    return ia, ib


def align(*series: Series) -> tuple[np.ndarray, list[np.ndarray]]:
    """The stamps every series holds ``t_ns`` and, per series, the indices of those stamps."""
    if not series:
        return np.zeros(0, dtype=np.int64), []
    common = series[0].t_ns
    for s in series[1:]:
        common = np.intersect1d(common, s.t_ns, assume_unique=True)
    return common, [np.searchsorted(s.t_ns, common) for s in series]


def interpolate(series: Series, field_name: str, t_ns: np.ndarray,
                max_gap_ns: int | None = None) -> np.ndarray:
    """Linear interpolation of a field at the stamps ``t_ns`` (only when asked for).

    NaN outside the series' time span, and where the two neighbouring samples are more than
    ``max_gap_ns`` apart (if given).
    """
    values = np.asarray(series.fields[field_name], dtype=np.float64)
    t_ns = np.asarray(t_ns, dtype=np.int64)
    flat = values.reshape(len(series), -1)
    x = (series.t_ns - series.t_ns[0]).astype(np.float64) if len(series) else series.t_ns
    xq = (t_ns - (series.t_ns[0] if len(series) else 0)).astype(np.float64)
    out = np.full((t_ns.shape[0], flat.shape[1]), np.nan)
    if len(series) == 0:
        return out.reshape((t_ns.shape[0],) + values.shape[1:])
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(xq, x, flat[:, j], left=np.nan, right=np.nan)
    if max_gap_ns is not None and len(series) > 1:
        k = np.clip(np.searchsorted(series.t_ns, t_ns), 1, len(series) - 1)
        gap = series.t_ns[k] - series.t_ns[k - 1]
        exact = np.isin(t_ns, series.t_ns)
        out[(gap > max_gap_ns) & ~exact] = np.nan
    return out.reshape((t_ns.shape[0],) + values.shape[1:])


def time_derivative(t_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """d values / dt by central differences on the samples' own (possibly uneven) times.

    Second order inside (``numpy.gradient`` with coordinates), first order at both ends.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.shape[0] < 2:
        return np.full_like(values, np.nan)
    return np.gradient(values, np.asarray(t_s, dtype=np.float64), axis=0)


# -- frames ----------------------------------------------------------------------------------
def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """(N,3,3) rotation matrices of (N,4) unit quaternions [x y z w] (normalised here)."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def yaw_from_quaternion(q: np.ndarray) -> np.ndarray:
    """(N,) [rad] heading (rotation about z, ZYX convention) of (N,4) quaternions [x y z w]."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    x, y, z, w = q.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def odom_to_base(points_odom: np.ndarray, base_position: np.ndarray,
                 base_orientation: np.ndarray) -> np.ndarray:
    """(N,3) points given in ``odom`` expressed in ``base_link`` (full 3-D pose, tilt included).

    ``p_base = R^T (p_odom - t)`` with ``(t, R)`` the pose of ``base_link`` in ``odom``.
    """
    rot = quaternion_matrix(base_orientation)
    d = np.asarray(points_odom, dtype=np.float64) - np.asarray(base_position, dtype=np.float64)
    return np.einsum('nji,nj->ni', rot, d)
