"""Trajectory generator SIGKILLed mid-goal (realtime): the controller stops the tool smoothly
(a bounded deceleration, measured on the plant's ground truth) and holds; its status says why."""
import numpy as np
import pytest

from fault_helpers import (DT_NS, RT_FACTOR, assert_not_tipped, ee_track, hold_reference, kill,
                           ns, send_goal, sim_now, start_run, status_values, subscribe_all,
                           unexpected_dead, wait_sim, wait_status, watchdog_brakes)
from zmp_mm_control.launch import ProcessGraph

STOP_DECELERATION = 1.0     # [m/s^2] the controller's default stop_deceleration
STOP_RAMP = 0.1             # [s] the controller's default stop_ramp_time
WATCHDOG = 0.02             # [s sim time] the controller's default watchdog_timeout
ATTEMPTS = 3                # a run whose controller stalled past the plant's watchdog is redone


def smoothed_derivative(t, x, window: int, dt: float = DT_NS * 1e-9):
    """Central differences over `window` samples: (t_mid, dx/dt), only where the window holds
    every tick (a message the probe missed would stretch it: a difference over a gap is not
    the robot's derivative)."""
    span = t[window:] - t[:-window]
    whole = np.abs(span - window * dt) < 1e-6
    return ((t[window:] + t[:-window]) / 2)[whole], ((x[window:] - x[:-window]) /
                                                      span[:, None])[whole]


def _kill_generator_while_cruising(graph, probe, subscribe: bool) -> list[str]:
    """Graph up, a 0.3 m goal, the generator SIGKILLed while cruising, 1.2 s of sim time on:
    the plant's watchdog brakes of the run (none: the controller's stop is measurable)."""
    start_run(graph, realtime=True)
    if subscribe:
        subscribe_all(probe)
    start = hold_reference(probe)
    wait_status(probe, '/plant/status', lambda s: s['braking'] == 'false', 60)
    send_goal(probe, start, (0.3, 0.0, 0.0))
    t_goal = sim_now(probe)
    wait_sim(probe, graph, t_goal + 400_000_000, timeout=120)    # cruising
    assert kill(graph.nodes['trajectory_generator']) == -9
    t_kill = sim_now(probe)
    wait_sim(probe, graph, t_kill + 1_200_000_000, timeout=180)   # stop (~0.3 s) + settle
    return watchdog_brakes(graph)


def test_generator_sigkill_stops_the_tool_smoothly_and_holds(graph, probe, ros_domain,
                                                             tmp_path):
    """A run in which the controller stalled for more than the plant's watchdog (20 ms of sim
    time, 0.4 s of wall time at RT_FACTOR) is the plant's brake, not the controller's stop: it
    is redone on a fresh graph, up to ATTEMPTS runs; if every one stalled, the test fails."""
    runs, current = [], graph
    try:
        for attempt in range(ATTEMPTS):
            if attempt:
                current.stop(timeout=3.0)
                for messages in probe.messages.values():
                    messages.clear()
                current = ProcessGraph(ros_domain, tmp_path / f'logs_retry{attempt}')
            brakes = _kill_generator_while_cruising(current, probe, subscribe=attempt == 0)
            runs.append(brakes)
            if not brakes:
                break
            print(f'run {attempt + 1}: the plant\'s watchdog braked ({brakes[0]}); again')
        else:
            pytest.fail(f'in all {ATTEMPTS} runs the controller stalled for more than the '
                        f'plant\'s watchdog ({WATCHDOG} s of sim time, '
                        f'{WATCHDOG / RT_FACTOR:.1f} s of wall time here) and the plant braked: '
                        f'the stop was never measurable: {[r[0] for r in runs]}')
        _check_the_stop(current, probe)
    finally:
        if current is not graph:
            current.stop(timeout=3.0)


def _check_the_stop(graph, probe):
    refs = probe.messages['/reference']
    t_ref = max(ns(m) for m in refs)
    last = max(refs, key=ns).points[0].velocities[0].linear
    v_ref = float(np.linalg.norm([last.x, last.y, last.z]))

    t, p = ee_track(probe, since_ns=t_ref - 200_000_000)
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, p = t[keep], p[keep]
    tv, v = smoothed_derivative(t, p, 10)                 # [m/s] over 10 ms
    ta, a = smoothed_derivative(tv, v, 20)                # [m/s^2] over 20 ms
    speed = np.linalg.norm(v, axis=1)
    after = ta > t_ref * 1e-9
    a_max = float(np.linalg.norm(a[after], axis=1).max())
    # holds: from 0.1 s after the stop's end, the tool stays put (the shaped base may still
    # be settling, the tool must not follow it); net speed over the last 100 ms
    t_stop_end = t_ref * 1e-9 + WATCHDOG + v_ref / STOP_DECELERATION + STOP_RAMP
    hold = t > t_stop_end + 0.1
    wobble = float(np.linalg.norm(p[hold] - p[-1], axis=1).max())
    k = np.searchsorted(t, t[-1] - 0.1)
    v_end = float(np.linalg.norm(p[-1] - p[k]) / (t[-1] - t[k]))
    before = speed[(tv > t_ref * 1e-9 - 0.05) & (tv < t_ref * 1e-9)]
    statuses = [status_values(m) for m in probe.messages['/controller/status']
                if ns(m) > t_ref]
    stopping = [s for s in statuses if 'stale inputs: ref' in s.get('reason', '')]
    missing = int(round((t[-1] - t[0]) / (DT_NS * 1e-9))) + 1 - len(t)
    print(f'{missing} ground-truth samples the probe missed (no derivative across them)')
    print(f'last reference {t_ref * 1e-9:.3f} s at {v_ref:.3f} m/s; tool {before.mean():.3f} m/s '
          f'before; peak tool deceleration after the loss {a_max:.3f} m/s^2 (stop_deceleration '
          f'{STOP_DECELERATION} m/s^2); holding within {wobble * 1e3:.3f} mm over '
          f'{t[-1] - t_stop_end - 0.1:.2f} s, {v_end * 1e3:.3f} mm/s at the end; last '
          f"status: {statuses[-1]['mode']}, {statuses[-1]['reason']!r}")
    assert v_ref > 0.1 and before.mean() > 0.1          # it was moving when the generator died
    assert a_max < 1.5 * STOP_DECELERATION              # bounded: no jump, no hard brake
    assert hold.sum() > 300 and wobble < 0.5e-3 and v_end < 2e-3   # stopped and holds
    assert stopping and statuses[-1]['mode'] == 'hold', statuses[-1]
    assert statuses[-1]['stopping'] == 'stopped' and 'ref' in statuses[-1]['stale_inputs']
    # stopped where the profile says: carried on for the watchdog (20 ms), then
    # v^2 / (2 a) + v T_ramp / 2 (the deceleration ramps in and out over T_ramp)
    p_ref = max(refs, key=ns).points[0].transforms[0].translation
    overshoot = float(np.linalg.norm(p[-1] - [p_ref.x, p_ref.y, p_ref.z]))
    expected = v_ref * WATCHDOG + v_ref ** 2 / 2 / STOP_DECELERATION + v_ref * STOP_RAMP / 2
    print(f'stopped {overshoot * 1e3:.1f} mm past the last reference (v T_w + v^2/2a + '
          f'v T_ramp/2 = {expected * 1e3:.1f} mm)')
    assert abs(overshoot - expected) < 3e-3
    plant = status_values(probe.messages['/plant/status'][-1])
    assert plant['braking'] == 'false'                  # the controller, not the watchdog
    assert_not_tipped(probe)
    assert not unexpected_dead(graph)
