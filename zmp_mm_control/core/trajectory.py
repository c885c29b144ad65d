"""Jerk-limited, path-synchronised end-effector trajectories through waypoints.

The paper's eq. 20 takes ``r_d, rd_d, rdd_d`` from "a trapezoidal trajectory generator with
continuous acceleration": this module is that generator, for the end-effector pose
(position [m] and orientation, a unit quaternion ``[x, y, z, w]``, both in ``odom``).

How a plan is built (see docs/trajectory.md for the user's view):

- **Segments.** Waypoint ``k-1 -> k`` is a straight line in position and a rotation about one
  fixed world axis (the shortest one) in orientation, both driven by one scalar path
  parameter ``s(t)`` from 0 to 1: position and orientation are path-synchronised and arrive
  together. ``s(t)`` is a rest-to-rest profile with piecewise-constant jerk (trapezoidal
  acceleration, so acceleration is continuous), time-optimal within
  ``|v| <= v_max, |a| <= a_max, |j| <= j_max`` and the angular counterparts, which become limits
  on ``s``: ``s' <= min(v_max / L, w_max / phi)`` and so on (L [m], phi [rad] the segment's
  length and rotation angle).
- **Stops and pass-through waypoints.** A stop waypoint ends its segment at rest, exactly on the
  waypoint. A pass-through waypoint lets the next segment start while the previous one is still
  decelerating (the two motions are added): the largest such overlap that keeps every limit (on
  the norms of the sum, checked on a fine grid) is chosen, so the path cuts the corner by a few
  millimetres at most (``Trajectory.waypoint_deviation``). Since each part has continuous
  acceleration, so has the sum.
- **Timed waypoints.** With a ``time_from_start`` per waypoint, each segment runs exactly from the
  previous waypoint's time to its own, rest to rest (timed waypoints are reached at their time
  and at rest; stop flags are then implied). The profile keeps the acceleration and jerk limits
  and lowers its cruise velocity to fill the time; a time shorter than the minimum is refused
  with :class:`InfeasibleTiming` (it carries the segment, the time given and the time needed).
- **Starting from motion (preemption).** A plan may start from any state (position, velocity,
  acceleration, linear and angular). That motion is brought to rest by jerk-limited stopping
  profiles, one along the velocity and one along the orthogonal part of the acceleration (their
  acceleration and jerk limits split so that the norms stay within the limits), and the first
  segment starts as early as the limits allow while the braking finishes, but never ends before
  it (the segment is planned from the pose at rest after braking, so its waypoint is reached,
  exactly and at rest, only once the braking has ended too). The reference is therefore
  continuous in position, velocity and acceleration across a preemption.
  If the limits are lower than the preempted motion's acceleration (|a0| > a_max), no profile
  can keep them from the first instant without a jump in acceleration: the braking first ramps
  the acceleration down at the jerk limit (|a| shrinks along a0's direction at j_max and is back
  within a_max after (|a0| - a_max) / j_max: the only time it exceeds a_max) and then stops
  exactly at rest within the new limits. The first segment never overlaps that ramp (the limit
  check of its overlap refuses it). Rejecting such a preemption instead would leave the old,
  faster motion running, which is worse than braking it.

Everything is plain numpy; times are float seconds from the plan's start.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

_EPS = 1e-12
#: The grid [s] the limits of a blend are checked on (plus every breakpoint in the window).
CHECK_STEP = 5e-4
#: Relative slack of the limit checks (floating point only).
CHECK_SLACK = 1e-9


# ---------------------------------------------------------------------------------------------
# Data
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Limits:
    """Limits on the norms of the end-effector's motion (linear in odom, angular in odom)."""
    linear_velocity: float          # [m/s]
    linear_acceleration: float      # [m/s^2]
    linear_jerk: float              # [m/s^3]
    angular_velocity: float         # [rad/s]
    angular_acceleration: float     # [rad/s^2]
    angular_jerk: float             # [rad/s^3]

    def problems(self) -> list[str]:
        """Why these limits are unusable (empty if they are fine)."""
        out = []
        for name in ('linear_velocity', 'linear_acceleration', 'linear_jerk',
                     'angular_velocity', 'angular_acceleration', 'angular_jerk'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                out.append(f"limit '{name}' = {value!r} must be a finite number > 0")
        return out


@dataclass(frozen=True)
class ReferenceSample:
    """The end-effector reference at one instant, everything in odom (SI units)."""
    position: np.ndarray                # [m] (3,)
    quaternion: np.ndarray              # [x, y, z, w] unit (4,)
    linear_velocity: np.ndarray         # [m/s] (3,)
    angular_velocity: np.ndarray        # [rad/s] (3,)
    linear_acceleration: np.ndarray     # [m/s^2] (3,)
    angular_acceleration: np.ndarray    # [rad/s^2] (3,)

    @classmethod
    def at_rest(cls, position, quaternion) -> ReferenceSample:
        z = np.zeros(3)
        q = np.asarray(quaternion, float)
        return cls(np.asarray(position, float).copy(), q / np.linalg.norm(q), z, z.copy(),
                   z.copy(), z.copy())

    def is_at_rest(self, tol: float = 1e-12) -> bool:
        return all(np.linalg.norm(v) <= tol for v in (
            self.linear_velocity, self.angular_velocity, self.linear_acceleration,
            self.angular_acceleration))

    def is_finite(self) -> bool:
        return all(np.all(np.isfinite(v)) for v in (
            self.position, self.quaternion, self.linear_velocity, self.angular_velocity,
            self.linear_acceleration, self.angular_acceleration))


@dataclass(frozen=True)
class Waypoint:
    """Where the end-effector must go: position [m], orientation [x, y, z, w] in odom."""
    position: np.ndarray
    quaternion: np.ndarray
    stop: bool = True                       # come to rest exactly here
    time_from_start: float | None = None    # [s] when to be here (timed goals), else None


class InfeasibleTiming(ValueError):
    """A timed segment is shorter than the limits allow. Carries the numbers."""

    def __init__(self, segment: int, given: float, needed: float, detail: str = ''):
        self.segment, self.given, self.needed = segment, given, needed
        super().__init__(
            f'point {segment}: {given:.4g} s given for its segment, at least {needed:.4g} s '
            f'needed within the limits{detail}')


# ---------------------------------------------------------------------------------------------
# Quaternion / rotation helpers ([x, y, z, w])
# ---------------------------------------------------------------------------------------------
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b for quaternions [x, y, z, w]; broadcasts over leading axes."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """exp of a rotation vector [rad] (..., 3) -> quaternion (..., 4)."""
    r = np.asarray(r, float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle, with its series near 0
    k = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0),
                 0.5 - angle**2 / 48.0)
    return np.concatenate([r * k, np.cos(half)], axis=-1)


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """log of a unit quaternion: the rotation vector [rad] of the shortest rotation."""
    q = np.asarray(q, float)
    if q[3] < 0:
        q = -q
    s = np.linalg.norm(q[:3])
    if s < 1e-12:
        return 2.0 * q[:3]
    angle = 2.0 * math.atan2(s, q[3])
    return q[:3] / s * angle


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    q = np.asarray(q, float)
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _axpy(a: float, x: tuple, y: tuple) -> tuple:
    """a x + y for 3-tuples."""
    return (a * x[0] + y[0], a * x[1] + y[1], a * x[2] + y[2])


def _cross3(a: tuple, b: tuple) -> tuple:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _quat_multiply4(a: tuple, b: tuple) -> tuple:
    """``quat_multiply`` for one pair of [x, y, z, w] tuples."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _quat_from_rotvec3(x: float, y: float, z: float) -> tuple:
    """``quat_from_rotvec`` of one rotation vector [rad]."""
    angle = math.sqrt(x * x + y * y + z * z)
    half = 0.5 * angle
    k = math.sin(half) / angle if angle > 1e-8 else 0.5 - angle**2 / 48.0
    return (x * k, y * k, z * k, math.cos(half))


def _rotate3(q: tuple, v: tuple) -> tuple:
    """``rotate`` of one 3-tuple by one unit quaternion tuple."""
    u, w = q[:3], q[3]
    t = _cross3(u, v)
    t = (2.0 * t[0], 2.0 * t[1], 2.0 * t[2])
    ut = _cross3(u, t)
    return (v[0] + w * t[0] + ut[0], v[1] + w * t[1] + ut[1], v[2] + w * t[2] + ut[2])


# ---------------------------------------------------------------------------------------------
# 1-D profiles with piecewise-constant jerk
# ---------------------------------------------------------------------------------------------
class JerkProfile:
    """x(t) from (x0, v0, a0) under piecewise-constant jerk; pieces are (duration [s], jerk)."""

    def __init__(self, pieces, x0: float = 0.0, v0: float = 0.0, a0: float = 0.0):
        pieces = [(float(d), float(j)) for d, j in pieces if d > 0.0]
        self.pieces = pieces
        n = len(pieces)
        self.t = np.zeros(n + 1)
        self.x = np.zeros(n + 1)
        self.v = np.zeros(n + 1)
        self.a = np.zeros(n + 1)
        self.j = np.array([j for _, j in pieces] + [0.0])
        self.x[0], self.v[0], self.a[0] = x0, v0, a0
        for i, (d, j) in enumerate(pieces):
            x, v, a = self.x[i], self.v[i], self.a[i]
            self.t[i + 1] = self.t[i] + d
            self.x[i + 1] = x + v * d + a * d * d / 2 + j * d**3 / 6
            self.v[i + 1] = v + a * d + j * d * d / 2
            self.a[i + 1] = a + j * d
        self.duration = float(self.t[-1])
        # the same breakpoints as Python floats, for evaluate_scalar
        self._rows = (self.t.tolist(), self.x.tolist(), self.v.tolist(), self.a.tolist(),
                      self.j.tolist())

    def evaluate(self, t: np.ndarray):
        """(x, v, a) at times t [s] (array); constant-acceleration extrapolation is not done:
        before 0 the initial state, after the end the final state (x, v, a held)."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, t, side='right') - 1, 0, len(self.pieces))
        dt = t - self.t[i]
        j = self.j[i]
        x = self.x[i] + self.v[i] * dt + self.a[i] * dt**2 / 2 + j * dt**3 / 6
        v = self.v[i] + self.a[i] * dt + j * dt**2 / 2
        a = self.a[i] + j * dt
        return x, v, a

    def evaluate_scalar(self, t: float) -> tuple[float, float, float]:
        """``evaluate`` for one time t [s], in Python floats (numpy's per-call overhead would be
        most of the cost of a 1 kHz sample)."""
        ts, xs, vs, accs, js = self._rows
        t = min(max(float(t), 0.0), self.duration)
        i = min(max(bisect.bisect_right(ts, t) - 1, 0), len(self.pieces))
        dt = t - ts[i]
        j, a = js[i], accs[i]
        x = xs[i] + vs[i] * dt + a * dt**2 / 2 + j * dt**3 / 6
        v = vs[i] + a * dt + j * dt**2 / 2
        return x, v, a + j * dt

    @property
    def x_end(self) -> float:
        return float(self.x[-1])


def _accel_phase(vp: float, a: float, j: float):
    """Rest -> vp with jerk j and acceleration a: (ramp time, constant time, peak accel)."""
    if vp * j >= a * a:
        return a / j, vp / a - a / j, a
    ap = math.sqrt(vp * j)
    return ap / j, 0.0, ap


def _accel_time(vp: float, a: float, j: float) -> float:
    tj, ta, _ = _accel_phase(vp, a, j)
    return 2 * tj + ta


def _rest_to_rest_pieces(vp: float, cruise: float, a: float, j: float):
    tj, ta, _ = _accel_phase(vp, a, j)
    return [(tj, j), (ta, 0.0), (tj, -j), (cruise, 0.0), (tj, -j), (ta, 0.0), (tj, j)]


def _peak_velocity(distance: float, v: float, a: float, j: float) -> float:
    """The cruise velocity of the time-optimal rest-to-rest profile over `distance`."""
    if distance <= 0:
        return 0.0
    if distance >= v * _accel_time(v, a, j):
        return v
    vp = (-a * a / j + math.sqrt((a * a / j) ** 2 + 4 * a * distance)) / 2
    if vp * j >= a * a:
        return min(vp, v)
    return min((distance * math.sqrt(j) / 2) ** (2.0 / 3.0), v)


def rest_to_rest(distance: float, v: float, a: float, j: float) -> JerkProfile:
    """Time-optimal rest-to-rest profile over `distance` >= 0 within v, a, j (> 0)."""
    if distance <= 0:
        return JerkProfile([])
    vp = _peak_velocity(distance, v, a, j)
    cruise = max(0.0, distance / vp - _accel_time(vp, a, j))
    return JerkProfile(_rest_to_rest_pieces(vp, cruise, a, j))


def minimum_duration(distance: float, v: float, a: float, j: float) -> float:
    """Duration [s] of :func:`rest_to_rest`."""
    if distance <= 0:
        return 0.0
    vp = _peak_velocity(distance, v, a, j)
    return distance / vp + _accel_time(vp, a, j)


def rest_to_rest_in(distance: float, duration: float, v: float, a: float,
                    j: float) -> JerkProfile | None:
    """Rest-to-rest over `distance` in exactly `duration` [s]; None if shorter than possible.

    Keeps the acceleration and jerk limits and lowers the cruise velocity (the duration of the
    profile decreases monotonically with its cruise velocity, so a bisection finds it).
    """
    if distance <= 0:
        return JerkProfile([(duration, 0.0)])
    t_min = minimum_duration(distance, v, a, j)
    if duration < t_min * (1 - 1e-12):
        return None
    hi = _peak_velocity(distance, v, a, j)
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= 0:
            break
        if distance / mid + _accel_time(mid, a, j) > duration:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * max(hi, 1e-300):
            break
    vp = hi
    acc = _accel_time(vp, a, j)
    # a rest-to-rest profile lasts cruise + 2 * acc: fill the rest of the duration exactly
    cruise = max(0.0, duration - 2 * acc)
    return JerkProfile(_rest_to_rest_pieces(vp, cruise, a, j))


def stop_from(v0: float, a0: float, a: float, j: float) -> JerkProfile:
    """Jerk-limited motion from (x=0, v0, a0) to rest, time-optimal for |jerk| <= j.

    The acceleration goes to -ap (limited to `a`), holds, and returns to 0 as the velocity
    reaches 0. An initial |a0| above `a` is brought back first (still within the jerk limit).
    """
    if abs(v0) < 1e-15 and abs(a0) < 1e-15:
        return JerkProfile([], 0.0, 0.0, 0.0)
    v_if_ramp = v0 + a0 * abs(a0) / (2 * j)      # velocity after ramping a0 to zero
    if abs(v_if_ramp) <= 1e-15:
        return JerkProfile([(abs(a0) / j, -math.copysign(j, a0))], 0.0, v0, a0)
    sigma = 1.0 if v_if_ramp > 0 else -1.0
    v, acc = sigma * v0, sigma * a0               # mirrored: the velocity must decrease
    ap = math.sqrt(max(j * v + acc * acc / 2, 0.0))
    if ap <= a:
        hold = 0.0
    else:
        ap = a
        # phase 1: acc -> -ap (jerk -/+ j), phase 2: hold -ap, phase 3: -ap -> 0 (jerk +j)
        t1 = abs(acc + ap) / j
        dv1 = (acc - ap) / 2 * t1
        dv3 = -ap * ap / (2 * j)
        hold = max(0.0, (v + dv1 + dv3) / ap)
    t1 = abs(acc + ap) / j
    j1 = -j if acc > -ap else j
    pieces = [(t1, sigma * j1), (hold, 0.0), (ap / j, sigma * j)]
    return JerkProfile(pieces, 0.0, v0, a0)


# ---------------------------------------------------------------------------------------------
# The trajectory: a sum of scalar profiles along fixed directions
# ---------------------------------------------------------------------------------------------
@dataclass
class _Component:
    """One scalar profile x(t - start) moving the position along `linear` [m per unit x] and
    rotating about the fixed world axis `angular` [rad per unit x]."""
    start: float
    profile: JerkProfile
    linear: np.ndarray
    angular: np.ndarray
    final: float            # x at the end (exact: 1.0 for a segment)

    def __post_init__(self):
        # the scalar sample's copies: None when the component does not move / rotate
        lin = np.asarray(self.linear, float)
        ang = np.asarray(self.angular, float)
        self.linear_tuple = tuple(lin.tolist()) if np.any(lin) else None
        self.angular_tuple = tuple(ang.tolist()) if np.any(ang) else None

    @property
    def end(self) -> float:
        return self.start + self.profile.duration

    def evaluate(self, t: np.ndarray):
        tau = np.asarray(t, float) - self.start
        x, v, a = self.profile.evaluate(tau)
        x = np.where(tau >= self.profile.duration, self.final, x)
        v = np.where(tau >= self.profile.duration, 0.0, v)
        a = np.where(tau >= self.profile.duration, 0.0, a)
        return x, v, a

    def evaluate_scalar(self, t: float) -> tuple[float, float, float]:
        """``evaluate`` for one time t [s], in Python floats."""
        tau = t - self.start
        if tau >= self.profile.duration:
            return self.final, 0.0, 0.0
        return self.profile.evaluate_scalar(tau)

    def breakpoints(self) -> np.ndarray:
        return self.start + self.profile.t


@dataclass
class Trajectory:
    """A planned end-effector trajectory: ``sample(t)`` for t [s] from its start.

    ``waypoint_times[k]`` is when waypoint k is reached (a stop: its segment ends; a blended
    waypoint: the closest approach); ``waypoint_deviation[k]`` is how far [m] the path passes
    from it then (0 for stops).
    """
    start_state: ReferenceSample
    components: list = field(default_factory=list)
    waypoints: list = field(default_factory=list)
    waypoint_times: list = field(default_factory=list)
    waypoint_deviation: list = field(default_factory=list)
    limits: Limits | None = None

    def __post_init__(self):
        self._prepare()

    def _prepare(self):
        comps = self.components
        self._ends = np.array([c.end for c in comps])
        self._starts = np.array([c.start for c in comps])
        # prefix[k]: position offset and rotation with components 0..k-1 complete
        self._prefix_p = [np.asarray(self.start_state.position, float)]
        self._prefix_q = [np.asarray(self.start_state.quaternion, float)]
        for c in comps:
            self._prefix_p.append(self._prefix_p[-1] + c.linear * c.final)
            self._prefix_q.append(quat_multiply(quat_from_rotvec(c.angular * c.final),
                                                self._prefix_q[-1]))
        # the first index whose component has not ended at time t is non-decreasing in t only
        # if the ends are sorted; keep a running maximum so "all before k complete" holds
        self._ends_cummax = np.maximum.accumulate(self._ends) if len(comps) else self._ends
        # the scalar sample's copies of the same, as Python floats
        self._ends_cummax_list = self._ends_cummax.tolist()
        self._starts_list = self._starts.tolist()
        self._prefix_p_tuples = [tuple(p.tolist()) for p in self._prefix_p]
        self._prefix_q_tuples = [tuple(np.asarray(q, float).tolist()) for q in self._prefix_q]
        self.duration = float(max(self._ends.max(initial=0.0), 0.0))

    # -- sampling ----------------------------------------------------------------------------
    def sample(self, t: float) -> ReferenceSample:
        """The reference at t [s] from the start (clamped: before 0 the start, after the end
        the final pose at rest).

        The same sums as ``_evaluate`` for one time, in Python floats on 3- and 4-tuples: the
        generator samples at 1 kHz, and numpy's per-call overhead on (1, 3) arrays made a
        sample cost ~200 us (``sample_many`` stays vectorised; the tests hold the two equal).
        Before 0 it is the start state, motion included: a preempted plan starts moving (the
        one-sample path of ``_evaluate`` skipped the braking there and returned it at rest)."""
        t = max(float(t), 0.0)
        first = bisect.bisect_right(self._ends_cummax_list, t)
        last = bisect.bisect_right(self._starts_list, t)
        p = self._prefix_p_tuples[first]
        v = acc = w = al = (0.0, 0.0, 0.0)
        rel = (0.0, 0.0, 0.0, 1.0)
        for c in self.components[first:max(first, last)]:
            x, xd, xdd = c.evaluate_scalar(t)
            lin, ang = c.linear_tuple, c.angular_tuple
            if lin is not None:
                p = _axpy(x, lin, p)
                v = _axpy(xd, lin, v)
                acc = _axpy(xdd, lin, acc)
            if ang is not None:
                e = _quat_from_rotvec3(x * ang[0], x * ang[1], x * ang[2])
                wi = (xd * ang[0], xd * ang[1], xd * ang[2])
                ew = _rotate3(e, w)
                wxe = _cross3(wi, ew)
                rotated_al = _rotate3(e, al)
                al = tuple(xdd * ang[k] + wxe[k] + rotated_al[k] for k in range(3))
                w = (wi[0] + ew[0], wi[1] + ew[1], wi[2] + ew[2])
                rel = _quat_multiply4(e, rel)
        q = _quat_multiply4(rel, self._prefix_q_tuples[first])
        norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        return ReferenceSample(np.array(p), np.array(q) / norm, np.array(v), np.array(w),
                               np.array(acc), np.array(al))

    def linear_acceleration_many(self, ts) -> np.ndarray:
        """(len(ts), 3) [m/s^2] linear accelerations at ts (core/speed_scaling.py's preview)."""
        return self.sample_many(ts)['linear_acceleration']

    def sample_many(self, ts) -> dict:
        """Vectorised sampling: arrays with a leading axis over ts."""
        p, q, v, w, a, al = self._evaluate(np.asarray(ts, float))
        return dict(position=p, quaternion=q, linear_velocity=v, angular_velocity=w,
                    linear_acceleration=a, angular_acceleration=al)

    def _evaluate(self, ts: np.ndarray, components=None):
        ts = np.atleast_1d(ts)
        n = ts.shape[0]
        if components is None:
            comps = self.components
            if n == 1 and len(comps):
                # components 0..first-1 are complete: start from their prefix
                first = int(np.searchsorted(self._ends_cummax, ts[0], side='right'))
                last = int(np.searchsorted(self._starts, ts[0], side='right'))
                base_p, base_q = self._prefix_p[first], self._prefix_q[first]
                comps = comps[first:max(first, last)]
            else:
                base_p, base_q = self._prefix_p[0], self._prefix_q[0]
        else:
            comps = components
            base_p, base_q = self._prefix_p[0], self._prefix_q[0]
        p = np.repeat(base_p[None, :], n, axis=0)
        v = np.zeros((n, 3))
        acc = np.zeros((n, 3))
        q = np.repeat(base_q[None, :], n, axis=0)   # the rotation so far, applied to nothing yet
        rel = np.zeros((n, 4))
        rel[:, 3] = 1.0                              # product of this call's component rotations
        w = np.zeros((n, 3))
        al = np.zeros((n, 3))
        for c in comps:
            x, xd, xdd = c.evaluate(ts)
            if np.any(c.linear):
                p += x[:, None] * c.linear
                v += xd[:, None] * c.linear
                acc += xdd[:, None] * c.linear
            if np.any(c.angular):
                e = quat_from_rotvec(x[:, None] * c.angular)
                wi = xd[:, None] * c.angular
                ew = rotate(e, w)
                al = xdd[:, None] * c.angular + np.cross(wi, ew) + rotate(e, al)
                w = wi + ew
                rel = quat_multiply(e, rel)
        q = quat_multiply(rel, q)
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        return p, q, v, w, acc, al

    # -- helpers -------------------------------------------------------------------------------
    def breakpoints(self) -> np.ndarray:
        if not self.components:
            return np.zeros(1)
        return np.unique(np.concatenate([c.breakpoints() for c in self.components]))

    @property
    def final_sample(self) -> ReferenceSample:
        return self.sample(self.duration)


def _limits_hold(traj: Trajectory, comps, t0: float, t1: float, limits: Limits) -> bool:
    """Do the norms of the sum of `comps` stay within `limits` over [t0, t1]?"""
    if t1 <= t0:
        return True
    n = int(math.ceil((t1 - t0) / CHECK_STEP)) + 1
    grid = np.linspace(t0, t1, n)
    bps = np.concatenate([c.breakpoints() for c in comps])
    bps = bps[(bps > t0) & (bps < t1)]
    ts = np.unique(np.concatenate([grid, bps, bps - 1e-9, bps + 1e-9]))
    _, _, v, w, a, al = traj._evaluate(ts, components=comps)
    k = 1 + CHECK_SLACK
    if np.max(np.linalg.norm(v, axis=1)) > limits.linear_velocity * k:
        return False
    if np.max(np.linalg.norm(w, axis=1)) > limits.angular_velocity * k:
        return False
    if np.max(np.linalg.norm(a, axis=1)) > limits.linear_acceleration * k:
        return False
    if np.max(np.linalg.norm(al, axis=1)) > limits.angular_acceleration * k:
        return False
    dt = np.diff(ts)
    ok = dt > 1e-7
    if np.any(ok):
        jl = np.linalg.norm(np.diff(a, axis=0), axis=1)[ok] / dt[ok]
        ja = np.linalg.norm(np.diff(al, axis=0), axis=1)[ok] / dt[ok]
        if np.max(jl) > limits.linear_jerk * k or np.max(ja) > limits.angular_jerk * k:
            return False
    return True


def _segment_rate_limits(length: float, angle: float, limits: Limits):
    """Limits on the path parameter s in [0, 1] of a segment of `length` [m], `angle` [rad]."""
    def lim(lin, ang):
        cands = []
        if length > _EPS:
            cands.append(lin / length)
        if angle > _EPS:
            cands.append(ang / angle)
        return min(cands) if cands else math.inf
    return (lim(limits.linear_velocity, limits.angular_velocity),
            lim(limits.linear_acceleration, limits.angular_acceleration),
            lim(limits.linear_jerk, limits.angular_jerk))


def _braking(start: ReferenceSample, limits: Limits) -> list:
    """Components that bring the start state's motion to rest (linear and angular)."""
    comps = []
    for kind in ('linear', 'angular'):
        if kind == 'linear':
            v0, a0 = start.linear_velocity, start.linear_acceleration
            amax, jmax = limits.linear_acceleration, limits.linear_jerk
        else:
            v0, a0 = start.angular_velocity, start.angular_acceleration
            amax, jmax = limits.angular_acceleration, limits.angular_jerk
        v0 = np.asarray(v0, float)
        a0 = np.asarray(a0, float)
        speed = float(np.linalg.norm(v0))
        if speed > 1e-12:
            e1 = v0 / speed
        elif np.linalg.norm(a0) > 1e-12:
            e1 = a0 / np.linalg.norm(a0)
        else:
            continue
        a1 = float(a0 @ e1)
        a_perp = a0 - a1 * e1
        a2n = float(np.linalg.norm(a_perp))
        # split the acceleration / jerk budgets between the two orthogonal axes so that
        # c^2 + s^2 = 1: each axis gets what its initial acceleration needs plus half the slack.
        # An initial |a0| above amax (the limits were lowered below the preempted motion's
        # acceleration) is split in the ratio of a0's components: both axes then ramp their
        # acceleration down at their jerk shares simultaneously, so a(t) shrinks along a0's
        # direction at exactly jmax and is back within amax after (|a0| - amax) / jmax
        need_c = abs(a1) / amax
        need_s = a2n / amax if a2n > 1e-12 else 0.0
        need = math.hypot(need_c, need_s)
        if a2n <= 1e-12:
            c, s = 1.0, 0.0
        elif need >= 1.0:
            c, s = need_c / need, need_s / need
        else:
            slack = 1.0 - need**2
            c = math.sqrt(need_c**2 + slack / 2)
            s = math.sqrt(need_s**2 + slack / 2)
        c = max(c, 1e-3)          # guards a division only (an all-perpendicular peak state)
        axes = [(e1, speed, a1, c)]
        if a2n > 1e-12:
            axes.append((a_perp / a2n, 0.0, a2n, max(s, 1e-3)))
        for axis, vv, aa, share in axes:
            prof = stop_from(vv, aa, amax * share, jmax * share)
            lin = axis if kind == 'linear' else np.zeros(3)
            ang = axis if kind == 'angular' else np.zeros(3)
            comps.append(_Component(0.0, prof, lin.copy(), ang.copy(), prof.x_end))
    return comps


def plan(start: ReferenceSample, waypoints: list[Waypoint], limits: Limits,
         blend: bool = True) -> Trajectory:
    """Plan a trajectory from `start` through `waypoints` within `limits`.

    Timed if every waypoint has a ``time_from_start`` (strictly increasing, > 0, seconds from
    the plan's start), untimed if none has. Raises :class:`InfeasibleTiming` when a timed
    segment is too short, ``ValueError`` on inconsistent input (mixed timing, bad limits).
    """
    problems = limits.problems()
    if problems:
        raise ValueError('; '.join(problems))
    if not waypoints:
        raise ValueError('no waypoints')
    given = [w.time_from_start is not None for w in waypoints]
    if any(given) and not all(given):
        raise ValueError('either every waypoint has a time_from_start or none has')
    timed = all(given)
    traj = Trajectory(start_state=start, limits=limits)
    comps = _braking(start, limits)
    traj.components = comps
    traj._prepare()
    brake_end = max([c.end for c in comps], default=0.0)
    # the pose at rest after braking: where the first segment starts from
    prev_p = np.asarray(start.position, float) + sum((c.linear * c.final for c in comps),
                                                     np.zeros(3))
    prev_q = np.asarray(start.quaternion, float)
    for c in comps:
        prev_q = quat_multiply(quat_from_rotvec(c.angular * c.final), prev_q)
    prev_q = prev_q / np.linalg.norm(prev_q)
    prev_end = brake_end
    prev_time = 0.0
    prev_stop = True
    prev_seg: _Component | None = None
    times, deviations = [], []
    for k, wp in enumerate(waypoints):
        target_p = np.asarray(wp.position, float)
        target_q = np.asarray(wp.quaternion, float)
        target_q = target_q / np.linalg.norm(target_q)
        dp = target_p - prev_p
        rot = rotvec_from_quat(quat_multiply(target_q, quat_conjugate(prev_q)))
        length = float(np.linalg.norm(dp))
        angle = float(np.linalg.norm(rot))
        vs, as_, js = _segment_rate_limits(length, angle, limits)
        moves = math.isfinite(vs)
        if timed:
            assert wp.time_from_start is not None    # every waypoint is timed
            t_begin = max(prev_time, brake_end)
            duration = wp.time_from_start - t_begin
            if moves:
                needed = minimum_duration(1.0, vs, as_, js)
                prof = rest_to_rest_in(1.0, duration, vs, as_, js) if duration > 0 else None
                if prof is None:
                    extra = (f' (of which {brake_end:.4g} s braking from the current motion)'
                             if k == 0 and brake_end > 0 else '')
                    raise InfeasibleTiming(k, wp.time_from_start - prev_time,
                                           needed + (t_begin - prev_time), extra)
            else:
                if duration < 0:
                    raise InfeasibleTiming(k, wp.time_from_start - prev_time,
                                           t_begin - prev_time)
                prof = JerkProfile([(duration, 0.0)])
            seg = _Component(t_begin, prof, dp, rot, 1.0)
            comps.append(seg)
            prev_time = wp.time_from_start
            times.append(float(wp.time_from_start))
            deviations.append(0.0)
        else:
            prof = rest_to_rest(1.0, vs, as_, js) if moves else JerkProfile([])
            seg = _Component(prev_end, prof, dp, rot, 1.0)
            overlap_max = 0.0
            if blend and moves:
                if prev_seg is None and brake_end > 0:
                    # start while the braking finishes, but never end before it: the segment
                    # is planned from the pose at rest after braking, so the waypoint is only
                    # reached (and at rest) once every braking component has ended
                    overlap_max = min(brake_end, prof.duration)
                elif prev_seg is not None and not prev_stop:
                    acc = _accel_time(*_peak_and_limits(prof))
                    dec = _accel_time(*_peak_and_limits(prev_seg.profile))
                    overlap_max = min(acc, dec)
            chosen = 0.0
            t_hi = max([c.end for c in comps], default=0.0)
            for frac in (1.0, 0.75, 0.5, 0.3, 0.15, 0.05):
                o = overlap_max * frac
                if o <= 1e-9:
                    break
                seg.start = prev_end - o
                trial = comps + [seg]
                if _limits_hold(traj, trial, seg.start, max(prev_end, t_hi), limits):
                    chosen = o
                    break
            seg.start = prev_end - chosen
            comps.append(seg)
            if prev_seg is not None and not prev_stop and chosen > 0:
                # how far the corner is cut: the closest approach to the waypoint while the
                # two segments overlap, and when it happens
                window = np.linspace(seg.start, prev_end,
                                     int(math.ceil(chosen / CHECK_STEP)) + 2)
                pos = traj._evaluate(window, components=comps)[0]
                dist = np.linalg.norm(pos - prev_p, axis=1)
                i_min = int(np.argmin(dist))
                deviations[-1] = float(dist[i_min])
                times[-1] = float(window[i_min])
            prev_end = seg.end
            # a stop waypoint is reached when every motion so far has ended (the segment's end
            # also rounds to the braking's end when it was started as early as allowed)
            times.append(float(max(c.end for c in comps)))
            deviations.append(0.0)
        prev_seg = seg
        prev_stop = wp.stop or timed
        prev_p, prev_q = target_p, target_q
    traj.components = comps
    traj.waypoints = list(waypoints)
    traj.waypoint_times = times
    traj.waypoint_deviation = deviations
    traj._prepare()
    return traj


def _peak_and_limits(profile: JerkProfile):
    """(peak velocity, peak acceleration, jerk) of a rest-to-rest profile, for _accel_time."""
    peak_v = float(np.max(np.abs(profile.v))) if len(profile.v) else 0.0
    peak_a = float(np.max(np.abs(profile.a))) if len(profile.a) else 0.0
    jerk = float(np.max(np.abs(profile.j))) if len(profile.j) else 0.0
    if peak_v <= 0 or peak_a <= 0 or jerk <= 0:
        return 0.0, 1.0, 1.0
    return peak_v, peak_a, jerk


def hold(position, quaternion) -> Trajectory:
    """A trajectory that stays at a pose, at rest (duration 0)."""
    return Trajectory(start_state=ReferenceSample.at_rest(position, quaternion))
