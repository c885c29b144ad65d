"""Reachability: can the arm put the tool at a pose with every joint kept inside its limits?

Inverse kinematics on the nominal model with the base free (x, y, yaw: a differential drive
reaches any base pose, given time), damped least squares with the arm joints held a margin
inside their limits (an active set: a joint at its bound that the step would push out is
frozen for that step). Along a plan each sample starts from the last one's solution, so a
whole plan costs a few iterations a sample; a sample that does not converge so is tried from
fresh seeds before it is called unreachable. docs/trajectory.md (the generator's checks).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import ARM, ARM_JOINTS, RobotModel

#: A comfortable arm pose to start from (the paper's start pose, config/scenarios/paper.yaml).
HOME_ARM = np.array([0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0])


@dataclass(frozen=True)
class ReachConfig:
    joint_margin: float = 0.25          # [rad] the solution stays this far inside the limits
    position_tolerance: float = 1e-3    # [m] reached: position error at most this ...
    orientation_tolerance: float = 1e-2  # [rad] ... and orientation error at most this
    iterations: int = 60                # per seed
    damping: float = 1e-2               # damped least squares lambda [m]
    max_step: float = 0.3               # [rad or m] largest change of q in one iteration


@dataclass(frozen=True)
class ReachBand:
    """The controller's reach loops (core/controller.py): the tool's horizontal reach [m] from
    the arm's mount (``mount_x`` [m] ahead of base_link) and its bearing [rad] from the heading
    stay within +-band of their values at the plan's start."""
    mount_x: float
    reach: float
    bearing: float
    reach_band: float
    bearing_band: float

    @staticmethod
    def measure(mount_x: float, base_pose, position) -> tuple[float, float]:
        """(reach [m], bearing [rad]) of a tool position (odom) from a base pose."""
        x, y, yaw = (float(v) for v in base_pose)
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = float(position[0]) - x, float(position[1]) - y
        ux, uy = c * dx + s * dy - mount_x, -s * dx + c * dy
        return math.hypot(ux, uy), math.atan2(uy, ux)

    def holds(self, base_pose, position) -> bool:
        """Whether a tool position (odom) from a base pose is within the band."""
        r, b = self.measure(self.mount_x, base_pose, position)
        return abs(r - self.reach) <= self.reach_band and abs(b - self.bearing) <= self.bearing_band


@dataclass(frozen=True)
class Reach:
    """The best solution found: reached or not, its errors, the arm joint nearest a bound."""
    reached: bool
    q: np.ndarray                   # (10,) base x, y, yaw, 7 arm angles
    position_error: float           # [m]
    orientation_error: float        # [rad]
    limiting_joint: str             # the arm joint closest to its bound ('' if none within 1e-6)


class ReachChecker:
    """IK feasibility of tool poses on one model (not thread-safe: it owns a pinocchio Data)."""

    def __init__(self, model: RobotModel, config: ReachConfig = ReachConfig()):
        if not (config.joint_margin >= 0 and math.isfinite(config.joint_margin)):
            raise ValueError(f'reachability joint_margin must be a finite angle >= 0 [rad], '
                             f'got {config.joint_margin!r}')
        self.model = model
        self.config = config
        lo = model.limits.lower + config.joint_margin
        hi = model.limits.upper - config.joint_margin
        if np.any(lo >= hi):
            raise ValueError(f'reachability joint_margin {config.joint_margin} rad leaves no '
                             f'range for {ARM_JOINTS[int(np.argmax(lo >= hi))]}')
        self._lo, self._hi = lo, hi
        self._data = model.model.createData()

    def _error(self, q: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        m, d = self.model.model, self._data
        pin.framesForwardKinematics(m, d, q)
        oMe = d.oMf[self.model.ee_frame_id]
        return np.concatenate([position - oMe.translation,
                               pin.log3(rotation.dot(oMe.rotation.T))])

    def _band_rows(self, q: np.ndarray, band: ReachBand, J: np.ndarray
                   ) -> tuple[list, list, bool]:
        """Rows (Jacobian, error) of the reach and bearing outside their band (toward its
        edge), and whether both are inside it."""
        d = self._data
        p = d.oMf[self.model.ee_frame_id].translation
        x, y, yaw = float(q[0]), float(q[1]), float(q[2])
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = float(p[0]) - x, float(p[1]) - y
        ux, uy = c * dx + s * dy - band.mount_x, -s * dx + c * dy
        r = math.hypot(ux, uy)
        if r < 1e-6:
            return [], [], False
        b = math.atan2(uy, ux)
        # d(u)/dq: the tool's motion less the base's, in base axes, and the turn of the axes
        dd = J[:2].copy()
        dd[0, 0] -= 1.0
        dd[1, 1] -= 1.0
        du_x = c * dd[0] + s * dd[1]
        du_y = -s * dd[0] + c * dd[1]
        du_x[2] += -s * dx + c * dy
        du_y[2] += -c * dx - s * dy
        rows, errors = [], []
        for value, ref, width, grad in (
                (r, band.reach, band.reach_band, (ux * du_x + uy * du_y) / r),
                (b, band.bearing, band.bearing_band, (ux * du_y - uy * du_x) / (r * r))):
            gap = value - ref
            if abs(gap) > width:
                rows.append(grad)
                errors.append(math.copysign(width, gap) - gap)
        return rows, errors, not rows

    def _descend(self, q: np.ndarray, position: np.ndarray, rotation: np.ndarray,
                 band: ReachBand | None = None) -> Reach:
        cfg = self.config
        m, d = self.model.model, self._data
        lam2 = cfg.damping ** 2
        q = q.copy()
        q[ARM] = np.clip(q[ARM], self._lo, self._hi)
        e = self._error(q, position, rotation)
        inside = band is None
        for _ in range(cfg.iterations):
            J = pin.computeFrameJacobian(m, d, q, self.model.ee_frame_id,
                                         pin.LOCAL_WORLD_ALIGNED)
            if band is not None:
                rows, errors, inside = self._band_rows(q, band, J)
                if rows:
                    J = np.vstack([J] + rows)
                    e = np.concatenate([e, errors])
            if inside and self._within(e):
                break
            n_rows = J.shape[0]
            free = np.ones(q.size, bool)
            for _pass in range(3):
                Jf = J[:, free]
                dq = np.zeros(q.size)
                dq[free] = Jf.T.dot(np.linalg.solve(Jf.dot(Jf.T) + lam2 * np.eye(n_rows), e))
                arm_q, arm_dq = q[ARM], dq[ARM]
                out = ((arm_q <= self._lo + 1e-12) & (arm_dq < 0)) | \
                      ((arm_q >= self._hi - 1e-12) & (arm_dq > 0))
                if not out.any():
                    break
                free[ARM] &= ~out
            n = float(np.abs(dq).max())
            if n > cfg.max_step:
                dq *= cfg.max_step / n
            q = q + dq
            q[ARM] = np.clip(q[ARM], self._lo, self._hi)
            e = self._error(q, position, rotation)
        if band is not None:     # d holds q's placements: _error ran last
            inside = band.holds(q[:3], d.oMf[self.model.ee_frame_id].translation)
        slack = np.minimum(q[ARM] - self._lo, self._hi - q[ARM])
        limiting = ARM_JOINTS[int(np.argmin(slack))] if slack.min() < 1e-6 else ''
        return Reach(inside and self._within(e[:6]), q, float(np.linalg.norm(e[:3])),
                     float(np.linalg.norm(e[3:6])), limiting)

    def _within(self, e: np.ndarray) -> bool:
        return (float(np.linalg.norm(e[:3])) <= self.config.position_tolerance
                and float(np.linalg.norm(e[3:6])) <= self.config.orientation_tolerance)

    def seeds(self, position: np.ndarray, base_pose, band: ReachBand | None = None
              ) -> list[np.ndarray]:
        """Fresh starts: the home arm with the base where it is, with the base placed so that
        the tool has the band's reach and bearing (headings: the present one, toward the
        pose, +-0.5 rad), and turned toward the pose so that the home tool lands on it."""
        x, y, yaw = (float(v) for v in base_pose)
        out = [RobotModel.configuration((x, y, yaw), HOME_ARM)]
        if band is not None:
            toward = math.atan2(position[1] - y, position[0] - x)
            for heading in (yaw, toward, yaw + 0.5, yaw - 0.5):
                c, s = math.cos(heading), math.sin(heading)
                ax = band.mount_x + band.reach * math.cos(band.bearing)
                ay = band.reach * math.sin(band.bearing)
                out.append(RobotModel.configuration(
                    (position[0] - (c * ax - s * ay), position[1] - (s * ax + c * ay), heading),
                    HOME_ARM))
        home = self.model.ee_placement(RobotModel.configuration((0.0, 0.0, 0.0), HOME_ARM))
        ahead = float(home.translation[0])
        bearing = math.atan2(position[1] - y, position[0] - x)
        for turn in (bearing, bearing + 0.5, bearing - 0.5, yaw + math.pi):
            c, s = math.cos(turn), math.sin(turn)
            out.append(RobotModel.configuration(
                (position[0] - c * ahead, position[1] - s * ahead, turn), HOME_ARM))
        return out

    def reach(self, position, quaternion, base_pose, start: np.ndarray | None = None,
              band: ReachBand | None = None) -> Reach:
        """The pose (odom; quaternion x y z w) reached from `start` (a q to begin at), else
        from fresh seeds; the best attempt when none reaches it. With `band`, the base pose is
        one that keeps the tool's reach and bearing within it."""
        p = np.asarray(position, float)
        quat = np.asarray(quaternion, float)
        R = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).normalized().toRotationMatrix()
        best: Reach | None = None
        starts = ([start] if start is not None else []) + self.seeds(p, base_pose, band)
        for q0 in starts:
            r = self._descend(np.asarray(q0, float), p, R, band)
            if r.reached:
                return r
            if best is None or (r.position_error + 0.1 * r.orientation_error
                                < best.position_error + 0.1 * best.orientation_error):
                best = r
        assert best is not None
        return best
