"""The recorder as a real process: nothing lost, latched topics, clean close, crash bound."""
from __future__ import annotations

import signal

import pytest
import yaml
from bag_helpers import stamp_ns, status_counts, wait_exit, wait_traffic_done
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from zmp_mm_control.bag.reader import BagReader
from zmp_mm_control.bag.repair import repair_bag

TRAFFIC = 'zmp_mm_control.testing.traffic'


def _start_recorder(graph, bag, **params):
    base = {'output': str(bag), 'use_sim_time': True, 'status_period': 0.1,
            'discovery_period': 0.1}
    base.update(params)
    return graph.start('recorder', params=base)


def _latest_status(probe):
    msgs = probe.messages.get('/recorder/status', [])
    return msgs[-1] if msgs else None


def _wait_recorded(probe, expected: dict, timeout: float) -> bool:
    def done():
        status = _latest_status(probe)
        if status is None:
            return False
        counts = status_counts(status)
        return all(counts.get(t, 0) >= n for t, n in expected.items())
    return probe.spin_until(done, timeout)


def _shortfall(probe, expected: dict) -> dict:
    """{topic: (recorded, published)} of the topics the recorder's last status has short."""
    status = _latest_status(probe)
    counts = status_counts(status) if status is not None else {}
    return {t: (counts.get(t, 0), n) for t, n in expected.items() if counts.get(t, 0) < n}


def _bag_counts(bag) -> dict:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']}


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_records_every_message_at_1khz_and_closes_on_signal(graph, probe, tmp_path, sig):
    """9 topics at 1 kHz (publishers RELIABLE depth 1000, as the plant): counts are exact."""
    bag = tmp_path / 'run'
    probe.subscribe('/recorder/status', DiagnosticArray)
    recorder = _start_recorder(graph, bag)
    traffic = graph.start(TRAFFIC, params={'count': 1500, 'rate': 1000.0, 'linger': 60.0})
    published = wait_traffic_done(traffic, 60)
    assert sum(published.values()) == 9 * 1500 + 1
    if not _wait_recorded(probe, published, 30):
        short = _shortfall(probe, published)
        recorder.send(signal.SIGINT)       # close the bag to say which stamps are missing
        wait_exit(recorder, 15)
        topic = next(iter(short))
        got = {stamp_ns(m.header.stamp if hasattr(m, 'header') else m.clock) // 10**6
               for _, _, m in BagReader(bag).messages([topic])}
        missing = sorted(set(range(1, 1501)) - got)
        pytest.fail(f'recorded (of published) {short}; {topic} stamps missing [ms]: '
                    f'{missing[:40]}{" ..." if len(missing) > 40 else ""}\n'
                    f'{recorder.log_text()[-2000:]}')
    traffic.stop()
    recorder.send(sig)
    assert wait_exit(recorder, 15) == 0, recorder.log_text()

    counts = _bag_counts(bag)
    for topic, n in published.items():
        assert counts[topic] == n, topic
    assert counts['/robot_description'] == 1  # latched, published before the recorder matched
    assert '/recorder/status' not in counts

    reader = BagReader(bag)
    assert reader.warnings == [] and reader.has_summary
    assert {t: reader.message_counts()[t] for t in published} == published
    # log time = sim time: the recorder's /clock, not the wall clock
    js = [(t, stamp_ns(m.header.stamp)) for _, t, m in reader.messages(['/joint_states'])]
    assert [s for _, s in js] == [k * 10**6 for k in range(1, 1501)]
    # How far the recorder's /clock lags a message depends on the machine's load (here up to
    # 50+ ticks with other tests running), so only what does not: the log times are sim times
    # (0 .. 1.5 s, not the wall clock's 1.8e18 ns), never ahead of the last tick, in order.
    logs = [t for t, _ in js]
    assert all(0 <= t <= 1500 * 10**6 for t in logs)
    assert logs == sorted(logs)

    # it opens with rosbags and with mcap + mcap_ros2: every schema decodes every message
    store = get_typestore(Stores.EMPTY)
    with RosbagsReader(bag) as rb:
        for conn in rb.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        n = sum(1 for conn, _, raw in rb.messages() if store.deserialize_cdr(raw, conn.msgtype))
        assert n == sum(counts.values())
    with open(bag / 'run_0.mcap', 'rb') as f:
        n = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()])
                .iter_decoded_messages())
    assert n == sum(counts.values())
    latched = reader.offered_qos_profiles('/robot_description')
    assert latched and latched[0]['durability'] == 'transient_local'


def test_burst_as_fast_as_possible_selected_topics(graph, probe, tmp_path):
    """A burst of 1000 ticks on 3 topics, as fast as the publisher goes; 2 of them selected."""
    bag = tmp_path / 'burst'
    probe.subscribe('/recorder/status', DiagnosticArray)
    probe.subscribe('/ground_truth/ee_pose', PoseStamped)  # the topic not recorded
    _start_recorder(graph, bag, topics=['/joint_states', '/odom', '/robot_description'],
                    use_sim_time=False)
    traffic = graph.start(TRAFFIC, params={
        'count': 1000, 'rate': 0.0, 'clock': False, 'depth': 1000, 'linger': 60.0,
        'topics': ['/joint_states', '/odom', '/ground_truth/ee_pose']})
    published = wait_traffic_done(traffic, 60)
    wanted = {t: published[t] for t in ('/joint_states', '/odom', '/robot_description')}
    assert _wait_recorded(probe, wanted, 30), status_counts(_latest_status(probe))
    traffic.stop()
    graph.nodes['recorder'].send(signal.SIGINT)
    assert wait_exit(graph.nodes['recorder'], 15) == 0
    assert _bag_counts(bag) == wanted


def test_sigkill_loses_at_most_the_flush_interval_and_repair_rebuilds(graph, probe, tmp_path):
    bag = tmp_path / 'killed'
    probe.subscribe('/recorder/status', DiagnosticArray)
    recorder = _start_recorder(graph, bag, flush_interval=0.3)
    traffic = graph.start(TRAFFIC, params={
        'count': 5000, 'rate': 1000.0, 'linger': 0.0,
        'topics': ['/joint_states', '/odom', '/zmp']})

    def recorder_time():  # [ns] the recorder's clock (sim time) in its last status
        status = _latest_status(probe)
        return 0 if status is None else stamp_ns(status.header.stamp)
    assert probe.spin_until(lambda: recorder_time() >= 1_500_000_000, 60), recorder.log_text()
    t_status = recorder_time()
    recorder.send(signal.SIGKILL)
    assert wait_exit(recorder, 10) == -signal.SIGKILL
    traffic.stop()

    assert not (bag / 'metadata.yaml').exists()
    reader = BagReader(bag)  # no exception
    stamps = [stamp_ns(m.header.stamp) for _, _, m in reader.messages(['/joint_states'])]
    assert any('footer' in w for w in reader.warnings), reader.warnings
    # everything logged more than flush_interval (+2 ticks) before the status is there, in order
    bound = t_status - 300_000_000 - 2_000_000
    assert stamps[:len(stamps)] == [k * 10**6 for k in range(1, len(stamps) + 1)]
    assert stamps and stamps[-1] >= bound, (stamps[-1], t_status)

    report = repair_bag(bag)
    assert report.counts['/joint_states'] == len(stamps)
    assert (bag / 'metadata.yaml').exists()
    with RosbagsReader(bag) as rb:
        got = {c.topic: c.msgcount for c in rb.connections}
        assert got['/joint_states'] == len(stamps)
        assert sum(1 for _ in rb.messages()) == sum(got.values())
    assert _bag_counts(bag) == got


def test_bad_parameters_exit_non_zero_naming_them(graph, tmp_path):
    (tmp_path / 'exists').mkdir()
    cases = {'flush_interval': {'flush_interval': 2.0, 'output': str(tmp_path / 'a')},
             'output': {'output': str(tmp_path / 'exists')},
             'regex': {'regex': '(', 'output': str(tmp_path / 'b')}}
    nodes = {name: graph.start('recorder', params=params, name=f'recorder_{name}')
             for name, params in cases.items()}
    for name, node in nodes.items():
        assert wait_exit(node, 30) == 2, node.log_text()
        assert f"parameter '{name}'" in node.log_text()
        assert 'Traceback' not in node.log_text()
    assert str(tmp_path / 'exists') in nodes['output'].log_text()
    assert list((tmp_path / 'exists').iterdir()) == []
