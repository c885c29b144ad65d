"""Faults through ``scripts/start`` itself (a subprocess on the test's leased domain): a node
that dies is reported, the plant and the recorder run on, ``--respawn`` brings it back.

Realtime at RT_FACTOR (0.05: the watchdogs count sim time, see fault_helpers.py). Everything
measured in sim time, from the bag the run recorded and /plant/status.
"""
import os
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from fault_helpers import (
    DT_NS,
    REALTIME_1KHZ_ARGS,
    RT_FACTOR,
    arrays,
    first_braked_state,
    goal_msg,
    status_values,
    watchdog_command_stamp,
)
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from zmp_mm_control.bag.reader import BagReader
from zmp_mm_control.core.controller import ControllerConfig

ROOT = Path(__file__).resolve().parents[2]
WATCHDOG_NS = 20_000_000      # [ns sim] the plant's default watchdog_timeout
RELEASE_NS = 200_000_000      # [ns sim] its default brake_release_time
KILL_AFTER_NS = 120_000_000   # [ns sim] after the goal is accepted (test_controller_killed.py)


class Start:
    """scripts/start as a subprocess, its output in a file; the pids it printed."""

    def __init__(self, tmp: Path, domain_id: int, *args):
        self.out_path = tmp / 'start.out'
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        self.proc = subprocess.Popen(
            [str(ROOT / 'scripts' / 'start'), '--progress', '2', '--quiet',
             '--log-dir', str(tmp / 'logs'), *args], cwd=ROOT, env=env,
            stdout=open(self.out_path, 'w'), stderr=subprocess.STDOUT,
            start_new_session=True)

    def text(self) -> str:
        return self.out_path.read_text(errors='replace')

    def pid(self, name: str) -> int:
        found = re.findall(rf'started {name} \(pid (\d+)\)', self.text())
        assert found, self.text()[-3000:]
        return int(found[-1])

    def stop(self, timeout: float = 60.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(timeout=timeout)


def plant_sim_ns(probe) -> int:
    msgs = probe.messages['/plant/status']
    return int(round(float(status_values(msgs[-1])['sim_time']) * 1e9)) if msgs else 0


def wait_plant(probe, start: Start, predicate, timeout: float, what: str) -> dict:
    def ok():
        msgs = probe.messages['/plant/status']
        return (bool(msgs) and predicate(status_values(msgs[-1]))) or start.proc.poll() is not None
    assert probe.spin_until(ok, timeout) and start.proc.poll() is None, \
        f'{what}: {probe.messages["/plant/status"][-1:]}\n{start.text()[-3000:]}'
    return status_values(probe.messages['/plant/status'][-1])


def wait_any_plant(probe, start: Start, seen: int, predicate, timeout: float,
                   what: str) -> dict:
    """As wait_plant, for any status after the first `seen` (a respawn that comes quickly
    can end the brake between two checks of the newest)."""
    def hit():
        return next((v for v in (status_values(m) for m in probe.messages['/plant/status'][seen:])
                     if predicate(v)), None)
    assert probe.spin_until(lambda: hit() is not None or start.proc.poll() is not None,
                            timeout) and start.proc.poll() is None, \
        f'{what}: {probe.messages["/plant/status"][-1:]}\n{start.text()[-3000:]}'
    return hit()


def bag_messages(bag: Path, topic: str, msg_type) -> list:
    reader = BagReader(bag)
    return [deserialize_message(data, msg_type)
            for _, _, data, _ in reader.raw_messages([topic])]


def test_controller_sigkill_plant_brakes_graph_runs_on_respawn_takes_over(
        ros_domain, probe, tmp_path):
    bag = tmp_path / 'bag'
    probe.subscribe('/plant/status', DiagnosticArray, depth=10000)
    probe.subscribe('/reference', MultiDOFJointTrajectory, depth=10)
    probe.subscribe('/joint_states', JointState, depth=10)
    probe.subscribe('/trajectory_status', DiagnosticArray, depth=100, latched=True)
    pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    start = Start(tmp_path, ros_domain, '--realtime', '--realtime-factor', str(RT_FACTOR),
                  *REALTIME_1KHZ_ARGS,
                  '--record', str(bag), '--respawn')
    try:
        wait_plant(probe, start, lambda s: s['braking'] == 'false', 180, 'brake released')
        assert probe.spin_until(lambda: probe.messages['/reference'], 60)
        assert probe.wait_matched(pub, readers=2)     # generator and recorder
        seen = len(probe.messages['/trajectory_status'])
        hold = probe.messages['/reference'][-1].points[0].transforms[0]
        pub.publish(goal_msg(hold, (0.15, 0.0, 0.0)))
        assert probe.spin_until(lambda: any(
            status_values(m)['state'] in ('accepted', 'executing')
            for m in probe.messages['/trajectory_status'][seen:]), 120), (
            [status_values(m) for m in probe.messages['/trajectory_status']],
            start.text()[-2000:])
        t_goal = plant_sim_ns(probe)
        wait_plant(probe, start, lambda s: float(s['sim_time']) * 1e9 >= t_goal + KILL_AFTER_NS,
                   120, 'moving')
        # and the wheels turning (how far the base has got by then depends on when the probe
        # heard the acceptance)
        assert probe.spin_until(lambda: probe.messages['/joint_states'] and max(
            abs(v) for v in probe.messages['/joint_states'][-1].velocity[7:9]) > 0.3, 120)
        controller = start.pid('controller')
        os.kill(controller, signal.SIGKILL)
        t_kill = plant_sim_ns(probe)
        seen = len(probe.messages['/plant/status'])
        braked = wait_any_plant(probe, start, seen, lambda s: s['braking'] == 'true'
                                and 'watchdog' in s['braking_reason'], 60, 'watchdog brake')
        # start reports it, respawns generator + controller; the new controller releases the
        # brake, and runs 0.5 s of sim
        assert probe.spin_until(lambda: 'respawned controller' in start.text(), 60), \
            start.text()[-3000:]
        t_respawn = plant_sim_ns(probe)
        wait_plant(probe, start, lambda s: s['braking'] == 'false', 180, 'brake released again')
        t_free = plant_sim_ns(probe)
        wait_plant(probe, start, lambda s: float(s['sim_time']) * 1e9 >= t_free + 500_000_000,
                   120, 'after the respawn')
        assert start.proc.poll() is None, start.text()[-3000:]     # the graph ran on
    finally:
        code = start.stop()
    out = start.text()
    assert f'controller (pid {controller}) exited with status -9' in out, out[-3000:]
    assert 'respawned controller' in out, out     # alone: the plan lived in the old one
    assert code == 1, out[-3000:]         # a node exited on its own during the run

    # the plant braked within its watchdog plus one step after its last command (the bag)
    t_cmd = watchdog_command_stamp(braked['braking_reason'])
    c_stamps, c_eff = arrays(bag_messages(bag, '/joint_commands', JointState), 'effort')
    s_stamps, s_eff = arrays(bag_messages(bag, '/joint_states', JointState), 'effort')
    s_vel = arrays(bag_messages(bag, '/joint_states', JointState), 'velocity')[1]
    first_braked = first_braked_state(s_stamps, s_eff, t_cmd)
    latency = (first_braked - DT_NS) - t_cmd
    wheels = np.abs(s_vel[:, 7:9]).max(axis=1)         # [rad/s]
    at_kill = wheels[np.searchsorted(s_stamps, t_cmd)]
    # the brake alone: 100 ms after it began, or just before the respawned controller's first
    # command if that came sooner (it then holds with the stability controller, which moves the
    # base to settle the ZMP)
    respawned = c_stamps[c_stamps > t_cmd + WATCHDOG_NS]
    t_after = first_braked + 100_000_000
    if respawned.size and respawned[0] - DT_NS < t_after:
        t_after = respawned[0] - DT_NS
    # (a respawn as quick as the watchdog leaves just the first braked state)
    alone = (s_stamps >= first_braked) & (s_stamps <= max(t_after, first_braked))
    after = wheels[alone].max() if alone.any() else np.inf
    braked_for = (t_after - first_braked) * 1e-9
    # the bag is complete across the kill and the respawn: a state every step, none twice
    gaps = np.diff(s_stamps)
    # the hand-over: the new controller's commands change by at most its torque rate limit
    # per tick (while the plant brakes they chase the brake's torques, core/controller.py
    # take_over), and so does the effort the plant applies when its brake lets go of them
    new = c_stamps > t_cmd + WATCHDOG_NS
    step = ControllerConfig().torque_rate_limit * DT_NS * 1e-9      # [N m] per tick
    d_cmd = np.abs(np.diff(c_eff[new], axis=0)) / (np.diff(c_stamps[new])[:, None] / DT_NS)
    # the release: the plant applies commands once they have been fresh for its
    # brake_release_time (0.2 s); the first state after that applying an earlier command
    # (while braked, a state's torques equal only the command that copies them, same stamp)
    first_sent = {}
    for t, e in zip(c_stamps[new], c_eff[new], strict=True):
        first_sent.setdefault(tuple(e), t)
    later = np.nonzero(s_stamps >= c_stamps[new][0] + RELEASE_NS)[0]
    applied_ours = [i for i in later if first_sent.get(tuple(s_eff[i]), s_stamps[i]) < s_stamps[i]]
    assert applied_ours, 'the plant never applied a new command'
    k = applied_ours[0]
    window = np.abs(np.diff(s_eff[k - 1:k + 50], axis=0)).max(axis=1)
    print(f'controller SIGKILLed at sim {t_kill * 1e-9:.3f} s; plant: {braked["braking_reason"]}; '
          f'brake latency {latency * 1e-6:.1f} ms sim after the last command (watchdog '
          f'{WATCHDOG_NS * 1e-6:.0f} ms + 1 step); wheels {at_kill:.2f} rad/s at the last '
          f'command, at most {after * 1e3:.3f} mrad/s braked alone for {braked_for * 1e3:.0f} '
          f'ms; respawn seen at '
          f'{t_respawn * 1e-9:.3f} s, brake released at {t_free * 1e-9:.3f} s; bag '
          f'/joint_states {s_stamps[0] * 1e-9:.3f}..{s_stamps[-1] * 1e-9:.3f} s, '
          f'{len(s_stamps)} states, largest gap {gaps.max() * 1e-6:.0f} ms; new controller: '
          f'{new.sum()} commands, max change {d_cmd.max():.3f} N m per tick (limit '
          f'{step:.1f}); applied effort: release step {window[0]:.3f}, in the 50 ticks after '
          f'{window.max():.3f} N m; released at state {s_stamps[k] * 1e-9:.3f} s')
    assert WATCHDOG_NS <= latency <= WATCHDOG_NS + DT_NS
    # it was moving; the brake (velocity motors at the effort limits) stops the wheels within
    # one step and holds them until the respawned controller's first command, however soon
    # that comes, even in the same step (measured: 1.55 rad/s -> 0.26 mrad/s; at most
    # 0.001-1.24 mrad/s while braked, for 0-100 ms)
    assert at_kill > 0.1
    assert after < 3e-3, (at_kill, after, braked_for)
    assert np.all(gaps == DT_NS)
    assert s_stamps[-1] >= t_free + 500_000_000 - 200_000_000
    assert new.sum() > 100
    tipped = [s for s in (status_values(m) for m in probe.messages['/plant/status'])
              if s['tipped'] == 'true']
    assert not tipped, tipped[0]
    # measured (4 runs): commands at most 4.8 N m a tick, 4.8 N m in the 50 ticks from the release
    assert d_cmd.max() <= step + 1e-9, d_cmd.max()
    assert window.max() <= step + 1e-6, (window[0], window.max())


def test_recorder_sigkill_the_graph_runs_to_its_duration(ros_domain, probe, tmp_path):
    probe.subscribe('/plant/status', DiagnosticArray, depth=10000)
    # 2 s: the launcher must see the recorder's exit before the plant's end (at 1 s it once
    # did not: the plant finished 0.3 s of sim after the kill, first)
    start = Start(tmp_path, ros_domain, '--record', str(tmp_path / 'bag'), '--duration', '2.0')
    try:
        # after the recorder's first flush (0.5 s of log time)
        wait_plant(probe, start, lambda s: float(s['sim_time']) >= 0.7, 180, 'running')
        os.kill(start.pid('recorder'), signal.SIGKILL)
        t_kill = plant_sim_ns(probe)
        assert probe.spin_until(lambda: start.proc.poll() is not None, 300), start.text()[-3000:]
        code = start.proc.returncode
    finally:
        start.stop()
    out = start.text()
    last = status_values(probe.messages['/plant/status'][-1])
    print(f'recorder SIGKILLed at sim {t_kill * 1e-9:.3f} s; the plant went on to '
          f'{last["sim_time"]} s (finished {last["finished"]}); scripts/start exit {code}')
    assert re.search(r'recorder \(pid \d+\) exited with status -9', out), out[-3000:]
    assert 'the graph runs on without a recorder' in out
    assert 'the plant reached --duration 2 s' in out, out[-3000:]
    assert last['finished'] == 'true' and float(last['sim_time']) >= 2.0 - 1e-9
    assert t_kill < 2_000_000_000
    assert code == 1
    kept = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            for m in bag_messages(tmp_path / 'bag', '/joint_states', JointState)]
    print(f'the bag as the kill left it: /joint_states {kept[0] * 1e-9:.3f}..'
          f'{kept[-1] * 1e-9:.3f} s' if kept else 'the bag is empty')
    assert kept and kept[0] == 0


def controller_statuses(probe, since_ns: int) -> list[dict]:
    return [status_values(m) for m in probe.messages['/controller/status']
            if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec > since_ns]


def test_observer_and_generator_sigkill_respawned_the_controller_carries_on(
        ros_domain, probe, tmp_path):
    """Realtime at a fiftieth of real time (the 20 ms watchdogs are 1 s of wall). The plant's
    brakes are counted, not asserted: a respawned node's start-up (imports, ~2 s of CPU on 2
    shared cores) can starve the controller past the plant's watchdog; seen once, 1 s of wall
    without a /reference while the observer restarted."""
    probe.subscribe('/plant/status', DiagnosticArray, depth=10000)
    probe.subscribe('/controller/status', DiagnosticArray, depth=10000)
    start = Start(tmp_path, ros_domain, '--realtime', '--realtime-factor', '0.02', '--respawn',
                  *REALTIME_1KHZ_ARGS)
    try:
        wait_plant(probe, start, lambda s: s['braking'] == 'false', 180, 'brake released')
        t_released = plant_sim_ns(probe)
        report = []
        controller_log = tmp_path / 'logs' / 'controller.log'
        for name, _stale in (('zmp_observer', 'zmp'), ('trajectory_generator', 'ref')):
            os.kill(start.pid(name), signal.SIGKILL)
            t_kill = plant_sim_ns(probe)
            assert probe.spin_until(lambda name=name: f'respawned {name}' in start.text(), 120), \
                start.text()[-3000:]
            t_respawn = plant_sim_ns(probe)
            # the respawned node's input is fresh again: the controller runs on with it (it
            # holds: no goal is executing, and a stale /zmp aborts one)
            assert probe.spin_until(lambda t_respawn=t_respawn: any(
                s['stale_inputs'] == 'none' and s['mode'] in ('hold', 'tracking')
                for s in controller_statuses(probe, t_respawn)), 180), \
                (name, t_respawn, [(s.get('mode'), s.get('stale_inputs'), s.get('reason'))
                                   for s in controller_statuses(probe, 0)[-4:]])
            # what the controller saw meanwhile (its status comes every 0.1 s of sim and can
            # miss a short outage; its log has every /reference one)
            seen = sorted({s['stale_inputs'] for s in controller_statuses(probe, t_kill)})
            report.append(f'{name} SIGKILLed at {t_kill * 1e-9:.3f} s, respawned at '
                          f'{t_respawn * 1e-9:.3f} s, controller tracking with fresh inputs by '
                          f'{plant_sim_ns(probe) * 1e-9:.3f} s (stale inputs in its statuses '
                          f'since the kill: {seen})')
        # the controller holds its plan itself: a dead generator is no stale input of its
        assert '/reference stale' not in controller_log.read_text()
        assert start.proc.poll() is None, start.text()[-3000:]
    finally:
        code = start.stop()
    out = start.text()
    statuses = [status_values(m) for m in probe.messages['/plant/status']]
    braked = [s for s in statuses if float(s['sim_time']) * 1e9 > t_released
              and s['braking'] == 'true']
    print('; '.join(report) + f'; plant braked in {len(braked)} statuses after the release')
    for name in ('zmp_observer', 'trajectory_generator'):
        assert re.search(rf'{name} \(pid \d+\) exited with status -9', out), out[-3000:]
    assert 'respawned controller' not in out
    assert not [s for s in statuses if s['tipped'] == 'true']
    assert code == 1
