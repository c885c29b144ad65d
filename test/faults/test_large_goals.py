"""Goals at and beyond the documented maximum (core/goal_validation.py MAX_GOAL_POINTS,
MAX_GOAL_BYTES; docs/trajectory.md): the one at the maximum is accepted, those beyond it are
rejected with GOAL_TOO_LARGE naming the size, and a valid goal sent after each, on the same
publisher, is accepted.

A 2 MB goal used to get no verdict: the generator was planning it (planning time grows with the
square of the points: 1000 points 42 s here) with nothing else answered meanwhile; Fast DDS
delivered it (1.6 MB in 0.4 s, 4.8 MB in 2.8 s to a generator without state).
The graph: plant (lockstep, no controller: it publishes t = 0 and re-publishes it) and the
trajectory generator, which holds the current pose and validates goals at sim time 0.
"""
from diagnostic_msgs.msg import DiagnosticArray
from fault_helpers import start_run, status_values, unexpected_dead
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Path
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.core.goal_validation import MAX_GOAL_BYTES, MAX_GOAL_POINTS, Code, check_size


def line_goal(start: Transform, n: int, step: float = 0.001, stops: bool = True):
    """`n` waypoints `step` [m] apart along +x from the held tool pose; stop points carry a
    zero velocity and acceleration (the largest valid point)."""
    goal = MultiDOFJointTrajectory()
    goal.header.frame_id = 'odom'
    goal.joint_names = ['ee_link']
    for i in range(n):
        pt = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        tf.translation.x = start.translation.x + step * (i + 1)
        tf.translation.y = start.translation.y
        tf.translation.z = start.translation.z
        tf.rotation = start.rotation
        pt.transforms = [tf]
        if stops:
            pt.velocities, pt.accelerations = [Twist()], [Twist()]
        goal.points.append(pt)
    return goal


def around(goal_of, size: int):
    """Two goals made by `goal_of()` with a padded frame_id: the largest that serializes to at
    most `size` bytes and the smallest beyond it (CDR alignment makes some sizes impossible)."""
    goal = goal_of()
    base = len(serialize_message(goal))
    pad = size - base
    while True:
        goal.header.frame_id = 'odom' + 'x' * pad
        n = len(serialize_message(goal))
        if n <= size:
            below = goal_of()
            below.header.frame_id = goal.header.frame_id
            break
        pad -= 1
    while len(serialize_message(goal)) <= size:
        pad += 1
        goal.header.frame_id = 'odom' + 'x' * pad
    return below, goal


def verdict(probe, pub, msg, timeout: float = 60.0) -> dict:
    """Publish `msg` and return the first new accepted / rejected status."""
    seen = len(probe.messages['/trajectory_status'])
    pub.publish(msg)

    def found():
        for m in probe.messages['/trajectory_status'][seen:]:
            v = status_values(m)
            if v.get('state') in ('accepted', 'rejected'):
                return v
        return None
    assert probe.spin_until(lambda: found() is not None, timeout), \
        [status_values(m) for m in probe.messages['/trajectory_status'][seen:]]
    return found()


def test_check_size_names_the_limit():
    assert check_size(MAX_GOAL_POINTS, MAX_GOAL_BYTES) is None
    p = check_size(MAX_GOAL_POINTS + 1)
    assert p.code == Code.GOAL_TOO_LARGE and f'{MAX_GOAL_POINTS + 1} points' in p.reason
    p = check_size(1, MAX_GOAL_BYTES + 1)
    assert p.code == Code.GOAL_TOO_LARGE and f'{MAX_GOAL_BYTES + 1} bytes' in p.reason


def test_goals_at_and_beyond_the_maximum(graph, probe):
    start_run(graph, realtime=False, skip=('controller', 'zmp_observer'))
    probe.subscribe('/planned_path', Path, depth=10, latched=True)
    probe.subscribe('/trajectory_status', DiagnosticArray, depth=100, latched=True)
    # no controller (no /reference): the generator's hold path names the tool's pose
    assert probe.spin_until(lambda: len(probe.messages['/planned_path']) > 0, 60), 'no path'
    pose = probe.messages['/planned_path'][-1].poses[0].pose
    start = Transform()
    start.translation.x, start.translation.y, start.translation.z = (
        pose.position.x, pose.position.y, pose.position.z)
    start.rotation = pose.orientation
    pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    assert probe.wait_matched(pub, readers=1, timeout=20.0)

    def valid_after(what):
        v = verdict(probe, pub, line_goal(start, 1, step=0.05))
        assert v['state'] == 'accepted', (what, v)

    at_max = line_goal(start, MAX_GOAL_POINTS)
    v = verdict(probe, pub, at_max, timeout=120.0)
    print(f'{MAX_GOAL_POINTS} points ({len(serialize_message(at_max))} bytes): {v["state"]} '
          f'{v["reason"]}')
    assert v['state'] == 'accepted', v
    valid_after('at the maximum')

    beyond = line_goal(start, MAX_GOAL_POINTS + 1)
    v = verdict(probe, pub, beyond)
    assert v['state'] == 'rejected' and v['code'] == 'GOAL_TOO_LARGE', v
    assert v['code_value'] == str(int(Code.GOAL_TOO_LARGE))
    assert f'{MAX_GOAL_POINTS + 1} points' in v['reason'], v
    valid_after('one point beyond')

    # bytes: a message of (at most 8 bytes under) MAX_GOAL_BYTES is validated (its padded
    # frame is the problem), the next size CDR can make is too large
    at, over = around(lambda: line_goal(start, 1), MAX_GOAL_BYTES)
    n_at, n_over = len(serialize_message(at)), len(serialize_message(over))
    print(f'padded goals of {n_at} and {n_over} bytes (maximum {MAX_GOAL_BYTES})')
    assert MAX_GOAL_BYTES - 8 <= n_at <= MAX_GOAL_BYTES < n_over <= MAX_GOAL_BYTES + 8
    v = verdict(probe, pub, at)
    assert v['state'] == 'rejected' and v['code'] == 'INVALID_FRAME', v
    v = verdict(probe, pub, over)
    assert v['state'] == 'rejected' and v['code'] == 'GOAL_TOO_LARGE', v
    assert f'{n_over} bytes' in v['reason'], v
    valid_after('bytes beyond')

    # the goal of the report: 20 000 waypoints, ~2 MB
    huge = line_goal(start, 20000, step=1e-5, stops=False)
    size = len(serialize_message(huge))
    v = verdict(probe, pub, huge)
    print(f'20000 points ({size} bytes): {v["state"]} {v["code"]}: {v["reason"]}')
    assert size > 1_500_000
    assert v['state'] == 'rejected' and v['code'] == 'GOAL_TOO_LARGE', v
    valid_after('2 MB')
    assert not unexpected_dead(graph)
