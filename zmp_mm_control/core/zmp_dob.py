"""The ZMP disturbance observer (eqs. 11-19): the ZMP corrected for what the nominal model misses.

One sample at a time, ``ZmpObserver(model, params).update(q, v, tau_arm, dt, wheel_rates)``:

1. Accelerations: the backward difference of the measured velocities (see ``core/zmp.py`` for
   why), and the classic multi-body ZMP of eqs. 9-10 as the sums N_x, N_y, D at the *previous*
   sample: the estimate returned at t_k is the one of the interval (t_{k-1}, t_k], with
   positions at its start (which is where a physics engine's contact solver puts the contact
   points it reports for that step).
2. Joint disturbance torques of the 7 arm joints (eqs. 11-14) with ``core.dob``'s momentum
   observer over the *arm rows* of the 10-dof nominal dynamics: ``p_a = A[3:, :] v`` (so the
   inertial coupling with the accelerating base is part of the nominal model, and what the
   payload and the link errors add to it is in the estimate). Its momentum balance is eq. 11's,
   ``p_a' = tau - (g - C^T v)_a - d`` (``core.dob`` takes ``Adot v`` out of the momentum
   difference, so it is exact at any joint speed; the plain ``h`` would leave ``-Adot v`` in
   the estimate). The torque is the applied one (/joint_states.effort: the torque that acted
   over the interval) minus the identified friction ``tau_fri = coulomb sign(qd)`` for a joint
   moving faster than ``friction_velocity_threshold``. At rest the static friction is anywhere
   in its band (+-0.5 N m in the plant) and cannot be identified: it is taken as 0, the middle
   of the band, so a stuck joint's disturbance holds its friction (up to the band's half
   width) besides eq. 14's tau_(H-H_n) + (M - M_n) qdd. Step 3 therefore weighs it less.
3. Eq. 15: the equivalent end-effector wrench. With ``A v' + h + d = tau`` (core.dob's sign),
   ``d = J^T w_robot`` for the wrench the arm *applies* at the tool; the paper's eqs. 18-19 want
   the wrench *on the robot* (with ``- p_x f_z`` and ``D - f_z``, a payload hanging at the tool
   must have f_z = - m g), so ``w = [f; m] = - u`` with J the arm's 6 x 7 tool-point Jacobian
   (odom axes, LOCAL_WORLD_ALIGNED) and u the weighted least-squares solution of J^T u = d:

       u = argmin sum_j W_j (J_j^T u - d_j)^2 + lambda^2 |u|^2 + mu^2 |u - u_prev|^2
         = (J W J^T + (lambda^2 + mu^2) I)^-1 (J W d + mu^2 u_prev)

   W_j = 1 for a moving joint and ``stuck_joint_weight`` for one at rest now or within the last
   ``stuck_memory`` [s] (the DOB's low-pass still holds the friction it stuck with): a stuck
   joint's disturbance is mostly its unknown friction, which is internal to the robot and moves
   no ZMP, but the plain pseudo-inverse reads it as a wrench at the tool. Only what lies beyond
   the friction's band (``static_friction_band``) is certainly the wrench's: such a joint gets
   weight 1 with its friction at the band's edge (``tool_wrench``). What the moving
   joints cannot see (fewer than 6 of them move) is held at the last estimate by ``mu`` =
   ``wrench_hold``; ``lambda`` = ``wrench_damping`` keeps it bounded at a singularity.
   ``stuck_joint_weight = 1, wrench_hold = 0`` is the paper's damped pseudo-inverse
   ``(J J^T + lambda^2 I)^-1 J d``.
4. Eqs. 16-19 as in the paper, ``ZMP = N / D + (p_z f_x - p_x f_z + m_y) / (D - f_z)``
   (``zmp``), and the exact single fraction of the note under eq. 19,
   ``(N_x + p_z f_x - p_x f_z + m_y) / (D - f_z)`` (``zmp_exact``), which is the moment balance
   of the robot with that wrench on it. The paper's sum counts the disturbance's weight in the
   denominator of the correction but not of the classic part: it overstates the classic ZMP's
   share. ``params.zmp_form`` says which one ``estimate.zmp_selected`` (and so /zmp) is.

All positions in odom [m] (ground plane z = 0) and converted to base_link; forces [N], moments
[N m]. The first sample after a reset has no acceleration yet: it is quasi-static (a = 0) and
flagged ``dynamic = False``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from .dob import JointDisturbanceObserver
from .model import ARM, ARM_FRICTION, NQ, RobotModel
from .small_arrays import all_finite
from .zmp import (
    PlanarPose,
    ZmpCalculator,
    ZmpSums,
    vector_to_base_frame,
    wheel_momentum_rate,
    xyz_floats,
)

ZMP_FORMS = ('paper', 'exact', 'classic')   # classic: no DOB correction (ablation)


@dataclass(frozen=True)
class ZmpObserverParams:
    """Observer settings; units in brackets. ``validate()`` names the culprit."""
    dob_cutoff: float = 400.0                  # [rad/s] joint DOB low-pass cut-off (100: the
                                               # payload's shift in a 0.1 s pulse lagged, the
                                               # shaped ZMP missed the CoP by ~3 mm)
    coulomb_friction: float = ARM_FRICTION.dynamic  # [N m] identified arm-joint friction
    friction_velocity_threshold: float = ARM_FRICTION.stiction_velocity  # [rad/s] at rest below
    acceleration_cutoff: float = 0.0          # [rad/s] low-pass on the differenced v; 0 = none
    acceleration_window: int = 2               # [samples] v differenced over 1 or 2 intervals
                                               # (1: a torque chatter at period 2 read ~15x
                                               # what it moves the plant's CoP; docs/zmp.md)
    wrench_damping: float = 1e-3               # [-] lambda of the damped pseudo-inverse
    wheel_spin: bool = True                    # add the wheels' spin momentum rate
    zmp_form: str = 'exact'                    # which form zmp_selected is: paper | exact
    max_dt: float = 0.1                        # [s] a longer gap between samples resets
    stuck_joint_weight: float = 0.0            # [-] weight of a joint at rest in eq. 15's
                                               # least squares (1 = the paper's pseudo-inverse;
                                               # docs/results.md compares the two)
    stuck_memory: float = 0.01                 # [s] a joint counts as at rest this long after
                                               # it was (4 time constants of 400 rad/s)
    wrench_hold: float = 0.03                  # [m] pull toward the last wrench of what the
                                               # moving joints cannot see
    static_friction_band: float = ARM_FRICTION.static  # [N m] stuck joint's friction within +-

    def validate(self) -> None:
        checks = (
            ('dob_cutoff', self.dob_cutoff > 0 if _num(self.dob_cutoff) else False, '> 0'),
            ('coulomb_friction', _num(self.coulomb_friction) and self.coulomb_friction >= 0,
             '>= 0'),
            ('friction_velocity_threshold', _num(self.friction_velocity_threshold)
             and self.friction_velocity_threshold > 0, '> 0'),
            ('acceleration_cutoff', _num(self.acceleration_cutoff)
             and self.acceleration_cutoff >= 0, '>= 0'),
            ('wrench_damping', _num(self.wrench_damping) and self.wrench_damping >= 0, '>= 0'),
            ('stuck_joint_weight', _num(self.stuck_joint_weight)
             and 0 <= self.stuck_joint_weight <= 1, 'in [0, 1]'),
            ('stuck_memory', _num(self.stuck_memory) and self.stuck_memory >= 0, '>= 0'),
            ('wrench_hold', _num(self.wrench_hold) and self.wrench_hold >= 0, '>= 0'),
            ('static_friction_band', _num(self.static_friction_band)
             and self.static_friction_band >= 0, '>= 0'),
            ('max_dt', _num(self.max_dt) and self.max_dt > 0, '> 0'),
            ('acceleration_window', self.acceleration_window in (1, 2)
             and not isinstance(self.acceleration_window, bool), '1 or 2 (samples)'),
        )
        for name, ok, rule in checks:
            if not ok:
                raise ValueError(f'ZMP observer parameter {name} must be {rule}, '
                                 f'got {getattr(self, name)!r}')
        if self.stuck_joint_weight < 1 and self.wrench_damping == 0 and self.wrench_hold == 0:
            raise ValueError('ZMP observer parameters: with stuck_joint_weight < 1, '
                             'wrench_damping or wrench_hold must be > 0 (else the wrench is '
                             'undetermined when fewer than 6 arm joints move)')
        if self.zmp_form not in ZMP_FORMS:
            raise ValueError(f'ZMP observer parameter zmp_form must be one of {list(ZMP_FORMS)}, '
                             f'got {self.zmp_form!r}')
        if not isinstance(self.wheel_spin, bool):
            raise ValueError(f'ZMP observer parameter wheel_spin must be a boolean, '
                             f'got {self.wheel_spin!r}')


def tool_wrench(J: np.ndarray, d: np.ndarray, weights: np.ndarray, band: float,
                regulariser: np.ndarray, hold: float, previous: np.ndarray) -> np.ndarray:
    """Eq. 15 as weighted least squares: the wrench on the robot at the tool [N, N m] (6).

    J: the arm's 6 x 7 tool Jacobian; d: the joint disturbances [N m] (7); weights: W_j (7), 1
    for a moving joint, less for one at rest; band: a joint at rest holds an unknown friction
    within +-band [N m]; regulariser: (lambda^2 + mu^2) I (6 x 6); hold: mu; previous: the
    wrench the arm applied at the last sample (u_prev, 6). A joint at rest whose disturbance the
    solution leaves more than `band` unexplained cannot be held by friction alone: its friction
    is taken at the band's edge and the rest as the wrench's (weight 1); two such passes settle
    it (a third is a safeguard). At rest with a payload this is what keeps its weight seen."""
    prior = hold ** 2 * previous
    edge = np.zeros(7)            # -1 / +1: a joint at rest whose friction is at the band's edge
    for _ in range(3):
        JW = J * np.where(edge != 0, 1.0, weights)
        u = np.linalg.solve(JW @ J.T + regulariser, JW @ (d - band * edge) + prior)
        r = d - J.T @ u                           # what the wrench leaves of each joint's d
        beyond = (weights < 1.0) & (edge == 0) & (np.abs(r) > band)
        if band <= 0 or not beyond.any():
            break
        edge = np.where(beyond, np.sign(r), edge)
    return -u


class WindowAcceleration:
    """Accelerations of the last ``window`` (1 or 2) sampling intervals, optionally
    low-passed at ``cutoff`` [rad/s] (0: not filtered).

    ``update(q, v, dt, extra)`` returns ``(q_mid, v_mid, a, extra_then, span)`` or None at the
    first sample: ``a = (v_k - v_{k-w}) / span`` over ``span = t_k - t_{k-w}`` [s], and the
    sample ``q_mid, v_mid`` in the middle of that span (window 1: the interval's start,
    window 2: the sample between the two intervals: the centred difference). ``extra_then``
    is what was passed as ``extra`` at ``t_{k-w}`` (the wheel rates and heading of the
    wheels' own difference). Right after a reset the window fills: one interval first."""

    def __init__(self, window: int = 2, cutoff: float = 0.0):
        if window not in (1, 2):
            raise ValueError(f'acceleration window must be 1 or 2 samples, got {window!r}')
        if not (math.isfinite(cutoff) and cutoff >= 0):
            raise ValueError(f'acceleration cutoff must be >= 0 [rad/s], got {cutoff}')
        self.window = window
        self.cutoff = float(cutoff)
        self.reset()

    def reset(self) -> None:
        self._history: list = []       # (q, v, dt since the previous sample, extra), oldest 1st
        self._a = None

    def update(self, q: np.ndarray, v: np.ndarray, dt: float, extra=None):
        self._history.append((np.array(q, float), np.array(v, float), float(dt), extra))
        del self._history[:-(self.window + 1)]
        if len(self._history) < 2:
            return None
        first = self._history[0]
        span = sum(h[2] for h in self._history[1:])
        raw = (self._history[-1][1] - first[1]) / span
        if self.cutoff > 0 and self._a is not None:
            alpha = math.exp(-self.cutoff * dt)
            raw = alpha * self._a + (1.0 - alpha) * raw
        self._a = raw
        mid = self._history[-2] if len(self._history) > 2 else first
        return mid[0], mid[1], raw, first[3], span


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass
class ZmpEstimate:
    """One sample of the observer. Points (3,) [m]: odom and ``*_base`` (base_link), z = 0 for
    ZMPs. The base pose they were converted with is ``base_pose`` = (x0, y0, psi0)."""
    zmp: np.ndarray              # DOB-corrected, paper's additive form (eqs. 16-19), odom
    zmp_exact: np.ndarray        # DOB-corrected, single fraction (note under eq. 19), odom
    zmp_classic: np.ndarray      # eqs. 9-10 only, odom
    com: np.ndarray              # eq. 32 (with z), odom
    zmp_base: np.ndarray
    zmp_exact_base: np.ndarray
    zmp_classic_base: np.ndarray
    com_base: np.ndarray
    wrench: np.ndarray           # (6,) [f (N); m (N m)] estimated on the robot at the tool, odom
    tool_position: np.ndarray    # (3,) p of eqs. 18-19, odom [m]
    disturbance: np.ndarray      # (7,) joint disturbance torques of eq. 14 [N m]
    ground_force: np.ndarray     # (3,) total ground reaction force, odom [N]
    ground_force_classic: np.ndarray   # (3,) the same without the disturbance [N]
    base_pose: np.ndarray        # (3,) x0 [m], y0 [m], psi0 [rad] of the conversion
    form: str = 'exact'          # which of zmp / zmp_exact is selected
    dynamic: bool = True         # False: first sample after a reset (no acceleration yet)
    sums: ZmpSums | None = field(default=None, repr=False)

    @property
    def zmp_selected(self) -> np.ndarray:
        return {'exact': self.zmp_exact, 'paper': self.zmp, 'classic': self.zmp_classic}[
            self.form]

    @property
    def zmp_selected_base(self) -> np.ndarray:
        return {'exact': self.zmp_exact_base, 'paper': self.zmp_base,
                'classic': self.zmp_classic_base}[self.form]

    @property
    def ground_force_base(self) -> np.ndarray:
        return vector_to_base_frame(self.ground_force, self.base_pose[2])


def corrected_zmp(sums: ZmpSums, wrench: np.ndarray, p: np.ndarray, base_pose=None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 16-19 (paper, additive) and the single fraction, for a wrench [f; m] on the robot
    at the point p (odom). Returns (zmp_paper, zmp_exact), both in odom [m].

    The single fraction is the moment balance: it does not depend on the frame it is written
    in. The paper's sum ``N/D + dN/(D - f_z)`` does: it differs from the single fraction by
    ``(N/D) (-f_z)/(D - f_z)``, proportional to the classic ZMP's distance from the origin of
    the frame "o" the sums are taken in. In odom that grows with the distance travelled, so the
    additive form is evaluated in base_link (``base_pose`` = (x0, y0, psi0); None: in odom),
    the frame the paper's controller uses the ZMP in.
    """
    if base_pose is not None:
        x0, y0, psi0 = np.asarray(base_pose, float)[:3].tolist()
        base_pose = PlanarPose(x0, y0, psi0)
    return _corrected_zmp(sums, np.asarray(wrench, float).tolist(), xyz_floats(p), base_pose)


def _corrected_zmp(sums: ZmpSums, wrench: list, p, pose: PlanarPose | None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``corrected_zmp`` on Python floats (wrench: 6 floats, p: 3 floats), the base pose as a
    PlanarPose (None: the additive form in odom). The arithmetic of 3-vectors is written out:
    numpy's per-call overhead is ~1 us an operation on arrays this small."""
    fx, fy, fz, mx, my, _ = wrench
    px, py, pz = p
    den = sums.den - fz
    if not (sums.den > 0 and den > 0):
        nan = np.array([math.nan, math.nan, 0.0])
        return nan, nan.copy()
    dn_x = pz * fx - px * fz + my
    dn_y = pz * fy - py * fz - mx
    exact = np.array([(sums.num_x + dn_x) / den, (sums.num_y + dn_y) / den, 0.0])
    classic_x, classic_y = sums.num_x / sums.den, sums.num_y / sums.den
    if pose is None:
        paper = np.array([classic_x + dn_x / den, classic_y + dn_y / den, 0.0])
        return paper, exact
    # the same in base_link (z and the vertical components are the same in both frames)
    p_bx, p_by = pose.point_to_base_xy(px, py)
    f_bx, f_by = pose.vector_to_base_xy(fx, fy)
    m_bx, m_by = pose.vector_to_base_xy(mx, my)
    classic_bx, classic_by = pose.point_to_base_xy(classic_x, classic_y)
    paper_bx = classic_bx + (pz * f_bx - p_bx * fz + m_by) / den
    paper_by = classic_by + (pz * f_by - p_by * fz - m_bx) / den
    return np.array([*pose.point_to_odom_xy(paper_bx, paper_by), 0.0]), exact


class ZmpObserver:
    """Eqs. 9-19 sample by sample on the nominal model (its own pinocchio workspace)."""

    def __init__(self, model: RobotModel, params: ZmpObserverParams = ZmpObserverParams()):
        params.validate()
        self.robot = model
        self.params = params
        self.calc = ZmpCalculator(model)
        self.model = model.model
        self.data = self.calc.data
        self.ee_frame_id = model.ee_frame_id
        self.wheel_inertia = float(model.wheel_axle_inertia)
        self.mass = self.calc.mass
        self.g = self.calc.g
        self.dob = JointDisturbanceObserver(7, params.dob_cutoff)
        self.accel = WindowAcceleration(params.acceleration_window, params.acceleration_cutoff)
        self._prev: Any = None     # (q, v, wheel_rates) of the previous sample
        self._samples = 0
        self._weight = np.array([0.0, 0.0, self.mass * self.g])   # [N] (read only)
        self._strictly_lower = np.tri(NQ, k=-1, dtype=bool)       # mask below the diagonal
        self._regulariser_cache: Any = None   # (wrench_damping, wrench_hold, the 6 x 6 matrix)
        self._wrench_arm = np.zeros(6)   # u_prev: the last wrench the arm applied [N, N m]
        self._since_stuck = np.zeros(7)  # [s] per arm joint since it was last at rest

    def reset(self) -> None:
        self.dob.reset()
        self.accel.reset()
        self._prev = None
        self._wrench_arm = np.zeros(6)
        self._since_stuck = np.zeros(7)

    def set_params(self, params: ZmpObserverParams) -> None:
        """New settings; the filters restart when their cut-offs change."""
        params.validate()
        old = self.params
        self.params = params
        if params.dob_cutoff != old.dob_cutoff:
            self.dob = JointDisturbanceObserver(7, params.dob_cutoff)
            self.reset()
        if (params.acceleration_cutoff, params.acceleration_window) != (
                old.acceleration_cutoff, old.acceleration_window):
            self.accel = WindowAcceleration(params.acceleration_window, params.acceleration_cutoff)
            self.reset()

    def friction(self, qd_arm: np.ndarray) -> np.ndarray:
        """Identified arm-joint friction [N m] (the sign of d in A qdd + h + d = tau)."""
        p = self.params
        c, threshold = p.coulomb_friction, p.friction_velocity_threshold
        # per joint in Python floats: 7 elements, numpy's per-call overhead would dominate
        # (copysign(c, qd) = c sign(qd) for a moving joint, whose qd is not 0)
        return np.array([math.copysign(c, qd) if abs(qd) >= threshold else 0.0
                         for qd in np.asarray(qd_arm, float).tolist()])

    def _regulariser(self) -> np.ndarray:
        """(lambda^2 + mu^2) I (6 x 6) of eq. 15's least squares, cached for the params."""
        lam, mu = self.params.wrench_damping, self.params.wrench_hold
        if self._regulariser_cache is None or self._regulariser_cache[:2] != (lam, mu):
            self._regulariser_cache = (lam, mu, (lam ** 2 + mu ** 2) * np.eye(6))
        return self._regulariser_cache[2]

    def _joint_weights(self, qd_arm: np.ndarray, dt: float) -> np.ndarray:
        """W of eq. 15 for the interval that began at joint rates `qd_arm` (7)."""
        p = self.params
        threshold = p.friction_velocity_threshold
        self._since_stuck = np.where(np.abs(qd_arm) < threshold, 0.0, self._since_stuck + dt)
        return np.where(self._since_stuck > p.stuck_memory, 1.0, p.stuck_joint_weight)

    def _wrench(self, J: np.ndarray, d: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Eq. 15 for this sample, remembering what the arm applied for the next one."""
        p = self.params       # weights all 1 and hold 0: the paper's damped pseudo-inverse
        wrench = tool_wrench(J, d, weights, p.static_friction_band, self._regulariser(),
                             p.wrench_hold, self._wrench_arm)
        self._wrench_arm = -wrench
        return wrench

    def update(self, q, v, tau_arm, dt: float, wheel_rates=None) -> ZmpEstimate:
        """Advance to the sample (q, v) reached after `tau_arm` [N m] (7) acted for `dt` [s].

        q, v: the core model's coordinates (10): base x0, y0 [m], psi0 [rad] in odom, arm
        angles [rad] and their rates (base rates in odom axes). wheel_rates: (left, right)
        [rad/s] or None. Raises ValueError on non-finite input or dt <= 0 (nothing changes).
        """
        q = np.asarray(q, float)
        v = np.asarray(v, float)
        tau_arm = np.asarray(tau_arm, float)
        if q.shape != (NQ,) or v.shape != (NQ,) or tau_arm.shape != (7,):
            raise ValueError(f'q, v must be ({NQ},) and tau_arm (7,), got {q.shape}, '
                             f'{v.shape}, {tau_arm.shape}')
        if not (all_finite(q) and all_finite(v) and all_finite(tau_arm)):
            raise ValueError('non-finite q, v or tau_arm')
        wheels = None if wheel_rates is None else np.asarray(wheel_rates, float)
        if wheels is not None and (wheels.shape != (2,) or not all_finite(wheels)):
            raise ValueError(f'wheel_rates must be 2 finite rates, got {wheel_rates!r}')
        if self._prev is not None:
            if not (math.isfinite(dt) and dt > 0):
                raise ValueError(f'dt must be > 0 [s], got {dt}')
            if dt > self.params.max_dt:
                self.reset()
        p = self.params
        model, data = self.model, self.data

        # eqs. 11-14 at this sample: the arm rows of the nominal momentum balance
        M = pin.crba(model, data, q)
        M = np.where(self._strictly_lower, M.T, M)   # crba fills the upper triangle
        h = pin.nonLinearEffects(model, data, q, v)[ARM]   # C v + g; core.dob takes Mdot v out
        prev = self._prev
        if prev is None:
            tau_net = tau_arm - self.friction(v[ARM])   # unused by the first DOB update
            weights = self._joint_weights(v[ARM], 0.0)
        else:
            tau_net = tau_arm - self.friction(prev[1][ARM])
            weights = self._joint_weights(prev[1][ARM], dt)
        d = self.dob.update(M[ARM, :], h, tau_net, v, dt).copy()

        # eqs. 9-10 over the window's intervals, at the sample in its middle
        acc = self.accel.update(q, v, dt, (float(q[2]), wheels))
        if acc is None:
            q0, v0, a = q, v, np.zeros(NQ)
            dynamic = False
        else:
            q0, v0, a, (psi_then, wheels_then), span = acc
            dynamic = True
        sums = self.calc.sums_centroidal(q0, v0, a)
        if dynamic and p.wheel_spin and wheels is not None and wheels_then is not None:
            sums = sums.plus_angular(wheel_momentum_rate(self.wheel_inertia, psi_then,
                                                         wheels_then, q[2], wheels, span))
        self._prev = (q, v, wheels)

        # eq. 15: the wrench on the robot at the tool (kinematics at q0, as the sums)
        J = pin.computeFrameJacobian(model, data, q0, self.ee_frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)[:, ARM]
        tool = data.oMf[self.ee_frame_id].translation.copy()
        wrench = self._wrench(J, d, weights)

        # eqs. 16-19; the base_link conversions share one pose (and its cos/sin)
        x0, y0, psi0 = q0[:3].tolist()
        pose = PlanarPose(x0, y0, psi0)
        zmp_paper, zmp_exact = _corrected_zmp(sums, wrench.tolist(), tool.tolist(), pose)
        zmp_classic = sums.zmp
        com = sums.com
        ground_classic = sums.momentum_rate[:3] + self._weight
        return ZmpEstimate(
            zmp=zmp_paper, zmp_exact=zmp_exact, zmp_classic=zmp_classic, com=com.copy(),
            zmp_base=pose.point_to_base(zmp_paper), zmp_exact_base=pose.point_to_base(zmp_exact),
            zmp_classic_base=pose.point_to_base(zmp_classic), com_base=pose.point_to_base(com),
            wrench=wrench, tool_position=tool, disturbance=d, ground_force=ground_classic
            - wrench[:3], ground_force_classic=ground_classic, base_pose=np.array([x0, y0, psi0]),
            form=p.zmp_form, dynamic=dynamic, sums=sums)
