"""``scripts/ros``: the few ``ros2`` commands needed to look at a running graph (ros2cli is not
on PyPI).

    scripts/ros topic list [-t]                       topics (with types)
    scripts/ros topic echo TOPIC [--once | -n N]      messages as YAML-ish text, '---' between
    scripts/ros topic hz TOPIC [--window N]           receive rate [Hz] over the last N messages
    scripts/ros param list NODE
    scripts/ros param get NODE NAME
    scripts/ros param set NODE NAME VALUE             VALUE in YAML: 0.25, true, [1, 2], text

On the ``ROS_DOMAIN_ID`` of the environment (localhost discovery unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise, as every script). Exit codes: 0 done, 1 the
topic / node / parameter is not there or a set was refused (the reason is printed), 2 usage.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import yaml

DISCOVERY = 2.0      # [s wall] default wait for the graph to be discovered


# --- message text --------------------------------------------------------------------------

def _scalar(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if math.isfinite(value):
            return repr(value)
        return '.nan' if value != value else ('.inf' if value > 0 else '-.inf')
    if isinstance(value, str):
        plain = value and value.strip() == value and not any(c in value for c in ':#\n') \
            and value[0] not in '[]{}&*!|>%@`"\',-?'
        return value if plain else "'" + value.replace("'", "''").replace('\n', '\\n') + "'"
    if isinstance(value, bytes):
        return str(list(value))
    return str(value)


def _is_message(value) -> bool:
    return hasattr(value, 'get_fields_and_field_types')


def message_lines(msg, indent: int = 0) -> list[str]:
    """A message as ``ros2 topic echo`` prints it: ``field: value`` per line, nested messages
    indented, sequences as ``- item`` lines (numbers in one ``[a, b, c]`` line)."""
    pad = ' ' * indent
    lines = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if _is_message(value):
            lines.append(f'{pad}{name}:')
            lines += message_lines(value, indent + 2)
            continue
        if hasattr(value, 'tolist'):       # numpy arrays of numeric sequences
            value = value.tolist()
        if isinstance(value, (list, tuple)):
            if not value:
                lines.append(f'{pad}{name}: []')
            elif all(_is_message(v) for v in value):
                lines.append(f'{pad}{name}:')
                for item in value:
                    sub = message_lines(item, indent + 4)
                    lines.append(f'{pad}- {sub[0].lstrip()}' if sub else f'{pad}- {{}}')
                    lines += sub[1:]
            elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                lines.append(f'{pad}{name}: [{", ".join(_scalar(v) for v in value)}]')
            else:
                lines.append(f'{pad}{name}:')
                lines += [f'{pad}- {_scalar(v)}' for v in value]
        else:
            lines.append(f'{pad}{name}: {_scalar(value)}')
    return lines


def message_text(msg) -> str:
    return '\n'.join(message_lines(msg))


# --- a node to look with -------------------------------------------------------------------

class _Session:
    def __init__(self):
        import rclpy
        self.rclpy = rclpy
        rclpy.init(args=['scripts_ros'])
        self.node = rclpy.create_node(f'scripts_ros_{int(time.time() * 1000) % 10**9}')

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.rclpy.spin_once(self.node, timeout_sec=min(0.05, max(0.0, deadline -
                                                                      time.monotonic())))

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def _wait_for_topic(session: _Session, topic: str, wait: float) -> tuple[str | None, list]:
    """(type, publisher infos) of `topic` once it has a publisher, or (None, []) after `wait`."""
    deadline = time.monotonic() + wait
    while True:
        pubs = session.node.get_publishers_info_by_topic(topic)
        if pubs:
            return pubs[0].topic_type, pubs
        if time.monotonic() >= deadline:
            return None, []
        session.spin_for(0.05)


def _qos_for(pubs):
    """The subscription QoS that matches every publisher (as rosbag2 and ros2 topic echo)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=100,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _resolve_type(session, topic, wait, given):
    from zmp_mm_control.bag.types import UnknownMessageType, message_class
    type_name, pubs = _wait_for_topic(session, topic, wait)
    if type_name is None and given is None:
        print(f"scripts/ros: no publisher of '{topic}' after {wait} s (is the graph up on "
              f'this ROS_DOMAIN_ID? `scripts/ros topic list`)', file=sys.stderr)
        return None, None
    type_name = given or type_name
    try:
        cls = message_class(type_name)
    except (UnknownMessageType, ValueError) as exc:
        print(f"scripts/ros: topic '{topic}': {exc}", file=sys.stderr)
        return None, None
    return cls, pubs


# --- topic ---------------------------------------------------------------------------------

def cmd_topic_list(args) -> int:
    session = _Session()
    try:
        session.spin_for(args.wait)
        topics = sorted(session.node.get_topic_names_and_types())
    finally:
        session.close()
    for name, types in topics:
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def cmd_topic_echo(args) -> int:
    limit = 1 if args.once else args.count
    session = _Session()
    try:
        cls, pubs = _resolve_type(session, args.topic, args.wait, args.type)
        if cls is None:
            return 1
        received = []

        def on_message(msg):
            if limit is None or len(received) < limit:
                received.append(msg)
                print(message_text(msg) + '\n---', flush=True)

        from rclpy.qos import QoSProfile
        qos = _qos_for(pubs) if pubs else QoSProfile(depth=100)
        session.node.create_subscription(cls, args.topic, on_message, qos)
        deadline = None if args.timeout is None else time.monotonic() + args.timeout
        while limit is None or len(received) < limit:
            if deadline is not None and time.monotonic() >= deadline:
                print(f"scripts/ros: {len(received)} message(s) on '{args.topic}' within "
                      f'{args.timeout} s', file=sys.stderr)
                return 1 if limit is not None else 0
            session.rclpy.spin_once(session.node, timeout_sec=0.1)
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        session.close()


def rate_figures(stamps: list[float]) -> dict | None:
    """Rate [Hz] and period statistics [s] of receive times `stamps` [s]; None if < 2."""
    if len(stamps) < 2:
        return None
    periods = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    mean = sum(periods) / len(periods)
    std = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods))
    return {'rate': 1.0 / mean if mean > 0 else math.inf, 'min': min(periods),
            'max': max(periods), 'std': std, 'window': len(stamps)}


def cmd_topic_hz(args) -> int:
    from collections import deque
    session = _Session()
    try:
        cls, pubs = _resolve_type(session, args.topic, args.wait, args.type)
        if cls is None:
            return 1
        stamps: deque = deque(maxlen=args.window)
        from rclpy.qos import QoSProfile
        qos = _qos_for(pubs) if pubs else QoSProfile(depth=100)
        qos.depth = 1000
        session.node.create_subscription(cls, args.topic,
                                         lambda _data: stamps.append(time.monotonic()), qos,
                                         raw=True)
        reports = 0
        end = None if args.duration is None else time.monotonic() + args.duration
        next_report = time.monotonic() + args.period
        while end is None or time.monotonic() < end:
            session.rclpy.spin_once(session.node, timeout_sec=0.02)
            if time.monotonic() >= next_report:
                next_report += args.period
                f = rate_figures(list(stamps))
                if f is None:
                    print(f"no new messages on '{args.topic}'" if not stamps else
                          'one message so far', flush=True)
                else:
                    print(f"average rate: {f['rate']:.3f} Hz\n"
                          f"\tmin: {f['min']:.6f} s max: {f['max']:.6f} s std dev: "
                          f"{f['std']:.6f} s window: {f['window']}", flush=True)
                reports += 1
                if args.count is not None and reports >= args.count:
                    break
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        session.close()


# --- param ---------------------------------------------------------------------------------

def _node_name(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def _call(session, service_type, service: str, request, wait: float):
    client = session.node.create_client(service_type, service)
    if not client.wait_for_service(timeout_sec=wait):
        print(f"scripts/ros: no service '{service}' after {wait} s (is the node running? "
              f'`scripts/ros topic list` shows the graph)', file=sys.stderr)
        return None
    future = client.call_async(request)
    session.rclpy.spin_until_future_complete(session.node, future, timeout_sec=max(wait, 5.0))
    if not future.done():
        print(f"scripts/ros: '{service}' did not answer", file=sys.stderr)
        return None
    return future.result()


def cmd_param_list(args) -> int:
    from rcl_interfaces.srv import ListParameters
    session = _Session()
    try:
        result = _call(session, ListParameters, f'{_node_name(args.node)}/list_parameters',
                       ListParameters.Request(), args.wait)
        if result is None:
            return 1
        for name in sorted(result.result.names):
            print(f'  {name}')
        return 0
    finally:
        session.close()


def cmd_param_get(args) -> int:
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    session = _Session()
    try:
        result = _call(session, GetParameters, f'{_node_name(args.node)}/get_parameters',
                       GetParameters.Request(names=[args.name]), args.wait)
        if result is None:
            return 1
        value = result.values[0] if result.values else None
        if value is None or value.type == ParameterType.PARAMETER_NOT_SET:
            print(f"scripts/ros: node '{args.node}' has no parameter '{args.name}'",
                  file=sys.stderr)
            return 1
        python = parameter_value_to_python(value)
        if hasattr(python, 'tolist'):
            python = python.tolist()
        kinds = {ParameterType.PARAMETER_BOOL: 'boolean', ParameterType.PARAMETER_INTEGER:
                 'integer', ParameterType.PARAMETER_DOUBLE: 'double',
                 ParameterType.PARAMETER_STRING: 'string'}
        kind = kinds.get(value.type, 'array')
        print(f'{kind.capitalize()} value is: {list(python) if kind == "array" else python}')
        return 0
    finally:
        session.close()


def parse_value(text: str):
    """A parameter value from the command line, read as YAML (``ros2 param set`` does)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if value is None:
        return text
    if isinstance(value, list) and value and all(isinstance(v, int) for v in value) and \
            any(isinstance(v, bool) for v in value) and not all(isinstance(v, bool)
                                                                for v in value):
        raise ValueError(f'{text!r}: a list mixing booleans and numbers')
    return value


def cmd_param_set(args) -> int:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    try:
        value = parse_value(args.value)
        param = Parameter(args.name, value=value)
    except (ValueError, TypeError) as exc:
        print(f'scripts/ros: value {args.value!r}: {exc}', file=sys.stderr)
        return 2
    session = _Session()
    try:
        result = _call(session, SetParameters, f'{_node_name(args.node)}/set_parameters',
                       SetParameters.Request(parameters=[param.to_parameter_msg()]), args.wait)
        if result is None:
            return 1
        outcome = result.results[0]
        if not outcome.successful:
            print(f'Setting parameter failed: {outcome.reason}', file=sys.stderr)
            return 1
        print('Set parameter successful')
        return 0
    finally:
        session.close()


# --- command line --------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='scripts/ros', description='Inspect a running ROS 2 graph: topics and parameters '
        '(stand-ins for ros2 topic / ros2 param).',
        epilog='Uses ROS_DOMAIN_ID of the environment (scripts/start prints it).')
    sub = parser.add_subparsers(dest='group', required=True, metavar='{topic,param}')

    topic = sub.add_parser('topic', help='list, echo, hz',
                           description='Topics of the running graph.')
    tsub = topic.add_subparsers(dest='command', required=True, metavar='{list,echo,hz}')
    p = tsub.add_parser('list', help='the topics (with -t their types)',
                        description='Print every topic the graph has.')
    p.add_argument('-t', '--show-types', action='store_true', help='also print the types')
    p.add_argument('--wait', type=float, default=DISCOVERY, metavar='SECONDS',
                   help=f'discovery time before listing (default {DISCOVERY})')
    p.set_defaults(func=cmd_topic_list)

    p = tsub.add_parser('echo', help="print a topic's messages",
                        description="Print a topic's messages as YAML-ish text, '---' after "
                                    'each, until Ctrl-C (or --once / -n N).')
    p.add_argument('topic')
    p.add_argument('--once', action='store_true', help='print one message and exit')
    p.add_argument('-n', '--count', type=int, metavar='N', help='print N messages and exit')
    p.add_argument('--type', help='message type (default: the publishers\')')
    p.add_argument('--timeout', type=float, metavar='SECONDS',
                   help='give up after this long (exit 1 if fewer than --once / -n arrived)')
    p.add_argument('--wait', type=float, default=DISCOVERY, metavar='SECONDS',
                   help=f'wait this long for a publisher (default {DISCOVERY})')
    p.set_defaults(func=cmd_topic_echo)

    p = tsub.add_parser('hz', help="a topic's receive rate",
                        description='Print the receive rate (wall clock) over the last '
                                    '--window messages, every --period seconds, until Ctrl-C '
                                    '(or --duration / -n).')
    p.add_argument('topic')
    p.add_argument('--window', '-w', type=int, default=1000, metavar='N',
                   help='messages the rate is taken over (default 1000)')
    p.add_argument('--period', type=float, default=1.0, metavar='SECONDS',
                   help='report every this long (default 1)')
    p.add_argument('-n', '--count', type=int, metavar='N', help='print N reports and exit')
    p.add_argument('--duration', type=float, metavar='SECONDS', help='stop after this long')
    p.add_argument('--type', help='message type (default: the publishers\')')
    p.add_argument('--wait', type=float, default=DISCOVERY, metavar='SECONDS',
                   help=f'wait this long for a publisher (default {DISCOVERY})')
    p.set_defaults(func=cmd_topic_hz)

    param = sub.add_parser('param', help='list, get, set',
                           description="A running node's parameters.")
    psub = param.add_subparsers(dest='command', required=True, metavar='{list,get,set}')
    for name, helptext, func in (('list', "a node's parameter names", cmd_param_list),
                                 ('get', 'a parameter value', cmd_param_get),
                                 ('set', 'change a parameter (the node may refuse: exit 1)',
                                  cmd_param_set)):
        p = psub.add_parser(name, help=helptext, description=helptext[0].upper() + helptext[1:]
                            + '.')
        p.add_argument('node', help='node name, e.g. recorder or /recorder')
        if name != 'list':
            p.add_argument('name', help='parameter name')
        if name == 'set':
            p.add_argument('value', help='the value in YAML: 0.25, 3, true, text, [1.0, 2.0]')
        p.add_argument('--wait', type=float, default=5.0, metavar='SECONDS',
                       help="wait this long for the node's parameter service (default 5)")
        p.set_defaults(func=func)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    for name in ('count', 'window'):
        value = getattr(args, name, None)
        if value is not None and value < 1:
            print(f'scripts/ros: --{name} must be >= 1', file=sys.stderr)
            return 2
    return args.func(args)


if __name__ == '__main__':
    sys.exit(main())
