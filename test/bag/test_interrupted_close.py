"""A Ctrl-C in the middle of a bag write: the closed bag's counts still agree (and bag info says
which counts differ, by topic, when they do not)."""
from __future__ import annotations

import os
import signal

import mcap._chunk_builder
import pytest
import yaml

from zmp_mm_control.bag import interrupts
from zmp_mm_control.bag.reader import BagReader
from zmp_mm_control.bag.types import default_qos_dict
from zmp_mm_control.bag.writer import BagWriter
from zmp_mm_control.cli import bag as bag_cli

TOPICS = ('/a', '/b')
N = 200                  # messages per topic
INTERRUPT_AT = 137       # the chunk builder call during which SIGINT arrives


@pytest.fixture
def restore_sigint():
    saved = signal.getsignal(signal.SIGINT)
    yield
    signal.signal(signal.SIGINT, saved)
    interrupts.GUARD.pending = False


def _cdr(i: int) -> bytes:
    return b'\x00\x01\x00\x00' + i.to_bytes(4, 'little') + bytes(8)


def _metadata_counts(bag) -> dict:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']}


def _record_with_sigint(bag, monkeypatch) -> int:
    """Write N messages per topic the way the recorder does (a KeyboardInterrupt leaves the
    loop, then the bag is closed); SIGINT is sent while mcap adds message INTERRUPT_AT to its
    chunk, after its statistics counted it. Returns how many writes were started."""
    original = mcap._chunk_builder.ChunkBuilder.add_message
    calls = {'n': 0}

    def add_message(self, message):
        calls['n'] += 1
        if calls['n'] == INTERRUPT_AT:
            os.kill(os.getpid(), signal.SIGINT)   # Python runs its handler right after this
        return original(self, message)

    monkeypatch.setattr(mcap._chunk_builder.ChunkBuilder, 'add_message', add_message)
    writer = BagWriter(bag)
    for topic in TOPICS:
        writer.add_topic(topic, 'std_msgs/msg/Header', [default_qos_dict()])
    started = 0
    try:
        for i in range(N):
            for topic in TOPICS:
                started += 1
                writer.write(topic, 1_000_000 * (i + 1), _cdr(i))
    except KeyboardInterrupt:
        pass
    writer.close()
    return started


def test_sigint_during_a_write_leaves_counts_that_agree(tmp_path, monkeypatch, restore_sigint):
    assert interrupts.defer_sigint_during_writes()     # what the recorder does at start
    bag = tmp_path / 'run'
    started = _record_with_sigint(bag, monkeypatch)
    assert started < 2 * N, 'the SIGINT did not stop the writing'
    reader = BagReader(bag)
    scanned = reader.scanned_counts()
    stats = reader.statistics_counts()
    meta = _metadata_counts(bag)
    assert stats == scanned, f'MCAP statistics {stats} vs the file {scanned}'
    assert meta == scanned, f'metadata.yaml {meta} vs the file {scanned}'
    # the KeyboardInterrupt came once the interrupted message was written: it is in the file
    assert sum(scanned.values()) == started == INTERRUPT_AT, (scanned, started)


def test_sigint_outside_a_write_still_interrupts(restore_sigint):
    assert interrupts.defer_sigint_during_writes()
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):    # the handler runs at the next bytecode boundary
            pass


def test_bag_info_names_each_topic_whose_counts_differ(tmp_path, capsys):
    bag = tmp_path / 'run'
    with BagWriter(bag) as writer:
        for topic in TOPICS:
            writer.add_topic(topic, 'std_msgs/msg/Header', [default_qos_dict()])
        for i in range(10):
            for topic in TOPICS:
                writer.write(topic, 1_000_000 * (i + 1), _cdr(i))
    meta_path = bag / 'metadata.yaml'
    text = meta_path.read_text()
    doc = yaml.safe_load(text)
    for entry in doc['rosbag2_bagfile_information']['topics_with_message_count']:
        if entry['topic_metadata']['name'] == '/b':
            entry['message_count'] = 11
    meta_path.write_text(yaml.safe_dump(doc))
    assert bag_cli.main(['info', str(bag)]) == 0
    out = capsys.readouterr().out
    lines = [line.strip() for line in out.splitlines()]
    assert any('message counts differ on 1 topic' in line for line in lines), out
    assert '/b: 11 / 10 / 10 (metadata.yaml wrong; the file holds 10)' in lines, out
    assert not any(line.startswith('/a:') for line in lines), out
    assert len(out) < 2000, out      # no dump of every topic's count


ROS_SCRIPT = r'''
import os, signal, sys, time
import rclpy
from zmp_mm_control.bag import interrupts
rclpy.init()
assert interrupts.defer_sigint_during_writes()
interrupts.GUARD.depth += 1            # inside a bag write
os.kill(os.getpid(), signal.SIGINT)
for _ in range(1000):
    pass
print('deferred', interrupts.GUARD.pending, flush=True)
deadline = time.monotonic() + 5
while rclpy.ok() and time.monotonic() < deadline:
    time.sleep(0.01)
print('rclpy shut down', not rclpy.ok(), flush=True)
interrupts.GUARD.depth -= 1
try:
    interrupts.leave()
except KeyboardInterrupt:
    print('raised after the write', flush=True)
'''


def test_rclpy_still_shuts_down_on_sigint_and_the_interrupt_follows_the_write(ros_domain):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, '-c', ROS_SCRIPT], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines() == ['deferred True', 'rclpy shut down True',
                                       'raised after the write'], out.stdout + out.stderr
