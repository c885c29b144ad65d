"""Goal validation: a goal trajectory in plain data -> a verdict (code, reasons, plan).

No exception leaves :func:`validate_goal`: every problem is a :class:`Problem` with a code and a
one-line reason naming the culprit (point index, field, value, limit). The checks, in order:

0. size: at most :data:`MAX_GOAL_POINTS` points and :data:`MAX_GOAL_BYTES` of serialized
   message (``GOAL_TOO_LARGE``; the bytes are checked by the node, which has them);
1. structure: points present, ``joint_names == ['ee_link']``, frame ``odom`` (or empty), one
   transform per point, at most one velocity / acceleration per point;
2. numbers: every float finite; every quaternion unit (``| |q| - 1 | <= tolerance``, a zero
   quaternion has its own message); ``time_from_start`` all zero (the generator times the goal)
   or strictly increasing from > 0; waypoint velocities / accelerations empty (pass through) or
   zero (stop there) -- any other value is refused, the generator does not take via velocities;
3. workspace (see :class:`Workspace`): each waypoint's height within the arm's reach, and its
   horizontal distance from the base within ``max_distance`` (the base turns and drives: a
   goal anywhere on the floor is reachable);
4. timing: the plan from the start state within the limits (a timed segment too short is
   ``INFEASIBLE_TIMING``); a stamp whose whole trajectory lies in the past is ``STAMP_IN_PAST``;
5. joint limits (:mod:`.reachability`): every pose of the plan, sampled, reachable with each arm
   joint ``joint_margin`` inside its limits for some base pose (``OUT_OF_REACH_JOINT_LIMITS``);
   a plan may lead out of a pose beyond that margin (the robot is there already), not into one;
6. stability (:mod:`.zmp_prediction`): the ZMP the plan causes, predicted with the nominal
   model, keeps the safety band; if not, the linear acceleration limit is lowered until it does
   (an untimed goal is re-timed; a timed goal keeps its times with the lower acceleration, or
   is ``UNSTABLE_TIMING``, naming the point and the predicted margin).

Structural and numeric problems are all reported (one line each); the workspace and timing
checks run only on a goal that passed them.
"""
from __future__ import annotations

import hashlib
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .reachability import ReachBand, ReachChecker, ReachConfig
from .trajectory import InfeasibleTiming, Limits, ReferenceSample, Trajectory, Waypoint, plan
from .zmp_prediction import Prediction, StabilityLimits, predict, retime

EE_JOINT = 'ee_link'
GOAL_FRAMES = ('odom', '')
# The largest goal taken (docs/trajectory.md, GOAL_TOO_LARGE). Planning time grows with the square
# of the points (plan() checks the limits over every component so far): 100 points 0.6 s,
# 1000 points 42 s on this 2-core machine; the generator answers nothing meanwhile.
MAX_GOAL_POINTS = 100
MAX_GOAL_BYTES = 65536      # [bytes] serialized (CDR) /goal_trajectory message


class Code(IntEnum):
    """Verdict codes on /trajectory_status (``code`` is the name, ``code_value`` the number)."""
    OK = 0
    NO_POINTS = 1
    INVALID_JOINT_NAMES = 2
    INVALID_FRAME = 3
    MALFORMED_POINT = 4
    NON_FINITE = 5
    INVALID_QUATERNION = 6
    NON_INCREASING_TIMES = 7
    UNSUPPORTED_WAYPOINT_MOTION = 8
    OUT_OF_REACH_HEIGHT = 9
    OUT_OF_REACH_HORIZONTAL = 10
    INFEASIBLE_TIMING = 11
    STAMP_IN_PAST = 12
    NO_STATE = 13
    INVALID_GOAL = 14
    GOAL_TOO_LARGE = 15
    ROBOT_TIPPED = 16
    OUT_OF_REACH_JOINT_LIMITS = 17
    UNSTABLE_TIMING = 18


@dataclass(frozen=True)
class GoalPoint:
    """One point of a /goal_trajectory message, as plain numbers."""
    positions: tuple            # one (x, y, z) [m] per transform
    quaternions: tuple          # one (x, y, z, w) per transform
    velocities: tuple = ()      # one (vx, vy, vz, wx, wy, wz) per twist
    accelerations: tuple = ()
    time_from_start_ns: int = 0


@dataclass(frozen=True)
class Goal:
    joint_names: tuple
    frame_id: str
    stamp_ns: int
    points: tuple


@dataclass(frozen=True)
class Problem:
    code: Code
    reason: str


@dataclass(frozen=True)
class Workspace:
    """What the arm can reach, from the model (see :meth:`from_model`).

    The base turns and drives (the controller's reach and bearing loops bring it after the
    tool, turning it toward a tool that moves sideways or behind), so a waypoint is out of
    reach only for its height or for a horizontal distance from the base beyond
    ``max_distance``; what the arm's joints allow along the plan is check 5.
    """
    shoulder_height: float      # [m] above the ground (arm_link_2's origin at q = 0)
    reach: float                # [m] shoulder to tool point, arm stretched (q = 0)
    min_height: float = 0.05    # [m] ground clearance of the tool point
    margin: float = 0.05        # [m] kept off the fully stretched (singular) arm
    max_distance: float = 10.0  # [m] a waypoint's horizontal distance from the base, at most
    # check 5 (None: not checked): inverse kinematics within the joint limits less a margin
    joints: ReachChecker | None = field(default=None, compare=False, repr=False)
    joint_spacing: float = 0.1  # [s] of plan time between the poses check 5 samples
    # check 5 with the base where the controller's reach loops keep it: the tool's reach and
    # bearing from the arm's mount within these of their values at the start (None: any base)
    reach_band: float | None = 0.12     # [m] (the controller's reach_deadband 0.07 + 0.05)
    bearing_band: float | None = 0.25   # [rad] (its bearing_deadband 0.15 + 0.10)
    mount_x: float = 0.2                # [m] the arm's mount ahead of base_link

    @classmethod
    def from_model(cls, model, min_height: float = 0.05, margin: float = 0.05,
                   joint_margin: float | None = 0.25, reach_band: float | None = 0.12,
                   bearing_band: float | None = 0.25, max_distance: float = 10.0
                   ) -> Workspace:
        q0 = np.zeros(model.model.nq)
        shoulder = model.frame_placement(q0, 'arm_link_2').translation
        tool = model.ee_placement(q0).translation
        mount = model.frame_placement(q0, 'arm_base_link').translation
        joints = (ReachChecker(model, ReachConfig(joint_margin=joint_margin))
                  if joint_margin is not None else None)
        return cls(shoulder_height=float(shoulder[2]),
                   reach=float(np.linalg.norm(tool - shoulder)), min_height=min_height,
                   margin=margin, max_distance=max_distance, joints=joints,
                   reach_band=reach_band, bearing_band=bearing_band, mount_x=float(mount[0]))

    @property
    def max_height(self) -> float:
        return self.shoulder_height + self.reach - self.margin


@dataclass(frozen=True)
class Context:
    """What the generator knows when a goal arrives."""
    now_ns: int                                   # sim time of the latest tick [ns]
    base_pose: tuple                              # (x [m], y [m], yaw [rad]) from /odom
    state_at: Callable[[int], ReferenceSample]    # the current reference at a sim time [ns]
    # the nominal model's COM (x, y, z) [m] in base_link at the current state (check 6;
    # None: not checked)
    com: tuple | None = None


@dataclass
class Verdict:
    code: Code
    reason: str
    problems: list = field(default_factory=list)
    trajectory: Trajectory | None = None
    start_ns: int = 0
    waypoints: list = field(default_factory=list)
    timed: bool = False
    prediction: Prediction | None = None      # check 6's, of the plan accepted
    # (requested, used) linear acceleration limit [m/s^2] when check 6 lowered it
    retimed: tuple | None = None

    @property
    def accepted(self) -> bool:
        return self.code == Code.OK


def goal_digest(goal: Goal) -> str:
    """A short fingerprint of a goal's content (the same on both ends of the topic)."""
    h = hashlib.sha256()
    h.update(repr((tuple(goal.joint_names), goal.frame_id, int(goal.stamp_ns))).encode())
    for pt in goal.points:
        for seq in (pt.positions, pt.quaternions, pt.velocities, pt.accelerations):
            for item in seq:
                h.update(struct.pack(f'<{len(item)}d', *[float(x) for x in item]))
            h.update(b'|')
        h.update(struct.pack('<q', int(pt.time_from_start_ns)))
    return h.hexdigest()[:12]


def _reject(problems: list[Problem]) -> Verdict:
    return Verdict(code=problems[0].code, reason='; '.join(p.reason for p in problems),
                   problems=problems)


def _finite(values) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in values)


def check_size(n_points: int, n_bytes: int | None = None) -> Problem | None:
    """Check 0 above: ``GOAL_TOO_LARGE`` naming the count and the maximum, or None."""
    if n_bytes is not None and n_bytes > MAX_GOAL_BYTES:
        return Problem(Code.GOAL_TOO_LARGE, f'goal message is {n_bytes} bytes, more than the '
                       f'maximum {MAX_GOAL_BYTES} (at most {MAX_GOAL_POINTS} points)')
    if n_points > MAX_GOAL_POINTS:
        return Problem(Code.GOAL_TOO_LARGE, f'goal has {n_points} points, more than the '
                       f'maximum {MAX_GOAL_POINTS}')
    return None


def check_structure(goal: Goal, quaternion_tolerance: float) -> list[Problem]:
    """Structural and numeric checks (0, 1 and 2 above): every problem found, in order."""
    too_large = check_size(len(goal.points))
    if too_large:
        return [too_large]
    out: list[Problem] = []
    if not goal.points:
        return [Problem(Code.NO_POINTS, 'goal has no points')]
    names = list(goal.joint_names)
    if names != [EE_JOINT]:
        out.append(Problem(Code.INVALID_JOINT_NAMES,
                           f"joint_names must be ['{EE_JOINT}'], got {names!r}"))
    if goal.frame_id not in GOAL_FRAMES:
        out.append(Problem(Code.INVALID_FRAME,
                           f"header.frame_id must be 'odom' (or empty), got '{goal.frame_id}'"))
    times = []
    for i, pt in enumerate(goal.points):
        if len(pt.positions) != 1 or len(pt.quaternions) != 1:
            out.append(Problem(Code.MALFORMED_POINT,
                               f'point {i}: needs exactly one transform, has '
                               f'{len(pt.positions)}'))
            continue
        if len(pt.velocities) > 1 or len(pt.accelerations) > 1:
            out.append(Problem(Code.MALFORMED_POINT,
                               f'point {i}: at most one velocity and one acceleration '
                               f'(for ee_link), has {len(pt.velocities)} and '
                               f'{len(pt.accelerations)}'))
        pos, quat = pt.positions[0], pt.quaternions[0]
        numbers = list(pos) + list(quat) + [x for v in pt.velocities for x in v] + \
            [x for a in pt.accelerations for x in a]
        if not _finite(numbers):
            bad = [f for f, seq in (('position', pos), ('orientation', quat),
                                    ('velocity', [x for v in pt.velocities for x in v]),
                                    ('acceleration', [x for a in pt.accelerations for x in a]))
                   if not _finite(seq)]
            out.append(Problem(Code.NON_FINITE,
                               f'point {i}: non-finite value (NaN or Inf) in {", ".join(bad)}'))
            continue
        norm = math.sqrt(sum(x * x for x in quat))
        if norm < 1e-9:
            out.append(Problem(Code.INVALID_QUATERNION,
                               f'point {i}: orientation is the zero quaternion'))
        elif abs(norm - 1.0) > quaternion_tolerance:
            out.append(Problem(Code.INVALID_QUATERNION,
                               f'point {i}: orientation quaternion has norm {norm:.6g}, not 1 '
                               f'(tolerance {quaternion_tolerance:g})'))
        motion = [x for v in pt.velocities for x in v] + [x for a in pt.accelerations for x in a]
        if any(x != 0.0 for x in motion):
            out.append(Problem(Code.UNSUPPORTED_WAYPOINT_MOTION,
                               f'point {i}: non-zero waypoint velocity/acceleration; give none '
                               f'(pass through) or zeros (stop here)'))
        times.append(pt.time_from_start_ns)
    if times and any(t != 0 for t in times):
        prev = 0
        for i, t in enumerate(times):
            if t <= prev:
                out.append(Problem(
                    Code.NON_INCREASING_TIMES,
                    f'point {i}: time_from_start {t / 1e9:.9g} s is not after '
                    f'{prev / 1e9:.9g} s (times must be all zero or strictly increasing '
                    f'from > 0)'))
                break
            prev = t
    return out


def waypoints_of(goal: Goal, start_quaternion=None) -> tuple[list[Waypoint], bool]:
    """The goal's waypoints (and whether it is timed). Assumes :func:`check_structure` passed.

    Velocities empty: pass through (the last waypoint is always a stop); given (zero): stop.
    """
    timed = any(pt.time_from_start_ns != 0 for pt in goal.points)
    out = []
    n = len(goal.points)
    for i, pt in enumerate(goal.points):
        q = np.asarray(pt.quaternions[0], float)
        q = q / np.linalg.norm(q)
        stop = bool(pt.velocities) or bool(pt.accelerations) or i == n - 1
        out.append(Waypoint(np.asarray(pt.positions[0], float), q, stop,
                            pt.time_from_start_ns / 1e9 if timed else None))
    return out, timed


def check_workspace(waypoints: Sequence[Waypoint], base_pose, ws: Workspace) -> list[Problem]:
    """Check 3 above: each waypoint's height, and its horizontal distance from the base."""
    out = []
    x, y, _yaw = base_pose
    for i, wp in enumerate(waypoints):
        z = float(wp.position[2])
        if z < ws.min_height or z > ws.max_height:
            out.append(Problem(
                Code.OUT_OF_REACH_HEIGHT,
                f'point {i}: height z = {z:.3f} m outside the arm\'s reach '
                f'[{ws.min_height:.3f}, {ws.max_height:.3f}] m (shoulder '
                f'{ws.shoulder_height:.3f} m + reach {ws.reach:.3f} m - margin '
                f'{ws.margin:.3f} m)'))
            continue
        dist = math.hypot(float(wp.position[0]) - x, float(wp.position[1]) - y)
        if dist > ws.max_distance:
            out.append(Problem(
                Code.OUT_OF_REACH_HORIZONTAL,
                f'point {i}: {dist:.3f} m from the base at ({x:.3f}, {y:.3f}) m on the floor; '
                f'goals are taken within {ws.max_distance:g} m of it (workspace.max_distance)'))
    return out


def check_joint_limits(traj: Trajectory, base_pose, ws: Workspace) -> list[Problem]:
    """Check 5 above: the plan's poses every ``ws.joint_spacing`` of plan time (and its end),
    each solved from the last one's solution."""
    checker = ws.joints
    if checker is None:
        return []
    n = max(1, int(math.ceil(traj.duration / ws.joint_spacing)))
    ts = np.minimum(np.arange(n + 1) * ws.joint_spacing, traj.duration)
    s = traj.sample_many(ts)
    band = None
    if ws.reach_band is not None and ws.bearing_band is not None:
        r0, b0 = ReachBand.measure(ws.mount_x, base_pose, s['position'][0])
        band = ReachBand(ws.mount_x, r0, b0, ws.reach_band, ws.bearing_band)
    q = None
    leaving = True          # still in the run of unreachable poses the plan starts in
    for k, t in enumerate(ts.tolist()):
        r = checker.reach(s['position'][k], s['quaternion'][k], base_pose, start=q, band=band)
        if r.reached:
            q, leaving = r.q, False
            continue
        if leaving:
            continue
        x, y, z = s['position'][k]
        margin = checker.config.joint_margin
        return [Problem(
            Code.OUT_OF_REACH_JOINT_LIMITS,
            f'plan at {t:.2f} s of {traj.duration:.2f} s: the tool pose at ({x:.3f}, '
            f'{y:.3f}, {z:.3f}) m with its orientation is beyond the arm with every joint '
            f'{margin:g} rad inside its limits'
            + (f', the base keeping the reach {band.reach:.2f} +- {band.reach_band:g} m and '
               f'bearing {band.bearing:.2f} +- {band.bearing_band:g} rad of the start'
               if band else ', for any base pose')
            + f' (nearest: '
            f'{r.position_error * 1e3:.0f} mm, {r.orientation_error:.3f} rad off'
            + (f', {r.limiting_joint} at its bound' if r.limiting_joint else '') + ')')]
    if leaving:
        x, y, z = s['position'][-1]
        return [Problem(
            Code.OUT_OF_REACH_JOINT_LIMITS,
            f'the final pose at ({x:.3f}, {y:.3f}, {z:.3f}) m is beyond the arm with every '
            f'joint {checker.config.joint_margin:g} rad inside its limits')]
    return []


def _point_at(traj: Trajectory, t: float) -> int:
    """The waypoint whose segment plan time `t` [s] lies in."""
    times = traj.waypoint_times or [traj.duration]
    for k, tk in enumerate(times):
        if t <= tk + 1e-9:
            return k
    return len(times) - 1


def _unstable(traj: Trajectory, prediction: Prediction, slower: InfeasibleTiming | None) -> str:
    """UNSTABLE_TIMING's reason: the point, the predicted margin, what the times would need."""
    k = _point_at(traj, prediction.time)
    text = f'point {k}: {prediction.describe()} with the given times'
    if slower is not None:
        text += (f'; at an acceleration that keeps it, segment {slower.segment} needs '
                 f'{slower.needed:.3f} s, given {slower.given:.3f} s')
    return text


def validate_goal(goal: Goal, context: Context, limits: Limits, workspace: Workspace,
                  quaternion_tolerance: float = 1e-3, blend: bool = True,
                  stability: StabilityLimits | None = None) -> Verdict:
    """The verdict on `goal`: accepted with its plan, or rejected with codes and reasons."""
    try:
        problems = check_structure(goal, quaternion_tolerance)
        if problems:
            return _reject(problems)
        waypoints, timed = waypoints_of(goal)
        now = int(context.now_ns)
        stamp = int(goal.stamp_ns)
        if stamp < 0:
            return _reject([Problem(Code.STAMP_IN_PAST, f'header.stamp {stamp} ns is negative')])
        start_ns = stamp if stamp > now else now
        late = (now - stamp) / 1e9 if 0 < stamp < now else 0.0      # [s]
        if timed and late > 0:
            times = [t for t in (w.time_from_start for w in waypoints) if t is not None]
            last = times[-1]                  # timed: every point has its time
            if last <= late:
                return _reject([Problem(
                    Code.STAMP_IN_PAST,
                    f'header.stamp is {late:.4g} s in the past: the whole trajectory '
                    f'({last:.4g} s) lies in the past')])
            due = [i for i, t in enumerate(times) if t <= late]
            if due:
                return _reject([Problem(
                    Code.INFEASIBLE_TIMING,
                    f'header.stamp is {late:.4g} s in the past: point {due[-1]} was due '
                    f'{late - times[due[-1]]:.4g} s ago')])
            waypoints = [Waypoint(w.position, w.quaternion, w.stop, t - late)
                         for w, t in zip(waypoints, times, strict=True)]
        start = context.state_at(start_ns)
        problems = check_workspace(waypoints, context.base_pose, workspace)
        if problems:
            return _reject(problems)
        try:
            traj = plan(start, waypoints, limits, blend=blend)
        except InfeasibleTiming as exc:
            return _reject([Problem(Code.INFEASIBLE_TIMING, str(exc))])
        if not timed and 0 < stamp < now and stamp + traj.duration * 1e9 <= now:
            return _reject([Problem(
                Code.STAMP_IN_PAST,
                f'header.stamp is {late:.4g} s in the past: the whole trajectory '
                f'({traj.duration:.4g} s) lies in the past')])
        prediction, retimed, note = None, None, ''
        if stability is not None and context.com is not None:
            try:
                stable, prediction, used = retime(
                    lambda lim: plan(start, waypoints, lim, blend=blend), limits, traj,
                    context.com, stability)
            except InfeasibleTiming as exc:
                first = predict(traj, context.com, stability)
                return _reject([Problem(Code.UNSTABLE_TIMING, _unstable(traj, first, exc))])
            if prediction.scale <= 0:       # the start itself: retime kept the first plan
                note = (f'; stability not predicted: at rest the nominal ZMP is '
                        f'{prediction.static_margin * 1e3:.1f} mm inside the polygon, '
                        f'within the {prediction.required * 1e3:.0f} mm required')
            else:
                if stable is not traj:
                    retimed = (limits.linear_acceleration, used.linear_acceleration)
                    change = ('within its times' if timed else
                              f'{stable.duration - traj.duration:+.3f} s')
                    note = (f'; re-timed for stability: linear acceleration '
                            f'{retimed[0]:.3g} -> {retimed[1]:.3g} m/s^2, {change}')
                    traj = stable
                note += f'; {prediction.describe()}'
                if not prediction.holds and timed:
                    return _reject([Problem(Code.UNSTABLE_TIMING, _unstable(
                        traj, prediction, None))])
        problems = check_joint_limits(traj, context.base_pose, workspace)
        if problems:
            return _reject(problems)
        return Verdict(code=Code.OK, reason=f'{len(waypoints)} waypoints, '
                       f'{traj.duration:.3f} s{" (timed)" if timed else ""}{note}',
                       trajectory=traj, start_ns=start_ns, waypoints=waypoints, timed=timed,
                       prediction=prediction, retimed=retimed)
    except Exception as exc:  # noqa: BLE001 -- a verdict, never an exception in the node loop
        return _reject([Problem(Code.INVALID_GOAL, f'goal could not be processed: {exc!r}')])
