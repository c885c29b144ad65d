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
and stops early once the plant reports tipped.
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
CHUNK = 0.1                  # [s] sim time between tipped checks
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
    fell: bool                   # the plant reported tipped
    tip_time: float              # [s] after the disturbance (nan: upright)
    min_margin: float            # [m] least true-CoP margin from the disturbance on
    margin_before: float         # [m] least true-CoP margin before it
    goal_done: bool              # moving: the line's end reached; holding: True unless fell
    final_error: float           # [m] tool position error at the run's end
    max_error: float             # [m] tool position error from the disturbance on, at most
    braked: bool                 # the controller gave up tracking (mode 'brake') at some tick
    sim_time: float              # [s]
    wall_time: float             # [s]

    def as_dict(self) -> dict:
        return asdict(self)


def _measure(loop: ClosedLoop, log: LoopLog, event_time: float, result: dict) -> None:
    a = log.arrays()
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
    tipped = np.asarray(a['tipped'], bool)
    result['fell'] = bool(tipped.any() or loop.state.tipped)
    if tipped.any():
        result['tip_time'] = float(t[np.argmax(tipped)] - event_time)
    elif loop.state.tipped:
        result['tip_time'] = float(loop.state.t - event_time)
    result['braked'] = bool(np.any(np.asarray(a['mode']) == 'brake'))
    result['sim_time'] = float(loop.state.t)


def _new_result(controller: str, case: str, impulse: float) -> dict:
    return dict(controller=controller, case=case, impulse=float(impulse), fell=False,
                tip_time=math.nan, min_margin=math.nan, margin_before=math.nan,
                goal_done=False, final_error=math.nan, max_error=math.nan, braked=False,
                sim_time=0.0)


def run_push(controller: str, point: str, direction: str, phase: str, impulse: float,
             model_errors: ModelErrors | None = None) -> RunResult:
    """One push of `impulse` [N s] at `point` (POINTS) towards `direction` (DIRECTIONS) while
    `phase` (PHASES), with the CONTROLLERS preset `controller`; see the module's docstring."""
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
        # scheduled before the first step: due at its sim time (World.schedule)
        loop.world.schedule(Disturbances((Push(push_time, vector, point, PUSH_DURATION),)))
        if phase == 'moving':
            loop.run(held, goal_start, log=log)     # at rest before the line
        end = push_time + AFTER_PUSH
        limit = end if phase == 'holding' else max(end, goal_start + MAX_TIME_FACTOR * duration)
        while loop.state.t < limit - 1e-9 and not loop.state.tipped:
            loop.run(trajectory, max(min(CHUNK, limit - loop.state.t), loop.dt), log=log,
                     start_time=goal_start)
            if phase == 'moving' and not result['goal_done'] and loop.follower is not None \
                    and loop.follower.done:
                result['goal_done'] = True
                limit = max(end, loop.state.t + MOVE_TAIL)
        _measure(loop, log, push_time, result)
        if phase == 'holding':
            result['goal_done'] = not result['fell']
    finally:
        loop.close()
    return RunResult(wall_time=time.perf_counter() - wall0, **result)


def sweep(controller: str, point: str, direction: str, phase: str, step: float = 5.0,
          cap: float = 60.0, on_run=None) -> dict:
    """Impulses step, 2 step, ... up to the first that tips (or `cap`): the largest survived
    [N s] (0: the first tipped; `cap`: none did), its run and the one that tipped.
    `on_run(RunResult)` is called after each run."""
    survived, fell_at, runs = None, None, []
    n = 1
    while n * step <= cap + 1e-9:
        r = run_push(controller, point, direction, phase, n * step)
        runs.append(r)
        if on_run is not None:
            on_run(r)
        if r.fell:
            fell_at = r
            break
        survived = r
        n += 1
    return dict(controller=controller, point=point, direction=direction, phase=phase,
                largest_survived=survived.impulse if survived is not None else 0.0,
                survived=survived.as_dict() if survived is not None else None,
                first_fell=fell_at.as_dict() if fell_at is not None else None,
                capped=fell_at is None, runs=[r.as_dict() for r in runs])


def run_payload(controller: str, mass: float = PAYLOAD_MASS, offset=PAYLOAD_OFFSET,
                arm=REACH_ARM, pick_time: float = PAYLOAD_TIME, hold_time: float = PAYLOAD_HOLD,
                model_errors: ModelErrors | None = None) -> RunResult:
    """Hold the tool still with the arm at `arm`; `mass` [kg] taken at `offset` (ee_link) at
    `pick_time`, held `hold_time` s more (stopped early once tipped)."""
    wall0 = time.perf_counter()
    result = _new_result(controller, f'payload {mass:g} kg reached out', 0.0)
    errors = ModelErrors.default() if model_errors is None else model_errors
    loop = ClosedLoop(arm, errors, base_xy_yaw=START_BASE,
                      **closed_loop_kwargs(controller_options(controller)),
                      disturbances=Disturbances((Payload(pick_time, mass, tuple(offset)),)))
    try:
        start = loop.start_sample()
        trajectory, log = hold(start.position, start.quaternion), LoopLog()
        limit = pick_time + hold_time
        while loop.state.t < limit - 1e-9 and not loop.state.tipped:
            loop.run(trajectory, max(min(CHUNK, limit - loop.state.t), loop.dt), log=log)
        _measure(loop, log, pick_time, result)
        result['goal_done'] = not result['fell']
    finally:
        loop.close()
    return RunResult(wall_time=time.perf_counter() - wall0, **result)
