"""Rebuild a bag whose recorder was killed: a readable, indexed MCAP file and ``metadata.yaml``.

A SIGKILL leaves ``NAME_0.mcap`` without its summary, index and footer (and maybe half a
chunk at the end) and no ``metadata.yaml``. :func:`repair_bag` reads every complete record
(:class:`~zmp_mm_control.bag.reader.BagReader`), writes them into a new, finished MCAP file
with the same schemas, channels and channel metadata, keeps the damaged file beside it as
``NAME_0.mcap.damaged``, and writes ``metadata.yaml`` from what was recovered.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import CompressionType, Writer

from .reader import BagReader, find_mcap_file
from .types import yaml_lines
from .writer import (
    DEFAULT_CHUNK_SIZE,
    LIBRARY,
    ROS_DISTRO,
    TopicInfo,
    metadata_document,
    write_metadata_file,
)


@dataclass
class RepairReport:
    bag_dir: Path
    mcap_path: Path
    damaged_copy: Path | None
    counts: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    repaired: bool = True

    def summary(self) -> str:
        lines = [f'bag {self.bag_dir}: ' + ('repaired' if self.repaired else 'nothing to repair'),
                 f'  {sum(self.counts.values())} messages on {len(self.counts)} topics '
                 f'in {self.mcap_path.name}']
        if self.damaged_copy is not None:
            lines.append(f'  the damaged file is kept as {self.damaged_copy.name}')
        lines += [f'  warning: {w}' for w in self.warnings]
        return '\n'.join(lines)


def repair_bag(path: str | Path, force: bool = False, keep_damaged: bool = True) -> RepairReport:
    """Repair the bag at `path` (its folder or its ``.mcap``); see the module docstring.

    A bag that is complete already (footer, summary and ``metadata.yaml``) is left alone unless
    `force`. Raises ``FileNotFoundError`` / :class:`~zmp_mm_control.bag.reader.NotMcapError` for
    a path that holds no MCAP bag.
    """
    path = Path(path)
    mcap_path = find_mcap_file(path)
    bag_dir = mcap_path.parent
    reader = BagReader(mcap_path)
    complete = reader.has_summary and not reader.truncated and reader.bag_metadata is not None
    if complete and not force:
        return RepairReport(bag_dir, mcap_path, None, reader.message_counts(),
                            list(reader.warnings), repaired=False)

    tmp = mcap_path.with_name(mcap_path.name + '.repair.tmp')
    topics: dict[int, TopicInfo] = {}
    start = end = None
    with open(tmp, 'wb') as out:
        writer = Writer(out, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library=LIBRARY + ' (repaired)')
        schema_ids: dict[tuple, int] = {}
        channel_ids: dict[int, int] = {}

        def register(channel) -> int:
            key = (channel.type, channel.schema_encoding, channel.schema_data)
            if key not in schema_ids:
                schema_ids[key] = writer.register_schema(
                    name=channel.type, encoding=channel.schema_encoding, data=channel.schema_data)
            channel_ids[channel.id] = writer.register_channel(
                topic=channel.topic, message_encoding=channel.message_encoding,
                schema_id=schema_ids[key], metadata=dict(channel.metadata))
            topics[channel.id] = TopicInfo(
                channel.topic, channel.type, channel.offered_qos_profiles(), channel.type_hash)
            return channel_ids[channel.id]

        for m in reader.raw_records():
            out_id = channel_ids.get(m.channel_id)
            if out_id is None:
                out_id = register(reader._channels[m.channel_id])
            writer.add_message(channel_id=out_id, log_time=m.log_time, data=m.data,
                               publish_time=m.publish_time, sequence=m.sequence)
            topics[m.channel_id].message_count += 1
            start = m.log_time if start is None else min(start, m.log_time)
            end = m.log_time if end is None else max(end, m.log_time)
        # Channels that had no readable message still belong to the bag.
        for channel_id, channel in sorted(reader._channels.items()):
            if channel_id not in channel_ids:
                register(channel)
        ordered = [topics[c] for c in sorted(topics)]
        info = metadata_document(ordered, mcap_path.name, start or 0,
                                 0 if start is None else end - start,
                                 custom_data={'repaired': 'true'})
        writer.flush()
        writer.add_metadata('rosbag2', {'serialized_metadata': '\n'.join(yaml_lines(info)),
                                        'ROS_DISTRO': ROS_DISTRO})
        writer.finish()
        out.flush()
        os.fsync(out.fileno())

    damaged = None
    if keep_damaged:
        damaged = mcap_path.with_name(mcap_path.name + '.damaged')
        n = 2
        while damaged.exists():  # an earlier repair's copy is never overwritten
            damaged = mcap_path.with_name(f'{mcap_path.name}.damaged.{n}')
            n += 1
        os.replace(mcap_path, damaged)
    os.replace(tmp, mcap_path)
    if info['relative_file_paths'] != [mcap_path.name]:  # pragma: no cover - defensive
        raise RuntimeError('metadata names the wrong file')
    write_metadata_file(bag_dir, info)
    return RepairReport(bag_dir, mcap_path, damaged, {t.name: t.message_count for t in ordered},
                        list(reader.warnings))
