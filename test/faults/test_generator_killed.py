"""Trajectory generator SIGKILLed mid-goal (realtime): the controller stops the tool smoothly
(a bounded deceleration, measured on the plant's ground truth) and holds; its status says why."""
import numpy as np
import pytest

from fault_helpers import (assert_not_tipped, ee_track, kill, ns, sim_now, start_moving,
                           status_values, unexpected_dead, wait_sim)

STOP_DECELERATION = 1.0     # [m/s^2] the controller's default stop_deceleration
WATCHDOG = 0.02             # [s sim time] the controller's default watchdog_timeout


def smoothed_derivative(t, x, window: int):
    """Central differences over `window` samples: (t_mid, dx/dt)."""
    return (t[window:] + t[:-window]) / 2, (x[window:] - x[:-window]) / (
        (t[window:] - t[:-window])[:, None])


@pytest.mark.xfail(strict=False, reason=(
    'open (issue 8), since ZMP shaping: the tool\'s peak deceleration on ground truth during '
    'the smooth stop measured 1.45-1.66 m/s^2 in several runs against the bound 1.5 (setting '
    '1.0); before the shaping 1.11-1.14. The shaped base\'s accelerations leak into the tool '
    'during the stop; the bound is kept, the behaviour must come back under it.'))
def test_generator_sigkill_stops_the_tool_smoothly_and_holds(graph, probe):
    _, _, t_goal = start_moving(graph, probe, (0.3, 0.0, 0.0))
    wait_sim(probe, graph, t_goal + 400_000_000, timeout=120)    # cruising
    assert kill(graph.nodes['trajectory_generator']) == -9
    t_kill = sim_now(probe)
    wait_sim(probe, graph, t_kill + 1_200_000_000, timeout=180)   # stop (~0.3 s) + settle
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
    v_end = float(speed[tv > tv[-1] - 0.05].max())
    before = speed[(tv > t_ref * 1e-9 - 0.05) & (tv < t_ref * 1e-9)]
    statuses = [status_values(m) for m in probe.messages['/controller/status']
                if ns(m) > t_ref]
    stopping = [s for s in statuses if 'stale inputs: ref' in s.get('reason', '')]
    print(f'last reference {t_ref * 1e-9:.3f} s at {v_ref:.3f} m/s; tool {before.mean():.3f} m/s '
          f'before; peak tool deceleration after the loss {a_max:.3f} m/s^2 (stop_deceleration '
          f'{STOP_DECELERATION} m/s^2); tool speed at the end {v_end * 1e3:.3f} mm/s; last '
          f"status: {statuses[-1]['mode']}, {statuses[-1]['reason']!r}")
    assert v_ref > 0.1 and before.mean() > 0.1          # it was moving when the generator died
    assert a_max < 1.5 * STOP_DECELERATION              # bounded: no jump, no hard brake
    assert v_end < 2e-3                                 # stopped
    assert stopping and statuses[-1]['mode'] == 'hold', statuses[-1]
    assert statuses[-1]['stopping'] == 'stopped' and 'ref' in statuses[-1]['stale_inputs']
    # stopped where the profile says: carried on for the watchdog (20 ms), then v^2 / (2 a)
    p_ref = max(refs, key=ns).points[0].transforms[0].translation
    overshoot = float(np.linalg.norm(p[-1] - [p_ref.x, p_ref.y, p_ref.z]))
    expected = v_ref * WATCHDOG + v_ref ** 2 / 2 / STOP_DECELERATION
    print(f'stopped {overshoot * 1e3:.1f} mm past the last reference (v T_w + v^2/2a = '
          f'{expected * 1e3:.1f} mm)')
    assert abs(overshoot - expected) < 3e-3
    plant = status_values(probe.messages['/plant/status'][-1])
    assert plant['braking'] == 'false'                  # the controller, not the watchdog
    assert_not_tipped(probe)
    assert not unexpected_dead(graph)
