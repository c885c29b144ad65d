"""Scenarios in-process: a scenario file -> plant conditions + goal, run in the ClosedLoop.

No rclpy. ``load_scenario`` reads what the plant node and ``send_goal`` read from a scenario
(docs/scenarios.md): the ``plant:`` section (initial arm positions, base pose, model errors,
disturbances: docs/disturbances.md) and the ``goal:`` section (parsed by ``cli.send_goal``'s
own functions). ``run_in_process`` runs it the way the node graph would: the reference holds
the end-effector pose measured at t = 0 (the trajectory generator's hold), the goal is planned
from that pose at t = ``hold`` with the generator's checks and defaults
(``core.goal_validation.validate_goal``: relative goals, kept orientations, the scenario's
limits, timed waypoints), and the loop runs ``tail`` seconds past its end. The stability
controller, when on, steers the base from the first tick, as the controller node does with the
generator's hold reference.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..core.goal_spec import GoalSpec, GoalSpecError, goal_spec_from_dict
from ..core.goal_validation import Context, Goal, GoalPoint, Verdict, Workspace, validate_goal
from ..core.model import RobotModel
from ..core.stability import StabilityGains
from ..core.trajectory import Limits, Trajectory
from ..core.trajectory import hold as hold_trajectory
from ..core.zmp_dob import ZmpObserverParams
from ..core.zmp_prediction import StabilityLimits, com_in_base
from ..paths import scenario_path
from .closed_loop import ClosedLoop, LoopLog
from .disturbances import Disturbances
from .model_errors import ModelErrors
from .plant_conditions import plant_conditions

#: The trajectory generator's parameter defaults that a scenario does not set
#: (``nodes.trajectory_generator``: ``limits.*``, ``workspace.*``, ``quaternion_tolerance``,
#: ``blend``); test_scenario checks they agree.
GENERATOR_LIMITS = dict(linear_velocity=0.25, linear_acceleration=1.0, linear_jerk=50.0,
                        angular_velocity=0.5, angular_acceleration=2.0, angular_jerk=50.0)
GENERATOR_WORKSPACE = dict(min_height=0.05, margin=0.05, joint_margin=0.25, reach_band=0.12,
                           bearing_band=0.25, max_distance=10.0)
GENERATOR_QUATERNION_TOLERANCE = 1e-3
GENERATOR_BLEND = True


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or run; the message names the file and the culprit."""


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path
    description: str
    initial_arm_positions: tuple            # (7,) [rad]; (0,) * 7 when not given (the plant's)
    initial_base_pose: tuple                # (x [m], y [m], yaw [rad]) in odom
    model_errors: ModelErrors
    model_errors_label: str                 # 'default', 'none', 'scenario'
    goal: GoalSpec = field(default_factory=GoalSpec)
    disturbances: Disturbances = Disturbances()   # pushes and payloads in sim time from t = 0

    def limits(self) -> Limits:
        """The generator's limits with the scenario's on top (what send_goal sets)."""
        return Limits(**{**GENERATOR_LIMITS, **self.goal.limits})


def scenario_from_dict(data, source: str = 'scenario') -> Scenario:
    """A parsed scenario file (its ``plant:`` and ``goal:`` sections; others are ignored)."""
    if not isinstance(data, dict):
        raise ScenarioError(f'{source}: not a YAML mapping')
    try:
        plant = plant_conditions(data, source)       # the plant node's own parser
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    errors = plant.model_errors if plant.model_errors is not None else ModelErrors.default()
    label = plant.model_errors_label or 'default'
    arm = plant.initial_arm_positions or (0.0,) * 7
    base = plant.initial_base_pose or (0.0, 0.0, 0.0)
    if 'goal' not in data:
        raise ScenarioError(f"{source}: no 'goal' section")
    try:
        goal = goal_spec_from_dict(data['goal'], source)
    except GoalSpecError as exc:
        raise ScenarioError(str(exc)) from None
    for i, wp in enumerate(goal.waypoints):
        if wp.time_from_start is not None and not (math.isfinite(wp.time_from_start)
                                                   and wp.time_from_start > 0):
            raise ScenarioError(f'{source}: waypoint {i}: time_from_start '
                                f'{wp.time_from_start} must be > 0 [s]')
    return Scenario(name=str(data.get('name', Path(source).stem)), path=Path(source),
                    description=str(data.get('description', '')).strip(),
                    initial_arm_positions=arm, initial_base_pose=base, model_errors=errors,
                    model_errors_label=label, goal=goal, disturbances=plant.disturbances)


def load_scenario(name_or_path) -> Scenario:
    """A scenario by name (``paper`` -> config/scenarios/paper.yaml) or by path."""
    import yaml
    try:
        path = scenario_path(str(name_or_path))
    except FileNotFoundError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        data = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{path}: not valid YAML: {exc}') from None
    return scenario_from_dict(data, str(path))


def goal_of(spec: GoalSpec, position, quaternion) -> Goal:
    """The goal as the generator receives it from send_goal (``build_goal_msg``, as plain
    data): relative positions from `position`, missing orientations kept from the previous
    waypoint (the first: `quaternion`), stops as zero velocities, times in ns."""
    points = []
    orientation = tuple(float(c) for c in quaternion)
    for wp in spec.waypoints:
        pos = wp.position
        if spec.relative:
            pos = tuple(float(c) + d for c, d in zip(position, wp.position, strict=True))
        if wp.orientation is not None:
            orientation = wp.orientation
        zero = ((0.0,) * 6,) if wp.stop else ()
        t_ns = 0 if wp.time_from_start is None else int(round(wp.time_from_start * 1e9))
        points.append(GoalPoint(positions=(tuple(pos),), quaternions=(tuple(orientation),),
                                velocities=zero, accelerations=zero, time_from_start_ns=t_ns))
    return Goal(joint_names=('ee_link',), frame_id='odom', stamp_ns=0, points=tuple(points))


@functools.lru_cache(maxsize=1)
def nominal_model() -> RobotModel:
    """The generator's model: the URDF's, without what the controller learns (its payload)."""
    return RobotModel.from_urdf()


@functools.lru_cache(maxsize=1)
def nominal_stability() -> StabilityLimits:
    """The generator's stability check with its defaults."""
    return StabilityLimits.from_model(nominal_model())


def plan_goal(scenario: Scenario, loop: ClosedLoop, start: Trajectory, now: float,
              stability_check: bool | None = None) -> Verdict:
    """The generator's verdict on the scenario's goal received at sim time `now` [s], while its
    reference is `start` (a hold): validated as the node validates it (accepted: its
    ``trajectory`` is the plan; rejected: ScenarioError). `stability_check`: the generator's
    stability.check (None: the scenario's ``goal.stability_check``, on unless it says false)."""
    if stability_check is None:
        stability_check = scenario.goal.stability_check is not False
    sample = start.sample(0.0)
    goal = goal_of(scenario.goal, sample.position, sample.quaternion)
    q, _ = loop.world.model_configuration(loop.state)
    workspace = Workspace.from_model(loop.model, **GENERATOR_WORKSPACE)
    context = Context(now_ns=int(round(now * 1e9)), base_pose=(q[0], q[1], q[2]),
                      state_at=lambda _t: sample, com=com_in_base(nominal_model(), q[3:3 + 7]))
    verdict = validate_goal(goal, context, scenario.limits(), workspace,
                            quaternion_tolerance=GENERATOR_QUATERNION_TOLERANCE,
                            blend=GENERATOR_BLEND,
                            stability=(nominal_stability() if stability_check else None))
    if not verdict.accepted:
        raise ScenarioError(f'{scenario.path}: goal rejected: {verdict.code.name}: '
                            f'{verdict.reason}')
    return verdict


def run_in_process(scenario: Scenario, stability: bool | StabilityGains = True, dob: bool = True,
                   hold: float = 1.0, tail: float = 1.0, seconds: float | None = None,
                   stability_check: bool | None = None,
                   **closed_loop_kwargs) -> tuple[ClosedLoop, LoopLog]:
    """Run `scenario` in the ClosedLoop: hold `hold` [s] (the DOB settles), the goal, `tail`
    [s] more. Returns the loop (open: ``close()`` it) and its log (every tick from t = 0).

    stability: True: eqs. 28-31 steer the base with ``StabilityGains()`` (or the gains given
    instead of True); False: the base follows the reference's feed-forward.
    dob: the stability controller is fed the DOB-corrected ZMP (the observer's default form);
    False: the classic ZMP of eqs. 9-10 (``ZmpObserverParams(zmp_form='classic')``).
    seconds: stop after this much sim time in all [s] (a piece of a long scenario); None:
    hold + the goal + tail.
    stability_check: the generator's stability check (``plan_goal``; None: the scenario's).
    ``closed_loop_kwargs`` go to ``ClosedLoop`` (plant, controller, observer, ...; the
    scenario's disturbances unless ``disturbances`` is given).
    The goal's time 0 is sim time ``loop.goal_start`` [s]; its plan is ``loop.trajectory``, the
    generator's verdict (its stability prediction, re-timing) ``loop.verdict``.
    """
    if not (math.isfinite(hold) and hold >= 0 and math.isfinite(tail) and tail >= 0):
        raise ValueError(f'hold and tail must be finite and >= 0 [s], got {hold}, {tail}')
    kwargs = dict(closed_loop_kwargs)
    kwargs.setdefault('base_xy_yaw', scenario.initial_base_pose)
    kwargs.setdefault('disturbances', scenario.disturbances)
    if not dob:
        kwargs['observer'] = replace(kwargs.get('observer', ZmpObserverParams()),
                                     zmp_form='classic')
    gains = stability if isinstance(stability, StabilityGains) else \
        (StabilityGains() if stability else None)
    loop = ClosedLoop(scenario.initial_arm_positions, scenario.model_errors,
                      stability=gains, **kwargs)
    try:
        start = loop.start_sample()
        held = hold_trajectory(start.position, start.quaternion)
        log = loop.run(held, hold if seconds is None else min(hold, seconds))
        now = loop.state.t
        loop.verdict = plan_goal(scenario, loop, held, now, stability_check)
        trajectory = loop.verdict.trajectory
        loop.goal_start, loop.trajectory = now, trajectory
        if seconds is None:     # until the plan is done (speed scaling may stretch it), then tail
            loop.run(trajectory, None, log=log, start_time=now, tail=tail,
                     max_seconds=2.0 * trajectory.duration + 20.0)
        else:
            loop.run(trajectory, min(trajectory.duration + tail, max(0.0, seconds - now)),
                     log=log, start_time=now)
    except BaseException:
        loop.close()
        raise
    return loop, log


def first_tip(log: LoopLog) -> float | None:
    """Sim time [s] the plant first reported tipped, or None."""
    tipped = np.asarray(log.tipped, bool)
    return float(np.asarray(log.t)[np.argmax(tipped)]) if tipped.any() else None
