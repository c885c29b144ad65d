"""The writer's bags are rosbag2 bags: rosbags and mcap + mcap-ros2-support read them."""
from __future__ import annotations

import pytest
import yaml
from bag_helpers import exact_cdr
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Transform, Twist
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.bag.reader import BagReader
from zmp_mm_control.bag.types import default_qos_dict, message_definition, type_hash
from zmp_mm_control.bag.writer import BagExistsError, BagWriter

RELIABLE = default_qos_dict(reliable=True, depth=100)
LATCHED = default_qos_dict(reliable=True, transient_local=True, depth=1)


def _messages(n: int):
    """(topic, type, log_time_ns, rclpy msg) of a small but varied run."""
    out = []
    for k in range(n):
        t = 5 * 10**9 + k * 10**6  # [ns] 1 kHz from 5 s
        js = JointState(name=[f'arm_joint_{i}' for i in range(1, 8)],
                        position=[0.1 * k + i for i in range(7)], velocity=[0.5] * 7,
                        effort=[float(k)] * 7)
        js.header.stamp.sec, js.header.stamp.nanosec = t // 10**9, t % 10**9
        out.append(('/joint_states', 'sensor_msgs/msg/JointState', t, js))
        odom = Odometry(child_frame_id='base_link')
        odom.header.frame_id = 'odom'
        odom.pose.pose.position.x = 0.001 * k
        odom.pose.covariance[0] = 1e-3
        out.append(('/odom', 'nav_msgs/msg/Odometry', t, odom))
        if k % 10 == 0:
            zmp = PointStamped()
            zmp.point.x, zmp.point.y = 0.01 * k, -0.02
            out.append(('/zmp', 'geometry_msgs/msg/PointStamped', t, zmp))
            status = DiagnosticArray(status=[DiagnosticStatus(
                name='plant', values=[KeyValue(key='tipped', value='false'),
                                      KeyValue(key='mode', value='lockstep')])])
            out.append(('/plant/status', 'diagnostic_msgs/msg/DiagnosticArray', t, status))
    ref = MultiDOFJointTrajectory(joint_names=['ee_link'], points=[
        MultiDOFJointTrajectoryPoint(transforms=[Transform()], velocities=[Twist()],
                                     accelerations=[Twist()])])
    out.append(('/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 5 * 10**9, ref))
    out.insert(0, ('/robot_description', 'std_msgs/msg/String', 5 * 10**9,
                   String(data='<robot name="r"/>')))
    return out


def _write(path, messages, **kwargs):
    with BagWriter(path, **kwargs) as bag:
        for topic, type_name, t, msg in messages:
            bag.add_topic(topic, type_name, [LATCHED if topic == '/robot_description'
                                             else RELIABLE])
            bag.write(topic, t, exact_cdr(msg, type_name))
    return bag


def test_round_trip_with_rosbags_and_mcap_ros2(tmp_path):
    messages = _messages(600)
    path = tmp_path / 'run'
    _write(path, messages, flush_interval_ns=100_000_000)
    counts = {}
    for topic, *_ in messages:
        counts[topic] = counts.get(topic, 0) + 1

    # metadata.yaml as rosbag2 writes it
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['files'][0]['path'] == 'run_0.mcap'
    assert info['message_count'] == len(messages)
    assert info['starting_time']['nanoseconds_since_epoch'] == 5 * 10**9
    assert info['duration']['nanoseconds'] == 599 * 10**6
    by_topic = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert {k: v['message_count'] for k, v in by_topic.items()} == counts
    latched = by_topic['/robot_description']['topic_metadata']['offered_qos_profiles'][0]
    assert latched['durability'] == 'transient_local' and latched['reliability'] == 'reliable'
    assert latched['deadline'] == {'sec': 9223372036, 'nsec': 854775807}

    # rosbags: reads the bag, every schema stored in it decodes every message
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    store = get_typestore(Stores.EMPTY)
    seen = {}
    with RosbagsReader(path) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
        for conn in reader.connections:
            assert conn.msgdef.format.name == 'MSG'
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            assert conn.digest == jazzy.hash_rihs01(conn.msgtype)
            assert conn.digest == by_topic[conn.topic]['topic_metadata']['type_description_hash']
        for conn, t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((t, msg))
    assert {k: len(v) for k, v in seen.items()} == counts
    assert [m.position[3] for _, m in seen['/joint_states']] == pytest.approx(
        [0.1 * k + 3 for k in range(600)])

    # mcap + mcap_ros2: independently, every message decodes with the stored schema
    with open(path / 'run_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == message_definition(schema.name)
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] in (1, 100)
            assert channel.metadata['topic_type_hash'] == type_hash(
                summary.schemas[channel.schema_id].name)
        decoded = {}
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
        assert {k: len(v) for k, v in decoded.items()} == counts
        assert decoded['/plant/status'][3].status[0].values[1].value == 'lockstep'
        assert decoded['/odom'][7].pose.pose.position.x == pytest.approx(0.007)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert yaml.safe_load(meta['rosbag2']['serialized_metadata'])['message_count'] == \
            len(messages)

    # and the package's own reader gives rclpy messages equal to the originals
    reader = BagReader(path)
    assert reader.warnings == []
    got = list(reader.messages())
    assert [(t, lt) for t, lt, _ in got] == [(t, lt) for t, _, lt, _ in messages]
    assert all(m == orig for (_, _, m), (_, _, _, orig) in zip(got, messages, strict=False))


def test_definition_is_rosbag2_full_text():
    text = message_definition('nav_msgs/msg/Odometry')
    sep = '\n' + '=' * 80 + '\n'
    parts = text.split(sep)
    names = [p.split('\n', 1)[0] for p in parts[1:]]
    # depth first, each dependency once, dependencies of one file in sorted order
    assert names == ['MSG: geometry_msgs/PoseWithCovariance', 'MSG: geometry_msgs/Pose',
                     'MSG: geometry_msgs/Point', 'MSG: geometry_msgs/Quaternion',
                     'MSG: geometry_msgs/TwistWithCovariance', 'MSG: geometry_msgs/Twist',
                     'MSG: geometry_msgs/Vector3', 'MSG: std_msgs/Header',
                     'MSG: builtin_interfaces/Time']
    assert parts[0].startswith('# This represents an estimate of a position and velocity')


def test_refuses_to_overwrite(tmp_path):
    path = tmp_path / 'bag'
    _write(path, _messages(3))
    before = (path / 'bag_0.mcap').read_bytes()
    with pytest.raises(BagExistsError) as err:
        BagWriter(path)
    assert str(path) in str(err.value) and 'overwrite' in str(err.value)
    assert (path / 'bag_0.mcap').read_bytes() == before
    (tmp_path / 'empty').mkdir()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'empty')


def test_flush_puts_complete_chunks_on_disk_without_close(tmp_path):
    """Before close, what is older than flush_interval of log time is readable already."""
    bag = BagWriter(tmp_path / 'open', flush_interval_ns=200_000_000)
    bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [RELIABLE])
    data = exact_cdr(JointState(name=['a'], position=[1.0]), 'sensor_msgs/msg/JointState')
    for k in range(1000):  # 1 s at 1 kHz
        bag.write('/joint_states', k * 10**6, data)
    reader = BagReader(tmp_path / 'open')
    times = [t for _, t, _, _ in reader.raw_messages()]
    assert times == [k * 10**6 for k in range(len(times))]
    assert times[-1] >= 999 * 10**6 - 200_000_000
    assert any('without a footer' in w for w in reader.warnings)
    bag.close()
    assert len(list(BagReader(tmp_path / 'open').raw_messages())) == 1000
