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
from dataclasses import asdict, dataclass, field

import numpy as np

from .arrays import Run, Series, match, odom_to_base, time_derivative, TOPICS


@dataclass(frozen=True)
class Settings:
    """What the metrics depend on besides the bag (all recorded in the JSON)."""
    zmp_des: tuple[float, float] = (0.2, 0.0)   # [m] desired ZMP in base_link (x, y)
    accel_threshold: float = 0.05    # [m/s^2] |a_ref| above this: an acceleration phase
    settle_time: float = 0.1         # [s] guard around acceleration phases: not constant vel.
    peak_fraction: float = 0.8       # |a_ref| >= this * max |a_ref|: an acceleration peak [-]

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
    'zmp_angle_deviation_max': PaperValue('~0.01 rad', None, 'fig. 11'),
    'zmp_estimate_angle_deviation_max': PaperValue('~0.01 rad', None, 'fig. 11'),
    'base_velocity_error_max': PaperValue('< 0.051 m/s', 0.051, 'fig. 12b'),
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

    @property
    def available(self) -> bool:
        return self.value is not None

    @property
    def paper(self) -> PaperValue | None:
        return PAPER.get(self.key)

    @property
    def within_paper(self) -> bool | None:
        """value <= the paper's bound (None: no bound, or no value)."""
        p = self.paper
        if p is None or p.bound is None or not isinstance(self.value, float):
            return None
        return bool(self.value <= p.bound)

    def to_dict(self) -> dict:
        p = self.paper
        return {'label': self.label, 'unit': self.unit, 'value': self.value,
                'available': self.available, 'reason': self.reason, 'samples': self.samples,
                'paper': None if p is None else {'text': p.text, 'bound': p.bound,
                                                 'figure': p.figure},
                'within_paper': self.within_paper, 'details': self.details}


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

    def __getitem__(self, key: str) -> Metric:
        return self.metrics[key]

    def __iter__(self):
        return iter(self.metrics.values())

    def to_dict(self) -> dict:
        return {'run': self.run_name, 'bag': self.bag, 'settings': asdict(self.settings),
                'truncated': self.truncated, 'duration_s': self.duration_s,
                'warnings': list(self.warnings),
                'metrics': {k: m.to_dict() for k, m in self.metrics.items()}}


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

    def on(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(known, accelerating, constant, peak) masks at stamps ``t_ns`` (exact stamps only)."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        if not len(self.t_ns):
            z = np.zeros(len(t_ns), dtype=bool)
            return z, z, z, z
        idx = np.clip(np.searchsorted(self.t_ns, t_ns), 0, len(self.t_ns) - 1)
        known = self.t_ns[idx] == t_ns
        return (known, known & self.accelerating[idx], known & self.constant[idx],
                known & self.peak[idx])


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

    @property
    def t0_ns(self) -> int:
        return self.run.t0_ns


def _missing(run: Run, *attrs: str) -> str:
    absent = [TOPICS[a] for a in attrs if getattr(run, a) is None]
    return ('not recorded (or empty): ' + ', '.join(absent)) if absent else ''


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
    constant = ~accelerating & ((t - last) >= settle) & ((next_ - t) >= settle)
    amax = float(acc.max()) if acc.size else 0.0
    peak = accelerating & (acc >= settings.peak_fraction * amax) if amax > 0 else \
        np.zeros_like(accelerating)
    return Phases(reference.t_ns, acc, accelerating, constant, peak)


def derive(run: Run, settings: Settings = Settings()) -> Derived:
    """Align the run's topics for the metrics and figures (see the module docstring)."""
    d = Derived(run, settings)
    ref, gt = run.reference, run.ee_ground_truth
    if ref is not None:
        d.phases = phases_of(ref, settings)
    if ref is None or gt is None:
        d.reasons['tracking'] = _missing(run, 'reference', 'ee_ground_truth')
    else:
        gt_velocity = time_derivative(gt.t, gt.position)
        ir, ig = match(ref, gt)
        if len(ir) == 0:
            d.reasons['tracking'] = ('/reference and /ground_truth/ee_pose share no stamp '
                                     '(they are compared at equal stamps only)')
        else:
            known, acc, const, peak = d.phases.on(ref.t_ns[ir])
            d.tracking = Tracking(ref.t_ns[ir], ref.position[ir], ref.velocity[ir],
                                  ref.acceleration[ir], gt.position[ig], gt_velocity[ig],
                                  acc, const, peak)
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


def _unavailable(key, label, unit, reason) -> Metric:
    return Metric(key, label, unit, None, reason or 'unavailable')


def compute_metrics(run: Run, settings: Settings = Settings(),
                    derived: Derived | None = None) -> MetricSet:
    """Every metric of the table for one run (see the module docstring)."""
    d = derived if derived is not None else derive(run, settings)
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
    ]
    for key, label, unit, which, phase, kind in ee_rows:
        if tr is None:
            add(_unavailable(key, label, unit, d.reasons.get('tracking')))
            continue
        err = tr.position_error if which == 'pos' else tr.velocity_error
        scale = 1000.0 if which == 'pos' else 1.0
        mask = getattr(tr, phase)
        m = _stat(key, label, unit, np.linalg.norm(err, axis=1), mask, kind, scale,
                  f'no {phase} sample (|a_ref| threshold {settings.accel_threshold} m/s^2)')
        if m.available:
            axis = np.abs(err[mask]) * scale
            m.details['per_axis_max'] = dict(zip('xyz', map(float, np.nanmax(axis, axis=0))))
            if kind == 'max':
                i = np.flatnonzero(mask)[int(np.nanargmax(np.linalg.norm(err[mask], axis=1)))]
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
                ('const_rms', f'ZMP_x error, {name}, RMS constant velocity', 'constant', 'rms')]
        for suffix, label, phase, kind in rows:
            key = f'{prefix}_{suffix}'
            if src is None:
                add(_unavailable(key, label, 'mm', d.reasons.get(what)))
                continue
            if d.phases is None:
                add(_unavailable(key, label, 'mm', 'no /reference: phases unknown'))
                continue
            masks = dict(zip(('known', 'accelerating', 'constant', 'peak'),
                             d.phases.on(src.t_ns)))
            err = src.position[:, 0] - zx_des
            m = _stat(key, label, 'mm', err, masks[phase], kind, 1000.0,
                      f'no {phase} sample at a /reference stamp')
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
        add(m)

    # base velocity
    for key, label, unit, kind, which in (
            ('base_velocity_error_max', 'Base velocity error |v0 - v0_cmd|, max', 'm/s', 'max',
             'v'),
            ('base_velocity_error_rms', 'Base velocity error, RMS', 'm/s', 'rms', 'v'),
            ('base_yaw_rate_error_max', 'Base yaw-rate error |psi0dot - cmd|, max', 'rad/s',
             'max', 'w')):
        if d.base_t_ns is None:
            add(_unavailable(key, label, unit, d.reasons.get('base')))
            continue
        err = d.base_v - d.base_v_cmd if which == 'v' else d.base_w - d.base_w_cmd
        add(_stat(key, label, unit, err, None, kind))

    # ZMP estimates against the ground-truth CoP
    for name, src, what in (('dob', d.zmp_dob, 'zmp_dob'), ('classic', d.zmp_classic,
                                                          'zmp_classic')):
        for kind in ('max', 'rms'):
            key = f'zmp_{name}_vs_cop_{kind}'
            label = (f"ZMP estimate ({'DOB' if name == 'dob' else 'classic'}) vs true CoP, "
                     f"{'max' if kind == 'max' else 'RMS'} |error_xy|")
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
            m = _stat(key, label, 'mm', np.linalg.norm(e, axis=1), None, kind, 1000.0)
            if m.available and kind == 'max':
                m.details['mean_error_xy_mm'] = [float(v) for v in np.mean(e, axis=0) * 1000]
            add(m)

    # stability
    st = run.stability
    margin = st.value('margin') if st is not None else None
    label = 'Stability margin (/stability, of /zmp), min'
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

    duration = (run.end_ns - run.t0_ns) * 1e-9 if run.series else 0.0
    return MetricSet(run.name, str(run.path), settings, out, list(run.warnings), run.truncated,
                     float(duration))


# -- the table -------------------------------------------------------------------------------
def _fmt(m: Metric) -> str:
    if m.value is None:
        return 'n/a'
    if isinstance(m.value, bool):
        return 'yes' if m.value else 'no'
    v = m.value
    return f'{v:.1f}' if abs(v) >= 100 else f'{v:.3g}'


def table_rows(sets: list[MetricSet]) -> tuple[list[str], list[list[str]]]:
    """Header and rows: metric, unit, one column per run, paper, verdict(s)."""
    header = ['metric', 'unit'] + [s.run_name for s in sets] + ['paper', 'vs paper']
    rows = []
    for key, first in sets[0].metrics.items():
        cells = [first.label, first.unit]
        verdicts = []
        for s in sets:
            m = s.metrics.get(key)
            cells.append(_fmt(m) if m is not None else 'n/a')
            w = None if m is None else m.within_paper
            verdicts.append('' if w is None else ('ok' if w else 'ABOVE'))
        p = first.paper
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
               f'{st.settle_time:g} s away from those; peaks |a_ref| >= {st.peak_fraction:g} max')
    return '\n'.join(out)
