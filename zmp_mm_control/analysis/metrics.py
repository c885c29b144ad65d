"""The paper's metrics from a recorded run, beside the paper's numbers.

    from zmp_mm_control.analysis.arrays import load_run
    from zmp_mm_control.analysis.metrics import Settings, compute_metrics, format_table
    run = load_run('bags/run1')
    result = compute_metrics(run, Settings(zmp_des=(0.2, 0.0)))
    result['ee_position_error_accel_max'].value      # [mm]
    print(format_table([result]))
    json.dumps(result.to_dict())

Definitions (every error against the plant's ground truth, never the controller's belief;
every pairing at equal header stamps, no interpolation):

- **Phases** come from the reference acceleration: *accelerating* where
  ``|a_ref| > accel_threshold``; *constant velocity* where ``|a_ref| <= accel_threshold`` and
  at least ``settle_time`` after the end of the last accelerating sample (the error's transient
  is not a constant-velocity error); *acceleration peaks* where
  ``|a_ref| >= peak_fraction * max |a_ref|``.
- **End-effector position error** ``|p_gt - p_ref|`` [mm], ``p_gt`` from
  ``/ground_truth/ee_pose`` and ``p_ref`` from ``/reference`` at the same stamp.
- **End-effector velocity error** ``|v_gt - v_ref|`` [m/s]; ``v_gt`` is the time derivative of the
  ground-truth positions by central differences on their own stamps
  (:func:`~zmp_mm_control.analysis.arrays.time_derivative`): the plant publishes no end-effector
  twist, and ``/odom`` holds the base's twist only. At 1 kHz the difference's own error is
  ``|jerk| dt^2 / 6``, negligible.
- **ZMP** in ``base_link``: the true ZMP is the ground-truth centre of pressure
  (``/ground_truth/cop``, ``odom``) moved into ``base_link`` with ``/odom``'s pose of the same
  stamp; the estimate is ``/zmp`` (DOB) and ``/zmp/classic``. ZMP_x error = ``zmp_x - ZMP_des_x``
  [mm] of the true ZMP (``zmp_x_error_*``) and of the DOB estimate the paper plots in fig. 10
  (``zmp_estimate_x_error_*``).
- **ZMP angle** ``atan2(zmp_y, zmp_x)`` [rad]; its deviation is from ``atan2(ZMP_des)`` (0 for a
  ZMP_des on the x-axis).
- **Base velocity error** ``|v_odom - v0_cmd|`` [m/s]: ``/odom`` twist linear.x (base frame)
  against ``/controller/base_command`` linear.x; the yaw rate alike [rad/s].
- **ZMP estimate error** ``|zmp_est_xy - cop_base_xy|`` [mm], DOB and classic.
- **Stability**: the minimum of ``margin`` [mm] (and ``force_angle``, as published) of
  ``/stability``; **tipped**: ``/plant/status`` said ``tipped: true`` at least once.

A metric whose topics are missing (or hold no common stamp, or no sample in its phase) is
``available=False`` with the reason; nothing raises.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from .arrays import TOPICS, Run, Series, match, odom_to_base, time_derivative


@dataclass(frozen=True)
class Settings:
    """What the metrics depend on besides the bag (all recorded in the JSON)."""
    zmp_des: tuple[float, float] = (0.2, 0.0)   # [m] desired ZMP in base_link (x, y)
    accel_threshold: float = 0.05    # [m/s^2] |a_ref| above this: an acceleration phase
    settle_time: float = 0.1         # [s] guard around acceleration phases: not constant vel.
    peak_fraction: float = 0.8       # |a_ref| >= this * max |a_ref|: an acceleration peak [-]
    t_from: float | None = None      # [s] from the run's first stamp; None: after that stamp
    t_to: float | None = None        # [s] from the run's first stamp; None: to the end
    compare_with_paper: bool | None = None   # None: only for the paper scenario (bag metadata)
    base_command_is_eq28: bool = False       # the run used eqs. 28-30 (--no-shaping): the
                                             # base command is eq. 28's v0_cmd (fig. 12)

    def __post_init__(self):
        if len(self.zmp_des) != 2 or not all(math.isfinite(v) for v in self.zmp_des):
            raise ValueError(f'zmp_des should be two finite numbers [m], it is {self.zmp_des!r}')
        if not (self.accel_threshold > 0):
            raise ValueError(f'accel_threshold should be > 0 [m/s^2], it is '
                             f'{self.accel_threshold}')
        if not (self.settle_time >= 0):
            raise ValueError(f'settle_time should be >= 0 [s], it is {self.settle_time}')
        if not (0 < self.peak_fraction <= 1):
            raise ValueError(f'peak_fraction should be in (0, 1], it is {self.peak_fraction}')
        for name in ('t_from', 't_to'):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f'{name} should be a time >= 0 [s] from the run\'s first '
                                 f'stamp, it is {v}')
        if self.t_from is not None and self.t_to is not None and self.t_to <= self.t_from:
            raise ValueError(f't_to ({self.t_to} s) should be after t_from ({self.t_from} s)')


# -- paper's numbers (EQUATIONS.md, "Simulation set-up and reported results") ------------------
@dataclass(frozen=True)
class PaperValue:
    text: str                      # as the paper says it
    bound: float | None = None     # an upper bound we can check against, in the metric's unit
    figure: str = ''


PAPER = {
    'ee_position_error_accel_max': PaperValue('< 1 mm', 1.0, 'fig. 7'),
    'ee_position_error_const_max': PaperValue('~0 mm', None, 'fig. 7'),
    'ee_position_error_const_rms': PaperValue('~0 mm', None, 'fig. 7'),
    'ee_velocity_error_accel_max': PaperValue('<= 0.01 m/s', 0.01, 'fig. 8'),
    'ee_velocity_error_const_max': PaperValue('~0 m/s', None, 'fig. 8'),
    'ee_velocity_error_const_rms': PaperValue('~0 m/s', None, 'fig. 8'),
    'zmp_x_error_peak_max': PaperValue('< 5 mm at 1 m/s^2 peaks', 5.0, 'fig. 10b'),
    'zmp_x_error_const_max': PaperValue('~0 mm', None, 'fig. 10b'),
    'zmp_x_error_const_rms': PaperValue('~0 mm', None, 'fig. 10b'),
    'zmp_estimate_x_error_peak_max': PaperValue('< 5 mm at 1 m/s^2 peaks', 5.0, 'fig. 10b'),
    'zmp_estimate_x_error_const_max': PaperValue('~0 mm', None, 'fig. 10b'),
    'zmp_x_error_guard_max': PaperValue('~0 mm', None, 'fig. 10b'),
    'zmp_x_error_moving_max': PaperValue('< 5 mm at the peaks, ~0 elsewhere', None, 'fig. 10b'),
    'zmp_estimate_x_error_guard_max': PaperValue('~0 mm', None, 'fig. 10b'),
    'zmp_estimate_x_error_moving_max': PaperValue('< 5 mm at the peaks, ~0 elsewhere', None,
                                                  'fig. 10b'),
    'zmp_angle_deviation_max': PaperValue('~0.01 rad', None, 'fig. 11'),
    'zmp_estimate_angle_deviation_max': PaperValue('~0.01 rad', None, 'fig. 11'),
    'base_velocity_error_max': PaperValue('< 0.051 m/s (vs eq. 28 v0_cmd)', 0.051, 'fig. 12b'),
}


@dataclass
class Metric:
    """One number of the table; ``value`` None when unavailable (``reason`` says why)."""
    key: str
    label: str
    unit: str
    value: float | bool | None = None
    reason: str = ''
    samples: int = 0
    details: dict = field(default_factory=dict)
    paper_applies: bool = True     # False: the paper's number is of another quantity

    @property
    def available(self) -> bool:
        return self.value is not None

    @property
    def paper(self) -> PaperValue | None:
        return PAPER.get(self.key) if self.paper_applies else None

    @property
    def within_paper(self) -> bool | None:
        """value <= the paper's bound (None: no bound, or no value)."""
        p = self.paper
        if p is None or p.bound is None or not isinstance(self.value, float):
            return None
        return bool(self.value <= p.bound)

    def to_dict(self, compare_with_paper: bool = True) -> dict:
        p = self.paper if compare_with_paper else None
        return {'label': self.label, 'unit': self.unit, 'value': self.value,
                'available': self.available, 'reason': self.reason, 'samples': self.samples,
                'paper': None if p is None else {'text': p.text, 'bound': p.bound,
                                                 'figure': p.figure},
                'within_paper': self.within_paper if compare_with_paper else None,
                'details': self.details}


@dataclass
class MetricSet:
    """The metrics of one run, in table order."""
    run_name: str
    bag: str
    settings: Settings
    metrics: dict[str, Metric]
    warnings: list[str]
    truncated: bool
    duration_s: float
    compare_with_paper: bool = True     # the paper's numbers mean something for this run
    scenario: str = ''                  # from the bag's metadata ('' unknown)
    window_s: tuple = (None, None)      # [s] from the run's first stamp, as analysed

    def __getitem__(self, key: str) -> Metric:
        return self.metrics[key]

    def __iter__(self):
        return iter(self.metrics.values())

    def to_dict(self) -> dict:
        return {'run': self.run_name, 'bag': self.bag, 'settings': asdict(self.settings),
                'scenario': self.scenario, 'compare_with_paper': self.compare_with_paper,
                'window_s': list(self.window_s),
                'truncated': self.truncated, 'duration_s': self.duration_s,
                'warnings': list(self.warnings),
                'metrics': {k: m.to_dict(self.compare_with_paper)
                            for k, m in self.metrics.items()}}


# -- derived, aligned arrays (shared by metrics and figures) ------------------------------------
@dataclass
class Tracking:
    """End-effector reference and ground truth at their common stamps (odom)."""
    t_ns: np.ndarray
    ref_position: np.ndarray        # (N,3) [m]
    ref_velocity: np.ndarray        # (N,3) [m/s]
    ref_acceleration: np.ndarray    # (N,3) [m/s^2]
    position: np.ndarray            # (N,3) [m] ground truth
    velocity: np.ndarray            # (N,3) [m/s] ground truth, central differences
    accelerating: np.ndarray        # (N,) bool
    constant: np.ndarray            # (N,) bool
    peak: np.ndarray                # (N,) bool
    guard: np.ndarray | None = None         # (N,) bool
    ref_orientation: np.ndarray | None = None   # (N,4) [x y z w]
    orientation: np.ndarray | None = None       # (N,4) ground truth

    @property
    def moving(self) -> np.ndarray:
        """(N,) bool: every phase of the motion (accelerating, guard, constant velocity)."""
        guard = self.guard if self.guard is not None else np.zeros_like(self.constant)
        return self.accelerating | guard | self.constant

    @property
    def orientation_error(self) -> np.ndarray | None:
        """(N,) [rad] angle of the rotation from the reference to the ground-truth tool
        orientation (None without both)."""
        if self.ref_orientation is None or self.orientation is None:
            return None
        return quaternion_angle(self.ref_orientation, self.orientation)

    @property
    def position_error(self) -> np.ndarray:
        """(N,3) [m] ground truth - reference."""
        return self.position - self.ref_position

    @property
    def velocity_error(self) -> np.ndarray:
        """(N,3) [m/s] ground truth - reference."""
        return self.velocity - self.ref_velocity


@dataclass
class PlanarSeries:
    """Stamped points in base_link (the ZMPs, the COM)."""
    t_ns: np.ndarray
    position: np.ndarray            # (N,3) [m] base_link
    source: str                     # the topic(s) it comes from


@dataclass
class Phases:
    """Phase masks on the reference's stamps."""
    t_ns: np.ndarray
    accel_norm: np.ndarray          # (N,) [m/s^2] |a_ref|
    accelerating: np.ndarray
    constant: np.ndarray
    peak: np.ndarray
    guard: np.ndarray               # within settle_time of an accelerating sample, not in it

    @property
    def moving(self) -> np.ndarray:
        return self.accelerating | self.guard | self.constant

    def on(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(known, accelerating, constant, peak) masks at stamps ``t_ns`` (exact stamps only)."""
        return self.masks(t_ns)[:4]

    def masks(self, t_ns: np.ndarray) -> tuple[np.ndarray, ...]:
        """(known, accelerating, constant, peak, guard, moving) masks at stamps ``t_ns``."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        if not len(self.t_ns):
            z = np.zeros(len(t_ns), dtype=bool)
            return z, z, z, z, z, z
        idx = np.clip(np.searchsorted(self.t_ns, t_ns), 0, len(self.t_ns) - 1)
        known = self.t_ns[idx] == t_ns
        return (known, known & self.accelerating[idx], known & self.constant[idx],
                known & self.peak[idx], known & self.guard[idx], known & self.moving[idx])


@dataclass
class Derived:
    """What the metrics and figures are computed from; None members are unavailable."""
    run: Run
    settings: Settings
    phases: Phases | None = None
    tracking: Tracking | None = None
    zmp_true: PlanarSeries | None = None      # ground-truth CoP in base_link
    zmp_dob: PlanarSeries | None = None
    zmp_classic: PlanarSeries | None = None
    com: PlanarSeries | None = None
    base_t_ns: np.ndarray | None = None       # common stamps of /odom and base_command
    base_v_cmd: np.ndarray | None = None      # [m/s]
    base_v: np.ndarray | None = None          # [m/s] odom twist linear.x (base_link)
    base_w_cmd: np.ndarray | None = None      # [rad/s]
    base_w: np.ndarray | None = None          # [rad/s]
    polygon: np.ndarray | None = None         # (M,3) [m] base_link, the last one published
    reasons: dict[str, str] = field(default_factory=dict)
    origin_ns: int | None = None              # [ns] the whole run's first stamp (time 0)
    base_path: Series | None = None           # /odom in the window (pose in odom)

    @property
    def t0_ns(self) -> int:
        return self.run.t0_ns if self.origin_ns is None else self.origin_ns


def _missing(run: Run, *attrs: str) -> str:
    absent = [TOPICS[a] for a in attrs if getattr(run, a) is None]
    return ('not recorded (or empty): ' + ', '.join(absent)) if absent else ''


MOVING_SPEED = 1e-3     # [m/s] |v_ref| above this: the reference moves (constant velocity)


def quaternion_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """(N,) [rad] angle of the rotation between (N,4) quaternions [x y z w] (normalised)."""
    q1, q2 = np.asarray(q1, np.float64), np.asarray(q2, np.float64)
    dot = np.abs(np.sum(q1 * q2, axis=1)) / (np.linalg.norm(q1, axis=1) *
                                              np.linalg.norm(q2, axis=1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def polygon_margin(points_xy: np.ndarray, vertices_xy: np.ndarray) -> np.ndarray:
    """(N,) [m] signed distance of points to a convex polygon's nearest edge (> 0 inside);
    the vertices in either winding."""
    v = np.asarray(vertices_xy, np.float64)[:, :2]
    p = np.asarray(points_xy, np.float64)[:, :2]
    area = 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    if area < 0:
        v = v[::-1]
    a, b = v, np.roll(v, -1, axis=0)
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    # inward normal of a counter-clockwise edge: (-ey, ex)
    normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / length[:, None]
    return np.einsum('nkj,kj->nk', p[:, None, :] - a[None, :, :], normal).min(axis=1)


def window_run(run: Run, settings: Settings) -> Run:
    """The run cut to the analysis window: ``[t0 + t_from, t0 + t_to]`` of its first stamp t0;
    without ``t_from`` every sample after t0 (the start-up sample at t = 0, before any motion
    and before the observer has an acceleration, is not part of what is measured). The
    latched support polygon is kept whole."""
    t0 = run.t0_ns
    lo = None if settings.t_from is None else t0 + int(round(settings.t_from * 1e9))
    hi = None if settings.t_to is None else t0 + int(round(settings.t_to * 1e9))
    series = {}
    for topic, s in run.series.items():
        if topic == TOPICS['support_polygon']:
            series[topic] = s
            continue
        keep = (s.t_ns > t0) if lo is None else (s.t_ns >= lo)
        if hi is not None:
            keep &= s.t_ns <= hi
        cut = s.take(keep)
        cut.duplicates = s.duplicates
        series[topic] = cut
    return replace(run, series=series, warnings=list(run.warnings))


def phases_of(reference: Series, settings: Settings) -> Phases:
    acc = np.linalg.norm(reference.acceleration, axis=1)
    acc = np.where(np.isfinite(acc), acc, 0.0)
    accelerating = acc > settings.accel_threshold
    t = reference.t_ns
    settle = int(round(settings.settle_time * 1e9))        # [ns], exact integer comparisons
    big = np.iinfo(np.int64).max // 4
    # constant velocity: at least settle_time away from every accelerating sample, both sides
    last = np.maximum.accumulate(np.where(accelerating, t, -big)) if t.size else t
    next_ = np.minimum.accumulate(np.where(accelerating, t, big)[::-1])[::-1] if t.size else t
    far = ((t - last) >= settle) & ((next_ - t) >= settle)
    speed = np.linalg.norm(reference.velocity, axis=1)
    moving = np.where(np.isfinite(speed), speed, 0.0) > MOVING_SPEED
    constant = ~accelerating & far & moving
    guard = ~accelerating & ~far
    amax = float(acc.max()) if acc.size else 0.0
    peak = accelerating & (acc >= settings.peak_fraction * amax) if amax > 0 else \
        np.zeros_like(accelerating)
    return Phases(reference.t_ns, acc, accelerating, constant, peak, guard)


def derive(run: Run, settings: Settings = Settings()) -> Derived:
    """Align the run's topics for the metrics and figures (see the module docstring), in the
    analysis window (``window_run``); the phases come from the whole reference, so a guard
    window that begins before the window's start is still one."""
    whole = run
    run = window_run(whole, settings)
    d = Derived(run, settings, origin_ns=whole.t0_ns)
    ref, gt = run.reference, run.ee_ground_truth
    if whole.reference is not None:
        d.phases = phases_of(whole.reference, settings)
    if ref is None or gt is None:
        d.reasons['tracking'] = _missing(run, 'reference', 'ee_ground_truth')
    else:
        gt_velocity = time_derivative(gt.t, gt.position)
        ir, ig = match(ref, gt)
        if len(ir) == 0:
            d.reasons['tracking'] = ('/reference and /ground_truth/ee_pose share no stamp '
                                     '(they are compared at equal stamps only)')
        else:
            _, acc, const, peak, guard, _ = d.phases.masks(ref.t_ns[ir])
            ref_q = ref.fields.get('orientation')
            gt_q = gt.fields.get('orientation')
            d.tracking = Tracking(ref.t_ns[ir], ref.position[ir], ref.velocity[ir],
                                  ref.acceleration[ir], gt.position[ig], gt_velocity[ig],
                                  acc, const, peak, guard,
                                  None if ref_q is None else ref_q[ir],
                                  None if gt_q is None else gt_q[ig])
    cop, odom = run.cop, run.odom
    if cop is None or odom is None:
        d.reasons['zmp_true'] = _missing(run, 'cop', 'odom')
    else:
        ic, io = match(cop, odom)
        if len(ic) == 0:
            d.reasons['zmp_true'] = '/ground_truth/cop and /odom share no stamp'
        else:
            points = cop.position[ic]
            if cop.frame_id in ('', 'odom'):
                points = odom_to_base(points, odom.position[io], odom.orientation[io])
            elif cop.frame_id != 'base_link':
                run.warnings.append(f"/ground_truth/cop is in frame '{cop.frame_id}'; treated "
                                    f'as odom')
                points = odom_to_base(points, odom.position[io], odom.orientation[io])
            d.zmp_true = PlanarSeries(cop.t_ns[ic], points, '/ground_truth/cop in base_link')
    for attr, topic_attr in (('zmp_dob', 'zmp'), ('zmp_classic', 'zmp_classic'), ('com', 'com')):
        s = getattr(run, topic_attr)
        if s is None:
            d.reasons[attr] = _missing(run, topic_attr)
        else:
            setattr(d, attr, PlanarSeries(s.t_ns, s.position, TOPICS[topic_attr]))
    cmd = run.base_command
    if cmd is None or odom is None:
        d.reasons['base'] = _missing(run, 'base_command', 'odom')
    else:
        io, ic = match(odom, cmd)
        if len(io) == 0:
            d.reasons['base'] = '/odom and /controller/base_command share no stamp'
        else:
            d.base_t_ns = odom.t_ns[io]
            d.base_v, d.base_w = odom.linear[io, 0], odom.angular[io, 2]
            d.base_v_cmd, d.base_w_cmd = cmd.linear[ic, 0], cmd.angular[ic, 2]
    if odom is not None:
        d.base_path = odom
    poly = run.support_polygon
    if poly is None:
        d.reasons['polygon'] = _missing(run, 'support_polygon')
    else:
        d.polygon = poly.vertices[-1]
    return d


# -- the metrics ---------------------------------------------------------------------------
def _stat(key, label, unit, values, mask=None, kind='max', scale=1.0, reason_empty=''):
    values = np.asarray(values, dtype=np.float64)
    if mask is not None:
        values = values[mask]
    values = values[np.isfinite(values)]
    m = Metric(key, label, unit, samples=int(values.size))
    if values.size == 0:
        m.reason = reason_empty or 'no sample'
        return m
    if kind == 'max':
        m.value = float(np.max(np.abs(values)) * scale)
    elif kind == 'rms':
        m.value = float(np.sqrt(np.mean(values ** 2)) * scale)
    elif kind == 'min':
        m.value = float(np.min(values) * scale)
    return m


def speed_scaling_series(run: Run) -> tuple[np.ndarray, np.ndarray, list[str]] | None:
    """(stamps [ns], f [-], reasons) of /controller/status while a plan executes, or None."""
    st = run.controller_status
    if st is None:
        return None
    f, state, why = (st.status_value(k) for k in ('speed_scaling', 'plan_state',
                                                   'scaling_reason'))
    keep = [i for i, (v, s) in enumerate(zip(f, state, strict=True))
            if v is not None and s == 'executing']
    if not keep:
        return None
    return (st.t_ns[keep], np.array([float(f[i]) for i in keep]),
            [why[i] or 'none' for i in keep])


def speed_scaling_metrics(run: Run) -> list[Metric]:
    """The least speed-scaling factor while a plan executed, and the time lost to it (the
    controller's time_lost at the end of each plan, summed)."""
    series = speed_scaling_series(run)
    if series is None:
        reason = (_missing(run, 'controller_status')
                  or '/controller/status reports no executing plan')
        return [_unavailable('speed_scaling_min', 'Speed scaling, least while executing', '-',
                             reason),
                _unavailable('time_lost', 'Time lost to speed scaling', 's', reason)]
    _, f, why = series
    m = Metric('speed_scaling_min', 'Speed scaling, least while executing', '-',
               float(f.min()), samples=int(f.size))
    reasons = sorted({w for w in why if w != 'none'})
    if reasons:
        m.details['reasons'] = ', '.join(reasons)
    st = run.controller_status
    lost, starts = {}, st.status_value('plan_start')
    for start, value in zip(starts, st.status_value('time_lost'), strict=False):
        if start and value is not None:
            lost[start] = float(value)
    return [m, Metric('time_lost', 'Time lost to speed scaling', 's', float(sum(lost.values())),
                      samples=len(lost))]


def prediction_metric(run: Run) -> Metric:
    """The least ZMP margin the generator predicted for the goals it accepted (nominal model,
    core/zmp_prediction.py; its belief before the run, beside the true CoP's)."""
    key, label = 'predicted_margin_min', 'Stability margin the generator predicted, min'
    st = run.trajectory_status
    if st is None:
        return _unavailable(key, label, 'mm', _missing(run, 'trajectory_status'))
    accepted = [i for i, s in enumerate(st.status_value('state')) if s == 'accepted']
    margins = [float(v) for i in accepted
               if (v := st.status_value('predicted_margin')[i]) is not None]
    if not margins:
        return _unavailable(key, label, 'mm', 'no accepted goal carries a predicted_margin '
                            '(stability.check off?)')
    m = Metric(key, label, 'mm', min(margins) * 1000.0, samples=len(margins),
               paper_applies=False)
    retimed = sorted({float(v) for i in accepted
                      if (v := st.status_value('retimed_acceleration')[i]) is not None})
    if retimed:
        m.details['retimed_acceleration'] = ', '.join(f'{a:.3g} m/s^2' for a in retimed)
    return m


def _unavailable(key, label, unit, reason) -> Metric:
    return Metric(key, label, unit, None, reason or 'unavailable')


def compute_metrics(run: Run, settings: Settings = Settings(),
                    derived: Derived | None = None) -> MetricSet:
    """Every metric of the table for one run (see the module docstring)."""
    d = derived if derived is not None else derive(run, settings)
    whole, run = run, d.run
    out: dict[str, Metric] = {}

    def add(m: Metric):
        out[m.key] = m

    # end-effector tracking
    tr = d.tracking
    ee_rows = [
        ('ee_position_error_accel_max', 'EE position error, max accelerating', 'mm', 'pos',
         'accelerating', 'max'),
        ('ee_position_error_const_max', 'EE position error, max constant velocity', 'mm', 'pos',
         'constant', 'max'),
        ('ee_position_error_const_rms', 'EE position error, RMS constant velocity', 'mm', 'pos',
         'constant', 'rms'),
        ('ee_velocity_error_accel_max', 'EE velocity error, max accelerating', 'm/s', 'vel',
         'accelerating', 'max'),
        ('ee_velocity_error_const_max', 'EE velocity error, max constant velocity', 'm/s', 'vel',
         'constant', 'max'),
        ('ee_velocity_error_const_rms', 'EE velocity error, RMS constant velocity', 'm/s', 'vel',
         'constant', 'rms'),
        ('ee_position_error_moving_max', 'EE position error, max while moving (every phase)',
         'mm', 'pos', 'moving', 'max'),
        ('ee_velocity_error_moving_max', 'EE velocity error, max while moving (every phase)',
         'm/s', 'vel', 'moving', 'max'),
    ]
    for key, label, unit, which, phase, kind in ee_rows:
        if tr is None:
            add(_unavailable(key, label, unit, d.reasons.get('tracking')))
            continue
        err = tr.position_error if which == 'pos' else tr.velocity_error
        scale = 1000.0 if which == 'pos' else 1.0
        mask = getattr(tr, phase)
        if which == 'vel':    # the window's edge samples are one-sided differences
            mask = mask.copy()
            mask[[0, -1]] = False
        m = _stat(key, label, unit, np.linalg.norm(err, axis=1), mask, kind, scale,
                  f'no {phase} sample (|a_ref| threshold {settings.accel_threshold} m/s^2)')
        if m.available:
            axis = np.abs(err[mask]) * scale
            m.details['per_axis_max'] = dict(zip('xyz', map(float, np.nanmax(axis, axis=0)),
                                                 strict=False))
            if kind == 'max':
                i = np.flatnonzero(mask)[int(np.nanargmax(np.linalg.norm(err[mask], axis=1)))]
                m.details['at_s'] = float((tr.t_ns[i] - d.t0_ns) * 1e-9)
        add(m)

    for key, label, phase in (
            ('ee_orientation_error_accel_max', 'EE orientation error, max accelerating',
             'accelerating'),
            ('ee_orientation_error_const_max', 'EE orientation error, max constant velocity',
             'constant'),
            ('ee_orientation_error_moving_max', 'EE orientation error, max while moving',
             'moving')):
        ori = None if tr is None else tr.orientation_error
        if ori is None:
            add(_unavailable(key, label, 'mrad', d.reasons.get('tracking') or
                             'no orientation in /reference or /ground_truth/ee_pose'))
            continue
        m = _stat(key, label, 'mrad', ori, getattr(tr, phase), 'max', 1000.0,
                  f'no {phase} sample')
        if m.available:
            mask = getattr(tr, phase)
            i = np.flatnonzero(mask)[int(np.nanargmax(ori[mask]))]
            m.details['at_s'] = float((tr.t_ns[i] - d.t0_ns) * 1e-9)
        add(m)

    # ZMP_x error against ZMP_des, the true ZMP (CoP) and the DOB estimate
    zx_des, zy_des = settings.zmp_des
    angle_des = math.atan2(zy_des, zx_des)
    for prefix, src, what in (('zmp_x_error', d.zmp_true, 'zmp_true'),
                              ('zmp_estimate_x_error', d.zmp_dob, 'zmp_dob')):
        name = 'true ZMP (CoP)' if what == 'zmp_true' else 'ZMP estimate (DOB)'
        rows = [('peak_max', f'ZMP_x error, {name}, max at accel. peaks', 'peak', 'max'),
                ('accel_max', f'ZMP_x error, {name}, max accelerating', 'accelerating', 'max'),
                ('const_max', f'ZMP_x error, {name}, max constant velocity', 'constant', 'max'),
                ('const_rms', f'ZMP_x error, {name}, RMS constant velocity', 'constant', 'rms'),
                ('guard_max', f'ZMP_x error, {name}, max {settings.settle_time:g} s around '
                 'the pulses', 'guard', 'max'),
                ('moving_max', f'ZMP_x error, {name}, max while moving (every phase)', 'moving',
                 'max')]
        for suffix, label, phase, kind in rows:
            key = f'{prefix}_{suffix}'
            if src is None:
                add(_unavailable(key, label, 'mm', d.reasons.get(what)))
                continue
            if d.phases is None:
                add(_unavailable(key, label, 'mm', 'no /reference: phases unknown'))
                continue
            masks = dict(zip(('known', 'accelerating', 'constant', 'peak', 'guard', 'moving'),
                             d.phases.masks(src.t_ns), strict=False))
            err = src.position[:, 0] - zx_des
            m = _stat(key, label, 'mm', err, masks[phase], kind, 1000.0,
                      f'no {phase} sample at a /reference stamp')
            if m.available and kind == 'max':
                i = np.flatnonzero(masks[phase])[int(np.nanargmax(np.abs(err[masks[phase]])))]
                m.details['at_s'] = float((src.t_ns[i] - d.t0_ns) * 1e-9)
            add(m)
    for key, src, what, label in (
            ('zmp_angle_deviation_max', d.zmp_true, 'zmp_true',
             'ZMP angle from x_base, true ZMP, max deviation'),
            ('zmp_estimate_angle_deviation_max', d.zmp_dob, 'zmp_dob',
             'ZMP angle from x_base, estimate (DOB), max deviation')):
        if src is None:
            add(_unavailable(key, label, 'rad', d.reasons.get(what)))
            continue
        angle = np.arctan2(src.position[:, 1], src.position[:, 0])
        dev = np.angle(np.exp(1j * (angle - angle_des)))
        m = _stat(key, label, 'rad', dev, None, 'max')
        if m.available:
            m.details['rms'] = float(np.sqrt(np.nanmean(dev ** 2)))
            m.details['desired_rad'] = angle_des
            i = int(np.nanargmax(np.abs(dev)))
            m.details['at_s'] = float((src.t_ns[i] - d.t0_ns) * 1e-9)
        add(m)
        moving_key = key.replace('_max', '_moving_max')
        moving_label = label.replace('max deviation', 'max deviation while moving')
        if d.phases is None:
            add(_unavailable(moving_key, moving_label, 'rad', 'no /reference: phases unknown'))
        else:
            add(_stat(moving_key, moving_label, 'rad', dev, d.phases.masks(src.t_ns)[5], 'max',
                      reason_empty='no moving sample at a /reference stamp'))

    # base velocity: against eq. 28's v0_cmd only when that is the command the base followed
    what = ('eq. 28 v0_cmd' if settings.base_command_is_eq28 else
            'the command followed (/controller/base_command; not eq. 28 with the ZMP shaping)')
    for key, label, unit, kind, which in (
            ('base_velocity_error_max', f'Base velocity error vs {what}, max', 'm/s', 'max',
             'v'),
            ('base_velocity_error_rms', 'Base velocity error, RMS', 'm/s', 'rms', 'v'),
            ('base_yaw_rate_error_max', 'Base yaw-rate error |psi0dot - cmd|, max', 'rad/s',
             'max', 'w')):
        if d.base_t_ns is None:
            add(_unavailable(key, label, unit, d.reasons.get('base')))
            continue
        err = d.base_v - d.base_v_cmd if which == 'v' else d.base_w - d.base_w_cmd
        m = _stat(key, label, unit, err, None, kind)
        m.paper_applies = settings.base_command_is_eq28
        add(m)

    # ZMP estimates against the ground-truth CoP (every sample of the window; while moving)
    for name, src, what in (('dob', d.zmp_dob, 'zmp_dob'), ('classic', d.zmp_classic,
                                                          'zmp_classic')):
        for kind, suffix, text in (('max', 'max', 'max'), ('rms', 'rms', 'RMS'),
                                   ('max', 'moving_max', 'max while moving')):
            key = f'zmp_{name}_vs_cop_{suffix}'
            label = (f"ZMP estimate ({'DOB' if name == 'dob' else 'classic'}) vs true CoP, "
                     f"{text} |error_xy|")
            if src is None or d.zmp_true is None:
                add(_unavailable(key, label, 'mm', d.reasons.get(what) or
                                 d.reasons.get('zmp_true')))
                continue
            _, ie, it = np.intersect1d(src.t_ns, d.zmp_true.t_ns, assume_unique=True,
                                       return_indices=True)
            if len(ie) == 0:
                add(_unavailable(key, label, 'mm', f'{src.source} and the true ZMP share no '
                                 f'stamp'))
                continue
            e = src.position[ie, :2] - d.zmp_true.position[it, :2]
            mask = None
            if suffix == 'moving_max':
                if d.phases is None:
                    add(_unavailable(key, label, 'mm', 'no /reference: phases unknown'))
                    continue
                mask = d.phases.masks(src.t_ns[ie])[5]
            norm = np.linalg.norm(e, axis=1)
            m = _stat(key, label, 'mm', norm, mask, kind, 1000.0)
            if m.available and kind == 'max':
                sel = np.ones(len(norm), bool) if mask is None else mask
                i = np.flatnonzero(sel)[int(np.nanargmax(norm[sel]))]
                m.details['at_s'] = float((src.t_ns[ie][i] - d.t0_ns) * 1e-9)
                if suffix == 'max':
                    m.details['mean_error_xy_mm'] = [float(v) for v in np.mean(e, axis=0) * 1000]
            add(m)

    # stability: the true CoP's margin (ground truth), then the observer's (its belief)
    label = 'Stability margin of the true CoP, min'
    if d.zmp_true is None or d.polygon is None or not len(d.polygon):
        add(_unavailable('true_cop_margin_min', label, 'mm', d.reasons.get('zmp_true') or
                         d.reasons.get('polygon')))
    else:
        margin = polygon_margin(d.zmp_true.position, d.polygon)
        m = _stat('true_cop_margin_min', label, 'mm', margin, None, 'min', 1000.0)
        if m.available:
            ok = np.isfinite(margin)
            i = np.flatnonzero(ok)[int(np.argmin(margin[ok]))]
            m.details['at_s'] = float((d.zmp_true.t_ns[i] - d.t0_ns) * 1e-9)
        add(m)
    add(prediction_metric(whole))     # the goals accepted, also before the window
    st = run.stability
    margin = st.value('margin') if st is not None else None
    label = "Stability margin of the estimate (/stability: the observer's /zmp), min"
    if margin is None or not np.isfinite(margin).any():
        add(_unavailable('stability_margin_min', label, 'mm',
                         _missing(run, 'stability') or "/stability carries no 'margin'"))
    else:
        m = _stat('stability_margin_min', label, 'mm', margin, None, 'min', 1000.0)
        ok = np.isfinite(margin)
        i = np.flatnonzero(ok)[int(np.argmin(margin[ok]))]
        m.details['at_s'] = float((st.t_ns[i] - d.t0_ns) * 1e-9)
        edge = st.value('least_stable_edge')
        if edge is not None and np.isfinite(edge[i]):
            m.details['least_stable_edge'] = float(edge[i])
        add(m)
    fa = st.value('force_angle') if st is not None else None
    if fa is None or not np.isfinite(fa).any():
        add(_unavailable('force_angle_min', 'Force-angle measure, min', 'rad N m',
                         _missing(run, 'stability') or "/stability carries no 'force_angle'"))
    else:
        add(_stat('force_angle_min', 'Force-angle measure, min', 'rad N m', fa, None,
                  'min'))

    ps = run.plant_status
    if ps is None:
        add(_unavailable('tipped', 'Tipped over', 'yes/no', _missing(run, 'plant_status')))
    else:
        values = [None if v is None else v.strip().lower() for v in ps.status_value('tipped')]
        said = [i for i, v in enumerate(values) if v is not None]
        if not said:
            add(_unavailable('tipped', 'Tipped over', 'yes/no',
                             "/plant/status carries no 'tipped' key"))
        else:
            tipped = [i for i in said if values[i] == 'true']
            m = Metric('tipped', 'Tipped over', 'yes/no', bool(tipped), samples=len(said))
            if tipped:
                m.details['first_at_s'] = float((ps.t_ns[tipped[0]] - d.t0_ns) * 1e-9)
            add(m)

    for m in speed_scaling_metrics(run):
        add(m)

    duration = (whole.end_ns - whole.t0_ns) * 1e-9 if whole.series else 0.0
    scenario = getattr(whole, 'scenario', '') or ''
    compare = settings.compare_with_paper
    if compare is None:
        compare = scenario == 'paper'
    lo = (run.t0_ns - d.t0_ns) * 1e-9 if run.series else None
    hi = (run.end_ns - d.t0_ns) * 1e-9 if run.series else None
    return MetricSet(whole.name, str(whole.path), settings, out, list(whole.warnings),
                     whole.truncated, float(duration), bool(compare), scenario, (lo, hi))


# -- the table -------------------------------------------------------------------------------
def _fmt(m: Metric) -> str:
    if m.value is None:
        return 'n/a'
    if isinstance(m.value, bool):
        return 'yes' if m.value else 'no'
    v = m.value
    return f'{v:.1f}' if abs(v) >= 100 else f'{v:.3g}'


def table_rows(sets: list[MetricSet]) -> tuple[list[str], list[list[str]]]:
    """Header and rows: metric, unit, one column per run, then the paper and the verdict(s)
    when at least one run compares with it (the paper scenario; see ``Settings``)."""
    compare = any(s.compare_with_paper for s in sets)
    header = ['metric', 'unit'] + [s.run_name for s in sets] + (
        ['paper', 'vs paper'] if compare else [])
    rows = []
    for key, first in sets[0].metrics.items():
        cells = [first.label, first.unit]
        verdicts = []
        for s in sets:
            m = s.metrics.get(key)
            cells.append(_fmt(m) if m is not None else 'n/a')
            w = None if m is None or not s.compare_with_paper else m.within_paper
            verdicts.append('' if w is None else ('ok' if w else 'ABOVE'))
        if compare:
            p = next((s.metrics[key].paper for s in sets
                      if s.compare_with_paper and key in s.metrics), None)
            cells.append(p.text if p else '')
            cells.append(' / '.join(verdicts) if any(verdicts) else '')
        rows.append(cells)
    return header, rows


def format_table(sets: list[MetricSet]) -> str:
    """The metric table as plain text (one column per run), with why a value is n/a."""
    header, rows = table_rows(sets)
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]
    line = lambda cells: '  '.join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa
    out = [line(header), line(['-' * w for w in widths])] + [line(r) for r in rows]
    notes = []
    for s in sets:
        for m in s:
            if not m.available:
                notes.append(f'  {s.run_name}: {m.key}: {m.reason}')
    if notes:
        out.append('n/a because:')
        out.extend(notes)
    st = sets[0].settings
    out.append(f'settings: ZMP_des = ({st.zmp_des[0]:g}, {st.zmp_des[1]:g}) m in base_link; '
               f'accelerating |a_ref| > {st.accel_threshold:g} m/s^2; constant velocity '
               f'(|v_ref| > {MOVING_SPEED * 1e3:g} mm/s) {st.settle_time:g} s away from those; '
               f'guard: within {st.settle_time:g} s of them; peaks |a_ref| >= '
               f'{st.peak_fraction:g} max; while moving: all of these')
    for s in sets:
        lo, hi = s.window_s
        if lo is not None:
            out.append(f'{s.run_name}: analysed {lo:.3f}-{hi:.3f} s from the first stamp'
                       + ('' if st.t_from is not None else ' (the start-up sample at 0 s left '
                          'out)'))
    if not any(s.compare_with_paper for s in sets):
        scen = sorted({s.scenario or 'unknown' for s in sets})
        out.append(f"no comparison with the paper: the scenario is {', '.join(scen)}, not "
                   "'paper' (--paper compares anyway)")
    return '\n'.join(out)
