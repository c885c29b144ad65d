"""``scripts/bag``: inspect, repair, play and record rosbag2 MCAP bags (no ``ros2 bag`` needed).

    scripts/bag info BAG                 topics, types, counts, QoS, duration, warnings
    scripts/bag repair BAG               rebuild the index and metadata.yaml after a crash
    scripts/bag play BAG [--rate 2] [--loop] [--topics /a /b] [--start-offset 1.5] [--lockstep]
    scripts/bag record [--output DIR] [--topics /a /b | --regex RE] [--use-sim-time]

``play`` and ``record`` run the ``player`` / ``recorder`` node in this process; anything after
``--ros-args`` goes to the node unchanged.
"""
from __future__ import annotations

import argparse
import json
import sys

from zmp_mm_control.launch import format_parameter


def _split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


def _ns(ns: int | None) -> str:
    return '-' if ns is None else f'{ns / 1e9:.9f} s'


def count_mismatch_lines(meta: dict[str, int], stats: dict[str, int] | None,
                         scanned: dict[str, int]) -> list[str]:
    """One line per topic whose counts disagree: metadata.yaml, MCAP statistics (if the file
    has a summary) and the messages actually in the file, and which of them is wrong."""
    topics = sorted(set(meta) | set(scanned) | set(stats or {}))
    bad = [t for t in topics
           if len({meta.get(t, 0), scanned.get(t, 0)}
                  | ({stats.get(t, 0)} if stats is not None else set())) > 1]
    if not bad:
        return []
    what = 'metadata.yaml / MCAP statistics / in the file' if stats is not None else \
        'metadata.yaml / in the file (no MCAP summary)'
    lines = [f'message counts differ on {len(bad)} topic{"s" * (len(bad) != 1)} ({what}):']
    for t in bad:
        n_meta, n_file = meta.get(t, 0), scanned.get(t, 0)
        wrong = []
        if n_meta != n_file:
            wrong.append('metadata.yaml')
        if stats is not None and stats.get(t, 0) != n_file:
            wrong.append('MCAP statistics')
        counts = f'{n_meta} / {stats.get(t, 0)} / {n_file}' if stats is not None else \
            f'{n_meta} / {n_file}'
        lines.append(f'  {t}: {counts} ({" and ".join(wrong)} wrong; the file holds {n_file})')
    return lines


def info_dict(path: str) -> dict:
    from zmp_mm_control.bag.reader import BagReader

    reader = BagReader(path)
    counts = reader.message_counts()
    meta = reader.bag_metadata
    meta_counts = None
    if meta is not None:
        meta_counts = {t['topic_metadata']['name']: t['message_count']
                       for t in meta.get('topics_with_message_count') or []}
    mismatch = []
    if meta_counts is not None and meta_counts != counts:
        scanned = reader.scanned_counts()
        mismatch = count_mismatch_lines(meta_counts, reader.statistics_counts(), scanned)
        counts = scanned            # the table shows what the file holds
    topics = []
    for topic, channel in sorted(reader.channels().items()):
        qos = channel.offered_qos_profiles()
        topics.append({
            'topic': topic, 'type': channel.type, 'count': counts.get(topic, 0),
            'reliability': sorted({q.get('reliability', '?') for q in qos}),
            'durability': sorted({q.get('durability', '?') for q in qos}),
            'publishers': len(qos), 'type_hash': channel.type_hash})
    warnings = list(reader.warnings) + mismatch
    return {'bag': str(reader.bag_dir), 'file': str(reader.mcap_path),
            'size_bytes': reader.size, 'indexed': reader.has_summary,
            'version': None if meta is None else meta.get('version'),
            'storage': None if meta is None else meta.get('storage_identifier'),
            'start_ns': reader.start_time_ns, 'end_ns': reader.end_time_ns,
            'duration_ns': reader.duration_ns, 'messages': sum(counts.values()),
            'topics': topics, 'warnings': warnings}


def cmd_info(args) -> int:
    info = info_dict(args.bag)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"bag:       {info['bag']}")
    print(f"file:      {info['file']} ({info['size_bytes']} bytes, "
          f"{'indexed' if info['indexed'] else 'NOT indexed'})")
    print('metadata:  ' + (f"rosbag2 version {info['version']}, storage {info['storage']}"
                             if info['version'] is not None else 'missing'))
    print(f"start:     {_ns(info['start_ns'])}   end: {_ns(info['end_ns'])}   "
          f"duration: {info['duration_ns'] / 1e9:.3f} s")
    print(f"messages:  {info['messages']}")
    width = max([len(t['topic']) for t in info['topics']] + [5])
    twidth = max([len(t['type']) for t in info['topics']] + [4])
    print(f"topics:    {len(info['topics'])}")
    for t in info['topics']:
        qos = '/'.join(t['reliability'] + t['durability'])
        print(f"  {t['topic']:<{width}}  {t['type']:<{twidth}}  {t['count']:>8}  {qos}")
    for w in info['warnings']:
        print(f'           {w}' if w.startswith('  ') else f'warning:   {w}')
    return 0


def cmd_repair(args) -> int:
    from zmp_mm_control.bag.repair import repair_bag

    report = repair_bag(args.bag, force=args.force, keep_damaged=not args.no_backup)
    print(report.summary())
    return 0


def _node_args(params: dict, ros_args: list[str]) -> list[str]:
    out = ['--ros-args']
    for name, value in params.items():
        out += ['-p', f'{name}:={format_parameter(value)}']
    if ros_args:
        out += ros_args[1:]
    return out


def cmd_play(args, ros_args) -> int:
    from zmp_mm_control.nodes import player

    params = {'bag': args.bag, 'rate': float(args.rate), 'loop': args.loop,
              'start_offset': float(args.start_offset), 'publish_clock': not args.no_clock,
              'delay': float(args.delay), 'wait_for_subscribers': args.wait_for_subscribers}
    if args.topics:
        params['topics'] = args.topics
    if args.lockstep:
        params['lockstep'] = True
    for name in ('lockstep_topic', 'lockstep_type', 'lockstep_timeout',
                 'lockstep_max_unanswered', 'lockstep_match_timeout'):
        if getattr(args, name) is not None:
            params[name] = getattr(args, name)
    return player.main(['player'] + _node_args(params, ros_args))  # 1: lockstep gave up


def cmd_record(args, ros_args) -> int:
    from zmp_mm_control.nodes import recorder

    params = {'flush_interval': float(args.flush_interval), 'use_sim_time': args.use_sim_time,
              'tf': not args.no_tf}
    for name in ('output', 'scenario', 'regex', 'exclude_regex'):
        value = getattr(args, name)
        if value:
            params[name] = value
    if args.topics:
        params['topics'] = args.topics
    return recorder.main(['recorder'] + _node_args(params, ros_args))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='scripts/bag', description='Inspect, repair, play and record rosbag2 MCAP bags.',
        epilog='Bags are rosbag2 version 9 folders (metadata.yaml + NAME_0.mcap); see '
               'docs/bags.md.')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    p = sub.add_parser('info', help='topics, types, counts, QoS, duration, warnings',
                       description='Print what a bag holds, read from its MCAP file (works on '
                                   'a bag whose recorder was killed, with warnings).')
    p.add_argument('bag', help='bag folder or .mcap file')
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')

    p = sub.add_parser('repair', help='rebuild index and metadata.yaml of a killed bag',
                       description='Rewrite the readable records of a bag into a finished, '
                                   'indexed MCAP file and write metadata.yaml. The damaged '
                                   'file is kept as NAME_0.mcap.damaged.')
    p.add_argument('bag', help='bag folder or .mcap file')
    p.add_argument('--force', action='store_true', help='rewrite even a complete bag')
    p.add_argument('--no-backup', action='store_true', help='do not keep the damaged file')

    p = sub.add_parser('play', help='publish a bag with its timing and /clock',
                       description='Run the player node on a bag. Extra node arguments after '
                                   '--ros-args.')
    p.add_argument('bag', help='bag folder or .mcap file')
    p.add_argument('--rate', type=float, default=1.0, help='speed factor, > 0 (default 1)')
    p.add_argument('--loop', action='store_true', help='play again at the end, until Ctrl-C')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='topics to play (default all)')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='SECONDS',
                   help='skip the first seconds of the bag (log time)')
    p.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    p.add_argument('--delay', type=float, default=0.5, metavar='SECONDS',
                   help='wall-clock wait before the first message (default 0.5)')
    p.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                   help='wait (max 10 s) until the publishers have N subscriptions in total')
    p.add_argument('--lockstep', action='store_true',
                   help='play one state (header stamp) at a time, each after the answer to '
                        'the previous one (docs/bags.md); needs --topics')
    p.add_argument('--lockstep-topic', metavar='TOPIC',
                   help='lockstep: the answer topic (default /zmp)')
    p.add_argument('--lockstep-type', metavar='TYPE',
                   help='lockstep: the answer type (default geometry_msgs/msg/PointStamped)')
    p.add_argument('--lockstep-timeout', type=float, metavar='SECONDS',
                   help='lockstep: wall-clock wait for an answer (default 5)')
    p.add_argument('--lockstep-max-unanswered', type=int, metavar='N',
                   help='lockstep: N states in a row without an answer end the replay with '
                        'exit 1 (default 3)')
    p.add_argument('--lockstep-match-timeout', type=float, metavar='SECONDS',
                   help='lockstep: wall-clock wait for the downstream to match; no publisher '
                        'of the answer topic by then: exit 1 (default 30)')

    p = sub.add_parser('record', help='record topics to a new bag (the recorder node)',
                       description='Run the recorder node until Ctrl-C / SIGTERM. Extra node '
                                   'arguments after --ros-args.')
    p.add_argument('--output', '-o', metavar='DIR',
                   help='bag folder to create (default bags/<date>_<time>_<scenario>)')
    p.add_argument('--scenario', help='scenario name for the default output name')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='topics (default all)')
    p.add_argument('--regex', help='record the topics this regex finds')
    p.add_argument('--exclude-regex', help='do not record the topics this regex finds')
    p.add_argument('--flush-interval', type=float, default=0.5, metavar='SECONDS',
                   help='log time a chunk may span before it is written, in (0, 1]')
    p.add_argument('--use-sim-time', action='store_true',
                   help='log time from /clock (as the nodes of the graph)')
    p.add_argument('--no-tf', action='store_true',
                   help='do not write /tf and /tf_static computed from /joint_states and /odom '
                        '(docs/bags.md); an explicit --topics list gets them only if it names /tf')
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    argv, ros_args = _split_ros_args(argv)
    args = build_parser().parse_args(argv)
    from zmp_mm_control.bag.reader import NotMcapError
    try:
        if args.command == 'info':
            return cmd_info(args)
        if args.command == 'repair':
            return cmd_repair(args)
        if args.command == 'play':
            return cmd_play(args, ros_args)
        return cmd_record(args, ros_args)
    except (FileNotFoundError, NotMcapError, ValueError) as exc:
        print(f'scripts/bag {args.command}: error: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
