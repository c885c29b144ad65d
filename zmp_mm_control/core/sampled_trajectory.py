"""A planned trajectory as timed samples, and its exact-enough interpolation.

The generator hands the accepted plan to the controller as samples (pose, twist and
acceleration at a fixed spacing, ``/planned_trajectory``); the controller interpolates them with
quintic Hermite polynomials, which match position, velocity and acceleration at both ends of each
interval: a jerk-limited profile (piecewise cubic) is reproduced exactly inside its pieces, and
to ``jerk * h^3 / 100``-ish across a jerk switch (h the spacing: 2 um at 50 m/s^3 and 20 ms).
Orientation: the rotation vector from each interval's start orientation, interpolated the same
way (odom axes), exact for rotations about a fixed axis.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .trajectory import ReferenceSample, quat_multiply

DEFAULT_SPACING = 0.02   # [s]
MAX_POINTS = 4000        # the spacing grows for long plans so that a plan stays below this


def _conj(q: np.ndarray) -> np.ndarray:
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def _rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors of unit quaternions [x, y, z, w] (..., 4) -> (..., 3), angle <= pi."""
    q = np.where(q[..., 3:] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:])
    with np.errstate(invalid='ignore', divide='ignore'):
        k = np.where(s > 1e-12, angle / s, 2.0)
    return q[..., :3] * k


def _quintic(p0, v0, a0, p1, v1, a1, h):
    """Coefficients c0..c5 (6, ..., 3) of the quintic through both ends' p, v, a over h [s]."""
    h = h[:, None]
    d = p1 - p0
    c3 = (20 * d - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h ** 2) / (2 * h ** 3)
    c4 = (-30 * d + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h ** 2) / (2 * h ** 4)
    c5 = (12 * d - 6 * (v1 + v0) * h - (a0 - a1) * h ** 2) / (2 * h ** 5)
    return np.stack([p0, v0, a0 / 2, c3, c4, c5])


@dataclass(frozen=True)
class PlanSamples:
    """Samples of a plan: times [s] from its start (n,), increasing, from 0; positions (n, 3)
    [m], quaternions (n, 4) [x y z w], linear / angular velocities (n, 3) [m/s, rad/s] and
    accelerations (n, 3) [m/s^2, rad/s^2], all in odom."""
    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    linear_velocities: np.ndarray
    angular_velocities: np.ndarray
    linear_accelerations: np.ndarray
    angular_accelerations: np.ndarray

    def problems(self) -> list[str]:
        """Why these samples are not a plan (empty if they are)."""
        t = np.asarray(self.times, float)
        out = []
        if t.ndim != 1 or len(t) < 1:
            return ['a plan needs at least one sample']
        for name in ('positions', 'linear_velocities', 'angular_velocities',
                     'linear_accelerations', 'angular_accelerations'):
            if np.shape(getattr(self, name)) != (len(t), 3):
                out.append(f'{name} has shape {np.shape(getattr(self, name))}, '
                           f'expected ({len(t)}, 3)')
        if np.shape(self.quaternions) != (len(t), 4):
            out.append(f'quaternions has shape {np.shape(self.quaternions)}, expected '
                       f'({len(t)}, 4)')
        if out:
            return out
        for name in ('times', 'positions', 'quaternions', 'linear_velocities',
                     'angular_velocities', 'linear_accelerations', 'angular_accelerations'):
            if not np.all(np.isfinite(getattr(self, name))):
                out.append(f'{name} are not all finite')
        if abs(float(t[0])) > 1e-9:
            out.append(f'the first sample is at {float(t[0]):.6g} s, not 0')
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            out.append('times do not increase')
        norms = np.linalg.norm(np.asarray(self.quaternions, float), axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-3):
            out.append('quaternions are not unit')
        return out


class SampledTrajectory:
    """``sample(t)``, ``sample_many(ts)``, ``duration``, ``final_sample``: the interface of
    core.trajectory.Trajectory that the controller uses, over interpolated samples."""

    def __init__(self, samples: PlanSamples):
        problems = samples.problems()
        if problems:
            raise ValueError('plan: ' + '; '.join(problems))
        self.samples = samples
        t = np.asarray(samples.times, float)
        self._t = t
        self.duration = float(t[-1])
        q = np.asarray(samples.quaternions, float)
        self._q = q / np.linalg.norm(q, axis=1, keepdims=True)
        if len(t) > 1:
            h = np.diff(t)
            p, v, a = (np.asarray(x, float) for x in (
                samples.positions, samples.linear_velocities, samples.linear_accelerations))
            self._lin = _quintic(p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:], h)
            w, al = (np.asarray(x, float) for x in (samples.angular_velocities,
                                                      samples.angular_accelerations))
            r1 = _rotvec(quat_multiply(self._q[1:], _conj(self._q[:-1])))
            self._ang = _quintic(np.zeros_like(r1), w[:-1], al[:-1], r1, w[1:], al[1:], h)
        self.final_sample = self._at_sample(len(t) - 1)
        self._t_list = t.tolist()
        self._q_list = self._q.tolist()
        self._cache: dict[int, tuple[list, list]] = {}

    def _at_sample(self, i: int) -> ReferenceSample:
        s = self.samples
        return ReferenceSample(np.array(s.positions[i], float), self._q[i].copy(),
                               np.array(s.linear_velocities[i], float),
                               np.array(s.angular_velocities[i], float),
                               np.array(s.linear_accelerations[i], float),
                               np.array(s.angular_accelerations[i], float))

    def sample(self, t: float) -> ReferenceSample:
        """The interpolated reference at t [s] (clamped to [0, duration]; before 0 the start,
        after the end the final sample). In Python floats: a tick samples once, and numpy's
        per-call overhead on 3-vectors would be most of the cost."""
        t = float(t)
        if len(self._t) == 1 or t <= 0.0:
            return self._at_sample(0)
        if t >= self.duration:
            return self.final_sample
        i = min(bisect.bisect_right(self._t_list, t) - 1, len(self._t_list) - 2)
        tau = t - self._t_list[i]
        lin, ang = self._coefficients(i)
        p, v, a = _evaluate(lin, tau)
        r, w, al = _evaluate(ang, tau)
        q = _quat_mul(_quat_from_rotvec(r), self._q_list[i])
        return ReferenceSample(np.array(p), np.array(q), np.array(v), np.array(w), np.array(a),
                               np.array(al))

    def _coefficients(self, i: int) -> tuple[list, list]:
        cached = self._cache.get(i)
        if cached is None:
            cached = self._cache[i] = (self._lin[:, i].tolist(), self._ang[:, i].tolist())
        return cached

    def linear_acceleration_many(self, ts) -> np.ndarray:
        """(len(ts), 3) [m/s^2]: ``sample(t).linear_acceleration`` for every t, vectorised
        with the same operations in the same order (equal bit for bit); the speed scaling's
        preview of a 30 s plan took 44 ms through ``sample`` (a stall of the loop)."""
        ts = np.atleast_1d(np.asarray(ts, float))
        acc = np.asarray(self.samples.linear_accelerations, float)
        out = np.empty((len(ts), 3))
        if len(self._t) == 1:
            out[:] = acc[0]
            return out
        first, last = ts <= 0.0, ts >= self.duration
        i = np.minimum(np.searchsorted(self._t, ts, side='right') - 1, len(self._t) - 2)
        i = np.maximum(i, 0)
        tau = (ts - self._t[i])[:, None]
        t2 = tau * tau
        t3 = t2 * tau
        c = self._lin[:, i]                     # (6, len(ts), 3)
        out[:] = 2 * c[2] + 6 * c[3] * tau + 12 * c[4] * t2 + 20 * c[5] * t3
        out[first] = acc[0]
        out[last] = self.final_sample.linear_acceleration
        return out

    def sample_many(self, ts) -> dict:
        """Arrays with a leading axis over ts (as Trajectory.sample_many)."""
        out: dict[str, list] = {k: [] for k in ('position', 'quaternion', 'linear_velocity',
                                               'angular_velocity', 'linear_acceleration',
                                               'angular_acceleration')}
        for t in np.atleast_1d(np.asarray(ts, float)):
            s = self.sample(float(t))
            out['position'].append(s.position)
            out['quaternion'].append(s.quaternion)
            out['linear_velocity'].append(s.linear_velocity)
            out['angular_velocity'].append(s.angular_velocity)
            out['linear_acceleration'].append(s.linear_acceleration)
            out['angular_acceleration'].append(s.angular_acceleration)
        return {k: np.array(v) for k, v in out.items()}


def _evaluate(c: list, tau: float) -> tuple[list, list, list]:
    """Position, velocity, acceleration (3 floats each) of coefficients c (6 x 3) at tau [s]."""
    t2 = tau * tau
    t3, t4, t5 = t2 * tau, t2 * t2, t2 * t2 * tau
    c0, c1, c2, c3, c4, c5 = c
    p = [c0[k] + c1[k] * tau + c2[k] * t2 + c3[k] * t3 + c4[k] * t4 + c5[k] * t5
         for k in range(3)]
    v = [c1[k] + 2 * c2[k] * tau + 3 * c3[k] * t2 + 4 * c4[k] * t3 + 5 * c5[k] * t4
         for k in range(3)]
    a = [2 * c2[k] + 6 * c3[k] * tau + 12 * c4[k] * t2 + 20 * c5[k] * t3 for k in range(3)]
    return p, v, a


def _quat_from_rotvec(r: list) -> list:
    angle = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    if angle < 1e-12:
        return [0.5 * r[0], 0.5 * r[1], 0.5 * r[2], 1.0]
    k = math.sin(0.5 * angle) / angle
    return [k * r[0], k * r[1], k * r[2], math.cos(0.5 * angle)]


def _quat_mul(a: list, b: list) -> list:
    """a * b, unit-normalised, quaternions [x, y, z, w]."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    q = [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
         aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz]
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [c / n for c in q]


def sample_plan(trajectory, spacing: float = DEFAULT_SPACING,
                max_points: int = MAX_POINTS) -> PlanSamples:
    """A plan's samples every `spacing` [s] (wider for a long plan: at most `max_points`), and
    at its end."""
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f'plan spacing must be > 0 [s], got {spacing}')
    duration = max(float(trajectory.duration), 0.0)
    spacing = max(spacing, duration / max(max_points - 1, 1))
    n = int(math.floor(duration / spacing + 1e-9)) + 1
    ts = np.arange(n) * spacing
    if duration - ts[-1] > 1e-9:
        ts = np.append(ts, duration)
    s = trajectory.sample_many(ts)
    return PlanSamples(ts, s['position'], s['quaternion'], s['linear_velocity'],
                       s['angular_velocity'], s['linear_acceleration'],
                       s['angular_acceleration'])
