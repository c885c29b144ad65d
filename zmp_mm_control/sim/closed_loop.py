"""The closed loop without ROS: the core controller and the PyBullet world in one Python loop.

Used by the in-process tests and as the floor of the speed benchmark. Errors are measured
against the world's ground truth at equal instants: the state at t_k (read before the step)
against the reference sampled at t_k.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.base_stabilizer import stabilizing_base_command
from ..core.controller import (
    BaseCommand,
    ControllerConfig,
    Observation,
    Reference,
    WholeBodyController,
)
from ..core.model import RobotModel
from ..core.speed_scaling import (
    PlanFollower,
    SpeedScalingConfig,
    StabilitySignals,
    joint_limit_slack,
)
from ..core.stability import StabilityController, StabilityGains
from ..core.support_polygon import support_polygon_from_urdf
from ..core.trajectory import Limits, ReferenceSample, Trajectory, Waypoint, plan
from ..core.zmp import to_base_frame
from ..core.zmp_dob import ZmpObserver, ZmpObserverParams
from .disturbances import Disturbances
from .model_errors import ModelErrors, apply_model_errors
from .world import PlantConfig, PlantState, World


@dataclass
class LoopLog:
    """Per-tick arrays of one run (SI units, odom unless named)."""
    t: list = field(default_factory=list)
    ref_position: list = field(default_factory=list)
    ref_velocity: list = field(default_factory=list)
    ref_acceleration: list = field(default_factory=list)
    ee_position: list = field(default_factory=list)       # ground truth
    cop: list = field(default_factory=list)               # ground truth, odom
    cop_base: list = field(default_factory=list)          # ground truth, base_link
    zmp_base: list = field(default_factory=list)          # observer (selected form), base_link
    zmp_classic_base: list = field(default_factory=list)  # observer eqs. 9-10, base_link
    com_base: list = field(default_factory=list)          # observer, base_link
    margin: list = field(default_factory=list)            # [m] true CoP to the polygon's edges
    base_pose: list = field(default_factory=list)         # x, y, yaw (ground truth)
    base_velocity: list = field(default_factory=list)     # v0, psi0_dot (ground truth)
    wheel_velocity: list = field(default_factory=list)    # [rad/s] left, right (ground truth)
    base_command: list = field(default_factory=list)      # v0_cmd, psi0dot_cmd
    effort: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    tipped: list = field(default_factory=list)
    compute_time: list = field(default_factory=list)
    speed_scaling: list = field(default_factory=list)     # f of the tick's reference
    plan_time: list = field(default_factory=list)         # [s] plan time of the tick's reference

    def arrays(self) -> dict:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


def observation_from_state(state: PlantState, previous_effort: np.ndarray | None) -> Observation:
    yaw = state.base_yaw
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    return Observation(
        t=state.t, arm_position=state.position[:7].copy(), arm_velocity=state.velocity[:7].copy(),
        wheel_velocity=state.velocity[7:9].copy(),
        base_pose=np.array([state.base_position[0], state.base_position[1], yaw]),
        base_velocity=np.array([heading @ state.base_linear_velocity[:2],
                                state.base_angular_velocity[2]]),
        applied_effort=previous_effort)


def state_cop_base(state: PlantState, q: np.ndarray) -> np.ndarray:
    """The ground-truth CoP in base_link (the base's own origin when there is no contact)."""
    if not np.all(np.isfinite(state.cop)):
        return np.zeros(3)
    return to_base_frame(state.cop, q)


def reference_from_sample(s: ReferenceSample) -> Reference:
    return Reference(position=s.position, quaternion=s.quaternion,
                     linear_velocity=s.linear_velocity, angular_velocity=s.angular_velocity,
                     linear_acceleration=s.linear_acceleration,
                     angular_acceleration=s.angular_acceleration)


def straight_line(start: ReferenceSample, offset, limits: Limits) -> Trajectory:
    """A rest-to-rest line from the start pose by `offset` [m], orientation kept."""
    end = np.asarray(start.position, float) + np.asarray(offset, float)
    return plan(start, [Waypoint(position=end, quaternion=start.quaternion, stop=True)], limits)


class ClosedLoop:
    """World + controller (+ ZMP observer and stability controller when `stability` is
    given); ``run(trajectory, seconds)`` logs every tick.

    The ZMP observer runs every tick (it is the estimate the paper's figures show); the base is
    steered by eqs. 28-31 from it when `stability` is given and `stability_enabled`, else by the
    reference's feed-forward.
    """

    def __init__(self, arm_positions, model_errors: ModelErrors | None = None,
                 plant: PlantConfig = PlantConfig(),
                 controller: ControllerConfig = ControllerConfig(),
                 stability: StabilityGains | None = None, stability_enabled: bool = True,
                 observer: ZmpObserverParams = ZmpObserverParams(), base_xy_yaw=(0.0, 0.0, 0.0),
                 zmp_shaping: bool = True,
                 speed_scaling: SpeedScalingConfig | bool = True,
                 disturbances: Disturbances | None = None):
        self.model = RobotModel.from_urdf()
        errors = ModelErrors.default() if model_errors is None else model_errors
        self.world = World(apply_model_errors(self.model.urdf_text, errors), plant)
        self.state = self.world.reset(arm_positions, base_xy_yaw)
        self.world.schedule(disturbances)     # pushes and payloads at their sim times
        self.controller = WholeBodyController(self.model, controller)
        self.observer = ZmpObserver(self.model, observer)
        self.polygon = support_polygon_from_urdf(self.model.urdf_text)
        self.stability = (StabilityController(stability, self.polygon)
                          if stability is not None and stability_enabled else None)
        self.dt = plant.dt
        self.zmp_shaping = zmp_shaping
        if isinstance(speed_scaling, bool):
            speed_scaling = SpeedScalingConfig(enabled=speed_scaling)
        self.speed_scaling = speed_scaling
        self.follower: PlanFollower | None = None
        self._followed: tuple | None = None    # (id of the plan, its start time) followed
        self._applied = None
        self.estimate = None

    def start_sample(self) -> ReferenceSample:
        q, _ = self.world.model_configuration(self.state)
        oMe = self.model.ee_placement(q)
        import pinocchio as pin
        return ReferenceSample.at_rest(oMe.translation, pin.Quaternion(oMe.rotation).coeffs())

    def signals(self) -> StabilitySignals:
        """The stability signals of the last tick: the observer's ZMP and the controller's
        prediction and reach (what the controller node has too; not ground truth)."""
        margin = math.inf
        if self.estimate is not None:
            zmp = self.estimate.zmp_selected_base
            margin = (self.polygon.margin(zmp)[0] if np.all(np.isfinite(zmp[:2])) else 0.0)
        c = self.controller
        if c.predicted_zmp is not None:
            margin = min(margin, self.polygon.margin(c.predicted_zmp)[0])
        lim, cfg = self.model.limits, self.speed_scaling
        slack = joint_limit_slack(self.state.position[:7], self.state.velocity[:7], lim.lower,
                                  lim.upper, cfg.joint_limit_deceleration)
        return StabilitySignals(zmp_margin=margin, reach=c.projected_reach[0],
                                bearing=c.projected_reach[1], joint_limit=slack)

    def run(self, trajectory: Trajectory | None, seconds: float | None,
            log: LoopLog | None = None, start_time: float = 0.0, tail: float = 0.0,
            max_seconds: float | None = None) -> LoopLog:
        """Run for `seconds` of sim time; the trajectory's time 0 is sim time `start_time`
        [s] (before it: hold), sampled with speed scaling. seconds None: until the plan is done
        and `tail` [s] more, at most `max_seconds`. Ticks with a trajectory sample are logged."""
        log = LoopLog() if log is None else log
        if self._followed != (id(trajectory), start_time):
            # a new plan (a run that continues the same plan from the same start, in pieces,
            # keeps its follower: plan time and speed scaling go on)
            self.follower, self._followed = None, (id(trajectory), start_time)
        n = None if seconds is None else int(round(seconds / self.dt))
        limit = None if max_seconds is None else int(round(max_seconds / self.dt))
        ticks, tail_left = 0, int(round(tail / self.dt))
        while True:
            if n is not None and ticks >= n:
                break
            if limit is not None and ticks >= limit:
                break
            if n is None and self.follower is not None and self.follower.done:
                if tail_left <= 0:
                    break
                tail_left -= 1
            ticks += 1
            state = self.state
            sample = None
            if trajectory is not None and state.t >= start_time - 1e-9:
                if self.follower is None:
                    self.follower = PlanFollower(trajectory, self.speed_scaling)
                    self.controller.begin_plan()
                sample = self.follower.step(self.signals(), self.dt)
            reference = reference_from_sample(sample) if sample is not None else None
            obs = observation_from_state(state, self._applied)
            q, v = self.world.model_configuration(state)
            tau_arm = self._applied[:7] if self._applied is not None else np.zeros(7)
            est = self.estimate = self.observer.update(q, v, tau_arm, self.dt,
                                                       state.velocity[7:9])
            base_cmd: BaseCommand | None = None
            shaping = None
            if self.stability is not None and reference is not None:
                base_cmd, shaping = stabilizing_base_command(
                    self.stability, est.zmp_selected_base, est.com_base, reference,
                    obs.base_pose[2], self.dt, self.zmp_shaping)
            cmd = self.controller.step(obs, reference, base_cmd, self.dt, shaping)
            if sample is not None:
                log.t.append(state.t)
                log.ref_position.append(sample.position)
                log.ref_velocity.append(sample.linear_velocity)
                log.ref_acceleration.append(sample.linear_acceleration)
                log.ee_position.append(state.ee_position)
                log.cop.append(state.cop)
                log.zmp_base.append(est.zmp_selected_base)
                log.zmp_classic_base.append(est.zmp_classic_base)
                log.com_base.append(est.com_base)
                log.cop_base.append(to_base_frame(state.cop, q) if np.all(np.isfinite(state.cop))
                                    else np.full(3, np.nan))
                log.margin.append(self.polygon.margin(state_cop_base(state, q))[0])
                log.base_pose.append(obs.base_pose)
                log.base_velocity.append(obs.base_velocity)
                log.wheel_velocity.append(obs.wheel_velocity)
                log.base_command.append([cmd.base_command.v0, cmd.base_command.psi0_dot])
                log.effort.append(cmd.effort)
                log.mode.append(cmd.mode)
                log.tipped.append(state.tipped)
                log.compute_time.append(cmd.compute_time)
                log.speed_scaling.append(self.follower.scaling.f)
                log.plan_time.append(self.follower.t)
            self.state = self.world.step(cmd.effort)
            self._applied = self.state.effort.copy()
        return log

    def close(self) -> None:
        self.world.close()


def tracking_errors(log: LoopLog, dt: float, accel_threshold: float = 0.05,
                    settle: float = 0.0) -> dict:
    """Position and velocity errors [m], [m/s] against ground truth, split into phases.

    Acceleration phases: |reference acceleration| > accel_threshold [m/s^2]; constant-velocity
    phases: the rest while the reference moves (|v| > 1 mm/s). The ground-truth velocity is the
    central difference of the ground-truth positions.
    """
    a = log.arrays()
    t = a['t']
    keep = t >= settle
    err = np.linalg.norm(a['ee_position'] - a['ref_position'], axis=1)
    v_gt = np.gradient(a['ee_position'], dt, axis=0)
    verr = np.linalg.norm(v_gt - a['ref_velocity'], axis=1)
    acc = np.linalg.norm(a['ref_acceleration'], axis=1) > accel_threshold
    moving = np.linalg.norm(a['ref_velocity'], axis=1) > 1e-3
    const = moving & ~acc
    out = {
        'max_position_error': float(err[keep].max()),
        'max_position_error_accel': float(err[keep & acc].max()) if np.any(keep & acc) else 0.0,
        'max_position_error_const': float(err[keep & const].max()) if np.any(keep & const) else 0.0,
        'rms_position_error_const': float(np.sqrt(np.mean(err[keep & const] ** 2)))
        if np.any(keep & const) else 0.0,
        'max_velocity_error': float(verr[keep][1:-1].max()),
    }
    return out


def run_timed(loop: ClosedLoop, trajectory: Trajectory, seconds: float,
              start_time: float = 0.0) -> tuple[LoopLog, float]:
    start = time.perf_counter()
    log = loop.run(trajectory, seconds, start_time=start_time)
    return log, time.perf_counter() - start
