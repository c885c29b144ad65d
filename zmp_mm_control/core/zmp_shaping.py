"""ZMP shaping (this package's addition to eqs. 28-30): the base accelerations that put the
predicted ZMP at its target, and the reach loops that keep the base with the tool.

``ZmpShaping.command(...)`` turns the stability controller's base command into the base's
accelerations, from the ZMP's affine dependence on them (core/zmp_feedforward.py, docs/zmp.md);
its state (the shaped velocity, the model-error offset, the target's approach, the reach
references) lives here, reset with ``reset()``, left with ``off()``. The stability signals the
speed scaling reads (``predicted_zmp``, ``projected_reach``, ``band_active``) are the last
tick's, the controller's belief.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .opspace import TaskDynamics
from .speed_scaling import ramp_down
from .types import BaseCommand, Dynamics, Observation, ZmpShapingInput
from .zmp import PlanarPose
from .zmp_feedforward import zmp_shift_rows

if TYPE_CHECKING:
    from .controller import ControllerConfig
    from .model import RobotModel


class ZmpShaping:
    """The shaping's state and step, on one model; the band box from the support polygon."""

    def __init__(self, model: RobotModel, mount_x: float, polygon_vertices, zmp_band: float):
        self.model = model
        self.mount_x = float(mount_x)        # [m] the arm's mount on base_link's x axis
        self._arm = _ArmGeometry.of(model)
        self._vertices = np.asarray(polygon_vertices, float)
        self._band_box = _band_box(self._vertices, zmp_band)
        # [m] base_link x of the wheels' axle (the polygon's back) and the casters' (its front)
        self._axles = (float(self._vertices[:, 0].min()), float(self._vertices[:, 0].max()))
        # (x, y) float pairs (base_link [m], or [m/s, rad/s] for v)
        self._v_shaped: tuple | None = None
        self._zmp_predicted: tuple | None = None
        self._zmp_offset = (0.0, 0.0)
        self._zmp_goal: Any = None
        self._yaw_rate_slow = 0.0
        self._reach_rate = 0.0
        self._reach_ref: tuple | None = None   # (reach [m], bearing [rad]) when tracking began
        # The last tick's stability signals: the predicted ZMP before the band (base_link [m],
        # None without shaping) and the reach and bearing changes at which their rates could
        # be stopped [m, rad]
        self.predicted_zmp: tuple | None = None
        self.projected_reach = (0.0, 0.0)
        self.band_active = False        # the ZMP target was moved into the safety band
        self.stop_gate = 1.0            # share of the base motion toward an arm stop let through
        self._arm_lower = model.limits.lower.tolist()
        self._arm_upper = model.limits.upper.tolist()

    @property
    def goal(self) -> tuple | None:
        """The ZMP it holds now, on its way to the target (base_link [m]); None when off."""
        return None if self._v_shaped is None else self._zmp_goal

    def set_band(self, zmp_band: float) -> None:
        """The safety band [m] the predicted ZMP is kept inside the support polygon by."""
        self._band_box = _band_box(self._vertices, zmp_band)

    def begin_plan(self) -> None:
        """A new plan starts: the reach loops keep the tool's reach and bearing of now."""
        self._reach_ref = None

    def reset(self) -> None:
        self._v_shaped = None
        self._zmp_predicted = None
        self._zmp_offset = (0.0, 0.0)
        self._zmp_goal = None
        self._reach_ref = None

    def off(self) -> None:
        """A tick without shaping: it starts afresh when it is on again."""
        self._v_shaped = None
        self.predicted_zmp, self.projected_reach, self.band_active = None, (0.0, 0.0), False

    def command(self, cfg: ControllerConfig, obs: Observation, base_cmd: BaseCommand,
                shaping: ZmpShapingInput, base_task: TaskDynamics, nud_task: np.ndarray,
                q: np.ndarray, rd: Dynamics, dt: float) -> BaseCommand:
        """Base accelerations that put the predicted ZMP at the target.

        The ZMP in base_link is ``COM + R nud + r0`` (core/zmp_feedforward.py), affine in the
        base's accelerations once the task's are fixed: the base gets the accelerations that
        put it at ``zmp_target + c (v - v_cmd)``. Held exactly at the target the reach of the
        arm would oscillate (the COM moves with it: a spring, the dynamic shift: a mass); the
        velocity term damps that at the cost of a few millimetres. The model's error (a
        payload the nominal model lacks) is the low-passed difference between the observer's
        ZMP of the last interval and this method's prediction for it. The velocity reference
        integrates the accelerations, so eq. 27's loop follows it and does not fight them."""
        R, r0 = zmp_shift_rows(self.model.model, self.model.data, q, rd.qdot, rd.S,
                               rd.Sdot_nu, self.model.total_mass, self.model.gravity)
        # Everything below is on 2-vectors: plain floats, numpy's per-call overhead would be
        # most of the cost (x: the forward / reach component, y: the lateral / heading one).
        com = self.model.data.com[0]
        com_x, com_y = PlanarPose(q[0], q[1], q[2]).point_to_base_xy(float(com[0]),
                                                                       float(com[1]))
        v_x, v_y = float(obs.base_velocity[0]), float(obs.base_velocity[1])    # measured
        G = R.dot(base_task.Jtilde)                    # base accelerations -> ZMP
        (g00, g01), (g10, g11) = G.tolist()
        # the ZMP with the base not accelerating: R (nud_task - Jtilde nud_task[:2]) + r0 + COM
        task_x, task_y = R.dot(nud_task).tolist()
        base_x, base_y = nud_task[:2].tolist()
        r0_x, r0_y = r0.tolist()
        free_x = task_x - (g00 * base_x + g01 * base_y) + r0_x + com_x
        free_y = task_y - (g10 * base_x + g11 * base_y) + r0_y + com_y
        zmp_measured = shaping.measured
        if zmp_measured is not None:
            zmp_measured = (float(zmp_measured[0]), float(zmp_measured[1]))
            if not (math.isfinite(zmp_measured[0]) and math.isfinite(zmp_measured[1])):
                zmp_measured = None   # the observer's ZMP is undefined off the ground: skip it
        cmd_x, cmd_y = float(base_cmd.v0), float(base_cmd.psi0_dot)
        if not (math.isfinite(cmd_x) and math.isfinite(cmd_y)):
            cmd_x, cmd_y = v_x, v_y   # eqs. 28-29 of a non-finite ZMP: no damping term
        if self._v_shaped is None:                     # shaping begins: from where things are
            self._v_shaped = (v_x, v_y)
            self._zmp_predicted = None
            start = (free_x, free_y) if zmp_measured is None else zmp_measured
            self._zmp_offset = (start[0] - free_x, start[1] - free_y)
            self._zmp_goal = start
            self._yaw_rate_slow = v_y
            self._reach_rate = v_x - cmd_x
            self._reach_ref = None
        elif zmp_measured is not None and self._zmp_predicted is not None:
            k = min(1.0, dt / cfg.zmp_offset_filter) if cfg.zmp_offset_filter > 0 else 1.0
            off_x, off_y = self._zmp_offset
            pred_x, pred_y = self._zmp_predicted
            self._zmp_offset = (off_x + (zmp_measured[0] - pred_x - off_x) * k,
                                off_y + (zmp_measured[1] - pred_y - off_y) * k)
        # A ZMP far from the target (a payload the model lacks, learnt by the observer) is
        # moved there gradually and never asked to be more than a window away from the static
        # ZMP: a static error can only be removed by moving the base under the COM; asked of
        # the dynamic shift, it would be a sustained acceleration (and the reach of the arm
        # an undamped spring: in the tip-over scenario the base ran off at 1.2 m/s).
        final_x, final_y = float(shaping.target[0]), float(shaping.target[1])
        k = min(1.0, dt / cfg.zmp_target_approach) if cfg.zmp_target_approach > 0 else 1.0
        goal_x, goal_y = self._zmp_goal
        goal_x += (final_x - goal_x) * k
        goal_y += (final_y - goal_y) * k
        off_x, off_y = self._zmp_offset
        w = cfg.zmp_target_window
        static_x, static_y = com_x + off_x, com_y + off_y
        goal_x = min(max(goal_x, static_x - w), static_x + w)
        goal_y = min(max(goal_y, static_y - w), static_y + w)
        self._zmp_goal = (goal_x, goal_y)
        # The heading's damping acts on the yaw rate's fast part only: the rate a lateral
        # motion needs is not eq. 29's (which lags it), and a bias here moves the ZMP sideways
        k = min(1.0, dt / cfg.zmp_yaw_washout) if cfg.zmp_yaw_washout > 0 else 1.0
        self._yaw_rate_slow += (v_y - self._yaw_rate_slow) * k
        k = min(1.0, dt / cfg.zmp_damping_filter) if cfg.zmp_damping_filter > 0 else 1.0
        self._reach_rate += (v_x - cmd_x - self._reach_rate) * k
        target_x = goal_x + cfg.zmp_damping * self._reach_rate
        target_y = goal_y + cfg.zmp_yaw_damping * (v_y - self._yaw_rate_slow)
        det = g00 * g11 - g01 * g10                    # G a = b by Cramer's rule
        if det == 0:
            raise FloatingPointError('ZMP shaping: the base accelerations do not move the ZMP')
        a_x, a_y = _solve2(g00, g01, g10, g11, det, target_x - off_x - free_x,
                           target_y - off_y - free_y)
        # The reach loops: the tool's reach from the arm's mount and its bearing beyond a band
        # around their values when tracking began add a spring and damper acceleration, so the
        # base keeps up with a tool that accelerates harder than holding the ZMP allows; the ZMP
        # then moves, but never out of the safety band.
        reach, bearing, reach_rate, bearing_rate, height, height_rate = self._reach(obs, rd)
        if self._reach_ref is None:
            self._reach_ref = (reach, bearing)
        reach_ref, reach_ref_rate = self._arm.reach_reference(
            self._reach_ref[0], height, height_rate, cfg)
        e_reach, e_bearing = reach - reach_ref, bearing - self._reach_ref[1]
        reach_rate -= reach_ref_rate
        projected = (_projected(e_reach, reach_rate, cfg), _projected(e_bearing, bearing_rate, cfg))
        # Reversing, the heading is held along the tool's reversed direction of motion: the
        # lateral ZMP held by the yaw and the bearing loop keep the tool on the base's axis, a
        # pursuit that turns a reversing base round (into the wrist roll's limit). A tool
        # far off to the side gives the yaw back to them.
        reverse, heading_error = _reverse_heading(shaping.reference_velocity,
                                                  float(obs.base_pose[2]), cfg)
        reverse *= ramp_down(abs(projected[1]), REVERSE_BEARING_ON, REVERSE_BEARING_OFF)
        if reverse > 0 and g00 != 0:
            a_heading = cfg.reverse_yaw_damping * (cfg.reverse_heading_gain * heading_error - v_y)
            a_y += (a_heading - a_y) * reverse
            a_x = (target_x - off_x - free_x - g01 * a_y) / g00
        a_x += _radial_share(bearing) * _reach_acceleration(projected[0], reach_rate,
                                                            cfg.reach_deadband, cfg)
        # a tool that far round is one the base failed to follow (the plan is held from
        # bearing_stop on): turning after it wound the arm into its stops and tipped the robot
        pursuit = (1.0 - reverse) * ramp_down(abs(projected[1]), *BEARING_GIVE_UP)
        a_y += pursuit * _reach_acceleration(projected[1], bearing_rate, cfg.bearing_deadband,
                                             cfg)
        # the bearing a reversing base leaves to the arm does not slow the task either
        self.projected_reach = (projected[0], (1.0 - reverse) * projected[1])
        a_x, a_y = self._stop_gate(obs, rd, a_x, a_y, v_x, v_y, cfg)
        pred_x = free_x + off_x + g00 * a_x + g01 * a_y
        pred_y = free_y + off_y + g10 * a_x + g11 * a_y
        self.predicted_zmp = (pred_x, pred_y)
        band_x, band_y = self._inside_band(pred_x, pred_y,
                                           self._traction_front(com_x, float(com[2]), cfg))
        self.band_active = (band_x, band_y) != (pred_x, pred_y)
        if self.band_active:
            a_x, a_y = _solve2(g00, g01, g10, g11, det, band_x - off_x - free_x,
                               band_y - off_y - free_y)
        bound_x, bound_y = cfg.zmp_max_acceleration, cfg.zmp_max_angular_acceleration
        a_x = min(max(a_x, -bound_x), bound_x)
        a_y = min(max(a_y, -bound_y), bound_y)
        if not (math.isfinite(a_x) and math.isfinite(a_y)):
            self._v_shaped = None     # start afresh next tick
            raise FloatingPointError(f'ZMP shaping: base acceleration {[a_x, a_y]} is not finite')
        self._zmp_predicted = (free_x + g00 * a_x + g01 * a_y, free_y + g10 * a_x + g11 * a_y)
        v_ref_x, v_ref_y = self._v_shaped
        self._v_shaped = (v_ref_x + a_x * dt, v_ref_y + a_y * dt)
        return BaseCommand(v0=v_ref_x, psi0_dot=v_ref_y, v0_dot=a_x, psi0_ddot=a_y)

    def _stop_gate(self, obs: Observation, rd: Dynamics, a_x: float, a_y: float,
                   v_x: float, v_y: float, cfg: ControllerConfig) -> tuple[float, float]:
        """The base's accelerations [m/s^2, rad/s^2] less what would wind an arm joint into
        its stop: with the tool held, base rates u need the arm at ``-J_arm^+ J_base u``; an arm
        joint within STOP_GATE_FROM of a limit that this moves toward it takes that direction
        from the base's acceleration (all of it at STOP_GATE_FULL) and brakes the base's rate
        in it."""
        q = [float(x) for x in obs.arm_position]
        lower, upper = self._arm_lower, self._arm_upper
        # (joint, share let through, +1 toward its upper stop / -1 its lower) of the near ones
        near = []
        for j in range(7):
            below, above = q[j] - lower[j], upper[j] - q[j]
            gap = min(below, above)
            if gap < STOP_GATE_FROM:
                near.append((j, ramp_down(STOP_GATE_FROM - gap, 0.0,
                                          STOP_GATE_FROM - STOP_GATE_FULL),
                             1.0 if above < below else -1.0))
        if not near:
            self.stop_gate = 1.0
            return a_x, a_y
        J = rd.J
        winding = -np.linalg.pinv(J[:, 2:]).dot(J[:, :2])    # arm rates per base rates (7 x 2)
        acc, rate = [a_x, a_y], [v_x, v_y]
        least = 1.0
        for k, damping in enumerate((cfg.reach_damping, cfg.reverse_yaw_damping)):
            gate, toward = 1.0, 0.0
            for j, g, to_limit in near:
                w = float(winding[j, k])
                if abs(w) >= STOP_GATE_WINDING and g < gate:
                    gate, toward = g, math.copysign(1.0, w * to_limit)
            # `toward`: the sign of this base rate that winds the nearest such joint to its stop
            if toward != 0.0:
                if acc[k] * toward > 0:
                    acc[k] *= gate
                if rate[k] * toward > 0:
                    acc[k] -= (1.0 - gate) * damping * rate[k]
            least = min(least, gate)
        self.stop_gate = least
        return acc[0], acc[1]

    def _reach(self, obs: Observation, rd: Dynamics) -> tuple[float, ...]:
        """The tool's horizontal reach [m] from the arm's mount, its bearing from the heading
        [rad], the wrist centre's height above the shoulder [m] and their rates [m/s, rad/s,
        m/s], from the nominal model's tool placement and twist."""
        yaw = float(obs.base_pose[2])
        c, s = math.cos(yaw), math.sin(yaw)
        p = rd.oMe.translation
        dx, dy = float(p[0]) - float(obs.base_pose[0]), float(p[1]) - float(obs.base_pose[1])
        x, y = c * dx + s * dy - self.mount_x, -s * dx + c * dy   # from the mount, base axes
        twist = rd.J_full[:3].dot(rd.qdot).tolist()                # tool velocity, odom
        # the wrist is above the tool (tilted by at most ~0.15 rad): its height's rate is the
        # tool's to within that
        height = (float(p[2]) + float(rd.oMe.rotation[2].dot(self._arm.wrist_in_tool))
                  - self._arm.shoulder_height)
        v0, w = float(obs.base_velocity[0]), float(obs.base_velocity[1])
        # the tool's velocity relative to base_link, in base axes
        vx = c * twist[0] + s * twist[1] - v0 + w * y
        vy = -s * twist[0] + c * twist[1] - w * (x + self.mount_x)
        reach = math.hypot(x, y)
        if reach < 1e-6:
            return reach, 0.0, 0.0, 0.0, height, twist[2]
        return (reach, math.atan2(y, x), (x * vx + y * vy) / reach,
                (x * vy - y * vx) / (reach * reach), height, twist[2])

    def _traction_front(self, com_x: float, com_z: float, cfg: ControllerConfig) -> float:
        return traction_front(com_x, com_z, cfg.traction_coefficient, *self._axles)

    def _inside_band(self, x: float, y: float, front: float = math.inf
                     ) -> tuple[float, float]:
        """(x, y) [m] base_link moved into the support polygon shrunk by ``zmp_band``, and
        behind `front`."""
        x0, x1, w0, w1 = self._band_box
        x = min(x, front)
        x = min(max(x, x0), x1)
        half = w0 + (w1 - w0) * (x - x0) / (x1 - x0) if x1 > x0 else w0
        return x, min(max(y, -half), half)


class _ArmGeometry:
    """What the reach loop needs of the arm: the shoulder's height [m], the upper arm's and
    forearm's lengths [m] (shoulder arm_joint_2 -> elbow arm_joint_4 -> wrist arm_joint_6),
    and the wrist centre in the tool frame [m] (on arm_joint_7's axis, so fixed there)."""

    def __init__(self, shoulder_height: float, upper: float, fore: float, wrist_in_tool):
        self.shoulder_height, self.upper, self.fore = shoulder_height, upper, fore
        self.wrist_in_tool = np.asarray(wrist_in_tool, float)

    @classmethod
    def of(cls, model: RobotModel) -> _ArmGeometry:
        m, d = model.model, model.data
        pin.framesForwardKinematics(m, d, pin.neutral(m))
        p2, p4, p6 = (d.oMi[m.getJointId(f'arm_joint_{i}')].translation.copy()
                      for i in (2, 4, 6))
        tool = d.oMf[model.ee_frame_id]
        return cls(float(p2[2]), float(np.linalg.norm(p4 - p2)), float(np.linalg.norm(p6 - p4)),
                   tool.rotation.T.dot(p6 - tool.translation))

    def wrist_distance(self, elbow: float) -> float:
        """Shoulder-to-wrist distance [m] at an elbow angle [rad] (0: straight)."""
        a, b = self.upper, self.fore
        return math.sqrt(max(a * a + b * b + 2.0 * a * b * math.cos(elbow), 0.0))

    def _horizontal(self, elbow: float, height: float, height_rate: float
                    ) -> tuple[float, float]:
        """The wrist's horizontal reach [m] at an elbow angle and height, and its rate [m/s]
        (0 with the wrist higher than that elbow reaches)."""
        d = self.wrist_distance(elbow)
        r2 = d * d - height * height
        if r2 <= 1e-6:
            return 0.0, 0.0
        r = math.sqrt(r2)
        return r, -height * height_rate / r

    def reach_reference(self, reach_ref: float, height: float, height_rate: float,
                        cfg: ControllerConfig) -> tuple[float, float]:
        """The reach loop's reference [m] and its rate [m/s]: the reach when tracking began,
        moved so that its deadband ends where the elbow leaves [reach_elbow_min,
        reach_elbow_max] at the wrist's present height above the shoulder."""
        far, far_rate = self._horizontal(cfg.reach_elbow_min, height, height_rate)
        near, near_rate = self._horizontal(cfg.reach_elbow_max, height, height_rate)
        band = cfg.reach_deadband
        if reach_ref > far - band:         # straightening: the danger, it wins
            return far - band, far_rate
        if reach_ref < near + band:
            return near + band, near_rate
        return reach_ref, 0.0


def _solve2(g00: float, g01: float, g10: float, g11: float, det: float, b_x: float,
            b_y: float) -> tuple[float, float]:
    """G a = b for a 2 x 2 G by Cramer's rule."""
    return (g11 * b_x - g01 * b_y) / det, (g00 * b_y - g10 * b_x) / det


def _projected(error: float, rate: float, cfg: ControllerConfig) -> float:
    """The reach or bearing change [m or rad] at which its rate could be stopped."""
    return error + rate * abs(rate) / (2.0 * cfg.reach_deceleration)


def _radial_share(bearing: float) -> float:
    """The sign and share of the reach loop's forward acceleration at a tool `bearing` [rad]:
    driving forward shortens the reach by ``cos(bearing)`` per metre, so a tool behind the
    mount's lateral line needs the base driven the other way (driving at it ran away), and a
    tool abeam none; full within REACH_RADIAL_FULL of the heading's axis."""
    c = math.cos(bearing) / REACH_RADIAL_FULL
    return min(max(c, -1.0), 1.0)


def _reach_acceleration(projected: float, rate: float, deadband: float,
                        cfg: ControllerConfig) -> float:
    """The reach loop's base acceleration for a projected reach or bearing change [m or rad]
    and its rate: a spring and damper on what lies beyond the deadband, 0 inside it."""
    excess = projected - min(max(projected, -deadband), deadband)
    if excess == 0.0:
        return 0.0
    # the damping fades in over the first reach_damping_ramp of the excess: a step in the
    # commanded acceleration at the band's edge would be a jerk that moves the ZMP
    fade = min(1.0, abs(excess) / (cfg.reach_damping_ramp * deadband))
    return cfg.reach_stiffness * excess + fade * cfg.reach_damping * rate


#: [m/s] the tool's reference speed at which the reverse heading loop has its full weight
REVERSE_FULL_SPEED = 0.005
#: cos of the angle between the tool's motion and the base's back: the weight rises from 0 at
#: REVERSE_FROM (about 45 degrees) to 1 at REVERSE_FULL (about 25 degrees)
REVERSE_FROM, REVERSE_FULL = 0.7, 0.9
#: [rad] projected bearing change up to which the reverse heading loop has its weight, and
#: beyond which it has none (the bearing loop turns the base toward the tool again)
REVERSE_BEARING_ON, REVERSE_BEARING_OFF = 0.5, 0.9
#: [rad] projected bearing change beyond which the bearing loop fades out, and has gone: the
#: base holds still under a held plan, which is then aborted as stalled
BEARING_GIVE_UP = (1.2, 1.6)
#: cos of the tool's bearing from the base's axis down to which the reach loop acts in full
#: (about 72 degrees); nearer abeam it fades to 0, and beyond it acts backwards
REACH_RADIAL_FULL = 0.3
# The stop gate: an arm joint this close to a stop [rad] starts to take the base motion that
# winds it there, all of it this close; joints moving less than STOP_GATE_WINDING per unit of
# base motion [rad/m, rad/rad] are left alone
STOP_GATE_FROM, STOP_GATE_FULL, STOP_GATE_WINDING = 0.25, 0.05, 0.2


def traction_front(com_x: float, com_z: float, mu: float, x_wheels: float,
                   x_casters: float) -> float:
    """[m] base_link x the ZMP may reach before the wheels slip (inf: mu or the COM's height
    0). The casters roll freely, so the wheels carry all the horizontal force,
    ``W (x - x_com) / h`` with the ZMP at x, on their axle's share of the load,
    ``W (x_c - x) / L``: within ``mu`` that puts x behind ``(x_com + k x_c) / (1 + k)``,
    ``k = mu h / L`` (docs/zmp.md)."""
    if mu <= 0 or com_z <= 0:
        return math.inf
    k = mu * com_z / (x_casters - x_wheels)
    return (com_x + k * x_casters) / (1.0 + k)


def _reverse_heading(velocity, yaw: float, cfg: ControllerConfig) -> tuple[float, float]:
    """(weight in [0, 1], heading error [rad]) of the reverse heading loop: the error to the
    reversed direction of the tool reference's motion, weighted in as that motion comes
    within REVERSE_FROM of the base's back and with speed up to REVERSE_FULL_SPEED."""
    if cfg.reverse_heading_gain <= 0:
        return 0.0, 0.0
    vx, vy = float(velocity[0]), float(velocity[1])
    speed = math.hypot(vx, vy)
    if speed < 1e-4:
        return 0.0, 0.0
    error = math.atan2(vy, vx) + math.pi - yaw
    error = math.atan2(math.sin(error), math.cos(error))
    backward = math.cos(error)                 # 1: straight back, 0: sideways
    weight = min(1.0, (backward - REVERSE_FROM) / (REVERSE_FULL - REVERSE_FROM))
    weight *= min(1.0, speed / REVERSE_FULL_SPEED)
    return (weight, error) if weight > 0 else (0.0, 0.0)


def _band_box(vertices: np.ndarray, band: float) -> tuple[float, float, float, float]:
    """(x0, x1, half-width at x0, at x1) [m]: the support polygon (symmetric about base_link's
    x axis) shrunk by `band`, as a trapezoid whose half-width is linear in x."""
    v = np.asarray(vertices, float)
    x0, x1 = float(v[:, 0].min()) + band, float(v[:, 0].max()) - band

    def half_width(x: float) -> float:
        ys = []
        for (ax, ay), (bx, by) in zip(v, np.roll(v, -1, axis=0), strict=False):
            if min(ax, bx) <= x <= max(ax, bx) and ax != bx:
                ys.append(abs(ay + (by - ay) * (x - ax) / (bx - ax)))
        return float(max(0.0, min(ys) - band)) if ys else 0.0
    return x0, x1, half_width(x0), half_width(x1)
