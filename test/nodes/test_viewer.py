"""viewer as a real process: the test plays the graph (/joint_states, /odom, /zmp,
/ground_truth/cop, /com, /support_polygon, /planned_path) and connects to the viewer's Foxglove
WebSocket server as the Foxglove app does (subprotocol foxglove.sdk.v1: serverInfo, advertise,
subscribe, binary message data), decoding each channel with the protobuf schema it advertises.
Checked: every link is drawn where the nominal model's forward kinematics of the published joint
state puts it, odom -> base_link is the published /odom pose, the markers are where their topics
say, and the viewer's readers are best-effort (they never make a writer wait) and its threads
are SCHED_IDLE (any thread of the loop preempts them)."""
import math
import os
import re
import time
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, PointStamped, PolygonStamped, PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.qos import QoSReliabilityPolicy
from sensor_msgs.msg import JointState

from zmp_mm_control.core.model import JOINT_NAMES, RobotModel
from zmp_mm_control.paths import urdf_path
from zmp_mm_control.view.client import SUBPROTOCOL, FoxgloveClient

ARM = np.array([0.4, -0.6, 0.3, 1.2, -0.5, 0.9, 0.2])
WHEELS = np.array([1.3, -0.7])
BASE = (1.5, -0.4, 0.01)                          # odom position [m]
YAW, PITCH = 0.7, 0.05                            # a slightly tilted base: the full 3-D pose
STAMP_NS = 12_345_000_000
ZMP = (0.213, -0.031, 0.0)
COP = (1.62, -0.33, 0.0)
COM = (0.18, 0.02, 0.61)
POLYGON = [(0.0, 0.25, 0.0), (0.45, 0.15, 0.0), (0.45, -0.15, 0.0), (0.0, -0.25, 0.0)]
PATH = [(1.0 + 0.01 * i, 0.2 * math.sin(0.05 * i), 0.9) for i in range(300)]
TOL = 1e-9                                        # [m] doubles all the way (protobuf double)
WANTED = ('/tf', '/view/robot', '/view/zmp', '/view/cop', '/view/com', '/view/support_polygon',
          '/view/planned_path')


def stamp(ns):
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def base_quaternion():
    R = pin.rpy.rpyToMatrix(0.0, PITCH, YAW)
    q = pin.Quaternion(R)
    return R, (q.x, q.y, q.z, q.w)


def graph_messages():
    js = JointState()
    js.header.stamp = stamp(STAMP_NS)
    js.name = list(JOINT_NAMES)
    js.position = [float(a) for a in ARM] + [float(w) for w in WHEELS]
    od = Odometry()
    od.header.stamp = stamp(STAMP_NS)
    od.header.frame_id, od.child_frame_id = 'odom', 'base_link'
    od.pose.pose.position.x, od.pose.pose.position.y, od.pose.pose.position.z = BASE
    o = od.pose.pose.orientation
    o.x, o.y, o.z, o.w = base_quaternion()[1]
    points = {}
    for topic, xyz, frame in (('/zmp', ZMP, 'base_link'), ('/ground_truth/cop', COP, 'odom'),
                              ('/com', COM, 'base_link')):
        m = PointStamped()
        m.header.stamp, m.header.frame_id = stamp(STAMP_NS), frame
        m.point.x, m.point.y, m.point.z = xyz
        points[topic] = m
    poly = PolygonStamped()
    poly.header.frame_id = 'base_link'
    poly.polygon.points = [Point32(x=x, y=y, z=z) for x, y, z in POLYGON]
    path = Path()
    path.header.frame_id = 'odom'
    for x, y, z in PATH:
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = x, y, z
        ps.pose.orientation.w = 1.0
        path.poses.append(ps)
    return js, od, points, poly, path


def urdf_visuals():
    """link -> (kind, link_T_visual) read from the URDF here, independently of the viewer."""
    out = {}
    for link in ET.fromstring(urdf_path().read_text()).findall('link'):
        visual = link.find('visual')
        if visual is None:
            continue
        origin = visual.find('origin')
        T = np.eye(4)
        T[:3, :3] = pin.rpy.rpyToMatrix(*map(float, origin.get('rpy').split()))
        T[:3, 3] = [float(v) for v in origin.get('xyz').split()]
        out[link.get('name')] = (visual.find('geometry')[0].tag, T)
    return out


def ns_of(ts):
    return ts.seconds * 10**9 + ts.nanos       # google.protobuf.Timestamp


def matrix(pose):
    o = pose.orientation
    T = np.eye(4)
    T[:3, :3] = pin.Quaternion(o.w, o.x, o.y, o.z).normalized().toRotationMatrix()
    T[:3, 3] = pose.position.x, pose.position.y, pose.position.z
    return T


def wait_for_url(node, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = re.search(r'live view at (ws://\S+:\d+)', node.log_text())
        if found:
            return found.group(1)
        assert node.alive(), f'viewer exited:\n{node.log_text()[-3000:]}'
        time.sleep(0.1)
    raise AssertionError(f'viewer printed no URL in {timeout} s:\n{node.log_text()[-3000:]}')


def complete(latest):
    return all(t in latest for t in WANTED) and \
        len(latest['/view/planned_path'].entities[0].lines[0].points) == len(PATH)


def test_viewer_draws_robot_and_markers(graph, probe):
    viewer = graph.start('viewer', params={'port': 0, 'rate': 30.0})
    js, od, points, poly, path = graph_messages()
    pubs = {'/joint_states': probe.publisher('/joint_states', JointState),
            '/odom': probe.publisher('/odom', Odometry),
            **{t: probe.publisher(t, PointStamped) for t in points}}
    probe.publisher('/support_polygon', PolygonStamped, depth=1, latched=True).publish(poly)
    probe.publisher('/planned_path', Path, depth=1, latched=True).publish(path)
    url = wait_for_url(viewer)
    assert url.startswith('ws://localhost:')
    client = FoxgloveClient(url.replace('localhost', '127.0.0.1')).start()
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not complete(client.latest) and client.error is None:
            pubs['/joint_states'].publish(js)
            pubs['/odom'].publish(od)
            for topic, msg in points.items():
                pubs[topic].publish(msg)
            probe.spin_for(0.02)
        # the viewer's readers of the per-tick topics: best-effort, never a reason to wait
        for topic in ('/joint_states', '/odom', '/zmp', '/ground_truth/cop', '/com'):
            infos = [i for i in probe.node.get_subscriptions_info_by_topic(topic)
                     if i.node_name.startswith('viewer')]
            assert infos, f'no viewer subscription on {topic}'
            assert all(i.qos_profile.reliability == QoSReliabilityPolicy.BEST_EFFORT
                       for i in infos), (topic, [i.qos_profile for i in infos])
        # it yields the CPU to the loop: every thread of it (DDS, the server's) is SCHED_IDLE
        tids = [int(t) for t in os.listdir(f'/proc/{viewer.pid}/task')]
        assert len(tids) > 3
        assert {os.sched_getscheduler(t) for t in tids} == {os.SCHED_IDLE}
    finally:
        client.stop()
    assert client.error is None, f'{client.error!r}\n{viewer.log_text()[-3000:]}'
    assert client.subprotocol == SUBPROTOCOL
    missing = [t for t in WANTED if t not in client.latest]
    assert not missing, (f'never received {missing}; advertised {list(client.advertised)}\n'
                         f'{viewer.log_text()[-2000:]}')
    for topic in WANTED:
        assert client.advertised[topic]['schemaName'] == (
            'foxglove.FrameTransforms' if topic == '/tf' else 'foxglove.SceneUpdate')

    # --- the robot: every link's shape where FK of the published joint state puts it -------
    model = RobotModel.from_urdf()
    q = np.r_[0.0, 0.0, 0.0, ARM]          # base at the origin: placements in base_link
    visuals = urdf_visuals()
    robot = client.latest['/view/robot']
    entities = {e.id: e for e in robot.entities}
    assert set(entities) == {f'link/{n}' for n in visuals}
    for link, (kind, link_T_visual) in visuals.items():
        e = entities[f'link/{link}']
        assert e.frame_id == 'base_link' and ns_of(e.timestamp) == STAMP_NS
        prims = {'box': e.cubes, 'cylinder': e.cylinders, 'sphere': e.spheres}[kind]
        assert len(prims) == 1, (link, e)
        expected = model.frame_placement(q, link).homogeneous @ link_T_visual
        if link.endswith('wheel_link'):    # turned about its axle (y) by its joint angle
            angle = WHEELS[0 if link.startswith('left') else 1]
            spin = np.eye(4)
            spin[:3, :3] = pin.exp3(np.array([0.0, angle, 0.0]))
            expected = model.frame_placement(q, link).homogeneous @ spin @ link_T_visual
        got = matrix(prims[0].pose)
        np.testing.assert_allclose(got[:3, 3], expected[:3, 3], atol=TOL, err_msg=link)
        np.testing.assert_allclose(got[:3, :3], expected[:3, :3], atol=1e-9, err_msg=link)
    tool = matrix(entities['link/ee_link'].spheres[0].pose)[:3, 3]
    np.testing.assert_allclose(tool, model.ee_placement(q).translation, atol=TOL)
    # the arm is really posed (not the home pose): the tool is far from where zeros put it
    assert np.linalg.norm(tool - model.ee_placement(np.zeros(10)).translation) > 0.2

    # --- frames: odom -> base_link is /odom (REP 105), base_link -> links is FK -----------
    tf = {(t.parent_frame_id, t.child_frame_id): t for t in client.latest['/tf'].transforms}
    base = tf[('odom', 'base_link')]
    assert ns_of(base.timestamp) == STAMP_NS
    np.testing.assert_allclose([base.translation.x, base.translation.y, base.translation.z],
                               BASE, atol=TOL)
    R, _ = base_quaternion()
    r = base.rotation
    np.testing.assert_allclose(pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix(), R,
                               atol=1e-9)
    ee = tf[('base_link', 'ee_link')]
    np.testing.assert_allclose([ee.translation.x, ee.translation.y, ee.translation.z],
                               model.ee_placement(q).translation, atol=TOL)
    assert {c for p, c in tf if p == 'base_link'} >= {f'arm_link_{i}' for i in range(1, 8)}

    # --- markers: where their topics say, in their frames ----------------------------------
    for topic, xyz, frame in (('/view/zmp', ZMP, 'base_link'), ('/view/cop', COP, 'odom'),
                              ('/view/com', COM, 'base_link')):
        e = client.latest[topic].entities[0]
        assert e.frame_id == frame, topic
        p = e.spheres[0].pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], xyz, atol=TOL, err_msg=topic)
    com_line = client.latest['/view/com'].entities[0].lines[0].points
    assert (com_line[-1].x, com_line[-1].y, com_line[-1].z) == (COM[0], COM[1], 0.0)
    poly_e = client.latest['/view/support_polygon'].entities[0]
    assert poly_e.frame_id == 'base_link'
    got = [(p.x, p.y, p.z) for p in poly_e.lines[0].points]
    np.testing.assert_allclose(got, POLYGON, atol=1e-6)    # Point32: float32 on the wire
    path_e = client.latest['/view/planned_path'].entities[0]
    assert path_e.frame_id == 'odom'
    np.testing.assert_allclose([(p.x, p.y, p.z) for p in path_e.lines[0].points], PATH,
                               atol=TOL)


def test_viewer_refuses_bad_rate(graph):
    viewer = graph.start('viewer', params={'port': 0, 'rate': -5.0})
    deadline = time.monotonic() + 60.0
    while viewer.alive() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not viewer.alive(), 'viewer kept running with rate = -5'
    assert viewer.popen.returncode == 2
    assert "parameter 'rate'" in viewer.log_text(), viewer.log_text()[-2000:]


def test_viewer_names_bad_joint_states_and_keeps_running(graph, probe):
    viewer = graph.start('viewer', params={'port': 0})
    url = wait_for_url(viewer)
    js, od, _, _, _ = graph_messages()
    js.name, js.position = js.name[:5], js.position[:5]          # arm_joint_6, 7 missing
    pub_js = probe.publisher('/joint_states', JointState)
    pub_od = probe.publisher('/odom', Odometry)
    client = FoxgloveClient(url.replace('localhost', '127.0.0.1')).start()
    try:
        reason = "/joint_states lacks positions of ['arm_joint_6', 'arm_joint_7']"
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and reason not in viewer.log_text():
            pub_js.publish(js)
            pub_od.publish(od)
            probe.spin_for(0.02)
        assert reason in viewer.log_text(), viewer.log_text()[-2000:]
        probe.spin_until(lambda: '/tf' in client.latest, 30.0)
    finally:
        client.stop()
    assert viewer.alive()
    assert '/view/robot' not in client.latest          # no robot drawn from a bad state
    tf = {(t.parent_frame_id, t.child_frame_id) for t in client.latest['/tf'].transforms}
    assert tf == {('odom', 'base_link')}                # the base is still placed by /odom
