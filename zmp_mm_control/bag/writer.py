"""A rosbag2 bag writer (MCAP storage), the bag `ros2 bag record` would have written.

A bag is a folder ``NAME/`` with ``NAME_0.mcap`` and, once closed, ``metadata.yaml`` (rosbag2
version 9, storage ``mcap``). The MCAP file has the ``ros2`` profile, one ``ros2msg`` schema per
type holding the complete definition (see :mod:`zmp_mm_control.bag.types`), one ``cdr`` channel
per topic with ``offered_qos_profiles`` and ``topic_type_hash`` in its metadata, and at close a
``rosbag2`` metadata record holding the same YAML as ``metadata.yaml``.

Crash safety: messages are grouped in chunks; a chunk is closed and handed to the operating
system as soon as it spans `flush_interval` of log time (and by :meth:`BagWriter.flush`). After
a SIGKILL every message logged more than `flush_interval` before the last one is in complete
chunks on disk; :mod:`zmp_mm_control.bag.reader` reads them and :mod:`zmp_mm_control.bag.repair`
rebuilds the index and ``metadata.yaml``.

    with BagWriter('bags/run1') as bag:
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_dict])
        bag.write('/joint_states', log_time_ns, cdr_bytes)
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import CompressionType, Writer

from . import interrupts
from .interrupts import GUARD
from .types import full_type_name, message_definition, qos_profiles_yaml, type_hash, yaml_lines

ROSBAG2_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
ROS_DISTRO = 'jazzy'
LIBRARY = 'zmp_mm_control bag writer (mcap-python)'
DEFAULT_FLUSH_INTERVAL_NS = 500_000_000  # [ns] 0.5 s of log time
DEFAULT_CHUNK_SIZE = 768 * 1024  # [bytes], as rosbag2's MCAP plugin


class BagExistsError(FileExistsError):
    """The target of a new bag exists already; bags are never overwritten."""

    def __init__(self, path: Path):
        self.path = Path(path)
        super().__init__(f"bag '{self.path}' exists already; refusing to overwrite it "
                         f"(choose another output or remove it)")


@dataclass
class TopicInfo:
    """One topic of a bag: what ``metadata.yaml`` says about it."""
    name: str
    type: str
    offered_qos_profiles: list[dict] = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = 'cdr'
    message_count: int = 0


def metadata_document(topics: list[TopicInfo], relative_file: str, starting_time_ns: int,
                      duration_ns: int, custom_data: dict | None = None,
                      ros_distro: str = ROS_DISTRO) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a one-file MCAP bag (rosbag2 key order)."""
    total = sum(t.message_count for t in topics)
    return {
        'version': ROSBAG2_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': int(duration_ns)},
        'starting_time': {'nanoseconds_since_epoch': int(starting_time_ns)},
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name,
                'type': t.type,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': list(t.offered_qos_profiles),
                'type_description_hash': t.type_description_hash,
            }, 'message_count': t.message_count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [relative_file],
        'files': [{
            'path': relative_file,
            'starting_time': {'nanoseconds_since_epoch': int(starting_time_ns)},
            'duration': {'nanoseconds': int(duration_ns)},
            'message_count': total,
        }],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def metadata_yaml(info: dict) -> str:
    """``metadata.yaml`` text: the document under ``rosbag2_bagfile_information``."""
    return '\n'.join(yaml_lines({'rosbag2_bagfile_information': info})) + '\n'


def write_metadata_file(bag_dir: Path, info: dict) -> Path:
    """Write ``metadata.yaml`` atomically (a reader never sees half a file)."""
    path = Path(bag_dir) / 'metadata.yaml'
    tmp = path.with_suffix('.yaml.tmp')
    tmp.write_text(metadata_yaml(info), encoding='utf-8')
    os.replace(tmp, path)
    return path


class BagWriter:
    """Writes one rosbag2 MCAP bag; see the module docstring.

    :param path: the bag folder to create (must not exist).
    :param flush_interval_ns: [ns] of log time a chunk may span before it goes to disk.
    :param chunk_size: [bytes] a chunk is also closed when it grows past this.
    :param compression: ``'zstd'`` (rosbag2's default), ``'lz4'`` or ``'none'``.
    :param custom_data: string key/values for ``metadata.yaml`` ``custom_data``.
    """

    def __init__(self, path: str | Path, flush_interval_ns: int = DEFAULT_FLUSH_INTERVAL_NS,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = 'zstd',
                 custom_data: dict | None = None):
        if flush_interval_ns <= 0:
            raise ValueError(f'flush_interval_ns must be > 0, got {flush_interval_ns}')
        compressions = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                        'none': CompressionType.NONE}
        if compression not in compressions:
            raise ValueError(f"compression must be one of {sorted(compressions)}, "
                             f"got '{compression}'")
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            raise BagExistsError(self.path)
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise BagExistsError(self.path) from None
        self.relative_file = f'{self.path.name}_0.mcap'
        self.mcap_path = self.path / self.relative_file
        self.flush_interval_ns = int(flush_interval_ns)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._file = open(self.mcap_path, 'xb')
        self._mcap = Writer(self._file, chunk_size=chunk_size,
                            compression=compressions[compression])
        self._mcap.start(profile='ros2', library=LIBRARY)
        self._file.flush()
        self._topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._last_flush_ns: int | None = None
        self._unflushed = 0
        self._taps: dict[str, list] = {}
        self.closed = False

    # -- topics -------------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, offered_qos_profiles: list[dict] = (),
                  type_description_hash: str | None = None,
                  definition: str | None = None) -> int:
        """Register a topic (once); returns its MCAP channel id.

        The definition and hash default to the installed ones; a type that is not installed
        needs `definition` (``ros2msg`` text) or is stored with an empty schema.
        """
        if topic in self._channels:
            return self._channels[topic]
        type_name = full_type_name(type_name)
        if type_description_hash is None:
            type_description_hash = type_hash(type_name)
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            if definition is None:
                definition = message_definition(type_name)
            schema_id = self._mcap.register_schema(
                name=type_name, encoding='ros2msg', data=definition.encode('utf-8'))
            self._schemas[type_name] = schema_id
        profiles = [dict(p) for p in offered_qos_profiles]
        channel_id = self._mcap.register_channel(
            topic=topic, message_encoding='cdr', schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_profiles_yaml(profiles),
                      'topic_type_hash': type_description_hash})
        self._channels[topic] = channel_id
        self._topics[topic] = TopicInfo(topic, type_name, profiles, type_description_hash)
        return channel_id

    def topics(self) -> dict[str, TopicInfo]:
        return dict(self._topics)

    def counts(self) -> dict[str, int]:
        return {name: t.message_count for name, t in self._topics.items()}

    # -- messages -----------------------------------------------------------------------------
    def add_tap(self, topic: str, tap) -> None:
        """Call ``tap(log_time_ns, data)`` after each message of `topic` is written (e.g.
        :mod:`~zmp_mm_control.bag.tf`); a tap writes with ``_write``."""
        self._taps.setdefault(topic, []).append(tap)

    def write(self, topic: str, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Append one serialized (CDR) message of a registered topic, then run its taps.

        A SIGINT in the middle is raised when the message is written and counted
        (:mod:`~zmp_mm_control.bag.interrupts`).
        """
        GUARD.depth += 1
        try:
            self._write(topic, log_time_ns, data, publish_time_ns, sequence)
            taps = self._taps.get(topic)
            if taps:
                for tap in taps:
                    tap(log_time_ns, data)
        finally:
            GUARD.depth -= 1
            if GUARD.pending:
                interrupts.leave()

    def _write(self, topic: str, log_time_ns: int, data: bytes,
               publish_time_ns: int | None = None, sequence: int = 0) -> None:
        channel_id = self._channels.get(topic)
        if channel_id is None:
            raise KeyError(f"topic '{topic}' was not added to bag '{self.path}'")
        self._mcap.add_message(
            channel_id=channel_id, log_time=log_time_ns, data=data,
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=sequence & 0xFFFFFFFF)
        self._topics[topic].message_count += 1
        if self._start_ns is None:
            self._start_ns = self._end_ns = self._last_flush_ns = log_time_ns
        else:
            if log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            if log_time_ns > self._end_ns:
                self._end_ns = log_time_ns
        self._unflushed += 1
        if log_time_ns - self._last_flush_ns >= self.flush_interval_ns:
            self.flush(log_time_ns)

    @property
    def unflushed(self) -> int:
        """Messages written since the last flush (lost if the process is killed now)."""
        return self._unflushed

    def flush(self, log_time_ns: int | None = None) -> None:
        """Close the current chunk and hand everything to the operating system."""
        GUARD.depth += 1
        try:
            self._mcap.flush()
            self._unflushed = 0
            if log_time_ns is not None:
                self._last_flush_ns = log_time_ns
            elif self._end_ns is not None:
                self._last_flush_ns = self._end_ns
        finally:
            GUARD.depth -= 1
            if GUARD.pending:
                interrupts.leave()

    # -- closing ------------------------------------------------------------------------------
    def metadata(self) -> dict:
        start = self._start_ns or 0
        duration = (self._end_ns - self._start_ns) if self._start_ns is not None else 0
        return metadata_document(list(self._topics.values()), self.relative_file, start,
                                 duration, self.custom_data)

    def close(self) -> dict:
        """Finish the MCAP file (summary, index) and write ``metadata.yaml``; idempotent."""
        if self.closed:
            return self.metadata()
        GUARD.depth += 1
        try:
            info = self.metadata()
            self._mcap.flush()
            self._mcap.add_metadata('rosbag2', {
                'serialized_metadata': '\n'.join(yaml_lines(info)),
                'ROS_DISTRO': ROS_DISTRO})
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            write_metadata_file(self.path, info)
            self.closed = True
        finally:
            GUARD.depth -= 1
            if GUARD.pending:
                interrupts.leave()
        return info

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
