"""Speed scaling: stability's authority over the task.

The controller owns the plan and advances along it by ``f * dt`` of trajectory time a tick, as
ros2_controllers' joint_trajectory_controller does with its speed scaling factor. ``f`` in [0, 1]
falls when the ZMP's margin to the support polygon, the tool's reach from the base or an arm
joint's slack to its limit leave their bands, and recovers when they are back; it moves with
bounded rate and acceleration so that the reference stays smooth and the tool stays on its path:

    position p(s),  velocity f v(s),  acceleration f^2 a(s) + f' v(s)   (s: trajectory time)

``PlanFollower.step(signals, dt) -> ReferenceSample`` on plain data; docs/speed_scaling.md.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from .trajectory import ReferenceSample


class Plan(Protocol):
    """What a plan offers (core.trajectory.Trajectory, core.sampled_trajectory's)."""
    duration: float
    final_sample: ReferenceSample

    def sample(self, t: float) -> ReferenceSample: ...

    def sample_many(self, ts) -> dict: ...

    def linear_acceleration_many(self, ts) -> np.ndarray: ...


@dataclass(frozen=True)
class SpeedScalingConfig:
    """When and how fast the task slows; units in brackets. ``validate()`` names the culprit."""
    enabled: bool = True
    margin_slow: float = 0.10       # [m] ZMP margin below which f falls ...
    margin_stop: float = 0.05       # [m] ... to 0 at this margin
    reach_slow: float = 0.09        # [m] projected reach change beyond which f falls ...
    reach_stop: float = 0.15        # [m] ... to 0 here
    bearing_slow: float = 0.16      # [rad] projected bearing change likewise
    bearing_stop: float = 0.35      # [rad]
    joint_limit_slow: float = 0.15  # [rad] an arm joint's projected slack to its limit below
                                    # which f falls ...
    joint_limit_stop: float = 0.03  # [rad] ... to 0 here (a last guard: the generator keeps
                                    # plans 0.25 rad in, the arm's redundancy may not)
    joint_limit_deceleration: float = 5.0  # [rad/s^2] slack projected at this stopping rate
    acceleration_limit: float = 1.4  # [m/s^2] the tool's planned acceleration is scaled to at
                                     # most this (f^2 |a|), f lowered ahead over `preview`:
                                     # about what the base brakes with on its wheels' grip
    preview: float = 0.5            # [s] of plan time looked ahead for that
    preview_rate: float = 1.0       # [1/s] largest rate at which f falls for the preview
    fall_rate: float = 2.0          # [1/s] largest rate at which f falls
    rise_rate: float = 0.5          # [1/s] largest rate at which f recovers
    max_f_acceleration: float = 20.0  # [1/s^2] bound on f'' (the reference's jerk)
    time_constant: float = 0.05     # [s] f's approach to its target inside those bounds
    stall_timeout: float = 10.0     # [s] the plan advanced less than stall_level times this
    stall_level: float = 0.05       # [-] in the last stall_timeout: it is stalled (a crawl too)
    # A plan from rest waits until the robot has settled: the ZMP within settle_zmp of the
    # shaping's target and the base slower than these, for settle_time; at most settle_timeout
    settle_zmp: float = 0.003       # [m]
    settle_speed: float = 0.01      # [m/s]
    settle_yaw_rate: float = 0.02   # [rad/s]
    settle_time: float = 0.3        # [s]
    settle_timeout: float = 5.0     # [s] then it starts unsettled (and says so); 0: no wait

    def validate(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == 'enabled':
                if not isinstance(v, bool):
                    raise ValueError(f'speed scaling parameter enabled must be a boolean, '
                                     f'got {v!r}')
                continue
            low = 'settle_timeout' == f.name     # 0 turns the wait off
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0 or (v == 0 and not low):
                raise ValueError(f'speed scaling parameter {f.name} must be a finite number '
                                 f"{'>= 0' if low else '> 0'}, got {v!r}")
        for slow, stop in (('margin_stop', 'margin_slow'), ('reach_slow', 'reach_stop'),
                           ('bearing_slow', 'bearing_stop'),
                           ('joint_limit_stop', 'joint_limit_slow')):
            if getattr(self, slow) >= getattr(self, stop):
                raise ValueError(f'speed scaling parameter {slow} = {getattr(self, slow)} must be '
                                 f'< {stop} = {getattr(self, stop)}')
        if self.stall_level >= 1:
            raise ValueError(f'speed scaling parameter stall_level must be < 1, got '
                             f'{self.stall_level}')


@dataclass(frozen=True)
class StabilitySignals:
    """What the last tick said about stability (the controller's belief, not ground truth)."""
    zmp_margin: float = math.inf       # [m] least margin of the observed and predicted ZMP
    reach: float = 0.0                 # [m] projected change of the tool's reach (signed)
    bearing: float = 0.0               # [rad] projected change of its bearing (signed)
    joint_limit: float = math.inf      # [rad] least projected slack of an arm joint to a limit
    # whether the robot has settled, for a plan that starts from rest (core/plan_executor.py):
    zmp_settle_error: float = 0.0      # [m] observed ZMP from the shaping's target (inf: none)
    base_speed: float = 0.0            # [m/s] |forward velocity| of the base
    base_yaw_rate: float = 0.0         # [rad/s] |yaw rate| of the base


def joint_limit_slack(position, velocity, lower, upper, deceleration: float) -> float:
    """[rad] the least distance of a joint to the limit it moves toward, less the distance it
    needs to stop at `deceleration` [rad/s^2] (to the nearer limit when at rest)."""
    q, qd = np.asarray(position, float), np.asarray(velocity, float)
    up, down = np.asarray(upper) - q, q - np.asarray(lower)
    ahead = np.where(qd > 0, up, np.where(qd < 0, down, np.minimum(up, down)))
    return float((ahead - qd * qd / (2.0 * deceleration)).min())


def ramp_down(value: float, slow: float, stop: float) -> float:
    """1 at or below `slow`, 0 at or beyond `stop`, linear between."""
    if value <= slow:
        return 1.0
    if value >= stop:
        return 0.0
    return (stop - value) / (stop - slow)


def scaling_target(signals: StabilitySignals, cfg: SpeedScalingConfig) -> tuple[float, str]:
    """(f_target, reason): the most restrictive of the signals; reason '' at 1."""
    candidates = (
        (ramp_down(-signals.zmp_margin, -cfg.margin_slow, -cfg.margin_stop), 'zmp_margin'),
        (ramp_down(abs(signals.reach), cfg.reach_slow, cfg.reach_stop), 'reach'),
        (ramp_down(abs(signals.bearing), cfg.bearing_slow, cfg.bearing_stop), 'bearing'),
        (ramp_down(-signals.joint_limit, -cfg.joint_limit_slow, -cfg.joint_limit_stop),
         'joint_limit'),
    )
    if not all(math.isfinite(c[0]) for c in candidates):   # min() would pass a NaN over
        return 0.0, 'not_finite'
    target, reason = min(candidates, key=lambda c: c[0])
    return target, (reason if target < 1.0 else '')


class SpeedScaling:
    """The factor f and its rate, moved toward a target with bounded rate and acceleration."""

    def __init__(self, config: SpeedScalingConfig = SpeedScalingConfig()):
        config.validate()
        self.config = config
        self.f = 1.0
        self.f_dot = 0.0            # [1/s]
        self.reason = ''
        self._clock = 0.0           # [s] sim time scaled
        self._progress = 0.0        # [s] trajectory time advanced
        self._window: deque = deque()   # (clock, progress) over the last stall_timeout

    def reset(self) -> None:
        self.f, self.f_dot, self.reason = 1.0, 0.0, ''
        self._clock, self._progress = 0.0, 0.0
        self._window.clear()

    @property
    def time_lost(self) -> float:
        """[s] sim time scaled minus trajectory time advanced."""
        return self._clock - self._progress

    @property
    def stalled(self) -> bool:
        """The plan advanced less than stall_level x stall_timeout over the last
        stall_timeout (held at f near 0, or crawling)."""
        window, timeout = self._window, self.config.stall_timeout
        return (bool(window) and self._clock - window[0][0] >= timeout - 1e-9
                and self.recent_progress < self.config.stall_level * timeout)

    def stall_reason(self) -> str:
        """Why a stalled plan is aborted (the controller node's goal status, the campaign)."""
        cfg = self.config
        return (f'stalled: the plan advanced {self.recent_progress:.2f} s in the last '
                f'{cfg.stall_timeout:g} s (less than stall_level {cfg.stall_level:g} of it; '
                f'speed scaling: {self.reason or "free"})')

    @property
    def recent_progress(self) -> float:
        """[s] trajectory time advanced over the last stall_timeout (or since the start)."""
        return self._progress - self._window[0][1] if self._window else 0.0

    def step(self, signals: StabilitySignals, dt: float, cap: float = 1.0) -> float:
        """Advance f by one tick of dt [s] toward the stability signals' target and at most
        `cap` (the preview of the plan's acceleration); returns f."""
        cfg = self.config
        if not cfg.enabled:
            self.f, self.f_dot, self.reason = 1.0, 0.0, ''
            return 1.0
        target, self.reason = scaling_target(signals, cfg)
        tau = cfg.time_constant
        rate = min(max((target - self.f) / tau, -cfg.fall_rate), cfg.rise_rate)
        cap_rate = min(max((cap - self.f) / tau, -cfg.preview_rate), cfg.rise_rate)
        if cap_rate < rate:
            rate = cap_rate
            self.reason = 'acceleration'

        step = cfg.max_f_acceleration * dt
        self.f_dot = min(max(rate, self.f_dot - step), self.f_dot + step)
        f = self.f + self.f_dot * dt
        if f >= 1.0 or f <= 0.0:
            f = min(max(f, 0.0), 1.0)
            self.f_dot = 0.0
        self.f = f
        self._observe_progress(f, dt)
        return f

    def _observe_progress(self, f: float, dt: float) -> None:
        """Advance the clock and the progress; keep the window's first sample the newest one
        at least stall_timeout old."""
        window, timeout = self._window, self.config.stall_timeout
        if not window:
            window.append((self._clock, self._progress))
        self._clock += dt
        self._progress += f * dt
        # a sample every timeout / 1000 at most: bounded memory for any timeout
        if self._clock - window[-1][0] >= 1e-3 * timeout - 1e-12:
            window.append((self._clock, self._progress))
        while len(window) > 2 and self._clock - window[1][0] >= timeout - 1e-9:
            window.popleft()


class PlanFollower:
    """A plan sampled with speed scaling: ``step(signals, dt)`` returns the tick's reference.

    ``t`` is the plan's time reached [s] (``s`` above); ``done`` once it reached the end."""

    GRID = 0.01     # [s] plan-time spacing of the acceleration preview

    def __init__(self, trajectory: Plan, config: SpeedScalingConfig = SpeedScalingConfig()):
        self.trajectory = trajectory
        self.scaling = SpeedScaling(config)
        self.t = 0.0
        self._cap = _acceleration_caps(trajectory, config, self.GRID)

    @property
    def done(self) -> bool:
        return self.t >= self.trajectory.duration

    def current(self) -> ReferenceSample:
        """The reference at the plan time reached, with the present scaling (no advance)."""
        return scale_sample(self.trajectory.sample(self.t), self.scaling.f, self.scaling.f_dot)

    def step(self, signals: StabilitySignals, dt: float) -> ReferenceSample:
        """The reference for this tick, then advance by f dt of plan time."""
        sample = self.current()
        i = min(int(self.t / self.GRID), len(self._cap) - 1)
        f = self.scaling.step(signals, dt, float(self._cap[i]))
        self.t = min(self.t + f * dt, max(self.trajectory.duration, 0.0))
        return sample


def _acceleration_caps(trajectory: Plan, cfg: SpeedScalingConfig,
                       grid: float) -> np.ndarray:
    """f's cap on a plan-time grid: sqrt(limit / |a|) of the largest planned linear
    acceleration within the preview ahead (1 where that is within the limit)."""
    duration = max(trajectory.duration, 0.0)
    n = max(1, int(math.ceil(duration / grid)) + 1)
    ts = np.minimum(np.arange(n) * grid, duration)
    a = np.linalg.norm(trajectory.linear_acceleration_many(ts), axis=1)
    ahead = int(math.ceil(cfg.preview / grid))
    # the largest of a[i .. i + ahead] for each i (the window shortens at the end)
    padded = np.concatenate([a, np.full(ahead, -np.inf)])
    peak = np.lib.stride_tricks.sliding_window_view(padded, ahead + 1).max(axis=1)
    return np.minimum(1.0, np.sqrt(cfg.acceleration_limit / np.maximum(peak, 1e-12)))


def scale_sample(sample: ReferenceSample, f: float, f_dot: float) -> ReferenceSample:
    """The sample as seen when plan time advances at rate f [-] changing at f_dot [1/s]."""
    if f == 1.0 and f_dot == 0.0:
        return sample
    return ReferenceSample(
        position=sample.position, quaternion=sample.quaternion,
        linear_velocity=f * np.asarray(sample.linear_velocity),
        angular_velocity=f * np.asarray(sample.angular_velocity),
        linear_acceleration=f * f * np.asarray(sample.linear_acceleration)
        + f_dot * np.asarray(sample.linear_velocity),
        angular_acceleration=f * f * np.asarray(sample.angular_acceleration)
        + f_dot * np.asarray(sample.angular_velocity))
