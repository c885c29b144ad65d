"""send_goal: send an end-effector goal to a running trajectory_generator and print the verdict.

    scripts/send_goal paper                      # the goal of config/scenarios/paper.yaml
    scripts/send_goal path/to/scenario.yaml --wait
    scripts/send_goal -w 1.0,0,0.9 -w 1.2,0.2,1.0,0,1,0,0 --times 5,8
    scripts/send_goal --relative -w 0.2,0,0 --limit linear_velocity=0.05

Exit status: 0 accepted (with --wait: succeeded), 1 rejected (with --wait: not succeeded),
2 bad arguments or scenario, 3 limits refused by the generator, 4 timeout (no generator, no
/reference, no verdict). See docs/trajectory.md.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time

from ..core.goal_spec import LIMIT_NAMES, GoalSpec, GoalSpecError, WaypointSpec, goal_spec_from_dict  # noqa: F401

VERDICTS = ('accepted', 'rejected')
FINAL = ('succeeded', 'aborted', 'preempted')
EXIT_OK, EXIT_REJECTED, EXIT_USAGE, EXIT_LIMITS, EXIT_TIMEOUT = 0, 1, 2, 3, 4


def load_scenario_goal(name_or_path: str) -> GoalSpec:
    import yaml

    from ..paths import scenario_path
    try:
        path = scenario_path(name_or_path)
    except FileNotFoundError as exc:
        raise GoalSpecError(str(exc)) from None
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    if 'goal' not in data:
        raise GoalSpecError(f"{path}: no 'goal' section")
    return goal_spec_from_dict(data['goal'], str(path))


def goal_spec_from_args(args) -> GoalSpec:
    spec = GoalSpec(relative=args.relative)
    times = None
    if args.times:
        try:
            times = [float(x) for x in args.times.split(',')]
        except ValueError:
            raise GoalSpecError(f'--times: not numbers: {args.times!r}') from None
        if len(times) != len(args.waypoint):
            raise GoalSpecError(f'--times: {len(times)} times for {len(args.waypoint)} '
                                f'waypoints')
    for i, text in enumerate(args.waypoint):
        try:
            values = [float(x) for x in text.split(',')]
        except ValueError:
            raise GoalSpecError(f'--waypoint {text!r}: not numbers') from None
        if len(values) not in (3, 7):
            raise GoalSpecError(f'--waypoint {text!r}: give X,Y,Z or X,Y,Z,QX,QY,QZ,QW')
        last = i == len(args.waypoint) - 1
        spec.waypoints.append(WaypointSpec(
            position=tuple(values[:3]), orientation=tuple(values[3:]) if len(values) == 7
            else None, stop=last or not args.pass_through,
            time_from_start=None if times is None else times[i]))
    return spec


def parse_limits(items) -> dict:
    out = {}
    for item in items or ():
        name, sep, value = item.partition('=')
        if not sep or name not in LIMIT_NAMES:
            raise GoalSpecError(f'--limit {item!r}: expected NAME=VALUE with NAME in '
                                f'{list(LIMIT_NAMES)}')
        try:
            out[name] = float(value)
        except ValueError:
            raise GoalSpecError(f'--limit {item!r}: {value!r} is not a number') from None
    return out


def build_goal_msg(spec: GoalSpec, current_position=None, current_orientation=None):
    """The /goal_trajectory message; orientation and relative positions from the current pose."""
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = 'odom'
    msg.joint_names = ['ee_link']
    orientation = current_orientation
    for i, wp in enumerate(spec.waypoints):
        pos = wp.position
        if spec.relative:
            pos = tuple(c + d for c, d in zip(current_position, wp.position, strict=False))
        if wp.orientation is not None:
            orientation = wp.orientation
        if orientation is None:
            raise GoalSpecError(f'waypoint {i}: no orientation and no current one to keep')
        pt = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = (float(c) for c in pos)
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = (
            float(c) for c in orientation)
        pt.transforms = [tf]
        if wp.stop:
            pt.velocities, pt.accelerations = [Twist()], [Twist()]
        if wp.time_from_start is not None:
            t = wp.time_from_start
            if not math.isfinite(t) or t < 0:
                raise GoalSpecError(f'waypoint {i}: time_from_start {t} must be >= 0')
            ns = int(round(t * 1e9))
            pt.time_from_start.sec, pt.time_from_start.nanosec = ns // 10**9, ns % 10**9
        msg.points.append(pt)
    return msg


def _status_values(arr) -> dict:
    if not arr.status:
        return {}
    return {kv.key: kv.value for kv in arr.status[0].values}


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='send_goal',
        description='Send an end-effector goal to a running trajectory_generator (topic '
                    '/goal_trajectory), wait for its verdict on /trajectory_status and print it.',
        epilog='Exit status: 0 accepted (--wait: succeeded), 1 rejected (--wait: aborted or '
               'preempted), 2 bad arguments, 3 limits refused, 4 timeout. ROS_DOMAIN_ID is '
               'taken from the environment.')
    p.add_argument('scenario', nargs='?',
                   help="a scenario name under config/scenarios (e.g. 'paper') or a path to a "
                        "scenario .yaml; its 'goal' section is sent")
    p.add_argument('-w', '--waypoint', action='append', default=[], metavar='X,Y,Z[,QX,QY,QZ,QW]',
                   help='a waypoint in odom [m] (orientation [x,y,z,w] optional: kept from the '
                        'previous waypoint); repeat for several; instead of a scenario')
    p.add_argument('--times', metavar='T1,T2,...',
                   help='time_from_start of each --waypoint [s] (default: the generator times '
                        'the goal within its limits)')
    p.add_argument('--pass-through', action='store_true',
                   help='blend through the intermediate --waypoints instead of stopping')
    p.add_argument('--relative', action='store_true',
                   help='--waypoint positions are offsets from the current end-effector position')
    p.add_argument('--limit', action='append', metavar='NAME=VALUE',
                   help=f'set a generator limit before sending ({", ".join(LIMIT_NAMES)}); '
                        'overrides the scenario\'s')
    p.add_argument('--keep-limits', action='store_true',
                   help="do not apply the scenario's limits (and stability_check) to the "
                        'generator')
    p.add_argument('--stability-check', choices=('on', 'off'),
                   help="the generator's stability check (parameter stability.check: the "
                        'predicted ZMP keeps the safety band, re-timing or UNSTABLE_TIMING) for '
                        "this goal; default: the scenario's setting (on), or left as it is")
    p.add_argument('--node', default='trajectory_generator',
                   help='the generator node name, for its set_parameters service '
                        '(default: %(default)s)')
    p.add_argument('--timeout', type=float, default=10.0,
                   help='wall-clock seconds to wait for the generator and its verdict '
                        '(default: %(default)s)')
    p.add_argument('--wait', action='store_true',
                   help='after acceptance, wait until the goal succeeds, is preempted or aborted')
    p.add_argument('--wait-timeout', type=float, default=None,
                   help='wall-clock seconds for --wait (default: no limit)')
    return p


# options whose value may start with '-' (a negative offset), and their long form
_VALUE_OPTIONS = {'-w': '--waypoint', '--waypoint': '--waypoint', '--times': '--times'}


def joined_values(argv: list[str]) -> list[str]:
    """argv with a negative value joined to its option (``-w -0.5,0,0`` ->
    ``--waypoint=-0.5,0,0``): argparse takes '-0.5,0,0' for an option, and a goal behind the
    robot is a negative offset."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _VALUE_OPTIONS and i + 1 < len(argv) and re.match(r'-[\d.]', argv[i + 1]):
            out.append(f'{_VALUE_OPTIONS[a]}={argv[i + 1]}')
            i += 2
        else:
            out.append(a)
            i += 1
    return out


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(joined_values(list(sys.argv[1:] if argv is None else argv)))
    try:
        if args.scenario and args.waypoint:
            raise GoalSpecError('give a scenario or --waypoint, not both')
        if args.scenario:
            spec = load_scenario_goal(args.scenario)
            if args.relative:
                spec.relative = True
        elif args.waypoint:
            spec = goal_spec_from_args(args)
        else:
            raise GoalSpecError('nothing to send: give a scenario or --waypoint')
        if args.keep_limits:
            spec.limits = {}
            spec.stability_check = None
        elif args.scenario and spec.stability_check is None:
            spec.stability_check = True        # a scenario says how its goal is checked
        if args.stability_check:
            spec.stability_check = args.stability_check == 'on'
        spec.limits.update(parse_limits(args.limit))
    except GoalSpecError as exc:
        print(f'send_goal: {exc}', file=sys.stderr)
        return EXIT_USAGE
    return _send(spec, args)


def _send(spec: GoalSpec, args) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from ..core.goal_validation import goal_digest
    from ..nodes.trajectory_generator import goal_from_msg

    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args'])
    node = rclpy.create_node(f'send_goal_{os.getpid()}', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    latched = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    statuses: list[dict] = []
    references = []
    node.create_subscription(DiagnosticArray, 'trajectory_status',
                             lambda m: statuses.append(_status_values(m)), latched)
    node.create_subscription(MultiDOFJointTrajectory, 'reference',
                             lambda m: references.append(m),
                             QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
    pub = node.create_publisher(MultiDOFJointTrajectory, 'goal_trajectory',
                                QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + args.timeout

    def spin_until(pred, until=None) -> bool:
        end = deadline if until is None else until
        while time.monotonic() < end:
            if pred():
                return True
            executor.spin_once(timeout_sec=0.02)
        return pred()

    try:
        if not spin_until(lambda: pub.get_subscription_count() > 0):
            print('send_goal: no trajectory_generator subscribes /goal_trajectory '
                  f'(ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})', file=sys.stderr)
            return EXIT_TIMEOUT
        if spec.limits or spec.stability_check is not None:
            client = node.create_client(SetParameters, f'{args.node}/set_parameters')
            if not spin_until(client.service_is_ready):
                print(f'send_goal: no service {args.node}/set_parameters', file=sys.stderr)
                return EXIT_TIMEOUT
            request = SetParameters.Request()
            request.parameters = [Parameter(f'limits.{k}', Parameter.Type.DOUBLE, v)
                                  .to_parameter_msg() for k, v in spec.limits.items()]
            if spec.stability_check is not None:
                request.parameters.append(Parameter('stability.check', Parameter.Type.BOOL,
                                                    spec.stability_check).to_parameter_msg())
            future = client.call_async(request)
            if not spin_until(future.done):
                print('send_goal: set_parameters timed out', file=sys.stderr)
                return EXIT_TIMEOUT
            for _param, result in zip(request.parameters, future.result().results, strict=False):
                if not result.successful:
                    print(f'send_goal: limit refused: {result.reason}', file=sys.stderr)
                    return EXIT_LIMITS
            if spec.limits:
                print('limits: ' + ', '.join(f'{k}={v:g}' for k, v in spec.limits.items()))
            if spec.stability_check is not None:
                print(f'stability check: {"on" if spec.stability_check else "off"}')
        need_pose = spec.relative or spec.waypoints[0].orientation is None
        position = orientation = None
        if need_pose:
            if not spin_until(lambda: bool(references)):
                print('send_goal: no /reference received: the generator does not know the '
                      'current end-effector pose yet (no /clock, /joint_states, /odom?)',
                      file=sys.stderr)
                return EXIT_TIMEOUT
            tf = references[-1].points[0].transforms[0]
            position = (tf.translation.x, tf.translation.y, tf.translation.z)
            orientation = (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w)
        try:
            msg = build_goal_msg(spec, position, orientation)
        except GoalSpecError as exc:
            print(f'send_goal: {exc}', file=sys.stderr)
            return EXIT_USAGE
        # the latched status of earlier goals: only a newer goal id can be ours
        spin_until(lambda: False, until=min(deadline, time.monotonic() + 0.3))
        seen = [int(s.get('goal_id') or 0) for s in statuses]
        last_id = max(seen, default=0)
        digest = goal_digest(goal_from_msg(msg))
        pub.publish(msg)

        def verdict():
            for s in statuses:
                # an 'executing' (or later) status means it was accepted, should the
                # 'accepted' one have been missed
                if s.get('goal_digest') == digest and int(s.get('goal_id') or 0) > last_id \
                        and s.get('state') in VERDICTS + ('executing',) + FINAL:
                    return s
            return None
        if not spin_until(lambda: verdict() is not None):
            print('send_goal: no verdict on /trajectory_status', file=sys.stderr)
            return EXIT_TIMEOUT
        v = verdict()
        if v['state'] == 'rejected':
            print(f"rejected: goal {v['goal_id']}: {v['code']}: {v['reason']}")
            return EXIT_REJECTED
        print(f"accepted: goal {v['goal_id']}: {v['reason']} (starts at "
              f"{float(v.get('start_time', 0)):.3f} s sim time)")
        sys.stdout.flush()
        if not args.wait:
            return EXIT_OK
        goal_id = v['goal_id']
        until = math.inf if args.wait_timeout is None else time.monotonic() + args.wait_timeout

        def final():
            for s in statuses:
                if s.get('goal_id') == goal_id and s.get('state') in FINAL:
                    return s
            return None
        while final() is None and time.monotonic() < until:
            executor.spin_once(timeout_sec=0.05)
        f = final()
        if f is None:
            print(f'send_goal: goal {goal_id} not finished in time', file=sys.stderr)
            return EXIT_TIMEOUT
        print(f"{f['state']}: goal {goal_id}: {f['reason']}")
        return EXIT_OK if f['state'] == 'succeeded' else EXIT_REJECTED
    except KeyboardInterrupt:
        return 130
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    sys.exit(main())
