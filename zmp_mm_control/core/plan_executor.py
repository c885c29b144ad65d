"""What the controller tracks each tick: the plan it was handed, sampled with speed scaling.

The policy, without ROS: a plan received with its start time waits until sim time reaches it,
then replaces the one executing (a preemption; received after its start time, it joins at the
plan time of now); a plan done leaves the tool held at its final
pose; ``abort(reason)`` (the plant reports a tip, the scaling stalled) stops following and holds.
``reference(t, signals, dt)`` returns the tick's reference, or None: hold where the tool is.
"""
from __future__ import annotations

from dataclasses import dataclass

from .speed_scaling import Plan, PlanFollower, SpeedScalingConfig, StabilitySignals
from .trajectory import ReferenceSample

IDLE, WAITING, EXECUTING, DONE, ABORTED = 'idle', 'waiting', 'executing', 'done', 'aborted'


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

    def receive(self, trajectory: Plan, start_ns: int) -> None:
        """A plan [Trajectory-like: duration, sample, sample_many] that starts at `start_ns`."""
        self._pending = (int(start_ns), trajectory)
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
        if self._pending is not None and t_ns >= self._pending[0]:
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
            reason=self._reason, sample_time=self._sample_time)
