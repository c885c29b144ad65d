"""What the controller tracks each tick: the plan it was handed, sampled with speed scaling.

The policy, without ROS: a plan received with its start time waits until sim time reaches it,
then replaces the one executing (a preemption; received after its start time, it joins at the
plan time of now); a plan done leaves the tool held at its final
pose; ``abort(reason)`` (the plant reports a tip, the scaling stalled) stops following and holds.
A plan from rest waits, past its start time, until the robot has settled (the speed scaling
config's ``settle_*``): a goal sent while the ZMP still moves (after start-up, after a stop)
would meet its first pulse off ZMP_des and start the base's slow oscillation again.
``reference(t, signals, dt)`` returns the tick's reference, or None: hold where the tool is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .speed_scaling import Plan, PlanFollower, SpeedScalingConfig, StabilitySignals
from .trajectory import ReferenceSample

IDLE, WAITING, EXECUTING, DONE, ABORTED = 'idle', 'waiting', 'executing', 'done', 'aborted'
SETTLING = 'waiting for the robot to settle (ZMP at its target, base at rest)'


@dataclass(frozen=True)
class PlanProgress:
    """For /controller/status: which plan, how far, how fast, and why."""
    state: str                  # idle / waiting / executing / done / aborted
    start_ns: int | None        # the plan's start stamp: names the plan
    plan_time: float            # [s] plan time reached
    duration: float             # [s] the plan's unscaled duration
    speed_scaling: float        # f of the last tick [-]
    scaling_reason: str         # '' at 1; zmp_margin / reach / bearing / acceleration
    time_lost: float            # [s] sim time spent beyond plan time
    reason: str = ''            # why it was aborted
    sample_time: float = 0.0    # [s] plan time of the last reference returned (/reference)
    settle: str = ''            # how the plan from rest started (settled after ... s, or not)
    pending_ns: int | None = None  # the start stamp of the plan waiting to start


def settle_error(zmp, target) -> float:
    """[m] the observed ZMP's distance from the shaping's target (base_link, x and y): inf
    for a ZMP not known or not finite (off the ground), 0 without a target (no shaping)."""
    if target is None:
        return 0.0
    if zmp is None:
        return math.inf
    dx, dy = float(zmp[0]) - float(target[0]), float(zmp[1]) - float(target[1])
    d = math.hypot(dx, dy)
    return d if math.isfinite(d) else math.inf


class PlanExecutor:
    def __init__(self, scaling: SpeedScalingConfig = SpeedScalingConfig()):
        scaling.validate()
        self.scaling_config = scaling
        self._pending: tuple[int, Plan] | None = None      # (start [ns], trajectory)
        self._follower: PlanFollower | None = None
        self._start_ns: int | None = None
        self._state = IDLE
        self._reason = ''
        self._hold: ReferenceSample | None = None
        self._halted = False       # aborted: the follower is not stepped until a plan starts
        self._sample_time = 0.0    # [s] plan time of the last reference returned
        self.started = False       # True on the tick a plan began (the caller resets loops)
        self._calm = 0.0           # [s] the robot has been settled this long
        self._waited = 0.0         # [s] the pending plan has waited this long past its start
        self.settle_note = ''      # how the last plan from rest started

    def _settled(self, signals: StabilitySignals, dt: float) -> bool:
        """Counts the time the signals have been calm; True once long enough, or once the
        pending plan has waited settle_timeout (it then starts unsettled)."""
        cfg = self.scaling_config
        if cfg.settle_timeout <= 0:
            return True
        self._waited += dt
        if self._calm >= cfg.settle_time - 1e-9:
            self.settle_note = f'settled after {self._waited:.3f} s'
            return True
        if self._waited >= cfg.settle_timeout - 1e-9:
            self.settle_note = (f'started unsettled after {cfg.settle_timeout:g} s '
                                f'(ZMP {signals.zmp_settle_error * 1e3:.1f} mm from its target, '
                                f'base {signals.base_speed:.3f} m/s, '
                                f'{signals.base_yaw_rate:.3f} rad/s)')
            return True
        return False

    def _count_calm(self, signals: StabilitySignals, dt: float) -> None:
        cfg = self.scaling_config
        calm = (signals.zmp_settle_error <= cfg.settle_zmp and signals.base_speed <=
                cfg.settle_speed and signals.base_yaw_rate <= cfg.settle_yaw_rate)
        self._calm = self._calm + dt if calm else 0.0

    def receive(self, trajectory: Plan, start_ns: int) -> None:
        """A plan [Trajectory-like: duration, sample, sample_many] that starts at `start_ns`."""
        self._pending = (int(start_ns), trajectory)
        self._waited, self.settle_note = 0.0, ''
        if self._state != EXECUTING:
            self._state = WAITING

    def abort(self, reason: str) -> None:
        """Stop following (the plan and any waiting one); the tool holds where it is."""
        if self._follower is not None and self._state == EXECUTING:
            here = self._follower.current()
            self._hold = ReferenceSample.at_rest(here.position, here.quaternion)
        self._pending = None
        self._halted = True
        self._state, self._reason = ABORTED, reason

    def reference(self, t_ns: int, signals: StabilitySignals, dt: float
                  ) -> ReferenceSample | None:
        """The reference for the tick at sim time t_ns, or None (hold the present pose)."""
        self.started = False
        self._count_calm(signals, dt)
        due = self._pending is not None and t_ns >= self._pending[0]
        if due and self._state != EXECUTING and not self._settled(signals, dt):
            due, self._reason = False, SETTLING     # what was followed goes on being held
        if due:
            assert self._pending is not None
            preempting = self._state == EXECUTING
            self._start_ns, trajectory = self._pending
            self._pending = None
            self._follower = PlanFollower(trajectory, self.scaling_config)
            # a preempting plan that arrives after its start (the generator planned while sim
            # time went on) joins at the plan time of now, where the plan it replaces was
            # continued to; from rest it starts at its beginning (the held pose), late
            late = (t_ns - self._start_ns) * 1e-9
            if late > 0 and preempting:
                self._follower.t = min(late, max(trajectory.duration, 0.0))
            self._state, self._reason, self._hold = EXECUTING, '', None
            self._halted = False
            self.started = True
        follower = self._follower
        if follower is None or self._halted:
            return self._hold
        if self._state == DONE:
            self._sample_time = follower.t
            return follower.trajectory.final_sample
        self._sample_time = follower.t
        sample = follower.step(signals, dt)
        if follower.scaling.stalled:
            self.abort(follower.scaling.stall_reason())
            return self._hold
        if follower.done and self._state == EXECUTING:
            self._state = DONE
        return sample

    def progress(self) -> PlanProgress:
        f = self._follower
        return PlanProgress(
            state=self._state, start_ns=self._start_ns,
            plan_time=f.t if f is not None else 0.0,
            duration=f.trajectory.duration if f is not None else 0.0,
            speed_scaling=f.scaling.f if f is not None else 1.0,
            scaling_reason=f.scaling.reason if f is not None else '',
            time_lost=f.scaling.time_lost if f is not None else 0.0,
            reason=self._reason, sample_time=self._sample_time, settle=self.settle_note,
            pending_ns=None if self._pending is None else self._pending[0])
