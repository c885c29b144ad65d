"""Two lockstep ``scripts/start --record`` runs of the same goal give the same bag.

The goal is stamped 3.0 s of sim time (the generator starts a goal at its stamp when that lies
ahead: core/goal_validation.py) and sent long before, so it starts at the same tick in both
runs whenever it arrives. The plant's start gate (graph.py ``start_gate``) holds the first
state until every node has its inputs and the recorder every topic of the graph, so every
stamped topic is in the bag from t = 0, every tick to the end, and the two bags hold the same
messages byte for byte, apart from what wall-clock timers publish (the nodes' status topics:
their count and timing fields) and the header stamp of the ``accepted`` status (the sim time the
goal arrived).
"""
import os
import signal
import struct
import subprocess
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path as NavPath
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from zmp_mm_control.bag.reader import BagReader
from zmp_mm_control.core.plan_executor import SETTLING
from zmp_mm_control.graph import GraphOptions, recorded_topics

ROOT = Path(__file__).resolve().parents[2]
# 3 s ahead: on a loaded machine the recorder's match to the goal's writer took until 1.44 s
GOAL_STAMP_NS = 3_000_000_000
# [s sim] the 5 cm goal is due at 3.0 s; the controller starts it once the robot has settled
# (core/plan_executor.py, ~3.5 s after start-up) and it takes ~0.45 s
DURATION = 5.0
DT_NS = 1_000_000
STATUS_NS = 100_000_000    # the controller's status_period
# published on wall-clock timers: their number of messages differs from run to run
WALL_TIMED = ('/plant/status', '/controller/status', '/zmp_observer/status', '/diagnostics')
# published only while someone listens (the nodes skip the cost otherwise): a recorder whose
# reader the node's writer matched a little late (DDS discovery on a loaded machine) starts
# them later in that run; from the later start on they are every tick and identical
LISTENED = ('/controller/ee_pose', '/controller/ee_twist', '/controller/base_command',
            '/controller/base_acceleration', '/reference', '/zmp/classic', '/stability')
UNSTAMPED = ('/robot_description',)
_STAMP = struct.Struct('<iI')


def goal_msg(hold, stamp_ns):
    from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint
    goal = MultiDOFJointTrajectory()
    goal.header.frame_id = 'odom'
    goal.header.stamp.sec, goal.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    goal.joint_names = ['ee_link']
    pt = MultiDOFJointTrajectoryPoint()
    tf = hold.points[0].transforms[0]
    tf.translation.x += 0.05
    pt.transforms = [tf]
    goal.points = [pt]
    return goal


def status_values(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


def _poses(path) -> list:
    return [(p.pose.position.x, p.pose.position.y, p.pose.position.z, p.pose.orientation.x,
             p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w)
            for p in path.poses]


def one_run(tmp: Path, domain_id: int) -> tuple[Path, str]:
    """One recorded run with a probe of its own (a second run's goal sent by the first run's
    probe was matched but never reached the new generator)."""
    from zmp_mm_control.testing import RosProbe
    probe = RosProbe(domain_id, name=f'bag_probe_{os.getpid()}_{tmp.name}')
    try:
        return _run(tmp, probe, domain_id)
    finally:
        probe.close()


def _run(tmp: Path, probe, domain_id: int) -> tuple[Path, str]:
    probe.subscribe('/reference', MultiDOFJointTrajectory, depth=10)
    probe.subscribe('/trajectory_status', DiagnosticArray, depth=100, latched=True)
    bag = tmp / 'bag'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    # a new publisher per run, before the graph: matched both ways (a reader that has not
    # matched the writer yet drops a volatile sample) long before the first state
    pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    proc = subprocess.Popen([str(ROOT / 'scripts' / 'start'), '--record', str(bag),
                             '--duration', str(DURATION), '--progress', '0', '--quiet',
                             '--log-dir', str(tmp / 'logs')], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        n_ref = len(probe.messages['/reference'])
        n_status = len(probe.messages['/trajectory_status'])
        assert probe.spin_until(lambda: len(probe.messages['/reference']) > n_ref
                                or proc.poll() is not None, 180), 'no /reference'
        # both readers: the generator (its verdict is checked) and the recorder (the bag)
        assert probe.wait_matched(pub, readers=2, timeout=30)
        pub.publish(goal_msg(probe.messages['/reference'][-1], GOAL_STAMP_NS))

        def verdict():
            for m in probe.messages['/trajectory_status'][n_status:]:
                v = status_values(m)
                if v['state'] in ('accepted', 'rejected'):
                    return v
        assert probe.spin_until(lambda: verdict() is not None, 60)
        v = verdict()
        assert v['state'] == 'accepted' and v['start_time'] == '3.000000000', v
        out, _ = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=60)
    assert proc.returncode == 0, out[-3000:]
    assert 'the plant reached --duration' in out, out[-3000:]
    return bag, out


def contents(bag: Path) -> dict:
    """topic -> its messages' CDR in file order."""
    reader = BagReader(bag)
    assert reader.warnings == [] and reader.has_summary, reader.warnings
    out = {}
    for topic, _log_ns, data, _ in reader.raw_messages(list(reader.message_counts())):
        out.setdefault(topic, []).append(bytes(data))
    return out


def stamps(messages) -> list[int]:
    return [a * 1_000_000_000 + b for a, b in (_STAMP.unpack_from(m, 4) for m in messages)]


def deduplicated(messages) -> tuple[list, int]:
    """Consecutive identical messages (a state the lockstep plant re-published while it waited
    0.5 s of wall for the command, and the answers to it) once; and how many were dropped."""
    out = [m for i, m in enumerate(messages) if i == 0 or m != messages[i - 1]]
    return out, len(messages) - len(out)


def test_two_lockstep_runs_give_the_same_bag(ros_domain, tmp_path):
    bags = [one_run(tmp_path / f'run{i}', ros_domain)[0] for i in (1, 2)]
    a, b = contents(bags[0]), contents(bags[1])
    # the graph's topics and the test's goal (the recorder had discovered the probe by then)
    # ... plus what the recorder writes itself (TF) and every node's /diagnostics
    expected = set(recorded_topics(GraphOptions(record='bag'))) | {
        '/goal_trajectory', '/tf', '/tf_static', '/diagnostics'}
    assert set(a) == expected == set(b), (set(a) ^ expected, set(b) ^ expected)
    end = int(round(DURATION * 1e9))
    report = []
    for topic in sorted(expected - set(WALL_TIMED) - set(UNSTAMPED)):
        ma, da = deduplicated(a[topic])
        mb, db = deduplicated(b[topic])
        sa = stamps(ma)
        if topic == '/trajectory_status':
            # accepted (stamp: the sim time the goal arrived), accepted again while it waits
            # for the robot to settle, executing, succeeded
            va = [status_values(deserialize_message(m, DiagnosticArray)) for m in ma]
            vb = [status_values(deserialize_message(m, DiagnosticArray)) for m in mb]
            assert [v['state'] for v in va] == ['accepted', 'accepted', 'executing',
                                                'succeeded'], va
            assert va[1]['reason'] == SETTLING and 'settled after' in va[2]['reason'], va
            # the goal's statuses carry the ZMP predicted from the arm as it was when the goal
            # arrived, which, like the accepted stamp, differs between the runs (the robot still
            # settles then: 157.1 and 144.7 mm in one CI run): both must keep the check's
            # requirement (band + model margin), the rest is equal
            predicted = ('predicted_margin', 'predicted_traction', 'predicted_time')
            for x, y in zip(va, vb, strict=True):
                for v in (x, y):
                    assert float(v['predicted_margin']) >= 0.07, v
                    assert float(v['predicted_traction']) >= 0.03, v
                x, y = dict(x), dict(y)
                for v in (x, y):
                    v['reason'] = v['reason'].split('; predicted')[0]
                assert {k: v for k, v in x.items() if k not in predicted} == \
                    {k: v for k, v in y.items() if k not in predicted}, (x, y)
            assert stamps(ma)[1:] == stamps(mb)[1:]
            report.append(f'{topic}: {len(ma)} statuses equal (the accepted one stamped '
                          f'{stamps(ma)[0] * 1e-9:.3f} / {stamps(mb)[0] * 1e-9:.3f} s)')
            continue
        if topic == '/planned_path':
            # the hold path is stamped with the sim time the generator first heard the state
            # (DDS discovery: a reader may match after the plant's first states); its poses and
            # the goal's path (stamped with the goal's start) are identical
            pa = [deserialize_message(m, NavPath) for m in ma]
            pb = [deserialize_message(m, NavPath) for m in mb]
            assert len(pa) == len(pb) == 2, (len(pa), len(pb))
            assert [_poses(p) for p in pa] == [_poses(p) for p in pb]
            assert ma[1] == mb[1]
            report.append(f'{topic}: the hold (stamped {stamps(ma)[0] * 1e-9:.3f} / '
                          f'{stamps(mb)[0] * 1e-9:.3f} s) and the goal\'s path, equal')
            continue
        if topic == '/goal_trajectory':
            assert ma == mb and len(ma) == 1, (len(ma), len(mb))
            report.append(f'{topic}: the goal, identical')
            continue
        if topic in LISTENED and len(ma) > 2:
            sb = stamps(mb)
            for s in (sa, sb):
                assert s == list(range(s[0], s[-1] + DT_NS, DT_NS)), (topic, s[:5])
                assert s[-1] >= end - DT_NS, (topic, s[-1])
            t0 = max(sa[0], sb[0])
            tail_a = [m for m, s in zip(ma, sa, strict=True) if s >= t0]
            tail_b = [m for m, s in zip(mb, sb, strict=True) if s >= t0]
            assert tail_a == tail_b, (topic, len(tail_a), len(tail_b))
            report.append(f'{topic}: from {sa[0] * 1e-9:.3f} / {sb[0] * 1e-9:.3f} s every tick, '
                          f'{len(tail_a)} identical from {t0 * 1e-9:.3f} s')
            continue
        if topic in ('/markers', '/planned_trajectory', '/tf', '/tf_static'):   # no tick stamps
            pass
        elif topic == '/controller/payload':    # with each status: every 0.1 s of sim time
            assert sa == list(range(0, end + 1, STATUS_NS))[:len(sa)], (topic, sa[:5])
            assert sa[-1] >= end - STATUS_NS, (topic, sa[-1])
        elif len(ma) > 2:   # the 1 kHz topics: every tick from t = 0 to the end
            assert sa == list(range(0, end + DT_NS, DT_NS))[:len(sa)], (topic, sa[:5])
            assert sa[-1] >= end - DT_NS, (topic, sa[-1])
        else:
            assert sa[0] == 0, (topic, sa)        # latched: published at t = 0
        if topic == '/tf':
            # written per state whose /joint_states and /odom were both recorded: the run's last
            # state may miss its pair when the plant stops; identical up to there
            n = min(len(ma), len(mb))
            assert abs(len(ma) - len(mb)) <= 1 and ma[:n] == mb[:n], (topic, len(ma), len(mb))
            report.append(f'{topic}: {n} identical')
            continue
        first = next((i for i, (x, y) in enumerate(zip(ma, mb, strict=False)) if x != y),
                     min(len(ma), len(mb)))
        assert ma == mb, (topic, len(ma), len(mb), first)
        report.append(f'{topic}: {len(ma)} identical from {sa[0] * 1e-9:.3f} s'
                      + (f' (re-published duplicates dropped: {da} / {db})' if da or db else ''))
    for topic in WALL_TIMED:
        first = stamps(a[topic])[0], stamps(b[topic])[0]
        # the first timer tick after the gate opened: the plant's at t = 0 (it publishes its
        # status from its start), the others' when their timer first fires
        assert topic != '/plant/status' or first == (0, 0), (topic, first)
        report.append(f'{topic}: {len(a[topic])} / {len(b[topic])} (wall-clock timer), '
                      f'first at {first[0] * 1e-9:.3f} / {first[1] * 1e-9:.3f} s')
    print('\n'.join(report))
