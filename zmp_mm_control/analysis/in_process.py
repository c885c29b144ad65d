"""A scenario run in-process with everything the bag analysis measures, as plain arrays.

    from zmp_mm_control.analysis.in_process import record_in_process, moving_phase_metrics
    rec = record_in_process('paper', zmp_shaping=False)     # the paper's eqs. 28-30
    figures = moving_phase_metrics(rec)                     # worst over every moving phase

It runs ``sim.scenario``'s steps (hold, the generator's plan, the goal, a tail) in the
``ClosedLoop`` and records per tick, besides its ``LoopLog``: the whole ZMP estimate (both
forms, the wrench, the joint disturbances), the reference's orientation, the plant's tool
orientation, eq. 28's ``v0_cmd`` as the stability controller computed it (which with the ZMP
shaping is not the command the base follows) and the joint velocities. No rclpy.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.stability import StabilityGains
from ..core.trajectory import hold as hold_trajectory
from ..core.zmp import to_base_frame
from ..sim.closed_loop import ClosedLoop
from ..sim.scenario import Scenario, load_scenario, plan_goal


class _Recorder:
    """Wraps the loop's observer and stability controller to keep what they return (and the
    plant's state of each tick)."""

    def __init__(self, loop: ClosedLoop):
        self.rows: dict[str, list] = {k: [] for k in (
            'est_t', 'zmp_exact_base', 'zmp_paper_base', 'zmp_classic_base', 'com_base',
            'wrench', 'disturbance', 'dynamic', 'v0_cmd_eq28', 'psi0dot_cmd_eq29',
            'ee_orientation', 'joint_velocity', 'cop_base_state', 'obs_q', 'obs_v', 'obs_tau',
            'obs_wheels', 'obs_dt')}
        self._eq28 = (math.nan, math.nan)
        observer, stability = loop.observer, loop.stability

        def update(q, v, tau_arm, dt, wheel_rates=None):
            est = observer.__class__.update(observer, q, v, tau_arm, dt, wheel_rates)
            r = self.rows
            r['obs_q'].append(np.array(q, float))
            r['obs_v'].append(np.array(v, float))
            r['obs_tau'].append(np.array(tau_arm, float))
            r['obs_wheels'].append(np.full(2, np.nan) if wheel_rates is None
                                   else np.array(wheel_rates, float))
            r['obs_dt'].append(float(dt))
            r['zmp_exact_base'].append(est.zmp_exact_base.copy())
            r['zmp_paper_base'].append(est.zmp_base.copy())
            r['zmp_classic_base'].append(est.zmp_classic_base.copy())
            r['com_base'].append(est.com_base.copy())
            r['wrench'].append(est.wrench.copy())
            r['disturbance'].append(est.disturbance.copy())
            r['dynamic'].append(bool(est.dynamic))
            state = loop.state
            r['est_t'].append(state.t)
            r['ee_orientation'].append(np.asarray(state.ee_orientation, float).copy())
            r['joint_velocity'].append(np.asarray(state.velocity, float).copy())
            r['cop_base_state'].append(to_base_frame(state.cop, q) if np.all(
                np.isfinite(state.cop)) else np.full(3, np.nan))
            r['v0_cmd_eq28'].append(math.nan)
            r['psi0dot_cmd_eq29'].append(math.nan)
            return est

        observer.update = update
        if stability is not None:
            def step(*args, **kwargs):
                cmd = stability.__class__.step(stability, *args, **kwargs)
                self.rows['v0_cmd_eq28'][-1] = cmd.v0_cmd
                self.rows['psi0dot_cmd_eq29'][-1] = cmd.psi0dot_cmd
                return cmd
            stability.step = step


def record_in_process(scenario: str | Scenario = 'paper', hold: float = 1.0, tail: float = 1.0,
                      zmp_shaping: bool = True, stability: bool = True,
                      **closed_loop_kwargs) -> dict:
    """Run `scenario` as ``sim.scenario.run_in_process`` does; returns per-tick arrays.

    Keys: those of ``LoopLog.arrays()`` (the ticks with a reference: every tick here) and
    ``ref_quaternion`` (N,4), ``ee_orientation`` (N,4) (plant), ``zmp_exact_base``,
    ``zmp_paper_base``, ``zmp_classic_base``, ``com_base`` (N,3) [m], ``wrench`` (N,6),
    ``disturbance`` (N,7), ``dynamic`` (N,), ``v0_cmd_eq28`` [m/s] and ``psi0dot_cmd_eq29``
    [rad/s] (eq. 28-29 as computed; NaN without the stability controller), ``joint_velocity``
    (N,9); the observer's inputs ``obs_q``, ``obs_v`` (N,10), ``obs_tau`` (N,7),
    ``obs_wheels`` (N,2), ``obs_dt`` (N,) (to replay it, ``replay_observer``); and
    ``goal_start`` [s], ``goal_end`` [s], ``zmp_des`` (2,) [m], ``zmp_shaping``."""
    sc = load_scenario(scenario) if not isinstance(scenario, Scenario) else scenario
    gains = StabilityGains() if stability else None
    kwargs = dict(closed_loop_kwargs)
    kwargs.setdefault('base_xy_yaw', sc.initial_base_pose)
    loop = ClosedLoop(sc.initial_arm_positions, sc.model_errors, stability=gains,
                      zmp_shaping=zmp_shaping, **kwargs)
    try:
        rec = _Recorder(loop)
        start = loop.start_sample()
        held = hold_trajectory(start.position, start.quaternion)
        quats = []
        log = _run(loop, held, hold, None, 0.0, quats)
        now = loop.state.t
        trajectory = plan_goal(sc, loop, held, now).trajectory
        _run(loop, trajectory, trajectory.duration + tail, log, now, quats)
        out = log.arrays()
        n = len(out['t'])
        for k, rows in rec.rows.items():
            out[k] = np.asarray(rows)[:n]
        out['ref_quaternion'] = np.asarray(quats)
        out['goal_start'] = now
        out['goal_end'] = now + trajectory.duration
        out['zmp_des'] = np.asarray(StabilityGains().zmp_des, float)
        out['zmp_shaping'] = zmp_shaping
        out['dt'] = loop.dt
        return out
    finally:
        loop.close()


def _run(loop: ClosedLoop, trajectory, seconds, log, start_time, quats):
    """loop.run, keeping the reference's orientation of every logged tick."""
    sample = trajectory.sample

    class _Spy:
        def __getattr__(self, name):
            return getattr(trajectory, name)

        def sample(self, t):
            s = sample(t)
            if s is not None:
                quats.append(np.asarray(s.quaternion, float).copy())
            return s
    return loop.run(_Spy(), seconds, log=log, start_time=start_time)


def replay_observer(rec: dict, params=None) -> dict:
    """The ZMP observer with `params` (``ZmpObserverParams``) run again on a recording's
    inputs: ``zmp_exact_base``, ``zmp_paper_base``, ``wrench``, ``disturbance`` (N, ...)."""
    from ..core.model import RobotModel
    from ..core.zmp_dob import ZmpObserver, ZmpObserverParams
    obs = ZmpObserver(RobotModel.from_urdf(), params or ZmpObserverParams())
    rows = {k: [] for k in ('zmp_exact_base', 'zmp_paper_base', 'wrench', 'disturbance')}
    for q, v, tau, wheels, dt in zip(rec['obs_q'], rec['obs_v'], rec['obs_tau'],
                                     rec['obs_wheels'], rec['obs_dt'], strict=False):
        est = obs.update(q, v, tau, float(dt), None if np.isnan(wheels).any() else wheels)
        rows['zmp_exact_base'].append(est.zmp_exact_base)
        rows['zmp_paper_base'].append(est.zmp_base)
        rows['wrench'].append(est.wrench)
        rows['disturbance'].append(est.disturbance)
    return {k: np.asarray(v) for k, v in rows.items()}


def phases(rec: dict, accel_threshold: float = 0.05, settle_time: float = 0.1,
           peak_fraction: float = 0.8) -> dict:
    """Phase masks of the goal (``analysis.metrics.phases_of``'s definitions) plus the
    *guard* window (``settle_time`` after each accelerating sample, while the reference
    moves or has just stopped) that neither 'accelerating' nor 'constant' covers."""
    t = rec['t']
    acc = np.linalg.norm(rec['ref_acceleration'], axis=1)
    accelerating = acc > accel_threshold
    big = 1e9
    last = np.maximum.accumulate(np.where(accelerating, t, -big))
    nxt = np.minimum.accumulate(np.where(accelerating, t, big)[::-1])[::-1]
    goal = (t >= rec['goal_start'] - 1e-9) & (t <= rec['goal_end'] + 1e-9)
    moving = np.linalg.norm(rec['ref_velocity'], axis=1) > 1e-3
    constant = goal & moving & ~accelerating & (t - last >= settle_time) & (nxt - t >= settle_time)
    guard = goal & ~accelerating & ~constant & ((t - last < settle_time) | (nxt - t < settle_time))
    peak = goal & accelerating & (acc >= peak_fraction * acc[goal].max())
    accelerating = goal & accelerating
    return dict(accelerating=accelerating, peak=peak, constant=constant, guard=guard,
                moving=accelerating | guard | constant, goal=goal)


def _max(x, m):
    x = np.abs(np.asarray(x, float)[m])
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else math.nan


def _rms(x, m):
    x = np.asarray(x, float)[m]
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan


def quaternion_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """(N,) [rad] angle of the rotation between unit quaternions [x y z w] (N,4) each."""
    dot = np.abs(np.sum(np.asarray(q1, float) * np.asarray(q2, float), axis=1))
    n = np.linalg.norm(q1, axis=1) * np.linalg.norm(q2, axis=1)
    return 2.0 * np.arccos(np.clip(dot / n, 0.0, 1.0))


def moving_phase_metrics(rec: dict) -> dict:
    """The acceptance figures of a recorded in-process run, worst over each phase [SI]:
    tool position [m] / velocity [m/s] / orientation [rad] errors against the plant, the true
    ZMP (plant CoP) and the estimate's ZMP_x error from ZMP_des and angle [rad], the estimate
    vs the true CoP [m], base velocity against eq. 28's v0_cmd and against the command the
    base followed, the least true-CoP margin [m]."""
    ph = phases(rec)
    t, dt = rec['t'], rec['dt']
    pos_err = np.linalg.norm(rec['ee_position'] - rec['ref_position'], axis=1)
    v_gt = np.gradient(rec['ee_position'], dt, axis=0)
    vel_err = np.linalg.norm(v_gt - rec['ref_velocity'], axis=1)
    vel_err[[0, -1]] = np.nan
    ori_err = quaternion_angle(rec['ee_orientation'], rec['ref_quaternion'])
    des = rec['zmp_des']
    true, est, cls = rec['cop_base'], rec['zmp_exact_base'], rec['zmp_classic_base']
    angle_des = math.atan2(des[1], des[0])
    out = {}
    for name in ('accelerating', 'peak', 'guard', 'constant', 'moving'):
        m = ph[name]
        out[f'tool_position_{name}'] = _max(pos_err, m)
        out[f'tool_velocity_{name}'] = _max(vel_err, m)
        out[f'tool_orientation_{name}'] = _max(ori_err, m)
        for label, z in (('true', true), ('estimate', est)):
            out[f'zmp_x_{label}_{name}'] = _max(z[:, 0] - des[0], m)
            out[f'zmp_angle_{label}_{name}'] = _max(
                np.angle(np.exp(1j * (np.arctan2(z[:, 1], z[:, 0]) - angle_des))), m)
        e = np.linalg.norm(est[:, :2] - true[:, :2], axis=1)
        out[f'estimate_vs_cop_{name}'] = _max(e, m)
        out[f'estimate_vs_cop_rms_{name}'] = _rms(e, m)
        out[f'classic_vs_cop_rms_{name}'] = _rms(np.linalg.norm(cls[:, :2] - true[:, :2], axis=1),
                                                 m)
    goal = ph['goal']
    out['zmp_x_true_constant_rms'] = _rms(true[:, 0] - des[0], ph['constant'])
    out['base_velocity_vs_eq28'] = _max(rec['base_velocity'][:, 0] - rec['v0_cmd_eq28'], goal)
    out['base_velocity_vs_command'] = _max(rec['base_velocity'][:, 0] - rec['base_command'][:, 0],
                                           goal)
    out['margin_true_min'] = float(np.nanmin(rec['margin'][goal]))
    out['tipped'] = bool(np.any(rec['tipped']))
    out['estimate_vs_cop_rms_goal'] = _rms(np.linalg.norm(est[:, :2] - true[:, :2], axis=1), goal)
    out['classic_vs_cop_rms_goal'] = _rms(np.linalg.norm(cls[:, :2] - true[:, :2], axis=1), goal)
    out['samples'] = {k: int(v.sum()) for k, v in ph.items()}
    out['t_span'] = (float(t[0]), float(t[-1]))
    return out


def format_metrics(m: dict) -> str:
    """The figures of ``moving_phase_metrics`` as lines, in mm / mrad / m/s."""
    lines = []
    for k, v in m.items():
        if isinstance(v, float):
            unit, scale = ('m/s', 1.0) if ('velocity' in k) else \
                (('mrad', 1e3) if ('angle' in k or 'orientation' in k) else ('mm', 1e3))
            lines.append(f'{k:34s} {v * scale:10.4g} {unit}')
        else:
            lines.append(f'{k:34s} {v}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m zmp_mm_control.analysis.in_process``: the figures of one in-process run."""
    import argparse
    ap = argparse.ArgumentParser(
        prog='python -m zmp_mm_control.analysis.in_process',
        description='Run a scenario in-process (core + PyBullet, no ROS) and print the worst '
                    'figure of every moving phase against the plant\'s ground truth (the '
                    'ablation of docs/zmp.md).')
    ap.add_argument('--scenario', default='paper', help='name or path (default: paper)')
    ap.add_argument('--no-shaping', action='store_true',
                    help="the paper's eqs. 28-30 as published instead of the ZMP shaping")
    ap.add_argument('--hold', type=float, default=1.0,
                    help='[s] hold before the goal (default: 1.0, as sim.scenario)')
    ap.add_argument('--save', metavar='FILE.npz', help='also save the per-tick arrays')
    args = ap.parse_args(argv)
    rec = record_in_process(args.scenario, hold=args.hold, zmp_shaping=not args.no_shaping)
    if args.save:
        np.savez(args.save, **{k: np.asarray(v) for k, v in rec.items()})
    print(format_metrics(moving_phase_metrics(rec)))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
