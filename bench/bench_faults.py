"""Faults at full speed (issue 19): prints figures, asserts nothing (machines are shared).

    .venv/bin/python bench/bench_faults.py [--faults none,controller,...] [--json PATH]
    scripts/bench faults -- --faults controller,recorder

Each run is ``scripts/start --realtime --record B --respawn --duration D`` as a user starts it
(real-time factor 1.0, the state every 4 ms, the loop under SCHED_FIFO), a goal 1 m forward
(``scripts/send_goal -w 1,0,0 --relative``), and one node SIGKILLed ``--kill-after`` s of sim
time into the goal's motion (``none``: no fault, to count what brakes without one). Figures,
in sim time, from the bag (the plant's ground truth) and the plant's log:

- brakes without a fault: the plant's watchdog brakes before the kill (issue 19: none);
- brake latency: from the last command the plant held to its watchdog brake (<= 20 ms + one
  step, the fault tests assert it at 1 kHz);
- base speed at the brake and how long the wheels took to stop (|v| < 1 mm/s, /odom);
- tilt: the largest base tilt after the kill (/plant/status), and whether it tipped;
- respawned: ``scripts/start`` restarted the node, and when the plant's brake let go;
- the bag: /joint_states from its first stamp, gaps beyond one publish period (a killed
  recorder's bag ends at the kill, by design);
- the goal's last status.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402

from zmp_mm_control.bag.reader import BagReader  # noqa: E402
from zmp_mm_control.launch import DomainLease  # noqa: E402
from zmp_mm_control.ros.stamps import stamp_to_ns  # noqa: E402
from zmp_mm_control.testing import RosProbe  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FAULTS = ('none', 'controller', 'zmp_observer', 'trajectory_generator', 'recorder')
PUBLISH_PERIOD_NS = 4_000_000       # the realtime plant's default realtime_publish_period
_BRAKE = re.compile(r'braking at t = ([\d.]+) s: newest command \(stamp ([\d.]+) s\)')
_RELEASE = re.compile(r'fresh commands at t = ([\d.]+) s: brake released')


def _values(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


def _stamp(msg) -> float:
    return stamp_to_ns(msg.header.stamp) * 1e-9


def run_fault(fault: str, work: Path, duration: float, kill_after: float) -> dict:
    bag, logs, out_path = work / f'{fault}_bag', work / f'{fault}_logs', work / f'{fault}.out'
    with DomainLease() as lease:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id))
        start = subprocess.Popen(
            [str(ROOT / 'scripts' / 'start'), '--realtime', '--record', str(bag), '--respawn',
             '--duration', str(duration), '--quiet', '--progress', '0', '--log-dir', str(logs)],
            env=env, stdout=open(out_path, 'w'), stderr=subprocess.STDOUT,
            start_new_session=True)
        probe = RosProbe(lease.domain_id, 'bench_faults')
        probe.subscribe('/plant/status', DiagnosticArray, depth=10000)
        result: dict = {'fault': fault}
        try:
            def sim() -> float:
                msgs = probe.messages['/plant/status']
                return float(_values(msgs[-1])['sim_time']) if msgs else 0.0
            up = probe.spin_until(lambda: probe.messages['/plant/status'] and _values(
                probe.messages['/plant/status'][-1])['braking'] == 'false', 120)
            if not up:
                raise RuntimeError(f'{fault}: the plant never released its brake')
            for _ in range(3):      # the generator may not be discovered yet on a busy machine
                goal = subprocess.run([str(ROOT / 'scripts' / 'send_goal'), '-w', '1.0,0,0',
                                       '--relative', '--timeout', '30'], env=env,
                                      capture_output=True, text=True, timeout=120)
                found = re.search(r'starts at ([\d.]+) s sim time', goal.stdout)
                if goal.returncode == 0 and found:
                    break
            else:
                raise RuntimeError(f'{fault}: goal not accepted (exit {goal.returncode}): '
                                   f'{(goal.stdout + goal.stderr)[-500:]}')
            begin = float(found.group(1))
            if not probe.spin_until(lambda: sim() >= begin + kill_after, 60):
                raise RuntimeError(f'{fault}: the plant did not reach {begin + kill_after:.2f} s')
            t_kill = sim()
            result['kill_time'] = t_kill
            if fault != 'none':
                text = out_path.read_text(errors='replace')
                pid = int(re.findall(rf'started {fault} \(pid (\d+)\)', text)[-1])
                os.kill(pid, signal.SIGKILL)
            start.wait(timeout=3 * duration + 120)
        finally:
            probe.close()
            if start.poll() is None:
                start.send_signal(signal.SIGINT)
                start.wait(timeout=60)
    result.update(_figures(fault, bag, logs, out_path.read_text(errors='replace'),
                           result.get('kill_time', 0.0)))
    return result


def _figures(fault: str, bag: Path, logs: Path, out: str, t_kill: float) -> dict:
    plant_log = (logs / 'plant.log').read_text(errors='replace')
    brakes = [(float(t), float(s)) for t, s in _BRAKE.findall(plant_log)]
    releases = [float(t) for t in _RELEASE.findall(plant_log)]
    before = [t for t, _ in brakes if t < t_kill]
    after = [(t, s) for t, s in brakes if t >= t_kill]
    fig: dict = {'brakes_without_fault': len(before), 'brake_times_without_fault': before,
                 'respawned': f'respawned {fault}' in out}
    reader = BagReader(bag)
    states, odom, tilt, tipped, goal = [], [], [], False, ''
    for topic, _, msg in reader.messages(['/joint_states', '/odom', '/plant/status',
                                          '/trajectory_status']):
        if topic == '/joint_states':
            states.append(_stamp(msg))
        elif topic == '/odom':
            odom.append((_stamp(msg), msg.twist.twist.linear.x))
        elif topic == '/plant/status':
            v = _values(msg)
            if float(v['sim_time']) >= t_kill:
                tilt.append(float(v['tilt']))
            tipped = tipped or v['tipped'] == 'true'
        else:
            goal = msg.status[0].message
    stamps = np.array(states)
    gaps = np.diff(stamps) * 1e9 if stamps.size > 1 else np.zeros(0)
    fig.update(bag_first=float(stamps[0]) if stamps.size else None,
               bag_last=float(stamps[-1]) if stamps.size else None,
               bag_gaps=int(np.count_nonzero(gaps > PUBLISH_PERIOD_NS * 1.5)),
               tilt_max=max(tilt) if tilt else None, tipped=tipped, goal=goal)
    if after and fault == 'controller':
        t_brake, t_cmd = after[0]
        fig['brake_latency_ms'] = (t_brake - t_cmd) * 1e3
        t_o = np.array([t for t, _ in odom])
        v_o = np.abs(np.array([v for _, v in odom]))
        k = int(np.searchsorted(t_o, t_brake))
        if k < len(t_o):
            fig['speed_at_brake'] = float(v_o[k])
            still = np.nonzero(v_o[k:] < 1e-3)[0]
            fig['stop_time_ms'] = float((t_o[k + still[0]] - t_brake) * 1e3) if still.size else None
        later = [t for t in releases if t > t_brake]
        fig['brake_released'] = later[0] if later else None
    fig['watchdog_brakes_after_kill'] = len(after)
    return fig


def _row(r: dict) -> str:
    def f(key, fmt):
        v = r.get(key)
        return '-' if v is None else format(v, fmt)
    return (f"{r['fault']:21s} {r['brakes_without_fault']:>8d} {f('brake_latency_ms', '.1f'):>9s}"
            f" {f('speed_at_brake', '.3f'):>9s} {f('stop_time_ms', '.0f'):>8s}"
            f" {f('tilt_max', '.2e'):>9s} {str(r['tipped']):>6s} {str(r['respawned']):>6s}"
            f" {f('bag_first', '.3f'):>6s}..{f('bag_last', '.2f'):<6s} {r['bag_gaps']:>4d}  "
            f"{r['goal'][:60]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--faults', default=','.join(FAULTS),
                    help=f'comma-separated subset of {",".join(FAULTS)} (default: all)')
    ap.add_argument('--duration', type=float, default=20.0,
                    help='sim time of each run [s] (default 20)')
    ap.add_argument('--kill-after', type=float, default=1.0,
                    help="the fault this long [s sim] into the goal's motion (default 1)")
    ap.add_argument('--json', default=None, metavar='PATH', help='also write the figures here')
    args = ap.parse_args(argv)
    faults = [f for f in args.faults.split(',') if f]
    unknown = set(faults) - set(FAULTS)
    if unknown:
        ap.error(f'unknown fault(s) {sorted(unknown)}: one of {",".join(FAULTS)}')
    results = []
    with tempfile.TemporaryDirectory(prefix='bench_faults_') as tmp:
        for fault in faults:
            t0 = time.monotonic()
            try:
                results.append(run_fault(fault, Path(tmp), args.duration, args.kill_after))
            except (RuntimeError, subprocess.TimeoutExpired) as exc:
                results.append({'fault': fault, 'error': str(exc)})
            print(f'{fault}: {time.monotonic() - t0:.0f} s of wall time', flush=True)
    print('\nfaults at real-time factor 1.0 (scripts/start --realtime --record --respawn), '
          f'SIGKILL {args.kill_after:g} s into a 1 m goal; sim time, from the bag and the '
          "plant's log")
    print(f"{'fault':21s} {'brakes*':>8s} {'latency':>9s} {'v brake':>9s} {'stop':>8s} "
          f"{'tilt':>9s} {'tipped':>6s} {'respwn':>6s} {'/joint_states':>14s} {'gaps':>4s}  goal")
    print(f"{'':21s} {'':>8s} {'[ms]':>9s} {'[m/s]':>9s} {'[ms]':>8s} {'[rad]':>9s}")
    for r in results:
        print(f"{r['fault']:21s} error: {r['error']}" if 'error' in r else _row(r))
    print('* watchdog brakes before the fault: a brake without a fault')
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
