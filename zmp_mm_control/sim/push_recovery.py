"""Push recovery: pushes of growing impulse and a payload picked up, run in-process.

No rclpy. :func:`run_push` runs one push (a point, a direction, a phase, an impulse) in the
:class:`~zmp_mm_control.sim.closed_loop.ClosedLoop` with one of ``sim.campaign.CONTROLLERS``
and measures it against the plant's ground truth (``state.tipped``, the true CoP's margin to
the support polygon), never the controller's belief. :func:`sweep` raises the impulse in steps
until the first run that tips (or a cap): the largest impulse survived is the one before.
:func:`run_payload` picks up a payload with the arm reached out and holds it. The benchmark is
``bench/bench_pushes.py``; docs/disturbances.md has its figures.

Phases, from the paper's start pose (``campaign.START_ARM``, base at the odom origin, so odom
axes are the robot's start frame):

- ``holding``: the tool holds its start pose; the push comes at ``HOLD_PUSH_TIME``.
- ``moving``: after ``MOVE_HOLD`` s the tool follows a straight line ``MOVE_OFFSET`` forward at
  ``MOVE_LIMITS`` (``closed_loop.straight_line``); the push comes halfway through the line's
  unscaled duration.

A run lasts until ``AFTER_PUSH`` s after the push's start (moving: at least until the line is
done and ``MOVE_TAIL`` s more, at most ``MAX_TIME_FACTOR`` times its duration after its start),
and stops early once it fell by its criterion (CRITERIA):

- ``tipped``: the plant reports tipped (``state.tipped``, latched: the base tilted more than the
  plant's ``tilt_limit``, 0.1 rad, or a wheel was off the ground for its ``lift_time``, 0.1 s).
- ``over``: the base tilted more than ``tilt_limit`` (it is going over), whatever the wheels
  did: a robot that rocked on a wheel for 0.1 s and came back down survived. Every run records
  both (``tipped``, ``max_tilt``).
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..core.trajectory import Limits, hold
from .campaign import START_ARM, START_BASE, closed_loop_kwargs, controller_options
from .closed_loop import ClosedLoop, LoopLog, straight_line
from .disturbances import Disturbances, Payload, Push
from .model_errors import ModelErrors

POINTS = ('tool', 'base')
#: unit directions in odom (the robot's start frame)
DIRECTIONS = {'forward': (1.0, 0.0, 0.0), 'backward': (-1.0, 0.0, 0.0),
              'left': (0.0, 1.0, 0.0), 'right': (0.0, -1.0, 0.0)}
PHASES = ('holding', 'moving')
PUSH_DURATION = 0.1          # [s]
AFTER_PUSH = 3.0             # [s] a tip within this after the push's start counts
HOLD_PUSH_TIME = 3.0         # [s] sim time of the push while holding
MOVE_HOLD = 1.0              # [s] at rest before the line starts
MOVE_OFFSET = (0.6, 0.0, 0.0)   # [m] the tool's line, odom
MOVE_LIMITS = Limits(linear_velocity=0.2, linear_acceleration=0.5, linear_jerk=50.0,
                     angular_velocity=0.5, angular_acceleration=2.0, angular_jerk=50.0)
MOVE_TAIL = 0.5              # [s] after the line is done
MAX_TIME_FACTOR = 4.0        # the line may take this times its unscaled duration
CHUNK = 0.01                 # [s] sim time between checks of tipped and the tilt
CRITERIA = ('tipped', 'over')
#: The arm reached out forward for the payload: the tool at about (0.80, 0, 0.95) m, pointing
#: down as in START_ARM (arm_joint_2, 4 and 6 changed, the tool's pitch kept).
REACH_ARM = (0.0, 0.65, 0.0, 0.45, 0.0, 2.042, 0.0)
PAYLOAD_MASS = 5.0           # [kg]
PAYLOAD_OFFSET = (0.0, 0.0, 0.05)   # [m] in ee_link: 5 cm beyond the tool, along its axis
PAYLOAD_TIME = 2.0           # [s] sim time it is picked up
PAYLOAD_HOLD = 5.0           # [s] held after that


@dataclass
class RunResult:
    """One run against the plant's ground truth (SI units)."""
    controller: str
    case: str                    # 'tool forward holding', 'payload 5 kg reached out', ...
    impulse: float               # [N s] (0 for the payload)
    fell: bool                   # by the run's criterion (CRITERIA)
    tip_time: float              # [s] after the disturbance it fell (nan: upright)
    min_margin: float            # [m] least true-CoP margin from the disturbance on
    margin_before: float         # [m] least true-CoP margin before it
    goal_done: bool              # moving: the line's end reached; holding: True unless fell
    final_error: float           # [m] tool position error at the run's end
    max_error: float             # [m] tool position error from the disturbance on, at most
    braked: bool                 # the controller gave up tracking (mode 'brake') at some tick
    sim_time: float              # [s]
    wall_time: float             # [s]
    criterion: str = 'tipped'
    tipped: bool = False         # the plant reported tipped (latched)
    tipped_time: float = math.nan   # [s] after the disturbance it first did
    tilt_at_tipped: float = math.nan   # [rad] the base's tilt then
    max_tilt: float = 0.0        # [rad] the base's largest tilt from the disturbance on

    def as_dict(self) -> dict:
        return asdict(self)


class _Watch:
    """The base's tilt and the plant's tipped report at each chunk's end, from `event_time`
    on; `fallen` by `criterion`."""

    def __init__(self, loop: ClosedLoop, event_time: float, criterion: str):
        if criterion not in CRITERIA:
            raise ValueError(f'criterion must be one of {CRITERIA}, got {criterion!r}')
        self.loop, self.event_time, self.criterion = loop, event_time, criterion
        self.tilt_limit = loop.world.config.tilt_limit
        self.max_tilt, self.tipped_time, self.tilt_at_tipped = 0.0, math.nan, math.nan
        self.over_time = math.nan

    def __call__(self) -> None:
        s = self.loop.state
        if s.t >= self.event_time - 1e-9:
            self.max_tilt = max(self.max_tilt, float(s.tilt))
        if s.tipped and math.isnan(self.tipped_time):
            self.tipped_time, self.tilt_at_tipped = s.t - self.event_time, float(s.tilt)
        if s.tilt > self.tilt_limit and math.isnan(self.over_time):
            self.over_time = s.t - self.event_time

    @property
    def fallen(self) -> bool:
        return self.loop.state.tipped if self.criterion == 'tipped' else \
            not math.isnan(self.over_time)

    def fill(self, result: dict) -> None:
        result.update(criterion=self.criterion, tipped=not math.isnan(self.tipped_time),
                      tipped_time=self.tipped_time, tilt_at_tipped=self.tilt_at_tipped,
                      max_tilt=self.max_tilt)
        result['fell'] = result['tipped'] if self.criterion == 'tipped' else \
            not math.isnan(self.over_time)
        result['tip_time'] = (self.tipped_time if self.criterion == 'tipped'
                              else self.over_time)


def _measure(loop: ClosedLoop, log: LoopLog, event_time: float, result: dict) -> None:
    a = log.arrays()
    result['sim_time'] = float(loop.state.t)
    if not len(a['t']):
        return
    t, margin = a['t'], np.asarray(a['margin'], float)
    after = t >= event_time - 1e-9
    if np.any(after) and np.any(np.isfinite(margin[after])):
        result['min_margin'] = float(np.nanmin(margin[after]))
    if np.any(~after) and np.any(np.isfinite(margin[~after])):
        result['margin_before'] = float(np.nanmin(margin[~after]))
    err = np.linalg.norm(a['ee_position'] - a['ref_position'], axis=1)
    result['final_error'] = float(err[-1])
    if np.any(after):
        result['max_error'] = float(err[after].max())
    result['braked'] = bool(np.any(np.asarray(a['mode']) == 'brake'))


def _new_result(controller: str, case: str, impulse: float) -> dict:
    return dict(controller=controller, case=case, impulse=float(impulse), fell=False,
                tip_time=math.nan, min_margin=math.nan, margin_before=math.nan,
                goal_done=False, final_error=math.nan, max_error=math.nan, braked=False,
                sim_time=0.0)


def run_push(controller: str, point: str, direction: str, phase: str, impulse: float,
             model_errors: ModelErrors | None = None, criterion: str = 'tipped') -> RunResult:
    """One push of `impulse` [N s] at `point` (POINTS) towards `direction` (DIRECTIONS) while
    `phase` (PHASES), with the CONTROLLERS preset `controller`, judged by `criterion`
    (CRITERIA); see the module's docstring."""
    if point not in POINTS or direction not in DIRECTIONS or phase not in PHASES:
        raise ValueError(f'unknown case {point!r} {direction!r} {phase!r}: points {POINTS}, '
                         f'directions {list(DIRECTIONS)}, phases {PHASES}')
    wall0 = time.perf_counter()
    result = _new_result(controller, f'{point} {direction} {phase}', impulse)
    vector = tuple(impulse * d for d in DIRECTIONS[direction])
    errors = ModelErrors.default() if model_errors is None else model_errors
    loop = ClosedLoop(START_ARM, errors, base_xy_yaw=START_BASE,
                      **closed_loop_kwargs(controller_options(controller)))
    try:
        start = loop.start_sample()
        held = hold(start.position, start.quaternion)
        log = LoopLog()
        if phase == 'holding':
            trajectory, goal_start, duration = held, 0.0, 0.0
            push_time = HOLD_PUSH_TIME
        else:
            trajectory = straight_line(start, MOVE_OFFSET, MOVE_LIMITS)
            goal_start, duration = MOVE_HOLD, float(trajectory.duration)
            push_time = goal_start + 0.5 * duration
        watch = _Watch(loop, push_time, criterion)
        # scheduled before the first step: due at its sim time (World.schedule)
        loop.world.schedule(Disturbances((Push(push_time, vector, point, PUSH_DURATION),)))
        if phase == 'moving':
            loop.run(held, goal_start, log=log)     # at rest before the line
        end = push_time + AFTER_PUSH
        limit = end if phase == 'holding' else max(end, goal_start + MAX_TIME_FACTOR * duration)
        while loop.state.t < limit - 1e-9 and not watch.fallen:
            loop.run(trajectory, max(min(CHUNK, limit - loop.state.t), loop.dt), log=log,
                     start_time=goal_start)
            watch()
            if phase == 'moving' and not result['goal_done'] and loop.follower is not None \
                    and loop.follower.done:
                result['goal_done'] = True
                limit = max(end, loop.state.t + MOVE_TAIL)
        _measure(loop, log, push_time, result)
        watch.fill(result)
        if phase == 'holding':
            result['goal_done'] = not result['fell']
    finally:
        loop.close()
    return RunResult(wall_time=time.perf_counter() - wall0, **result)


def sweep(controller: str, point: str, direction: str, phase: str, step: float = 5.0,
          cap: float = 60.0, on_run=None, first: float | None = None,
          criterion: str = 'tipped') -> dict:
    """Impulses `first` (default `step`), first + step, ... up to the first run that falls by
    `criterion` (or `cap`): the largest survived [N s] (0: the first fell; capped: none did),
    its run and the one that fell. `on_run(RunResult)` is called after each run. A `first`
    above `step` takes the impulses below it as survived (``survived`` is then None until a
    run survives): only sound when they are known to be."""
    first = step if first is None else first
    survived, fell_at, runs = None, None, []
    n = 0
    largest = first - step
    while first + n * step <= cap + 1e-9:
        r = run_push(controller, point, direction, phase, first + n * step,
                     criterion=criterion)
        runs.append(r)
        if on_run is not None:
            on_run(r)
        if r.fell:
            fell_at = r
            break
        survived, largest = r, r.impulse
        n += 1
    return dict(controller=controller, point=point, direction=direction, phase=phase,
                criterion=criterion, first=first, largest_survived=max(largest, 0.0),
                survived=survived.as_dict() if survived is not None else None,
                first_fell=fell_at.as_dict() if fell_at is not None else None,
                capped=fell_at is None, runs=[r.as_dict() for r in runs])


def run_payload(controller: str, mass: float = PAYLOAD_MASS, offset=PAYLOAD_OFFSET,
                arm=REACH_ARM, pick_time: float = PAYLOAD_TIME, hold_time: float = PAYLOAD_HOLD,
                model_errors: ModelErrors | None = None,
                criterion: str = 'tipped') -> RunResult:
    """Hold the tool still with the arm at `arm`; `mass` [kg] taken at `offset` (ee_link) at
    `pick_time`, held `hold_time` s more (stopped early once fallen by `criterion`)."""
    wall0 = time.perf_counter()
    result = _new_result(controller, f'payload {mass:g} kg reached out', 0.0)
    errors = ModelErrors.default() if model_errors is None else model_errors
    loop = ClosedLoop(arm, errors, base_xy_yaw=START_BASE,
                      **closed_loop_kwargs(controller_options(controller)),
                      disturbances=Disturbances((Payload(pick_time, mass, tuple(offset)),)))
    try:
        start = loop.start_sample()
        trajectory, log = hold(start.position, start.quaternion), LoopLog()
        watch = _Watch(loop, pick_time, criterion)
        limit = pick_time + hold_time
        while loop.state.t < limit - 1e-9 and not watch.fallen:
            loop.run(trajectory, max(min(CHUNK, limit - loop.state.t), loop.dt), log=log)
            watch()
        _measure(loop, log, pick_time, result)
        watch.fill(result)
        result['goal_done'] = not result['fell']
    finally:
        loop.close()
    return RunResult(wall_time=time.perf_counter() - wall0, **result)
