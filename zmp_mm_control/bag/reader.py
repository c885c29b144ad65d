"""Read rosbag2 MCAP bags, including bags whose recorder was killed.

    reader = BagReader('bags/2026-12-12_10-31-05_paper')     # the folder or the .mcap file
    reader.topics()                   # {'/joint_states': 'sensor_msgs/msg/JointState', ...}
    for topic, log_time_ns, msg in reader.messages(['/joint_states']):
        ...
    reader.warnings                   # what could not be read, one line each

The reader walks the MCAP records itself, so a file cut short (SIGKILL, full disk) is read up
to the last complete chunk: what is missing is reported in ``warnings``, never raised. A
chunk that fails its CRC or does not decompress is skipped with a warning and reading goes on
after it. A message of a type that is not installed is skipped with a warning. A file that is
not MCAP raises :class:`NotMcapError`; a path with no bag raises ``FileNotFoundError``.

Messages come in file order. Bags of this package's recorder are written in receive order, so
file order is log-time order for them.
"""
from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema, Statistics
from mcap.stream_reader import breakup_chunk

MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEADER = struct.Struct('<BQ')
_FOOTER_SIZE = 9 + 8 + 8 + 4


class NotMcapError(ValueError):
    """The file is not an MCAP file (wrong magic bytes)."""

    def __init__(self, path: Path, head: bytes):
        self.path = Path(path)
        shown = head[:8]
        super().__init__(f"'{self.path}' is not an MCAP file: it starts with {shown!r}, "
                         f"an MCAP file starts with {MAGIC!r}")


def find_mcap_file(path: str | Path) -> Path:
    """The ``.mcap`` file of a bag folder (per ``metadata.yaml`` if there is one) or a file."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.exists():
        raise FileNotFoundError(f"bag '{path}' does not exist")
    if not path.is_dir():
        raise FileNotFoundError(f"bag '{path}' is neither a folder nor a file")
    meta = path / 'metadata.yaml'
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
            for rel in info.get('relative_file_paths') or []:
                if (path / rel).is_file():
                    return path / rel
        except (yaml.YAMLError, TypeError, KeyError, OSError):
            pass
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f"bag folder '{path}' holds no .mcap file")
    return files[0]


@dataclass
class ChannelInfo:
    """One MCAP channel: a topic with its type and recorded QoS."""
    id: int
    topic: str
    type: str
    message_encoding: str
    schema_encoding: str
    schema_data: bytes = field(repr=False)
    metadata: dict

    def offered_qos_profiles(self) -> list[dict]:
        text = self.metadata.get('offered_qos_profiles', '')
        if not text:
            return []
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            return []
        return value if isinstance(value, list) else []

    @property
    def type_hash(self) -> str:
        return self.metadata.get('topic_type_hash', '')


@dataclass
class RawMessage:
    topic: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes
    type: str
    channel_id: int


class BagReader:
    """A rosbag2 MCAP bag opened for reading (see the module docstring)."""

    def __init__(self, path: str | Path, validate_crcs: bool = True):
        self.path = Path(path)
        self.bag_dir = self.path if self.path.is_dir() else self.path.parent
        self.mcap_path = find_mcap_file(self.path)
        self.validate_crcs = validate_crcs
        self.warnings: list[str] = []
        self._warned: set[str] = set()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, ChannelInfo] = {}
        self._counts: dict[int, int] | None = None
        self._stats_counts: dict[int, int] | None = None
        self._start: int | None = None
        self._end: int | None = None
        self.metadata_records: dict[str, dict] = {}
        self.has_summary = False
        self.truncated = False
        with open(self.mcap_path, 'rb') as f:
            head = f.read(len(MAGIC))
            self.size = f.seek(0, 2)
        if head != MAGIC:
            raise NotMcapError(self.mcap_path, head)
        self.bag_metadata = self._read_metadata_yaml()
        self._read_summary()

    # -- public API -----------------------------------------------------------------------------
    def topics(self) -> dict[str, str]:
        """``{topic: type_name}`` of every channel in the file."""
        self._ensure_channels()
        return {c.topic: c.type for c in self._channels.values()}

    def channels(self) -> dict[str, ChannelInfo]:
        self._ensure_channels()
        return {c.topic: c for c in self._channels.values()}

    def offered_qos_profiles(self, topic: str) -> list[dict]:
        """The QoS the recorded publishers offered on `topic` (rosbag2 dicts)."""
        return self.channels()[topic].offered_qos_profiles()

    def message_counts(self) -> dict[str, int]:
        """``{topic: messages readable in the file}``."""
        self._ensure_stats()
        return {c.topic: self._counts.get(c.id, 0) for c in self._channels.values()}

    def statistics_counts(self) -> dict[str, int] | None:
        """``{topic: count}`` of the MCAP Statistics record; None without a summary."""
        if not self.has_summary or self._stats_counts is None:
            return None
        return {c.topic: self._stats_counts.get(c.id, 0) for c in self._channels.values()}

    def scanned_counts(self) -> dict[str, int]:
        """``{topic: messages}`` counted by reading the whole file (not from its summary)."""
        counts: dict[int, int] = {}
        for message in self._scan_messages():
            counts[message.channel_id] = counts.get(message.channel_id, 0) + 1
        return {c.topic: counts.get(c.id, 0) for c in self._channels.values()}

    @property
    def start_time_ns(self) -> int | None:
        """[ns] the first log time in the file (None if there is no message)."""
        self._ensure_stats()
        return self._start

    @property
    def end_time_ns(self) -> int | None:
        """[ns] the last log time in the file (None if there is no message)."""
        self._ensure_stats()
        return self._end

    @property
    def duration_ns(self) -> int:
        self._ensure_stats()
        return 0 if self._start is None else self._end - self._start

    def raw_records(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Every readable message (file order) as a :class:`RawMessage`."""
        wanted = set(topics) if topics is not None else None
        for message in self._scan_messages():
            channel = self._channels.get(message.channel_id)
            if channel is None:
                self._warn_once(f'nochannel:{message.channel_id}',
                                f'messages of channel {message.channel_id} have no channel '
                                f'record; skipped')
                continue
            if wanted is not None and channel.topic not in wanted:
                continue
            yield RawMessage(channel.topic, message.log_time, message.publish_time,
                             message.sequence, message.data, channel.type, channel.id)

    def raw_messages(self, topics: Iterable[str] | None = None
                     ) -> Iterator[tuple[str, int, bytes, str]]:
        """``(topic, log_time_ns, cdr_bytes, type_name)`` of every readable message."""
        for m in self.raw_records(topics):
            yield m.topic, m.log_time, m.data, m.type

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, object]]:
        """``(topic, log_time_ns, msg)``, msg an rclpy message; unknown types skipped."""
        from rclpy.serialization import deserialize_message

        classes: dict[int, object] = {}
        for m in self.raw_records(topics):
            cls = classes.get(m.channel_id)
            if cls is None:
                cls = self._message_class(self._channels[m.channel_id])
                classes[m.channel_id] = cls
            if cls is False:
                continue
            try:
                msg = deserialize_message(m.data, cls)
            except Exception as exc:  # noqa: BLE001 - a corrupt message is data, not a crash
                self._warn_once(f'deser:{m.topic}', f"topic '{m.topic}': a message at log time "
                                f'{m.log_time} ns does not deserialize as {m.type} ({exc}); '
                                f'such messages are skipped')
                continue
            yield m.topic, m.log_time, msg

    # -- internals ------------------------------------------------------------------------------
    def _warn(self, text: str) -> None:
        if text not in self.warnings:  # a second pass over the file finds the same things
            self.warnings.append(text)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self._warn(text)

    def _message_class(self, channel: ChannelInfo):
        if channel.message_encoding != 'cdr':
            self._warn_once(f'enc:{channel.topic}', f"topic '{channel.topic}': message encoding "
                            f"'{channel.message_encoding}' is not cdr; its messages are skipped")
            return False
        from .types import UnknownMessageType, message_class
        try:
            return message_class(channel.type)
        except (UnknownMessageType, ValueError) as exc:
            self._warn_once(f'type:{channel.topic}', f"topic '{channel.topic}': message type "
                            f"'{channel.type}' is not installed ({exc}); its messages are "
                            f"skipped")
            return False

    def _read_metadata_yaml(self) -> dict | None:
        meta = self.bag_dir / 'metadata.yaml'
        if not meta.is_file():
            self._warn(f"no metadata.yaml in '{self.bag_dir}' (the bag was not closed; "
                       f"`scripts/bag repair {self.bag_dir}` rebuilds it)")
            return None
        try:
            return yaml.safe_load(meta.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
        except (yaml.YAMLError, TypeError, KeyError, OSError) as exc:
            self._warn(f"'{meta}' is not a rosbag2 metadata file ({exc}); ignored")
            return None

    def _map(self):
        f = open(self.mcap_path, 'rb')
        try:
            if self.size == 0:
                return f, b''
            return f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError):
            return f, f.read()

    def _records(self, buf, start: int, end: int, stop_at_data_end: bool = True,
                 where: str = 'file') -> Iterator[tuple[int, int, int, bytes]]:
        """``(offset, opcode, length, body)`` of complete records in ``buf[start:end]``."""
        pos = start
        while pos < end:
            if pos + 9 > end:
                self.truncated = True
                self._warn(f"'{self.mcap_path}' is truncated: it ends at byte {end} inside a "
                           f'record header at byte {pos}; what follows is lost')
                return
            opcode, length = _RECORD_HEADER.unpack_from(buf, pos)
            body_start = pos + 9
            if body_start + length > end:
                self.truncated = True
                name = Opcode(opcode).name if opcode in Opcode._value2member_map_ else opcode
                self._warn(f"'{self.mcap_path}' is truncated: a {name} record at byte {pos} needs "
                           f'{length} bytes, only {end - body_start} are there; it and what '
                           f'follows are lost')
                return
            yield pos, opcode, length, bytes(buf[body_start:body_start + length])
            pos = body_start + length
            if opcode == Opcode.FOOTER or (stop_at_data_end and opcode == Opcode.DATA_END):
                return
        if where == 'file':
            self.truncated = True
            self._warn(f"'{self.mcap_path}' ends at byte {end} without a footer (the writer "
                       f'did not finish it: recorder killed?); read up to there')

    def _read_summary(self) -> None:
        if self.size < len(MAGIC) * 2 + _FOOTER_SIZE:
            return
        f, buf = self._map()
        try:
            if bytes(buf[self.size - 8:]) != MAGIC:
                return
            footer_at = self.size - 8 - _FOOTER_SIZE
            opcode, length = _RECORD_HEADER.unpack_from(buf, footer_at)
            if opcode != Opcode.FOOTER or length != _FOOTER_SIZE - 9:
                return
            summary_start, _offsets, summary_crc = struct.unpack_from('<QQI', buf, footer_at + 9)
            if summary_start == 0 or not (len(MAGIC) <= summary_start <= footer_at):
                return
            if summary_crc:
                crc = zlib.crc32(buf[summary_start:footer_at + 9 + 16])
                if crc != summary_crc:
                    self._warn(f"'{self.mcap_path}': summary CRC mismatch; scanning the file")
                    return
            counts, stats = {}, None
            for _pos, op, _length, body in self._records(buf, summary_start, footer_at,
                                                         stop_at_data_end=False,
                                                         where='summary'):
                stream = ReadDataStream(BytesIO(body))
                if op == Opcode.SCHEMA:
                    self._add_schema(Schema.read(stream))
                elif op == Opcode.CHANNEL:
                    self._add_channel(Channel.read(stream))
                elif op == Opcode.STATISTICS:
                    stats = Statistics.read(stream)
            if stats is not None:
                counts = dict(stats.channel_message_counts)
                self._counts = counts
                self._stats_counts = dict(counts)
                if stats.message_count:
                    self._start, self._end = stats.message_start_time, stats.message_end_time
            self.has_summary = True
        except (struct.error, ValueError, UnicodeDecodeError):
            self._schemas.clear()
            self._channels.clear()
            self._counts = None
        finally:
            if isinstance(buf, mmap.mmap):
                buf.close()
            f.close()

    def _add_schema(self, schema: Schema) -> None:
        self._schemas[schema.id] = schema

    def _add_channel(self, channel: Channel) -> None:
        if channel.id in self._channels:
            return
        schema = self._schemas.get(channel.schema_id)
        self._channels[channel.id] = ChannelInfo(
            id=channel.id, topic=channel.topic,
            type=schema.name if schema is not None else '',
            message_encoding=channel.message_encoding,
            schema_encoding=schema.encoding if schema is not None else '',
            schema_data=schema.data if schema is not None else b'',
            metadata=dict(channel.metadata))

    def _scan_messages(self) -> Iterator[Message]:
        """Linear pass over the data section; schemas and channels are learnt on the way."""
        f, buf = self._map()
        try:
            for pos, opcode, length, body in self._records(buf, len(MAGIC), self.size):
                try:
                    if opcode == Opcode.CHUNK:
                        try:
                            chunk = Chunk.read(ReadDataStream(BytesIO(body)))
                            records = breakup_chunk(chunk, validate_crc=self.validate_crcs)
                        except Exception as exc:  # noqa: BLE001 - corrupt chunk: skip, go on
                            self._warn(f"'{self.mcap_path}': the chunk at byte {pos} is "
                                       f'unreadable ({exc}); its messages are skipped')
                            continue
                        for record in records:
                            if isinstance(record, Message):
                                yield record
                            elif isinstance(record, Schema):
                                self._add_schema(record)
                            elif isinstance(record, Channel):
                                self._add_channel(record)
                    elif opcode == Opcode.MESSAGE:
                        yield Message.read(ReadDataStream(BytesIO(body)), length)
                    elif opcode == Opcode.SCHEMA:
                        self._add_schema(Schema.read(ReadDataStream(BytesIO(body))))
                    elif opcode == Opcode.CHANNEL:
                        self._add_channel(Channel.read(ReadDataStream(BytesIO(body))))
                    elif opcode == Opcode.METADATA:
                        record = Metadata.read(ReadDataStream(BytesIO(body)))
                        self.metadata_records[record.name] = dict(record.metadata)
                except (struct.error, ValueError, UnicodeDecodeError) as exc:
                    self._warn(f"'{self.mcap_path}': the record at byte {pos} is corrupt "
                               f'({exc}); skipped')
                if opcode == Opcode.DATA_END and not self.has_summary:
                    self.truncated = True
                    self._warn(f"'{self.mcap_path}': the data section is complete but the "
                               f'summary and footer are missing or damaged (file cut short)')
        finally:
            if isinstance(buf, mmap.mmap):
                buf.close()
            f.close()

    def _ensure_channels(self) -> None:
        if not self.has_summary and self._counts is None:
            self._full_scan()

    def _ensure_stats(self) -> None:
        if self._counts is None:
            self._full_scan()

    def _full_scan(self) -> None:
        counts: dict[int, int] = {}
        start = end = None
        for message in self._scan_messages():
            counts[message.channel_id] = counts.get(message.channel_id, 0) + 1
            t = message.log_time
            if start is None or t < start:
                start = t
            if end is None or t > end:
                end = t
        self._counts = counts
        self._start, self._end = start, end
