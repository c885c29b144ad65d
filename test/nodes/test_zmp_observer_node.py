"""zmp_observer as a real process; the test process plays the plant (/clock, /joint_states,
/odom) and checks /zmp, /zmp/classic, /com, /stability, /support_polygon, /markers and the
status against the core computed here."""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PolygonStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from zmp_mm_control.core.model import JOINT_NAMES, RobotModel
from zmp_mm_control.core.support_polygon import support_polygon_from_urdf
from zmp_mm_control.core.zmp_dob import ZmpObserver, ZmpObserverParams
from zmp_mm_control.nodes.zmp_observer import STABILITY_FIELDS
from zmp_mm_control.paths import config_path

HOME = [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]
PARAMS_FILE = config_path('zmp_observer.yaml')
MODEL = RobotModel.from_urdf()


def stamp(ns):
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def ns_of(s):
    return s.sec * 10**9 + s.nanosec


def sample(k):
    """A moving state at tick k (1 ms): base accelerating along a turning heading, arm moving."""
    t = k * 1e-3
    psi = 0.3 + 0.2 * t
    x = 0.5 + 0.4 * t ** 2
    arm = np.array(HOME) + 0.05 * np.sin(2.0 * t + np.arange(7))
    q = np.r_[x * math.cos(psi), x * math.sin(psi), psi, arm]
    vx = 0.8 * t * math.cos(psi) - x * 0.2 * math.sin(psi)
    vy = 0.8 * t * math.sin(psi) + x * 0.2 * math.cos(psi)
    v = np.r_[vx, vy, 0.2, 0.1 * np.cos(2.0 * t + np.arange(7))]
    tau = 3.0 * np.sin(t + np.arange(7))
    wheels = np.array([4.0 * t, 4.5 * t])
    return q, v, tau, wheels


def messages(k, q, v, tau, wheels):
    t_ns = k * 1_000_000
    js = JointState()
    js.header.stamp = stamp(t_ns)
    js.name = list(JOINT_NAMES)
    js.position = [float(x) for x in q[3:]] + [0.0, 0.0]
    js.velocity = [float(x) for x in v[3:]] + [float(w) for w in wheels]
    js.effort = [float(x) for x in tau] + [1.0, 1.0]
    od = Odometry()
    od.header.stamp = stamp(t_ns)
    od.header.frame_id = 'odom'
    od.child_frame_id = 'base_link'
    od.pose.pose.position.x, od.pose.pose.position.y = float(q[0]), float(q[1])
    od.pose.pose.orientation.z = math.sin(q[2] / 2)
    od.pose.pose.orientation.w = math.cos(q[2] / 2)
    c, s = math.cos(q[2]), math.sin(q[2])
    od.twist.twist.linear.x = c * v[0] + s * v[1]       # base_link axes (REP 105)
    od.twist.twist.linear.y = -s * v[0] + c * v[1]
    od.twist.twist.angular.z = float(v[2])
    return js, od


class FakePlant:
    def __init__(self, probe):
        self.probe = probe
        self.clock = probe.publisher('/clock', Clock, depth=100)
        self.joints = probe.publisher('/joint_states', JointState, depth=100)
        self.odom = probe.publisher('/odom', Odometry, depth=100)
        for topic, kind in (('/zmp', PointStamped), ('/zmp/classic', PointStamped),
                            ('/com', PointStamped), ('/stability', JointState),
                            ('/markers', MarkerArray), ('/zmp_observer/status', DiagnosticArray)):
            probe.subscribe(topic, kind)
        probe.subscribe('/support_polygon', PolygonStamped, latched=True)

    def connect(self):
        ok = self.probe.spin_until(
            lambda: (self.joints.get_subscription_count() > 0
                     and self.odom.get_subscription_count() > 0
                     and self.probe.node.count_publishers('/zmp') > 0
                     and self.probe.node.count_publishers('/stability') > 0), 30.0)
        assert ok, 'zmp_observer did not come up'
        self.probe.spin_for(1.0)     # the node's readers match our writers too (volatile)

    def msgs(self, topic):
        return self.probe.messages[topic]

    def publish(self, js, od, t_ns, odom_first=False):
        self.clock.publish(Clock(clock=stamp(t_ns)))
        if odom_first:
            self.odom.publish(od)
            self.joints.publish(js)
        else:
            self.joints.publish(js)
            self.odom.publish(od)

    def wait_zmp(self, t_ns, timeout=5.0):
        ok = self.probe.spin_until(
            lambda: any(ns_of(m.header.stamp) == t_ns for m in self.msgs('/stability'))
            and any(ns_of(m.header.stamp) == t_ns for m in self.msgs('/zmp')), timeout)
        assert ok, f'no /zmp for {t_ns} ns'

    def last(self, topic, t_ns):
        found = [m for m in self.msgs(topic) if ns_of(m.header.stamp) == t_ns]
        assert len(found) == 1, (topic, t_ns, len(found))
        return found[0]


def test_zmp_is_stamped_with_the_state_and_matches_the_core(graph, probe):
    graph.start('zmp_observer', params_files=[PARAMS_FILE])
    plant = FakePlant(probe)
    plant.connect()
    core = ZmpObserver(MODEL, ZmpObserverParams())
    poly = support_polygon_from_urdf(MODEL.urdf_text)
    assert plant.probe.spin_until(lambda: bool(plant.msgs('/support_polygon')), 10.0)
    pg = plant.msgs('/support_polygon')[-1]
    assert pg.header.frame_id == 'base_link'
    np.testing.assert_allclose([[p.x, p.y] for p in pg.polygon.points], poly.vertices, atol=1e-6)
    for k in range(1, 121):
        q, v, tau, wheels = sample(k)
        js, od = messages(k, q, v, tau, wheels)
        t_ns = k * 1_000_000
        plant.publish(js, od, t_ns, odom_first=(k % 2 == 0))   # either order pairs
        plant.wait_zmp(t_ns)
        est = core.update(q, v, tau, 1e-3, wheels)
        zmp = plant.last('/zmp', t_ns)
        assert zmp.header.frame_id == 'base_link'
        np.testing.assert_allclose([zmp.point.x, zmp.point.y, zmp.point.z],
                                   est.zmp_exact_base, atol=1e-9)
        classic = plant.last('/zmp/classic', t_ns).point
        np.testing.assert_allclose([classic.x, classic.y], est.zmp_classic_base[:2], atol=1e-9)
        com = plant.last('/com', t_ns).point
        np.testing.assert_allclose([com.x, com.y, com.z], est.com_base, atol=1e-9)
        stab = plant.last('/stability', t_ns)
        assert tuple(stab.name) == STABILITY_FIELDS
        values = dict(zip(stab.name, stab.position, strict=False))
        margin, edge = poly.margin(est.zmp_exact_base)
        assert values['margin'] == pytest.approx(margin, abs=1e-9)
        assert values['least_stable_edge'] == edge
        assert values['zmp_paper_x'] == pytest.approx(est.zmp_base[0], abs=1e-9)
        assert values['dynamic'] == (1.0 if k > 1 else 0.0)
    # the motion is not static: the DOB and the dynamics did something
    assert abs(est.zmp_classic_base[0] - est.com_base[0]) > 1e-3
    # markers at 20 Hz of sim time: every 50 ms over 120 ms -> 3 (t = 1, 51, 101 ms)
    markers = plant.msgs('/markers')
    assert [ns_of(m.markers[0].header.stamp) for m in markers] == [1_000_000, 51_000_000,
                                                                   101_000_000]


def test_bad_input_is_dropped_counted_and_the_node_stays_up(graph, probe):
    node = graph.start('zmp_observer', params={'use_sim_time': True})
    plant = FakePlant(probe)
    plant.connect()
    k = 1
    for k in range(1, 4):
        plant.publish(*messages(k, *sample(k)), k * 1_000_000)
        plant.wait_zmp(k * 1_000_000)
    # NaN velocity
    q, v, tau, wheels = sample(4)
    js, od = messages(4, q, v, tau, wheels)
    js.velocity[2] = float('nan')
    plant.publish(js, od, 4_000_000)
    # wrong lengths
    js, od = messages(5, *sample(5))
    js.effort = js.effort[:5]
    plant.publish(js, od, 5_000_000)
    # a joint state whose odometry never comes, then a good pair after it
    js, _ = messages(6, *sample(6))
    plant.joints.publish(js)
    plant.publish(*messages(7, *sample(7)), 7_000_000)
    plant.wait_zmp(7_000_000)

    def status():
        arr = plant.msgs('/zmp_observer/status')
        return {kv.key: kv.value for kv in arr[-1].status[0].values} if arr else {}
    ok = plant.probe.spin_until(lambda: status().get('unpaired') == '1'
                                and status().get('non_finite') == '1'
                                and status().get('inconsistent') == '1', 10.0)
    assert ok, status()
    assert status()['processed'] == '4'
    stamps = [ns_of(m.header.stamp) for m in plant.msgs('/zmp')]
    assert stamps == [1_000_000, 2_000_000, 3_000_000, 7_000_000]
    assert node.alive()
    log = node.log_text()
    assert 'dropped input (non_finite)' in log
    # the node still works after the bad input
    plant.publish(*messages(8, *sample(8)), 8_000_000)
    plant.wait_zmp(8_000_000)


@pytest.mark.parametrize('name, value', [('dob_cutoff', -1.0), ('zmp_form', 'average'),
                                          ('friction.coulomb', float('nan'))])
def test_bad_parameter_exits_non_zero_naming_it(graph, name, value):
    bad = graph.start('zmp_observer', name=f'bad_{name}', params_files=[PARAMS_FILE],
                      params={name: value})
    assert bad.popen.wait(timeout=30) != 0
    assert f"'{name}'" in bad.log_text()


def test_parameter_change_is_validated(graph, probe):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    graph.start('zmp_observer', params_files=[PARAMS_FILE])
    client = probe.node.create_client(SetParameters, '/zmp_observer/set_parameters')
    assert probe.spin_until(client.service_is_ready, 20.0)
    for param, ok in ((Parameter('dob_cutoff', Parameter.Type.DOUBLE, 0.0), False),
                      (Parameter('zmp_form', Parameter.Type.STRING, 'mean'), False),
                      (Parameter('zmp_form', Parameter.Type.STRING, 'paper'), True),
                      (Parameter('dob_cutoff', Parameter.Type.DOUBLE, 50.0), True)):
        req = SetParameters.Request()
        req.parameters = [param.to_parameter_msg()]
        fut = client.call_async(req)
        assert probe.spin_until(fut.done, 10.0)
        res = fut.result().results[0]
        assert res.successful == ok, (param.name, res.reason)
        if not ok:
            assert f"'{param.name}'" in res.reason
