"""The reader never raises a traceback on a damaged bag: partial reads with warnings."""
from __future__ import annotations

import shutil
import subprocess
import sys

import pytest
from bag_helpers import exact_cdr
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader as RosbagsReader
from sensor_msgs.msg import JointState

from zmp_mm_control.bag.reader import BagReader, NotMcapError
from zmp_mm_control.bag.repair import repair_bag
from zmp_mm_control.bag.types import default_qos_dict
from zmp_mm_control.bag.writer import BagWriter

N = 2000  # [messages] 2 s at 1 kHz


def _bag(path, flush_ns=100_000_000, unknown=False):
    with BagWriter(path, flush_interval_ns=flush_ns) as bag:
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [default_qos_dict()])
        if unknown:
            bag.add_topic('/mystery', 'foo_msgs/msg/Bar', [default_qos_dict()],
                          type_description_hash='', definition='float64 x\n')
        for k in range(N):
            msg = JointState(name=['j'], position=[float(k)])
            bag.write('/joint_states', k * 10**6, exact_cdr(msg, 'sensor_msgs/msg/JointState'))
            if unknown and k % 100 == 0:
                bag.write('/mystery', k * 10**6, b'\x00\x01\x00\x00' + bytes(8))
    return path


def _truncated_copy(src, dst, keep: int):
    dst.mkdir()
    data = (src / f'{src.name}_0.mcap').read_bytes()
    (dst / f'{dst.name}_0.mcap').write_bytes(data[:keep])
    return dst, len(data)


@pytest.mark.parametrize('fraction', [0.05, 0.3, 0.5, 0.77, 0.999])
def test_truncated_file_reads_a_prefix_with_warnings(tmp_path, fraction):
    src = _bag(tmp_path / 'full')
    size = (src / 'full_0.mcap').stat().st_size
    bag, _ = _truncated_copy(src, tmp_path / 'cut', int(size * fraction))
    reader = BagReader(bag)
    got = [msg.position[0] for _, _, msg in reader.messages()]
    assert got == [float(k) for k in range(len(got))]  # a prefix, nothing skipped in it
    assert reader.truncated
    assert any('truncated' in w or 'without a footer' in w for w in reader.warnings)
    assert any('metadata.yaml' in w for w in reader.warnings)
    assert reader.message_counts().get('/joint_states', 0) == len(got)
    if fraction >= 0.5:
        # chunks of 0.1 s: at most the chunk cut in half (and the summary) is lost
        assert len(got) >= N * fraction - 150


def test_truncated_then_repaired_opens_with_rosbags(tmp_path):
    src = _bag(tmp_path / 'full')
    size = (src / 'full_0.mcap').stat().st_size
    bag, _ = _truncated_copy(src, tmp_path / 'cut', int(size * 0.6))
    readable = len(list(BagReader(bag).raw_messages()))
    report = repair_bag(bag)
    assert report.counts == {'/joint_states': readable}
    assert (bag / 'cut_0.mcap.damaged').stat().st_size == int(size * 0.6)
    with RosbagsReader(bag) as reader:
        assert reader.message_count == readable
        assert [c.topic for c in reader.connections] == ['/joint_states']
    again = BagReader(bag)
    assert again.has_summary and not again.truncated and again.warnings == []
    assert not repair_bag(bag).repaired  # complete now: left alone


def test_not_mcap_is_a_clear_error(tmp_path):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'bag_0.mcap').write_text('this is not a bag\n')
    with pytest.raises(NotMcapError, match='not an MCAP file'):
        BagReader(tmp_path / 'bag')
    with pytest.raises(FileNotFoundError, match='does not exist'):
        BagReader(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(FileNotFoundError, match='no .mcap file'):
        BagReader(tmp_path / 'empty')
    for args in (['info', str(tmp_path / 'bag')], ['info', str(tmp_path / 'nothing')],
                 ['repair', str(tmp_path / 'bag')]):
        run = subprocess.run([sys.executable, '-m', 'zmp_mm_control.cli.bag', *args],
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 1
        assert 'Traceback' not in run.stderr and 'error:' in run.stderr


def test_unknown_type_is_skipped_with_a_warning(tmp_path):
    bag = _bag(tmp_path / 'bag', unknown=True)
    reader = BagReader(bag)
    assert reader.topics() == {'/joint_states': 'sensor_msgs/msg/JointState',
                               '/mystery': 'foo_msgs/msg/Bar'}
    topics = [topic for topic, _, _ in reader.messages()]
    assert topics.count('/joint_states') == N and '/mystery' not in topics
    assert len([w for w in reader.warnings if 'foo_msgs/msg/Bar' in w]) == 1
    raw = [r for r in reader.raw_messages(['/mystery'])]
    assert len(raw) == N // 100 and raw[0][3] == 'foo_msgs/msg/Bar'


def test_corrupt_chunk_is_skipped_and_reading_goes_on(tmp_path):
    src = _bag(tmp_path / 'full')
    bag = tmp_path / 'bad'
    shutil.copytree(src, bag)
    (bag / 'full_0.mcap').rename(bag / 'bad_0.mcap')
    (bag / 'metadata.yaml').unlink()
    with open(bag / 'bad_0.mcap', 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 10
    bad = chunks[len(chunks) // 2]
    data = bytearray((bag / 'bad_0.mcap').read_bytes())
    middle = bad.chunk_start_offset + bad.chunk_length // 2
    data[middle:middle + 16] = bytes(16)  # inside the compressed data of one chunk
    (bag / 'bad_0.mcap').write_bytes(bytes(data))
    reader = BagReader(bag, validate_crcs=True)
    got = [msg.position[0] for _, _, msg in reader.messages()]
    assert 0 < len(got) < N
    assert got[-1] == float(N - 1)  # the chunks after the bad one are read
    assert len(got) >= N - 2 * N // len(chunks)  # only the bad chunk is lost
    assert any('unreadable' in w for w in reader.warnings)
