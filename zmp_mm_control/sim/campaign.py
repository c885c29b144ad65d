"""Random-goal campaign: seeded goals the trajectory generator accepts, run in-process.

No rclpy. :func:`draw_goal` draws one goal from a seed and an index (the same goal whatever
else is drawn): limits, 1-6 waypoints, orientations and the plant's model errors, all within
:class:`GoalRanges`. A draw is validated with the generator node's own check
(``core.goal_validation.validate_goal``, which plans it with ``core.trajectory.plan``) from the
paper's start pose; a rejected draw is drawn again and counted. :func:`run_goal` runs one goal
in the :class:`~zmp_mm_control.sim.closed_loop.ClosedLoop` (hold, goal, tail; it stops early
once the plant reports tipped) and measures it against the plant's ground truth
(:class:`GoalResult`). docs/campaign.md describes the campaign and its figures.
"""
from __future__ import annotations

import functools
import inspect
import math
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..core.goal_validation import Context, Goal, GoalPoint, Workspace, validate_goal
from ..core.stability import StabilityGains
from ..core.trajectory import Limits, ReferenceSample, hold, quat_from_rotvec, quat_multiply
from ..core.zmp_prediction import com_in_base
from .closed_loop import ClosedLoop
from .disturbances import Disturbances, Payload, Push
from .model_errors import ModelErrors
from .scenario import (
    GENERATOR_BLEND,
    GENERATOR_QUATERNION_TOLERANCE,
    GENERATOR_WORKSPACE,
    nominal_model,
    nominal_stability,
)

#: The paper's start pose (config/scenarios/paper.yaml): arm_joint_1..7 [rad], base x, y, yaw.
START_ARM = (0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0)
START_BASE = (0.0, 0.0, 0.0)
#: |reference acceleration| above this [m/s^2] is "accelerating" (as sim.closed_loop's
#: tracking_errors splits phases).
ACCEL_THRESHOLD = 0.05
#: Controller presets: keyword arguments for ClosedLoop on top of ``stability=StabilityGains()``.
#: ``speed_scaling`` goes to ClosedLoop only when its signature takes it.
CONTROLLERS = {
    'default': {},
    'paper': {'zmp_shaping': False, 'speed_scaling': False},
    'no_stability': {'stability_enabled': False},
}
#: ok: done, upright, the controller tracking and the true CoP inside the support polygon
#: throughout; edge: as ok, but the true CoP reached the polygon's edge (min_margin < 0: the
#: robot rocked on it); braked: not tipped, but the controller gave up tracking for its safe
#: command (mode 'brake': a tick it could not compute); fell: the plant reported tipped;
#: aborted: stalled (the speed scaling held the plan, core/speed_scaling.py), then held at the
#: tool's pose, as the controller node aborts it; unfinished: not done max_time_factor x the
#: plan's duration after its start; rejected: by the validation at run time; error: an
#: exception.
OUTCOMES = ('ok', 'edge', 'braked', 'fell', 'aborted', 'unfinished', 'rejected', 'error')
#: Options passed only if ClosedLoop accepts them (features that may not exist yet).
OPTIONAL_OPTIONS = ('speed_scaling',)
#: Log fields the completion time is read from, when the loop logs them.
LOG_TRAJECTORY_TIME = 'plan_time'      # LoopLog: the plan time each tick's reference is at
LOG_SPEED_SCALING = 'speed_scaling'         # [-] d(trajectory time) / d(sim time)


@dataclass(frozen=True)
class GoalRanges:
    """What the generator draws from (uniform unless said otherwise; SI units, odom)."""
    linear_velocity: tuple = (0.1, 1.0)          # [m/s]
    linear_acceleration: tuple = (0.25, 3.0)     # [m/s^2]
    linear_jerk: float = 50.0                    # [m/s^3] the generator's default
    angular_velocity: tuple = (0.25, 1.0)        # [rad/s]
    angular_acceleration: tuple = (0.5, 3.0)     # [rad/s^2]
    angular_jerk: float = 50.0                   # [rad/s^3] the generator's default
    waypoints: tuple = (1, 6)                    # count, inclusive
    radius: float = 3.0                          # [m] every waypoint within this of the start
    step_forward: float = 1.5                    # [m] |x step| between waypoints (start heading)
    lateral: float = 0.8                         # [m] |y - y_start| of a waypoint
    height: tuple = (0.35, 1.45)                 # [m] z of a waypoint
    p_stop: float = 0.5                          # an intermediate waypoint stops there
    p_new_orientation: float = 0.5               # a waypoint turns (else keeps the previous)
    yaw: float = 0.6                             # [rad] |turn about odom z| from the start
    tilt: float = 0.15                           # [rad] tilt about a horizontal axis, at most
    com_offset: float = 0.02                     # [m] |each component| on arm_link_1..7
    mass_scale: tuple = (0.85, 1.15)             # arm_link_1..7
    inertia_scale: tuple = (0.8, 1.3)            # arm_link_1..7
    payload_mass: tuple = (0.0, 2.0)             # [kg]
    payload_offset_xy: float = 0.02              # [m] |x|, |y| in ee_link
    payload_offset_z: tuple = (0.0, 0.1)         # [m] along the tool axis
    payload_radius: float = 0.05                 # [m]
    max_draws: int = 1000                        # per goal before giving up
    # disturbances while the goal runs (drawn from their own stream: the goals stay the same),
    # at a uniform share of the plan's duration; impulses within what the default survived
    # (docs/disturbances.md: 10 N s at the tool, 35 at the base, in every direction)
    p_push: float = 0.0                          # one horizontal push, direction uniform
    push_tool: tuple = (2.0, 7.5)                # [N s] at the tool (half of the pushes)
    push_base: tuple = (5.0, 25.0)               # [N s] at the base
    p_pickup: float = 0.0                        # a payload picked up, 5 cm beyond the tool
    pickup_mass: tuple = (0.5, 3.0)              # [kg]
    disturbance_window: tuple = (0.1, 0.9)       # share of the plan's duration


#: Goals anywhere on the floor (issue "Goals anywhere on the floor"): steps and lateral offsets
#: of up to the radius, so waypoints lie to the sides of and behind the robot as well
ANYWHERE = GoalRanges(step_forward=3.0, lateral=3.0)
#: ... and pushed (half the goals) or handed a payload (a third) while they run
DISTURBED = {'p_push': 0.5, 'p_pickup': 0.3}


@dataclass(frozen=True)
class CampaignGoal:
    """One drawn goal: what the generator receives, the limits it is given, the plant's
    errors. Positions [m] and quaternions [x, y, z, w] in odom."""
    seed: int
    index: int
    limits: Limits
    positions: tuple                 # per waypoint (x, y, z)
    quaternions: tuple               # per waypoint (x, y, z, w)
    stops: tuple                     # per waypoint; the last is a stop
    model_errors: ModelErrors
    redraws: int                     # draws the validation rejected before this one
    plan_duration: float             # [s] the generator's plan from the start pose
    path_length: float               # [m] through the waypoints
    start_position: tuple
    start_quaternion: tuple
    arm_positions: tuple = START_ARM
    base_pose: tuple = START_BASE
    # pushes and payloads, their times [s] from the goal's start (``disturbances_from``)
    disturbances: Disturbances = Disturbances()

    @property
    def name(self) -> str:
        return f'{self.seed}:{self.index}'

    def to_goal(self) -> Goal:
        """The /goal_trajectory message as plain data (stops as zero velocities)."""
        zero = ((0.0,) * 6,)
        return Goal(joint_names=('ee_link',), frame_id='odom', stamp_ns=0, points=tuple(
            GoalPoint(positions=(p,), quaternions=(q,), velocities=zero if s else (),
                      accelerations=zero if s else ())
            for p, q, s in zip(self.positions, self.quaternions, self.stops, strict=False)))

    def describe(self) -> str:
        lim = self.limits
        ends = ', '.join(f'({p[0] - self.start_position[0]:+.2f}, '
                         f'{p[1] - self.start_position[1]:+.2f}, '
                         f'{p[2] - self.start_position[2]:+.2f})' for p in self.positions)
        return (f'goal {self.name}: {len(self.positions)} waypoints, {self.path_length:.2f} m, '
                f'{self.plan_duration:.2f} s at {lim.linear_velocity:.2f} m/s, '
                f'{lim.linear_acceleration:.2f} m/s^2; offsets [m] {ends}; payload '
                f'{self.model_errors.payload_mass:.2f} kg' + ''.join(
                    f'; push {_norm(e.impulse):.1f} N s at the {e.at} at +{e.time:.2f} s'
                    if isinstance(e, Push) else
                    f'; picks up {e.mass - self.model_errors.payload_mass:.2f} kg at '
                    f'+{e.time:.2f} s'
                    for e in self.disturbances))

    def disturbances_from(self, goal_start: float) -> Disturbances:
        """The goal's disturbances at sim times, the goal starting at `goal_start` [s]."""
        return Disturbances(tuple(replace(e, time=e.time + goal_start)
                                  for e in self.disturbances))


@dataclass
class GoalResult:
    """One goal's run, in plain numbers against the plant's ground truth."""
    goal: str                        # CampaignGoal.name
    controller: str
    outcome: str                     # OUTCOMES
    fell: bool                       # the plant reported tipped
    tip_time: float                  # [s] sim time of the first tipped report (nan: none)
    brake_time: float                # [s] sim time the controller first braked (nan: never)
    min_margin: float                # [m] least true-CoP margin to the support polygon
    max_error_accel: float           # [m] tool position error, |ref accel| > ACCEL_THRESHOLD
    max_error: float                 # [m] tool position error from the goal's start on
    completion_ratio: float          # completion time / unscaled plan duration (nan: not done)
    plan_duration: float             # [s] the plan's unscaled duration
    sim_time: float                  # [s] simulated in all
    wall_time: float                 # [s]
    detail: str = ''
    # the generator's stability check (core/zmp_prediction.py): the acceleration limit asked
    # for and planned with [m/s^2] (equal: not re-timed) and the predicted least margin [m]
    asked_acceleration: float = math.nan
    planned_acceleration: float = math.nan
    predicted_margin: float = math.nan

    def as_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------------------------
# Drawing goals
# ---------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def start_pose(arm_positions=START_ARM, base_pose=START_BASE) -> tuple:
    """The tool's position and quaternion [x, y, z, w] at the start (the nominal model's
    forward kinematics: what the generator holds and plans from)."""
    import pinocchio as pin
    model = nominal_model()
    q = model.configuration(base_pose, list(arm_positions))
    placement = model.ee_placement(q)
    return (tuple(float(x) for x in placement.translation),
            tuple(float(x) for x in pin.Quaternion(placement.rotation).coeffs()))


def generator_workspace() -> Workspace:
    return Workspace.from_model(nominal_model(), **GENERATOR_WORKSPACE)


def validate(goal: Goal, limits: Limits, start_position, start_quaternion, base_pose,
             arm_positions, now: float = 0.0):
    """The generator node's verdict on `goal` received at sim time `now` [s] while it holds
    the start pose with the arm at `arm_positions` (``nodes.trajectory_generator._on_goal``)."""
    sample = ReferenceSample.at_rest(start_position, start_quaternion)
    context = Context(now_ns=int(round(now * 1e9)), base_pose=tuple(base_pose),
                      state_at=lambda _t: sample, com=com_in_base(nominal_model(), arm_positions))
    return validate_goal(goal, context, limits, generator_workspace(),
                         quaternion_tolerance=GENERATOR_QUATERNION_TOLERANCE,
                         blend=GENERATOR_BLEND, stability=nominal_stability())


def _uniform(rng: np.random.Generator, bounds) -> float:
    lo, hi = bounds
    return float(rng.uniform(lo, hi))


def draw_limits(rng: np.random.Generator, r: GoalRanges) -> Limits:
    return Limits(linear_velocity=_uniform(rng, r.linear_velocity),
                  linear_acceleration=_uniform(rng, r.linear_acceleration),
                  linear_jerk=float(r.linear_jerk),
                  angular_velocity=_uniform(rng, r.angular_velocity),
                  angular_acceleration=_uniform(rng, r.angular_acceleration),
                  angular_jerk=float(r.angular_jerk))


def draw_model_errors(rng: np.random.Generator, r: GoalRanges) -> ModelErrors:
    """Errors on the arm only, as ``ModelErrors.default()`` has them (the base's own errors
    are not seen by the joint observers and the paper's DOB does not claim them)."""
    links = [f'arm_link_{i}' for i in range(1, 8)]
    c = r.com_offset
    return ModelErrors(
        com_offsets={n: tuple(float(x) for x in rng.uniform(-c, c, 3)) for n in links},
        mass_scale={n: _uniform(rng, r.mass_scale) for n in links},
        inertia_scale={n: _uniform(rng, r.inertia_scale) for n in links},
        payload_mass=_uniform(rng, r.payload_mass),
        payload_offset=(float(rng.uniform(-r.payload_offset_xy, r.payload_offset_xy)),
                        float(rng.uniform(-r.payload_offset_xy, r.payload_offset_xy)),
                        _uniform(rng, r.payload_offset_z)),
        payload_radius=float(r.payload_radius))


def draw_orientation(rng: np.random.Generator, start_quaternion, r: GoalRanges) -> tuple:
    """The start orientation turned about odom z by up to ``yaw`` and tilted about a random
    horizontal axis by up to ``tilt``."""
    yaw = float(rng.uniform(-r.yaw, r.yaw))
    axis_angle = float(rng.uniform(0.0, 2.0 * math.pi))
    tilt = float(rng.uniform(0.0, r.tilt))
    q_tilt = quat_from_rotvec(tilt * np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0]))
    q_yaw = quat_from_rotvec(np.array([0.0, 0.0, yaw]))
    q = quat_multiply(q_yaw, quat_multiply(q_tilt, np.asarray(start_quaternion, float)))
    q = q / np.linalg.norm(q)
    return tuple(float(x) for x in q)


def draw_waypoints(rng: np.random.Generator, n: int, start_position, start_quaternion,
                   r: GoalRanges) -> tuple[tuple, tuple, tuple]:
    """`n` waypoints: forward steps of up to ``step_forward`` along the start heading (odom x),
    lateral offset and height drawn afresh for each, all within ``radius`` of the start."""
    p0 = np.asarray(start_position, float)
    positions, quaternions, stops = [], [], []
    x = p0[0]
    quat = tuple(start_quaternion)
    for k in range(n):
        while True:
            cand = np.array([x + rng.uniform(-r.step_forward, r.step_forward),
                             p0[1] + rng.uniform(-r.lateral, r.lateral),
                             rng.uniform(*r.height)])
            if np.linalg.norm(cand - p0) <= r.radius:
                break
        x = cand[0]
        if rng.uniform() < r.p_new_orientation:
            quat = draw_orientation(rng, start_quaternion, r)
        positions.append(tuple(float(c) for c in cand))
        quaternions.append(quat)
        stops.append(bool(k == n - 1 or rng.uniform() < r.p_stop))
    return tuple(positions), tuple(quaternions), tuple(stops)


def draw_goal(seed: int, index: int, ranges: GoalRanges = GoalRanges(),
              arm_positions=START_ARM, base_pose=START_BASE) -> CampaignGoal:
    """Goal `index` of the campaign seeded `seed`: the same for the same (seed, index,
    ranges), whatever else is drawn. Limits, the waypoint count and the model errors are
    drawn once; the waypoints are drawn again until the generator's validation accepts them
    (``redraws`` counts the rejected draws)."""
    rng = np.random.default_rng([int(seed), int(index)])
    limits = draw_limits(rng, ranges)
    n = int(rng.integers(ranges.waypoints[0], ranges.waypoints[1] + 1))
    errors = draw_model_errors(rng, ranges)
    p0, q0 = start_pose(tuple(arm_positions), tuple(base_pose))
    for redraws in range(ranges.max_draws):
        positions, quaternions, stops = draw_waypoints(rng, n, p0, q0, ranges)
        goal = CampaignGoal(seed=int(seed), index=int(index), limits=limits,
                            positions=positions, quaternions=quaternions, stops=stops,
                            model_errors=errors, redraws=redraws, plan_duration=math.nan,
                            path_length=math.nan, start_position=p0, start_quaternion=q0,
                            arm_positions=tuple(arm_positions), base_pose=tuple(base_pose))
        verdict = validate(goal.to_goal(), limits, p0, q0, base_pose, arm_positions)
        if verdict.accepted:
            pts = np.vstack([p0, np.asarray(positions)])
            length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            duration = float(verdict.trajectory.duration)
            return replace(goal, plan_duration=duration, path_length=length,
                           disturbances=draw_disturbances(seed, index, duration, ranges,
                                                          errors))
    raise RuntimeError(f'goal {seed}:{index}: no draw accepted in {ranges.max_draws} '
                       f'(last: {verdict.code.name}: {verdict.reason})')


def draw_disturbances(seed: int, index: int, duration: float, r: GoalRanges,
                      errors: ModelErrors) -> Disturbances:
    """Goal `index`'s push and payload (ranges ``p_push`` ...), times [s] from its start, from
    a stream of their own: the goal's waypoints and limits are those drawn without them. The
    payload picked up is added to the one the model errors hold (the plant's replaces it)."""
    rng = np.random.default_rng([int(seed), int(index), 7])
    events: list = []
    lo, hi = r.disturbance_window
    if rng.uniform() < r.p_push:
        at = 'tool' if rng.uniform() < 0.5 else 'base'
        size = _uniform(rng, r.push_tool if at == 'tool' else r.push_base)
        angle = rng.uniform(-math.pi, math.pi)
        events.append(Push(time=float(rng.uniform(lo, hi) * duration), at=at, impulse=(
            size * math.cos(angle), size * math.sin(angle), 0.0)))
    if rng.uniform() < r.p_pickup:
        m0, c0 = errors.payload_mass, np.asarray(errors.payload_offset, float)
        m = _uniform(rng, r.pickup_mass)
        com = (m0 * c0 + m * np.array([0.0, 0.0, 0.05])) / (m0 + m)
        events.append(Payload(time=float(rng.uniform(lo, hi) * duration), mass=m0 + m,
                              offset=tuple(float(x) for x in com)))
    return Disturbances(tuple(events))


def _norm(v) -> float:
    return math.sqrt(sum(float(x) ** 2 for x in v))


def draw_goals(n: int, seed: int, ranges: GoalRanges = GoalRanges(), first: int = 0
               ) -> list[CampaignGoal]:
    """Goals ``first .. first + n - 1`` of the campaign seeded `seed`."""
    return [draw_goal(seed, i, ranges) for i in range(first, first + n)]


# ---------------------------------------------------------------------------------------------
# Running one goal
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunOptions:
    """How a goal is run: the hold before it and the tail after it [s] (sim time), the chunk
    the loop runs between tipped checks [s], and how long past the unscaled plan the goal may
    take before it counts as unfinished (a factor on its duration)."""
    hold: float = 2.0
    tail: float = 2.0
    chunk: float = 0.1
    max_time_factor: float = 4.0
    controller_options: dict = field(default_factory=dict)


def closed_loop_kwargs(options: dict) -> dict:
    """ClosedLoop keyword arguments: ``stability=StabilityGains()`` unless given, then
    `options`; the keys of OPTIONAL_OPTIONS are left out when ClosedLoop does not take them
    (any other unknown key is ClosedLoop's TypeError)."""
    accepted = inspect.signature(ClosedLoop.__init__).parameters
    kwargs = {'stability': StabilityGains()}
    for key, value in options.items():
        if key in OPTIONAL_OPTIONS and key not in accepted:
            continue
        kwargs[key] = value
    return kwargs


def controller_options(name: str) -> dict:
    """A preset of CONTROLLERS by name (the error names the known ones)."""
    try:
        return dict(CONTROLLERS[name])
    except KeyError:
        raise ValueError(f'unknown controller {name!r}; known: {sorted(CONTROLLERS)}') from None


class CompletionWatch:
    """Sim time [s] from the goal's start until the tracked reference reached the plan's end
    (nan: not yet), from the log's trajectory time or speed scaling when it has them, else the
    unscaled plan duration once the run got that far. Called as the log grows: each sample is
    read once (converting the whole log every 0.1 s chunk made a stalled goal quadratic)."""

    def __init__(self, goal_start: float, duration: float, dt: float):
        self.goal_start, self.duration, self.dt = goal_start, duration, dt
        self.seen = 0              # log samples already read
        self.scaled = 0.0          # sum of speed scaling x dt since the goal's start
        self.completion = math.nan

    def __call__(self, log) -> float:
        if not math.isnan(self.completion):
            return self.completion
        k = self.seen
        t = np.asarray(log.t[k:], float)
        self.seen += len(t)
        after = t >= self.goal_start - 1e-9
        if not np.any(after):
            return math.nan
        t = t[after]
        plan_time = getattr(log, LOG_TRAJECTORY_TIME, None)
        scaling = getattr(log, LOG_SPEED_SCALING, None)
        if plan_time is not None and len(plan_time) == len(log.t):
            tau = np.asarray(plan_time[k:], float)[after]
        elif scaling is not None and len(scaling) == len(log.t):
            tau = self.scaled + np.cumsum(np.asarray(scaling[k:], float)[after]) * self.dt
            self.scaled = float(tau[-1])
        else:
            if t[-1] >= self.goal_start + self.duration - self.dt:
                self.completion = self.duration
            return self.completion
        done = np.flatnonzero(tau >= self.duration - 1e-9)
        if done.size:
            self.completion = float(t[done[0]] - self.goal_start)
        return self.completion


def run_goal(goal: CampaignGoal, options: RunOptions | dict | None = None,
             controller: str = 'default') -> GoalResult:
    """Run `goal` in-process: ``hold`` s at the start pose, the goal as the generator plans it
    when it arrives, ``tail`` s after its end (its completion, when the controller scales the
    speed); stop early once the plant reports tipped.

    `options`: a RunOptions, or a dict of ClosedLoop keyword arguments (the RunOptions
    defaults otherwise); `controller` names the run in the result (and, when `options` gives
    no controller options, picks the CONTROLLERS preset).
    """
    if options is None or isinstance(options, dict):
        opts = RunOptions(controller_options=dict(options) if options is not None
                          else controller_options(controller))
    else:
        opts = options
    wall0 = time.perf_counter()
    result = dict(goal=goal.name, controller=controller, fell=False, tip_time=math.nan,
                  brake_time=math.nan,
                  min_margin=math.nan, max_error_accel=math.nan, max_error=math.nan,
                  completion_ratio=math.nan, plan_duration=goal.plan_duration, sim_time=0.0)
    loop = None
    try:
        loop = ClosedLoop(goal.arm_positions, goal.model_errors, base_xy_yaw=goal.base_pose,
                          disturbances=goal.disturbances_from(opts.hold),
                          **closed_loop_kwargs(opts.controller_options))
        start = loop.start_sample()
        held = hold(start.position, start.quaternion)
        log = loop.run(held, opts.hold)
        outcome, detail = 'ok', ''
        if loop.state.tipped:
            outcome, detail = 'fell', 'during the hold'
        else:
            now = loop.state.t
            q, _ = loop.world.model_configuration(loop.state)
            verdict = validate(goal.to_goal(), goal.limits, start.position, start.quaternion,
                               (q[0], q[1], q[2]), q[3:3 + 7], now)
            if not verdict.accepted:
                outcome, detail = 'rejected', f'{verdict.code.name}: {verdict.reason}'
            else:
                asked = goal.limits.linear_acceleration
                result.update(asked_acceleration=asked, planned_acceleration=(
                    verdict.retimed[1] if verdict.retimed else asked), predicted_margin=(
                    verdict.prediction.margin if verdict.prediction else math.nan))
                outcome, detail = _run_plan(loop, log, verdict.trajectory, now, opts, result)
        arrays = log.arrays()
        _measure(arrays, result, getattr(loop, 'goal_start', math.inf))
        result['fell'] = bool(np.any(arrays['tipped'])) or bool(loop.state.tipped)
        if result['fell']:
            outcome = 'fell'
            if np.any(arrays['tipped']):
                result['tip_time'] = float(arrays['t'][np.argmax(arrays['tipped'])])
        braked = np.asarray(arrays['mode']) == 'brake'
        if braked.any():
            result['brake_time'] = float(arrays['t'][np.argmax(braked)])
        if not result['fell'] and braked.any() and outcome in ('ok', 'unfinished'):
            outcome = 'braked'
        elif outcome == 'ok' and result['min_margin'] < 0:
            outcome = 'edge'
        result['sim_time'] = float(loop.state.t)
    except Exception as exc:  # noqa: BLE001 -- one goal's failure is a result, not the end
        outcome, detail = 'error', repr(exc)
    finally:
        if loop is not None:
            loop.close()
    return GoalResult(outcome=outcome, detail=detail, wall_time=time.perf_counter() - wall0,
                      **result)


def _run_plan(loop: ClosedLoop, log, trajectory, now: float, opts: RunOptions,
              result: dict) -> tuple[str, str]:
    """Run `trajectory` from sim time `now` until its completion + tail (or tipped, or the
    time limit); fills the completion ratio into `result`."""
    loop.goal_start, loop.trajectory = now, trajectory
    duration = float(trajectory.duration)
    result['plan_duration'] = duration
    limit = now + opts.max_time_factor * max(duration, opts.chunk) + opts.tail
    watch = CompletionWatch(now, duration, loop.dt)
    while loop.state.t < limit - 1e-9:
        # at least one tick: a remainder below dt/2 rounds to no tick and never ends the loop
        step = max(min(opts.chunk, limit - loop.state.t), loop.dt)
        loop.run(trajectory, step, log=log, start_time=now)
        if loop.state.tipped:
            break
        if loop.state.t >= now + watch(log) + opts.tail - 1e-9:     # False while nan
            break
        follower = loop.follower
        if follower is not None and not follower.done and follower.scaling.stalled:
            # the controller node aborts the plan and holds the pose of now: so does this
            reason = follower.scaling.stall_reason()
            here = loop.start_sample()
            loop.run(hold(here.position, here.quaternion), opts.tail, log=log,
                     start_time=loop.state.t)
            return ('fell', reason) if loop.state.tipped else ('aborted', reason)
    completion = watch.completion
    if not math.isnan(completion):
        result['completion_ratio'] = completion / duration if duration > 0 else 1.0
        return 'ok', ''
    if loop.state.tipped:
        return 'fell', ''
    return 'unfinished', f'not at the plan\'s end {opts.max_time_factor:g} x its duration in'


def _measure(arrays: dict, result: dict, goal_start: float) -> None:
    """Least true-CoP margin over the run; tool position errors from the goal's start."""
    margin = np.asarray(arrays['margin'], float)
    if margin.size and np.any(np.isfinite(margin)):
        result['min_margin'] = float(np.nanmin(margin))
    t = arrays['t']
    keep = t >= goal_start - 1e-9
    if not np.any(keep):
        return
    err = np.linalg.norm(arrays['ee_position'][keep] - arrays['ref_position'][keep], axis=1)
    acc = np.linalg.norm(arrays['ref_acceleration'][keep], axis=1) > ACCEL_THRESHOLD
    result['max_error'] = float(err.max())
    result['max_error_accel'] = float(err[acc].max()) if np.any(acc) else 0.0


def summarize(results: list[GoalResult]) -> dict:
    """Counts and distributions (median, p90, max; the margin's min, p10, median) of results."""
    def dist(values, qs=(50, 90, 100)):
        v = np.asarray([x for x in values if math.isfinite(x)], float)
        return {f'p{q}': float(np.percentile(v, q)) if v.size else math.nan for q in qs}
    outcomes: dict = {}
    for r in results:
        outcomes[r.outcome] = outcomes.get(r.outcome, 0) + 1
    retimed = [r for r in results if r.planned_acceleration < r.asked_acceleration]
    return dict(goals=len(results), falls=sum(r.fell for r in results), outcomes=outcomes,
                retimed=len(retimed),
                retime_factor=dist(r.planned_acceleration / r.asked_acceleration
                                   for r in retimed),
                completion_ratio=dist(r.completion_ratio for r in results),
                min_margin=dist((r.min_margin for r in results), qs=(0, 10, 50)),
                max_error_accel=dist(r.max_error_accel for r in results),
                max_error=dist(r.max_error for r in results),
                sim_time=float(sum(r.sim_time for r in results)),
                wall_time=float(sum(r.wall_time for r in results)))
