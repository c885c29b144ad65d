"""What the controller does when an input goes stale (realtime; docs/faults.md), the plant
reports a tip, or no plan is followed, on plain data.

- stale state (or odometry): nothing to answer with; the plant brakes on its own watchdog.
- the plant applied torques it was not sent (its brake; realtime): ``OverrideWatch`` says so,
  and the controller takes over from the torques applied, as after the start's brake.
- the plant reports tipped: ``TipLatch`` keeps that until restart (plans refused, safe mode).
- no plan to follow: ``IdleHold`` keeps the pose of the first idle tick as the reference, so
  the stability controller settles the ZMP before a goal comes.
- stale ZMP / COM: the plan is aborted, the tool held where it is and the base brought to a
  stop at a bounded deceleration (a step to zero speed pitches a top-heavy robot onto its
  casters); the controller never steers the base on old ZMP data. ``StaleZmpStop`` is that
  stop: ``tick(stamp, stale, base_velocity, hold_now)`` every tick says what to track and the
  base command while the ZMP is stale (None, None once it is back).
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np

from .types import BaseCommand, Command, Reference


class TipLatch:
    """The plant's tip report, latched: once tipped the controller stays in its safe mode
    until it is restarted (a tipped robot is righted by hand, not by a plan)."""

    def __init__(self) -> None:
        self.reason = ''

    @property
    def tipped(self) -> bool:
        return bool(self.reason)

    def report(self, values: dict, message: str = '') -> bool:
        """One /plant/status entry's key/values; True when it newly latches a tip."""
        if self.reason or values.get('tipped') != 'true':
            return False
        self.reason = values.get('tip_reason') or message or 'tipped'
        return True


class OverrideWatch:
    """Whether the plant applied what the controller sent: the efforts a state reports are,
    bit for bit, one of the last `depth` commands (the realtime plant applies the newest
    command it has; saturation is the controller's own) unless the plant braked."""

    def __init__(self, depth: int):
        # as lists of floats: list equality is exact and one C loop (every realtime tick)
        self._sent: deque = deque(maxlen=max(1, int(depth)))

    def sent(self, effort) -> None:
        self._sent.append(np.asarray(effort, float).tolist())

    def overridden(self, applied) -> bool:
        """True if `applied` (the state's efforts) is none of the recent commands (False
        before the first)."""
        return bool(self._sent) and np.asarray(applied, float).tolist() not in self._sent


class IdleHold:
    """The reference while no plan is followed: the pose of the first tick without one, kept
    until a plan starts (then forgotten, and taken afresh when the controller is idle again)."""

    def __init__(self) -> None:
        self.hold: Reference | None = None

    def reference(self, plan_reference: Reference | None, plan_started: bool,
                  hold_now: Callable[[], Reference]) -> tuple[Reference, bool]:
        """(reference to track, idle): the plan's when it gives one, else the held pose."""
        if plan_started:
            self.hold = None
        if plan_reference is not None:
            return plan_reference, False
        if self.hold is None:
            self.hold = hold_now()
        return self.hold, True


def label(command: Command, idle: bool, stale: str, zmp_held: bool) -> Command:
    """The tick's mode and reason as the node reports them: holding (not tracking) while idle
    or while the stale-ZMP stop holds the tool; a stale input named unless braking."""
    if idle and command.mode == 'tracking':
        command.mode = 'hold'
    if stale and command.mode != 'brake':
        command.reason = f'stale inputs: {stale}'
        if zmp_held and command.mode == 'tracking':
            command.mode = 'hold'
    return command


class StaleZmpStop:
    """The base's speed and yaw rate ramped to zero from what they were when the ZMP went
    stale, at `deceleration` [m/s^2] and `angular_deceleration` [rad/s^2]."""

    def __init__(self, deceleration: float, angular_deceleration: float):
        for name, value in (('deceleration', deceleration),
                            ('angular_deceleration', angular_deceleration)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'stale-ZMP stop {name} must be a finite number > 0, '
                                 f'got {value!r}')
        self.deceleration = float(deceleration)
        self.angular_deceleration = float(angular_deceleration)
        self._from: tuple | None = None     # (stamp [ns], v0 [m/s], psi0_dot [rad/s])
        self.hold: Reference | None = None  # the tool pose held while the ZMP is stale

    @property
    def active(self) -> bool:
        return self._from is not None

    def clear(self) -> None:
        self._from = None
        self.hold = None

    @staticmethod
    def aborts(stale: bool, executing: bool) -> bool:
        """A plan executing when the ZMP goes stale is aborted (not resumed afterwards)."""
        return stale and executing

    def tick(self, stamp: int, stale: bool, base_velocity,
             hold_now: Callable[[], Reference]) -> tuple[Reference | None, BaseCommand | None]:
        """(reference to track, base command) while the ZMP is stale: the tool held where it
        was when it went stale (`hold_now()` then), the base ramped down; (None, None) when it
        is not (and the stop forgotten)."""
        if not stale:
            self.clear()
            return None, None
        if self.hold is None:
            self.hold = hold_now()
        return self.hold, self.command(stamp, base_velocity)

    def command(self, stamp: int, base_velocity) -> BaseCommand:
        """The base command at `stamp` [ns]; the first call fixes the ramp's start from the
        measured (v0, psi0_dot)."""
        if self._from is None:
            self._from = (int(stamp), float(base_velocity[0]), float(base_velocity[1]))
        t0, v0, w0 = self._from
        tau = (stamp - t0) * 1e-9
        a, alpha = self.deceleration, self.angular_deceleration
        v = math.copysign(max(abs(v0) - a * tau, 0.0), v0)
        w = math.copysign(max(abs(w0) - alpha * tau, 0.0), w0)
        return BaseCommand(v0=v, psi0_dot=w, v0_dot=-math.copysign(a, v0) if v else 0.0,
                           psi0_ddot=-math.copysign(alpha, w0) if w else 0.0)
