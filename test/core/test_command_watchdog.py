"""core.command_watchdog: the realtime plant brakes without a command, or on one older than
its watchdog; a command that comes after the next state is applied and counted late."""
import pytest

from zmp_mm_control.core.command_watchdog import CommandWatchdog, Verdict

MS = 1_000_000


def test_brakes_until_the_first_command_and_after_the_watchdog():
    w = CommandWatchdog(timeout_ns=20 * MS, late_ns=8 * MS)
    assert w.check(0) == Verdict(True, 'no command yet')
    w.arrive(100 * MS, 103 * MS)
    assert w.check(104 * MS) == Verdict(False)
    assert not w.check(120 * MS).brake                 # exactly the watchdog: still applied
    verdict = w.check(120 * MS + 1)
    assert verdict.brake and 'stamp 0.100 s' in verdict.reason and 'watchdog 0.02' in verdict.reason
    w.arrive(118 * MS, 121 * MS)                       # a fresh one releases
    assert not w.check(121 * MS).brake


def test_commands_from_the_future_or_older_than_the_held_one_are_refused():
    w = CommandWatchdog(timeout_ns=20 * MS, late_ns=8 * MS)
    assert 'ahead' in w.refusal(5 * MS, 4 * MS)
    assert w.refusal(4 * MS, 4 * MS) == ''
    w.arrive(4 * MS, 4 * MS)
    assert 'older than the command held' in w.refusal(3 * MS, 6 * MS)
    assert w.refusal(4 * MS, 6 * MS) == ''


def test_late_commands_and_ages_are_counted():
    w = CommandWatchdog(timeout_ns=20 * MS, late_ns=8 * MS)
    assert w.age_stats() == (0.0, 0.0, 0.0)
    for k, age in enumerate([4, 4, 4, 8, 12]):        # [ms] at arrival
        w.arrive(10 * k * MS, (10 * k + age) * MS)
    assert (w.accepted, w.late) == (5, 2)              # 8 ms and 12 ms: after the next state
    median, p99, worst = w.age_stats()
    assert median == pytest.approx(0.004) and worst == pytest.approx(0.012)
    assert 0.008 < p99 <= 0.012


def test_a_bad_timeout_is_refused():
    with pytest.raises(ValueError, match='timeout'):
        CommandWatchdog(timeout_ns=0, late_ns=1)


def test_the_brake_is_released_only_after_the_commands_were_fresh_for_the_release_time():
    w = CommandWatchdog(timeout_ns=20 * MS, late_ns=8 * MS, release_ns=50 * MS)
    assert w.check(0).brake
    for t in range(0, 50, 4):                  # a fresh command every 4 ms from t = 0
        w.arrive(t * MS, (t + 2) * MS)
        verdict = w.check((t + 2) * MS)
        assert verdict.brake and 'release the brake' in verdict.reason, t
    w.arrive(50 * MS, 52 * MS)
    assert not w.check(52 * MS).brake          # fresh since 2 ms: 50 ms later, released
    assert not w.check(70 * MS).brake
    assert w.check(71 * MS).brake              # 21 ms old: the watchdog
    w.arrive(71 * MS, 72 * MS)                 # back at once, but the release time runs again
    assert w.check(72 * MS).brake
    w.arrive(121 * MS, 122 * MS)
    assert not w.check(122 * MS).brake
    with pytest.raises(ValueError, match='release'):
        CommandWatchdog(timeout_ns=1, late_ns=1, release_ns=-1)
