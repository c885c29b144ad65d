"""/tf and /tf_static in every bag: the nominal model's link poses against the plant's.

In process: the link transforms of core/link_poses.py, chained from odom, against PyBullet's
link frames of the plant's true robot (model errors: masses, inertias, a payload; the same
kinematics), after it moved under random torques. Through the graph: a recorded 2 s run,
opened with rosbags; every state stamp has every link, and the chain odom -> ... -> ee_link is
/ground_truth/ee_pose of the same stamp.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from zmp_mm_control.bag.tf import TF_TYPE_HASH, serialize_tf, tf_definition
from zmp_mm_control.core.link_poses import LinkPoses, Transform
from zmp_mm_control.core.model import JOINT_NAMES
from zmp_mm_control.graph import GraphOptions, start_graph
from zmp_mm_control.paths import urdf_path
from zmp_mm_control.sim.model_errors import ModelErrors, apply_model_errors
from zmp_mm_control.sim.world import PlantConfig, World

JAZZY = get_typestore(Stores.ROS2_JAZZY)
POSITION_MARGIN = 1e-6     # [m] the same kinematics, float64 on both sides
ANGLE_MARGIN = 1e-6        # [rad]
# [s sim time] of the recorded run: the goal starts when it arrives, which on a loaded machine
# was after 1 s once and after 2 s in CI (the recorder matched the goal's writer late) and the
# tool never moved
DURATION = 5.0


def _se3(translation, rotation_xyzw) -> pin.SE3:
    x, y, z, w = rotation_xyzw
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.asarray(translation))


def _errors(a: pin.SE3, b: pin.SE3) -> tuple[float, float]:
    d = a.actInv(b)
    return float(np.linalg.norm(d.translation)), float(np.linalg.norm(pin.log3(d.rotation)))


def test_tf_schema_and_cdr_are_what_rosbags_knows():
    assert JAZZY.hash_rihs01('tf2_msgs/msg/TFMessage') == TF_TYPE_HASH
    store = get_typestore(Stores.EMPTY)
    from rosbags.typesys import get_types_from_msg
    types = {}
    for block in tf_definition().split('=' * 80 + '\n'):
        if block.startswith('MSG: '):
            name, text = block[5:].split('\n', 1)
        else:
            name, text = 'tf2_msgs/msg/TFMessage', block
        types.update(get_types_from_msg(text, name))
    store.register(types)
    t = [Transform('odom', 'base_link', (1.0, -2.0, 0.1), (0.0, 0.0, 0.6, 0.8)),
         Transform('arm_link_6', 'arm_link_7', (0.0, 0.0, 0.08), (0.1, 0.2, 0.3, 0.9))]
    msg = store.deserialize_cdr(serialize_tf(12_345_678_901, t), 'tf2_msgs/msg/TFMessage')
    assert [m.child_frame_id for m in msg.transforms] == ['base_link', 'arm_link_7']
    assert msg.transforms[1].header.frame_id == 'arm_link_6'
    assert (msg.transforms[0].header.stamp.sec, msg.transforms[0].header.stamp.nanosec) == \
        (12, 345_678_901)
    r = msg.transforms[1].transform.rotation
    assert (r.x, r.y, r.z, r.w) == (0.1, 0.2, 0.3, 0.9)
    assert msg.transforms[0].transform.translation.y == -2.0


def _chain(transforms: dict[str, tuple[str, pin.SE3]], link: str) -> pin.SE3:
    """odom_T_link from {child: (parent, parent_T_child)}."""
    placement = pin.SE3.Identity()
    while link != 'odom':
        parent, t = transforms[link]
        placement = t * placement
        link = parent
    return placement


def test_link_transforms_match_the_plants_link_frames():
    nominal = urdf_path().read_text()
    poses = LinkPoses(nominal)
    world = World(apply_model_errors(nominal, ModelErrors.default()), PlantConfig())
    rng = np.random.default_rng(3)
    try:
        world.reset()
        worst, checked = (0.0, 0.0), set()
        for _ in range(4):
            effort = rng.uniform(-1, 1, len(JOINT_NAMES)) * np.array(
                [40, 40, 20, 20, 10, 5, 4, 20, 20])
            for _ in range(150):
                state = world.step(effort)
            tree = {t.child: (t.parent, _se3(t.translation, t.rotation))
                    for t in poses.static_transforms()
                    + poses.moving_transforms(JOINT_NAMES, state.position)}
            tree[poses.root] = ('odom', _se3(state.base_position, state.base_orientation))
            assert set(tree) == set(poses.links)
            for link in poses.links[1:]:     # the true robot's payload link is no nominal one
                ls = p.getLinkState(world.robot, world.link_index[link], computeForwardKinematics=1,
                                    physicsClientId=world.client)
                dp, da = _errors(_chain(tree, link), _se3(ls[4], ls[5]))
                checked.add(link)
                assert dp < POSITION_MARGIN and da < ANGLE_MARGIN, (link, dp, da)
                worst = (max(worst[0], dp), max(worst[1], da))
        print(f'worst link error vs PyBullet: {worst[0]:.2e} m, {worst[1]:.2e} rad')
        assert checked == set(poses.links) - {poses.root}   # the root: the base pose itself
        # the robot moved: the test compared more than the home pose
        assert np.ptp(state.position[:7]) > 0.1
    finally:
        world.close()


def _stamp(header) -> int:
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def _goal_ahead(start, dx: float):
    """A one-waypoint tool goal `dx` [m] ahead of the pose `start` (a geometry_msgs Transform)."""
    from geometry_msgs.msg import Transform as TransformMsg
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    goal = MultiDOFJointTrajectory()
    goal.header.frame_id = 'odom'
    goal.joint_names = ['ee_link']
    target = TransformMsg()
    target.translation.x = start.translation.x + dx
    target.translation.y, target.translation.z = start.translation.y, start.translation.z
    target.rotation = start.rotation
    goal.points = [MultiDOFJointTrajectoryPoint(transforms=[target])]
    return goal


@pytest.fixture
def recorded_bag(graph, probe, tmp_path):
    """A 5 s lockstep run of the default graph with the recorder, the tool sent 10 cm ahead."""
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    bag = tmp_path / 'bag'
    probe.subscribe('/clock', Clock, depth=10)
    probe.subscribe('/reference', MultiDOFJointTrajectory, depth=10)
    goal_pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    start_graph(graph, GraphOptions(scenario='paper', record=str(bag), duration=DURATION))
    assert probe.spin_until(lambda: probe.messages.get('/reference') or graph.dead(), 120), \
        [n.log_text()[-1500:] for n in graph.nodes.values()]
    assert probe.wait_matched(goal_pub, readers=2, timeout=30)   # generator and recorder
    goal_pub.publish(_goal_ahead(probe.messages['/reference'][-1].points[0].transforms[0], 0.1))

    def sim_end():
        clock = probe.messages.get('/clock') or []
        return bool(clock) and _stamp_clock(clock[-1]) >= int(DURATION * 1e9)
    assert probe.spin_until(lambda: sim_end() or graph.dead(), 180), \
        [n.log_text()[-1500:] for n in graph.nodes.values()]
    probe.spin_for(0.5)
    codes = graph.stop(timeout=10.0)
    assert codes.get('recorder') == 0, codes
    return bag


def _stamp_clock(msg) -> int:
    return msg.clock.sec * 10**9 + msg.clock.nanosec


def test_recorded_bag_has_every_link_at_every_state_and_matches_ground_truth(recorded_bag):
    poses = LinkPoses(urdf_path().read_text())
    joints, odom, ee_truth, tf, static = set(), set(), {}, {}, {}
    with RosbagsReader(recorded_bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types['/tf'] == types['/tf_static'] == 'tf2_msgs/msg/TFMessage'
        assert '/markers' in types, 'the recorder records /markers by default'
        wanted = [c for c in reader.connections
                  if c.topic in ('/tf', '/tf_static', '/joint_states', '/odom',
                                 '/ground_truth/ee_pose')]
        for conn, _t, raw in reader.messages(connections=wanted):
            msg = JAZZY.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == '/joint_states':
                joints.add(_stamp(msg.header))
            elif conn.topic == '/odom':
                odom.add(_stamp(msg.header))
            elif conn.topic == '/ground_truth/ee_pose':
                ee_truth[_stamp(msg.header)] = _se3(
                    [msg.pose.position.x, msg.pose.position.y, msg.pose.position.z],
                    [msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
                     msg.pose.orientation.w])
            else:
                target = static if conn.topic == '/tf_static' else tf
                for t in msg.transforms:
                    tr, ro = t.transform.translation, t.transform.rotation
                    target.setdefault(_stamp(t.header), {})[t.child_frame_id] = (
                        t.header.frame_id, _se3([tr.x, tr.y, tr.z], [ro.x, ro.y, ro.z, ro.w]))
    # A state is a /joint_states and an /odom of one stamp: the recorder subscribes to topics
    # as it discovers them, so the first few ms of one of them may be missing (none is later).
    states = joints & odom
    assert len(states) >= 900, (len(joints), len(odom))
    assert max(joints | odom) in states
    assert len(static) == 1, 'one /tf_static message'
    fixed = next(iter(static.values()))
    assert set(fixed) == {j.child for j in poses.fixed}
    missing = sorted(states - set(tf))
    assert not missing, f'{len(missing)} of {len(states)} states have no /tf: {missing[:5]}'
    for stamp in states:
        assert set(tf[stamp]) | set(fixed) == set(poses.links), (stamp, sorted(tf[stamp]))
        assert tf[stamp][poses.root][0] == 'odom'
    checked = sorted(states & set(ee_truth))
    picks = [checked[i] for i in np.linspace(0, len(checked) - 1, 7).astype(int)]
    worst = (0.0, 0.0)
    for stamp in picks:
        dp, da = _errors(_chain({**fixed, **tf[stamp]}, 'ee_link'), ee_truth[stamp])
        worst = (max(worst[0], dp), max(worst[1], da))
        assert dp < POSITION_MARGIN and da < ANGLE_MARGIN, (stamp, dp, da)
    first, last = (ee_truth[s].translation for s in (checked[0], checked[-1]))
    moved = float(np.linalg.norm(last - first))
    print(f'{len(states)} states ({len(joints)} /joint_states, {len(odom)} /odom) with every '
          f'link; odom->ee_link vs /ground_truth/ee_pose at '
          f'{len(picks)} stamps: worst {worst[0]:.2e} m, {worst[1]:.2e} rad; the tool moved '
          f'{moved * 1000:.1f} mm')
    assert moved > 0.005, 'the tool did not move: the check saw one pose only'
