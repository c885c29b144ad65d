"""core.supervisor: the stale-ZMP stop ramps the base's speed and yaw rate to zero at bounded
decelerations from what they were, and starts afresh once cleared."""
import math

import pytest

from zmp_mm_control.core.supervisor import StaleZmpStop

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
