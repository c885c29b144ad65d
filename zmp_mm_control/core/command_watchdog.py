"""The realtime plant's command watchdog: which command to apply, when to brake, what was late.

Times are sim time [ns]. ``arrive(stamp, now)`` takes a valid command that came at `now`;
``check(now)`` says whether the step at `now` brakes and why:

- no command yet: brake;
- the newest command answers a state older than ``timeout_ns`` (the controller died, hangs, or
  is so far behind that it steers from the past): brake;
- after a brake, until the commands have been fresh for ``release_ns``: still braked (a
  controller that is starting, or recovering from a stall, is not handed a robot it may drop
  again a moment later; brake, release, brake ... shakes a top-heavy robot over).

A command that arrives ``late_ns`` or more after the state it answers is applied (late) and
counted; so is its age at arrival. Plain data; the plant node applies the verdicts.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AGE_WINDOW = 4096   # [commands] ring buffer of arrival ages for the status percentiles


@dataclass(frozen=True)
class Verdict:
    brake: bool
    reason: str = ''


class CommandWatchdog:
    def __init__(self, timeout_ns: int, late_ns: int, release_ns: int = 0):
        if timeout_ns <= 0:
            raise ValueError(f'the watchdog timeout must be > 0 ns, got {timeout_ns}')
        if release_ns < 0:
            raise ValueError(f'the release time must be >= 0 ns, got {release_ns}')
        self.timeout_ns = int(timeout_ns)
        self.late_ns = int(late_ns)
        self.release_ns = int(release_ns)
        self._fresh_since: int | None = None   # braked: sim time the commands became fresh
        self.braked = True
        self.stamp_ns: int | None = None     # stamp of the command held
        self.accepted = 0
        self.late = 0
        self._ages = np.zeros(AGE_WINDOW, dtype=np.int64)
        self._n = 0

    def refusal(self, stamp_ns: int, now_ns: int) -> str:
        """Why a command stamped `stamp_ns` cannot be used at `now_ns` ('' if it can)."""
        if stamp_ns > now_ns:
            return f'stamp {stamp_ns} ns is ahead of the sim time {now_ns} ns'
        if self.stamp_ns is not None and stamp_ns < self.stamp_ns:
            return f'stamp {stamp_ns} ns is older than the command held ({self.stamp_ns} ns)'
        return ''

    def arrive(self, stamp_ns: int, now_ns: int) -> None:
        """A usable command (``refusal`` said '') came at `now_ns`."""
        age = now_ns - stamp_ns
        self.stamp_ns = int(stamp_ns)
        self.accepted += 1
        self.late += int(age >= self.late_ns)
        self._ages[self._n % AGE_WINDOW] = age
        self._n += 1

    def check(self, now_ns: int) -> Verdict:
        """The verdict for the step at `now_ns` (checks come in time order)."""
        verdict = self._stale(now_ns)
        if verdict is not None:
            self.braked, self._fresh_since = True, None
            return verdict
        if self.braked:
            if self._fresh_since is None:
                self._fresh_since = now_ns
            fresh = now_ns - self._fresh_since
            if fresh < self.release_ns:
                return Verdict(True, f'commands fresh for {fresh * 1e-9:.3f} s of the '
                                     f'{self.release_ns * 1e-9:g} s that release the brake')
            self.braked = False
        return Verdict(False)

    def _stale(self, now_ns: int) -> Verdict | None:
        if self.stamp_ns is None:
            return Verdict(True, 'no command yet')
        if now_ns - self.stamp_ns > self.timeout_ns:
            return Verdict(True, f'newest command (stamp {self.stamp_ns * 1e-9:.3f} s) older than '
                                 f'the watchdog {self.timeout_ns * 1e-9:g} s of sim time')
        return None

    def age_stats(self) -> tuple[float, float, float]:
        """Median, p99 and max arrival age [s] of the last AGE_WINDOW commands (0 if none)."""
        n = min(self._n, AGE_WINDOW)
        if n == 0:
            return 0.0, 0.0, 0.0
        ages = self._ages[:n] * 1e-9
        return (float(np.median(ages)), float(np.percentile(ages, 99)), float(ages.max()))
