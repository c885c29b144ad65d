"""The ZMP a plan will cause, predicted before it runs, and the acceleration that keeps it safe.

The nominal rigid-robot model (docs/zmp_prediction.md): the whole robot moves with the tool's
planned horizontal acceleration ``a``, its pose relative to the base as at the start, the base
heading along the tool's path, driving forwards or reversed (the controller does either). The
ZMP is then at ``c - (h / g) a_b`` in base_link (``c``, ``h``: the nominal COM's ground point and
height at the start; ``a_b``: ``a`` with x along the path, y to its left, or both negated when
reversing). That is the swing of the paper's controller (eqs. 28-30: 44 mm per m/s^2 measured,
h / g = 44.3 mm in the paper's pose); ZMP shaping leans the arm against it and does better.

Required, at every sample and for both headings: the predicted ZMP ``band + model_margin``
inside every edge of the support polygon, and ``model_margin`` behind the traction front (how
far forward the ZMP may go before the braking wheels slip; core/zmp_shaping.py, docs/zmp.md).
The prediction is linear in the acceleration, so it also gives the largest factor on the plan's
accelerations that keeps the requirement (:attr:`Prediction.scale`).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .controller import ControllerConfig
from .support_polygon import SupportPolygon, support_polygon_from_urdf
from .trajectory import Limits
from .zmp_shaping import traction_front

GRAVITY = 9.81          # [m/s^2]
_SLOW = 1e-6            # [m/s] below this the path's direction is the acceleration's


@dataclass(frozen=True)
class StabilityLimits:
    """What a plan's predicted ZMP must keep (defaults: the controller's band and grip)."""
    polygon: SupportPolygon
    band: float = ControllerConfig.zmp_band                   # [m] the controller's
    # [m] for what the rigid model does not know: the true CoP's least margin came within 12 mm
    # of the prediction's with the default controller, 27 mm with the paper's (docs/...)
    model_margin: float = 0.03
    traction_coefficient: float = ControllerConfig.traction_coefficient   # [-] (0: no front)
    spacing: float = 0.01               # [s] between the plan samples checked

    @classmethod
    def from_model(cls, model, **kwargs) -> StabilityLimits:
        """The polygon from the model's URDF; `kwargs` the other fields."""
        return cls(polygon=support_polygon_from_urdf(model.urdf_text), **kwargs)

    def problems(self) -> list[str]:
        out = []
        for name in ('band', 'model_margin', 'traction_coefficient'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                out.append(f'{name} = {v!r} must be finite and >= 0')
        if not (math.isfinite(self.spacing) and self.spacing > 0):
            out.append(f'spacing = {self.spacing!r} must be finite and > 0')
        return out

    def traction_front(self, com) -> float:
        """[m] base_link x the ZMP may reach before the wheels slip (inf without a front)."""
        x = self.polygon.vertices[:, 0]                     # wheels' axle .. casters'
        return traction_front(float(com[0]), float(com[2]), self.traction_coefficient,
                              float(x.min()), float(x.max()))


@dataclass(frozen=True)
class Prediction:
    """The predicted ZMP's worst point along a plan."""
    margin: float          # [m] least distance to the polygon's edges (> 0 inside)
    traction: float        # [m] least distance behind the traction front (inf: no front)
    time: float            # [s] plan time of the least margin (or traction slack if worse)
    static_margin: float   # [m] the start's COM ground point to the polygon's edges
    scale: float           # [-] largest factor on the accelerations keeping the requirement
    required: float        # [m] band + model_margin (the polygon's); model_margin (the front)
    peak_acceleration: float  # [m/s^2] largest horizontal acceleration sampled
    front: float = math.inf   # [m] base_link x of the traction front (inf: none)

    @property
    def holds(self) -> bool:
        return self.scale >= 1.0

    def describe(self) -> str:
        front = '' if math.isinf(self.traction) else \
            f', {self.traction * 1e3:.1f} mm behind the traction front'
        return (f'predicted ZMP margin {self.margin * 1e3:.1f} mm{front} at '
                f'{self.time:.2f} s (required {self.required * 1e3:.0f} mm)')


def com_in_base(model, arm_positions) -> tuple:
    """The nominal model's COM (x, y, z) [m] in base_link with the arm at `arm_positions`."""
    q = model.configuration((0.0, 0.0, 0.0), [float(x) for x in arm_positions])
    return tuple(float(x) for x in model.center_of_mass(q))


def horizontal_shift(velocity: np.ndarray, acceleration: np.ndarray, com_height: float
                     ) -> np.ndarray:
    """(n, 2) ZMP shift [m] in base_link driving forwards along the path (reversed: minus)."""
    v = np.asarray(velocity, float)[:, :2]
    a = np.asarray(acceleration, float)[:, :2]
    speed = np.linalg.norm(v, axis=1)
    accel = np.linalg.norm(a, axis=1)
    t = np.where((speed > _SLOW)[:, None], v / np.maximum(speed, _SLOW)[:, None],
                 a / np.maximum(accel, 1e-12)[:, None])
    a_t = np.sum(a * t, axis=1)
    a_n = t[:, 0] * a[:, 1] - t[:, 1] * a[:, 0]           # to the path's left
    return -(com_height / GRAVITY) * np.stack([a_t, a_n], axis=1)


def predict(plan, com, limits: StabilityLimits) -> Prediction:
    """The prediction along `plan` (anything with ``duration`` and ``sample_many``) from a
    start with the nominal COM at `com` = (x, y, z) in base_link [m]."""
    c = np.asarray(com, float)
    n = max(2, int(math.ceil(plan.duration / limits.spacing)) + 1)
    ts = np.linspace(0.0, plan.duration, n)
    s = plan.sample_many(ts)
    shift = horizontal_shift(s['linear_velocity'], s['linear_acceleration'], float(c[2]))
    shift = np.concatenate([shift, -shift])                  # forwards and reversed
    times = np.concatenate([ts, ts])
    points = c[None, :2] + shift
    poly = limits.polygon
    edge = poly.edge_distances_many(points)
    margins = edge.min(axis=1)
    front = limits.traction_front(c)
    traction = front - points[:, 0]
    static = poly.edge_distances(c[:2])
    required = limits.band + limits.model_margin
    # the largest factor lam on each shift keeping every constraint: a half-plane
    # e(c) + lam * de >= req bounds lam where de < 0 (e is affine in the point)
    d_edge = edge - static[None, :]
    room = static[None, :] - required
    room_front = front - limits.model_margin - c[0]
    with np.errstate(divide='ignore', invalid='ignore'):
        lam_edges = np.where(d_edge < -1e-15, room / -d_edge, math.inf).min(axis=1)
        lam_front = np.where(shift[:, 0] > 1e-15, room_front / shift[:, 0], math.inf)
    lam = np.minimum(lam_edges, lam_front)
    if np.any(room < 0) or room_front < 0:
        lam = np.minimum(lam, 0.0)            # the start itself is outside the requirement
    worst = np.minimum(margins - required, traction - limits.model_margin)
    i = int(np.argmin(worst))
    accel = np.linalg.norm(np.asarray(s['linear_acceleration'])[:, :2], axis=1)
    return Prediction(margin=float(margins.min()), traction=float(traction.min()),
                      time=float(times[i]), static_margin=float(static.min()),
                      scale=float(max(lam.min(), 0.0)), required=required,
                      peak_acceleration=float(accel.max()), front=float(front))


#: Re-timing: a few plans at most (each lowers the acceleration limit by the prediction's
#: factor, less a little, since the direction of the worst sample may change with the timing).
RETIME_ATTEMPTS = 6
RETIME_BACKOFF = 0.98


def retime(replan: Callable[[Limits], Any], limits: Limits, first, com,
           stability: StabilityLimits) -> tuple[Any, Prediction, Limits]:
    """The plan with the linear acceleration limit lowered until its prediction holds:
    (plan, its prediction, the limits used). `replan` plans with given limits (and may raise
    InfeasibleTiming for a timed goal); `first` is the plan with `limits`. Returns the last
    plan tried when none holds within RETIME_ATTEMPTS (the caller decides)."""
    plan, pred, used = first, predict(first, com, stability), limits
    for _ in range(RETIME_ATTEMPTS):
        if pred.holds or pred.scale <= 0:
            break
        accel = used.linear_acceleration * min(pred.scale, 1.0) * RETIME_BACKOFF
        used = replace(used, linear_acceleration=accel)
        plan = replan(used)
        pred = predict(plan, com, stability)
    return plan, pred, used
