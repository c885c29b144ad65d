"""core.supervisor: the stale-ZMP stop ramps the base's speed and yaw rate to zero at bounded
decelerations from what they were, and starts afresh once cleared; the tip latch, the idle
hold and the tick's label."""
import math

import numpy as np
import pytest

from zmp_mm_control.core.supervisor import IdleHold, StaleZmpStop, TipLatch, label
from zmp_mm_control.core.types import Command, Reference

MS = 1_000_000


def test_the_ramp_runs_from_the_measured_speed_to_zero():
    stop = StaleZmpStop(0.5, 2.0)
    assert not stop.active
    first = stop.command(100 * MS, (0.4, -0.3))
    assert stop.active
    assert (first.v0, first.psi0_dot) == (0.4, -0.3)
    assert (first.v0_dot, first.psi0_ddot) == (-0.5, 2.0)
    # later velocities are measured differently: the ramp keeps its start
    mid = stop.command(200 * MS, (1.0, 1.0))
    assert mid.v0 == pytest.approx(0.35) and mid.psi0_dot == pytest.approx(-0.1)
    end = stop.command(1000 * MS, (0.0, 0.0))       # 0.8 s / 0.15 s after it: both at rest
    assert (end.v0, end.psi0_dot, end.v0_dot, end.psi0_ddot) == (0.0, 0.0, 0.0, 0.0)
    for k in range(100, 1001, 7):                    # monotone, never past zero
        c = stop.command(k * MS, (0.0, 0.0))
        assert 0.0 <= c.v0 <= 0.4 and -0.3 <= c.psi0_dot <= 0.0
    stop.clear()
    assert not stop.active
    assert stop.command(2000 * MS, (-0.2, 0.0)).v0 == -0.2


def test_bad_decelerations_are_refused():
    for bad in (0.0, -1.0, math.nan, math.inf, '1'):
        with pytest.raises(ValueError, match='deceleration'):
            StaleZmpStop(bad, 1.0)
        with pytest.raises(ValueError, match='angular_deceleration'):
            StaleZmpStop(1.0, bad)


def test_tick_holds_the_pose_of_when_it_went_stale_and_forgets_it_after():
    stop = StaleZmpStop(0.5, 2.0)
    poses = iter(['pose at 10 ms', 'pose at 50 ms'])
    assert stop.tick(5 * MS, False, (0.3, 0.0), lambda: next(poses)) == (None, None)
    held, cmd = stop.tick(10 * MS, True, (0.3, 0.0), lambda: next(poses))
    assert held == 'pose at 10 ms' and cmd.v0 == 0.3
    held, cmd = stop.tick(20 * MS, True, (9.9, 9.9), lambda: next(poses))
    assert held == 'pose at 10 ms' and cmd.v0 == pytest.approx(0.3 - 0.5 * 0.01)
    assert stop.tick(30 * MS, False, (0.0, 0.0), lambda: next(poses)) == (None, None)
    assert not stop.active and stop.hold is None
    assert stop.tick(50 * MS, True, (0.0, 0.0), lambda: next(poses))[0] == 'pose at 50 ms'
    assert StaleZmpStop.aborts(True, True)
    assert not StaleZmpStop.aborts(True, False) and not StaleZmpStop.aborts(False, True)


def test_a_tip_latches_once_with_its_reason():
    latch = TipLatch()
    assert not latch.tipped
    assert not latch.report({'tipped': 'false', 'tip_reason': 'x'})
    assert latch.report({'tipped': 'true', 'tip_reason': 'base tilt 0.12 rad'}, 'msg')
    assert latch.tipped and latch.reason == 'base tilt 0.12 rad'
    # later reports (even of another reason, or 'false') change nothing
    assert not latch.report({'tipped': 'true', 'tip_reason': 'wheel off'})
    assert not latch.report({'tipped': 'false'})
    assert latch.reason == 'base tilt 0.12 rad'
    other = TipLatch()
    assert other.report({'tipped': 'true'}, 'status message') and other.reason == 'status message'
    fresh = TipLatch()
    assert fresh.report({'tipped': 'true'}) and fresh.reason == 'tipped'


def _ref(x):
    return Reference(position=np.array([x, 0.0, 1.0]), quaternion=np.array([0, 0, 0, 1.0]))


def test_the_idle_hold_is_taken_once_and_forgotten_when_a_plan_starts():
    idle = IdleHold()
    calls = []

    def now(x):
        return lambda: calls.append(x) or _ref(x)
    ref, is_idle = idle.reference(None, False, now(1.0))
    assert is_idle and ref.position[0] == 1.0
    ref, is_idle = idle.reference(None, False, now(2.0))      # the first idle pose is kept
    assert is_idle and ref.position[0] == 1.0 and calls == [1.0]
    plan = _ref(5.0)
    ref, is_idle = idle.reference(plan, True, now(3.0))
    assert not is_idle and ref is plan and idle.hold is None
    ref, is_idle = idle.reference(plan, False, now(3.0))
    assert not is_idle and ref is plan
    ref, is_idle = idle.reference(None, False, now(4.0))      # idle again: the pose of now
    assert is_idle and ref.position[0] == 4.0 and calls == [1.0, 4.0]


@pytest.mark.parametrize('mode, idle, stale, held, want_mode, want_reason', [
    ('tracking', False, '', False, 'tracking', ''),
    ('tracking', True, '', False, 'hold', ''),
    ('tracking', False, 'zmp', True, 'hold', 'stale inputs: zmp'),
    ('tracking', False, 'com', False, 'tracking', 'stale inputs: com'),
    ('hold', False, 'zmp', True, 'hold', 'stale inputs: zmp'),
    ('brake', True, 'zmp', True, 'brake', 'singular'),
])
def test_the_label_names_holding_and_stale_inputs(mode, idle, stale, held, want_mode,
                                                   want_reason):
    cmd = Command(effort=np.zeros(9), mode=mode, reason='singular' if mode == 'brake' else '')
    out = label(cmd, idle, stale, held)
    assert (out.mode, out.reason) == (want_mode, want_reason)


def test_override_watch_tells_a_brake_from_a_command_applied():
    from zmp_mm_control.core.supervisor import OverrideWatch
    w = OverrideWatch(depth=3)
    assert not w.overridden([1.0] * 9)                  # nothing sent yet: nothing to tell
    for k in range(4):
        w.sent([float(k)] * 9)
    assert not w.overridden([3.0] * 9)                  # the newest command
    assert not w.overridden([1.0] * 9)                  # one the plant may still apply
    assert w.overridden([0.0] * 9)                      # older than the watch keeps
    assert w.overridden([3.0] * 8 + [2.9])              # the brake's torques
