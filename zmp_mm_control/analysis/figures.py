"""The paper's figures 5-13 from recorded runs, plus the ZMP estimate against the ground truth.

    from zmp_mm_control.analysis.figures import make_figures, save_figures
    figures = make_figures([('DOB on', derived_a), ('DOB off', derived_b)])  # name -> Figure
    paths, skipped = save_figures(items, 'out/')        # PNGs; skipped: name -> reason

Each function takes ``items``, a list of ``(label, Derived)`` (one run, or several overlaid in
compare mode: one colour per run) and returns a matplotlib ``Figure`` made without pyplot (no
GUI backend, no global figure registry: it is freed with its last reference). Time is
``t - t0`` of each run [s]. Conventions every figure keeps: axis labels carry their unit in
brackets; every axes has a legend; the figure title names the paper figure; the desired value
(command, ZMP_des, zero error) is a line with ``gid='desired'``; the paper's bounds are dotted
lines with ``gid='paper'``; acceleration phases (of the first run) are shaded.

A figure whose data no run holds raises :class:`Unavailable` (its reason says which topic).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .metrics import Derived

Items = list[tuple[str, Derived]]
AXES = 'xyz'
RUN_COLOURS = ['C0', 'C3', 'C2', 'C4', 'C1', 'C5']
AXIS_COLOURS = {'x': 'C0', 'y': 'C1', 'z': 'C2'}
DESIRED = dict(color='k', linestyle='--', linewidth=1.2, gid='desired', zorder=3)
PAPER = dict(color='tab:red', linestyle=':', linewidth=1.3, gid='paper')
SHADE = dict(color='0.85', alpha=0.6, linewidth=0, gid='phase')


class Unavailable(Exception):
    """No run holds the data of a figure; the message says what is missing."""


# -- helpers ---------------------------------------------------------------------------------
def _t(d: Derived, t_ns: np.ndarray) -> np.ndarray:
    return (np.asarray(t_ns, dtype=np.int64) - d.t0_ns) * 1e-9


def _colour(i: int) -> str:
    return RUN_COLOURS[i % len(RUN_COLOURS)]


def _name(items: Items, i: int, what: str) -> str:
    """A line label: ``what`` alone for one run, ``what (label)`` when runs are overlaid."""
    return what if len(items) == 1 else f'{what} ({items[i][0]})'


def _figure(rows: int, title: str, height: float | None = None) -> tuple[Figure, list]:
    fig = Figure(figsize=(10.5, height or (2.3 + 2.0 * rows)), layout='constrained')
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0].tolist()
    fig.suptitle(title, fontsize=12)
    return fig, axes


def _legend(ax) -> None:
    ax.legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize='small',
              borderaxespad=0.0, frameon=False)


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    starts = np.flatnonzero(np.diff(m) == 1)
    ends = np.flatnonzero(np.diff(m) == -1) - 1
    return [(t[a], t[b]) for a, b in zip(starts, ends, strict=False)]


def _shade(ax, items: Items) -> None:
    """Shade the first run's acceleration phases (|a_ref| above the threshold)."""
    d = items[0][1]
    if d.phases is None:
        return
    t = _t(d, d.phases.t_ns)
    for k, (a, b) in enumerate(_spans(t, d.phases.accelerating)):
        ax.axvspan(a, b, label='acceleration phase' if k == 0 else None, **SHADE)


def _need(items: Items, attr: str, what: str) -> list[tuple[int, str, Derived]]:
    """The runs (index, label, Derived) holding ``attr``; :class:`Unavailable` if none does."""
    have = [(i, label, d) for i, (label, d) in enumerate(items) if getattr(d, attr) is not None]
    if not have:
        key = 'base' if attr == 'base_t_ns' else attr
        reasons = '; '.join(f"{label}: {d.reasons.get(key, 'missing')}" for label, d in items)
        raise Unavailable(f'{what}: {reasons}')
    return have


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, equal_nan=True))


def _commands(ax, items, have, get_t, get_v, what='command'):
    """The runs' command (dashed): drawn once if every run had the same, else one per run."""
    data = [(i, get_t(d), get_v(d)) for i, _label, d in have]
    t0, v0 = data[0][1], data[0][2]
    if all(_same(t, t0) and _same(v, v0) for _i, t, v in data[1:]):
        ax.plot(t0, v0, label=what, **DESIRED)
        return
    for n, (i, t, v) in enumerate(data):
        style = dict(DESIRED)
        if n > 0:
            style.update(color=_colour(i), alpha=0.7)
        ax.plot(t, v, label=_name(items, i, what), **style)


# -- the paper's figures -------------------------------------------------------------------
def fig5_position(items: Items) -> Figure:
    """Fig. 5: end-effector position, command (reference) vs response (ground truth)."""
    have = _need(items, 'tracking', 'fig. 5')
    fig, axes = _figure(3, 'Fig. 5 — End-effector position: command vs response (odom)')
    for k, ax in enumerate(axes):
        _commands(ax, items, have, lambda d: _t(d, d.tracking.t_ns),
                  lambda d, k=k: d.tracking.ref_position[:, k], f'{AXES[k]} command')
        for i, _label, d in have:
            ax.plot(_t(d, d.tracking.t_ns), d.tracking.position[:, k], color=_colour(i),
                    linewidth=1.0, label=_name(items, i, f'{AXES[k]} response'))
        ax.set_ylabel(f'{AXES[k]} [m]')
        _legend(ax)
    axes[-1].set_xlabel('time [s]')
    return fig


def fig6_velocity(items: Items) -> Figure:
    """Fig. 6: end-effector velocity, command vs response (ground truth, central differences)."""
    have = _need(items, 'tracking', 'fig. 6')
    fig, axes = _figure(3, 'Fig. 6 — End-effector velocity: command vs response (odom)')
    for k, ax in enumerate(axes):
        _commands(ax, items, have, lambda d: _t(d, d.tracking.t_ns),
                  lambda d, k=k: d.tracking.ref_velocity[:, k], f'v{AXES[k]} command')
        for i, _label, d in have:
            ax.plot(_t(d, d.tracking.t_ns), d.tracking.velocity[:, k], color=_colour(i),
                    linewidth=1.0, label=_name(items, i, f'v{AXES[k]} response'))
        ax.set_ylabel(f'v{AXES[k]} [m/s]')
        _legend(ax)
    axes[-1].set_xlabel('time [s]')
    return fig


def _error_figure(items, title, get, unit, scale, bound, bound_text, ylabel):
    have = _need(items, 'tracking', title.split(' —')[0])
    fig, axes = _figure(3, title)
    for k, ax in enumerate(axes):
        _shade(ax, items)
        ax.axhline(0.0, label='desired (0)', **DESIRED)
        if bound is not None:
            ax.axhline(bound, label=bound_text, **PAPER)
            ax.axhline(-bound, **PAPER)
        for i, _label, d in have:
            ax.plot(_t(d, d.tracking.t_ns), get(d.tracking)[:, k] * scale, color=_colour(i),
                    linewidth=1.0, label=_name(items, i, f'{ylabel}{AXES[k]}'))
        ax.set_ylabel(f'{ylabel}{AXES[k]} [{unit}]')
        _legend(ax)
    axes[-1].set_xlabel('time [s]')
    return fig


def fig7_position_error(items: Items) -> Figure:
    """Fig. 7: end-effector position error, ground truth - reference [mm]."""
    return _error_figure(items, 'Fig. 7 — End-effector position error (ground truth - command)',
                         lambda tr: tr.position_error, 'mm', 1000.0, 1.0,
                         'paper: < 1 mm accelerating', 'error ')


def fig8_velocity_error(items: Items) -> Figure:
    """Fig. 8: end-effector velocity error [m/s]."""
    return _error_figure(items, 'Fig. 8 — End-effector velocity error (ground truth - command)',
                         lambda tr: tr.velocity_error, 'm/s', 1.0, 0.01,
                         'paper: <= 0.01 m/s', 'error v')


def fig9_acceleration(items: Items) -> Figure:
    """Fig. 9: the reference (commanded) accelerations, with the phase threshold."""
    have = [(i, label, d) for i, (label, d) in enumerate(items) if d.run.reference is not None]
    if not have:
        raise Unavailable('fig. 9: /reference not recorded')
    fig, axes = _figure(3, 'Fig. 9 — End-effector acceleration commands (odom)')
    thr = items[0][1].settings.accel_threshold
    for k, ax in enumerate(axes):
        _shade(ax, items)
        ax.axhline(thr, color='0.4', linestyle='-.', linewidth=0.9, gid='threshold',
                   label=f'phase threshold on |a_ref|: {thr:g} m/s²')
        ax.axhline(-thr, color='0.4', linestyle='-.', linewidth=0.9, gid='threshold')
        for i, _label, d in have:
            ref = d.run.reference
            ax.plot(_t(d, ref.t_ns), ref.acceleration[:, k], color=_colour(i), linewidth=1.1,
                    label=_name(items, i, f'a{AXES[k]} command'), gid='desired')
        ax.set_ylabel(f'a{AXES[k]} [m/s²]')
        _legend(ax)
    axes[-1].set_xlabel('time [s]')
    return fig


SOURCE_COLOURS = {'zmp_true': 'C0', 'zmp_dob': 'C1', 'zmp_classic': 'C2'}


def _zmp_sources(items: Items, what: str):
    """(run index, label, Derived, PlanarSeries, name, linestyle, colour) of the ZMPs to draw.

    One run: a colour per source (true, estimate); several: a colour per run, the source by
    line style.
    """
    rows = []
    for i, (label, d) in enumerate(items):
        for attr, name, style in (('zmp_true', 'true (CoP)', '-'), ('zmp_dob', 'estimate (DOB)',
                                                                      '--')):
            s = getattr(d, attr)
            if s is not None:
                colour = SOURCE_COLOURS[attr] if len(items) == 1 else _colour(i)
                rows.append((i, label, d, s, name, style, colour))
    if not rows:
        raise Unavailable(f'{what}: neither the true ZMP (/ground_truth/cop + /odom) nor /zmp '
                          f'is recorded')
    return rows


def fig10_zmp_x(items: Items) -> Figure:
    """Fig. 10: ZMP_x (true and DOB estimate) vs ZMP_des,x, and the error [mm]."""
    rows = _zmp_sources(items, 'fig. 10')
    fig, (ax_a, ax_b) = _figure(2, 'Fig. 10 — ZMP control on the desired point: (a) ZMP_x vs '
                                'ZMP_des,x, (b) error', height=6.5)
    zdes = items[0][1].settings.zmp_des[0] * 1000.0
    for ax in (ax_a, ax_b):
        _shade(ax, items)
    ax_a.axhline(zdes, label=f'desired ZMP_des,x = {zdes:g} mm', **DESIRED)
    ax_b.axhline(0.0, label='desired (0)', **DESIRED)
    ax_b.axhline(5.0, label='paper: < 5 mm at 1 m/s² peaks', **PAPER)
    ax_b.axhline(-5.0, **PAPER)
    for i, _label, d, s, name, style, colour in rows:
        t = _t(d, s.t_ns)
        zx = s.position[:, 0] * 1000.0
        des = d.settings.zmp_des[0] * 1000.0
        ax_a.plot(t, zx, color=colour, linestyle=style, linewidth=1.0,
                  label=_name(items, i, f'ZMP_x {name}'))
        ax_b.plot(t, zx - des, color=colour, linestyle=style, linewidth=1.0,
                  label=_name(items, i, f'ZMP_x - ZMP_des,x {name}'))
    ax_a.set_ylabel('ZMP_x [mm]')
    ax_b.set_ylabel('ZMP_x error [mm]')
    ax_b.set_xlabel('time [s]')
    _legend(ax_a)
    _legend(ax_b)
    return fig


def fig11_zmp_angle(items: Items) -> Figure:
    """Fig. 11: ZMP angle atan2(y, x) from the base x-axis: desired vs response, deviation."""
    rows = _zmp_sources(items, 'fig. 11')
    fig, (ax_a, ax_b) = _figure(2, 'Fig. 11 — ZMP deviation from the base x-axis: (a) angle, '
                                '(b) deviation from the desired angle', height=6.5)
    zd = items[0][1].settings.zmp_des
    des = math.atan2(zd[1], zd[0])
    ax_a.axhline(des, label=f'desired atan2(ZMP_des) = {des:.3g} rad', **DESIRED)
    ax_b.axhline(0.0, label='desired (0)', **DESIRED)
    for sign in (1, -1):
        ax_b.axhline(sign * 0.01, label='paper: ~0.01 rad' if sign > 0 else None, **PAPER)
    for i, _label, d, s, name, style, colour in rows:
        t = _t(d, s.t_ns)
        angle = np.arctan2(s.position[:, 1], s.position[:, 0])
        dd = d.settings.zmp_des
        dev = np.angle(np.exp(1j * (angle - math.atan2(dd[1], dd[0]))))
        ax_a.plot(t, angle, color=colour, linestyle=style, linewidth=1.0,
                  label=_name(items, i, f'angle {name}'))
        ax_b.plot(t, dev, color=colour, linestyle=style, linewidth=1.0,
                  label=_name(items, i, f'deviation {name}'))
    ax_a.set_ylabel('ZMP angle [rad]')
    ax_b.set_ylabel('deviation [rad]')
    ax_b.set_xlabel('time [s]')
    for ax in (ax_a, ax_b):
        _legend(ax)
    return fig


def fig12_base_velocity(items: Items) -> Figure:
    """Fig. 12: base velocity v0, command vs response (/odom), and the error."""
    have = _need(items, 'base_t_ns', 'fig. 12')
    fig, (ax_a, ax_b) = _figure(2, 'Fig. 12 — Mobile base velocity: (a) v0 command vs response, '
                                '(b) error', height=6.5)
    for ax in (ax_a, ax_b):
        _shade(ax, items)
    _commands(ax_a, items, have, lambda d: _t(d, d.base_t_ns), lambda d: d.base_v_cmd,
              'v0 command')
    ax_b.axhline(0.0, label='desired (0)', **DESIRED)
    ax_b.axhline(0.051, label='paper: < 0.051 m/s', **PAPER)
    ax_b.axhline(-0.051, **PAPER)
    for i, _label, d in have:
        t = _t(d, d.base_t_ns)
        ax_a.plot(t, d.base_v, color=_colour(i), linewidth=1.0,
                  label=_name(items, i, 'v0 response (/odom)'))
        ax_b.plot(t, d.base_v - d.base_v_cmd, color=_colour(i), linewidth=1.0,
                  label=_name(items, i, 'v0 - v0 command'))
    ax_a.set_ylabel('v0 [m/s]')
    ax_b.set_ylabel('v0 error [m/s]')
    ax_b.set_xlabel('time [s]')
    _legend(ax_a)
    _legend(ax_b)
    return fig


def fig13_zmp_path(items: Items) -> Figure:
    """Fig. 13: the ZMP path seen from above on the support polygon (base_link), and a zoom."""
    rows = _zmp_sources(items, 'fig. 13')
    fig = Figure(figsize=(12.0, 5.6), layout='constrained')
    ax_a, ax_b = fig.subplots(1, 2)
    fig.suptitle('Fig. 13 — ZMP projection in the base support plane (base_link, seen from '
                 'above): (a) on the support polygon, (b) zoom on ZMP_des', fontsize=12)
    zx, zy = items[0][1].settings.zmp_des
    poly = next((d.polygon for _, d in items if d.polygon is not None), None)
    if poly is not None and len(poly):
        closed = np.vstack([poly[:, :2], poly[:1, :2]])
        ax_a.fill(closed[:, 0], closed[:, 1], color='0.92', zorder=0)
        ax_a.plot(closed[:, 0], closed[:, 1], color='0.3', linewidth=1.5, gid='polygon',
                  label='support polygon')
    com_done = False
    spread = []
    for i, _label, d, s, name, style, colour in rows:
        xy = s.position[:, :2]
        finite = xy[np.all(np.isfinite(xy), axis=1)]     # a falling robot has no ZMP
        spread.append(float(np.abs(finite - (zx, zy)).max()) if len(finite) else 0.0)
        for ax in (ax_a, ax_b):
            ax.plot(xy[:, 0], xy[:, 1], color=colour, linestyle=style, linewidth=1.0,
                    label=_name(items, i, f'ZMP path {name}'))
            ax.plot(xy[0, 0], xy[0, 1], 'o', color=colour, markersize=6,
                    markerfacecolor='none', label=_name(items, i, f'start {name}'))
            ax.plot(xy[-1, 0], xy[-1, 1], 's', color=colour, markersize=5,
                    label=_name(items, i, f'end {name}'))
        if d.com is not None and not com_done and i == 0:
            ax_a.plot(d.com.position[:, 0], d.com.position[:, 1], color='tab:purple',
                      linewidth=0.8, marker='x', markevery=[-1], markersize=7,
                      label='COM (ground projection; x: end)')
            com_done = True
    for ax in (ax_a, ax_b):
        ax.plot([zx], [zy], marker='*', color='k', markersize=13, linestyle='none',
                label=f'desired ZMP_des = ({zx:g}, {zy:g}) m', gid='desired')
        ax.set_xlabel('x_base [m]')
        ax.set_ylabel('y_base [m]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, linewidth=0.4, alpha=0.5)
    half = max(max(spread) * 1.15 if spread else 0.0, 0.003)
    ax_b.set_xlim(zx - half, zx + half)
    ax_b.set_ylim(zy - half, zy + half)
    ax_b.set_aspect('equal', adjustable='box')
    ax_a.legend(loc='upper center', bbox_to_anchor=(0.5, -0.12), fontsize='small', ncol=2,
                frameon=False)
    ax_b.legend(loc='upper center', bbox_to_anchor=(0.5, -0.12), fontsize='small', ncol=2,
                frameon=False)
    return fig


# -- beyond the paper ----------------------------------------------------------------------
def fig_zmp_estimate(items: Items) -> Figure:
    """ZMP estimates (DOB /zmp, classic /zmp/classic) vs the true ZMP (CoP in base_link)."""
    have = [(i, label, d) for i, (label, d) in enumerate(items)
            if d.zmp_true is not None and (d.zmp_dob is not None or d.zmp_classic is not None)]
    if not have:
        raise Unavailable('ZMP estimate vs ground truth: ' + '; '.join(
            f"{label}: {d.reasons.get('zmp_true') or d.reasons.get('zmp_dob', 'missing')}"
            for label, d in items))
    fig, axes = _figure(3, 'ZMP estimate vs ground truth (not in the paper): DOB (eqs. 16-19) '
                        'and classic (eqs. 9-10) vs the centre of pressure', height=8.0)
    styles = {'zmp_dob': ('DOB', '--'), 'zmp_classic': ('classic', ':')}
    single = len(items) == 1
    for i, _label, d in have:
        true = d.zmp_true
        for k, ax in enumerate(axes[:2]):
            ax.plot(_t(d, true.t_ns), true.position[:, k] * 1000.0,
                    color=SOURCE_COLOURS['zmp_true'] if single else _colour(i),
                    linewidth=1.4, label=_name(items, i, f'true ZMP_{AXES[k]} (CoP)'),
                    gid='desired')
        for attr, (name, style) in styles.items():
            s = getattr(d, attr)
            if s is None:
                continue
            colour = SOURCE_COLOURS[attr] if single else _colour(i)
            for k, ax in enumerate(axes[:2]):
                ax.plot(_t(d, s.t_ns), s.position[:, k] * 1000.0, color=colour,
                        linestyle=style, linewidth=1.0,
                        label=_name(items, i, f'{name} ZMP_{AXES[k]}'))
            _, ie, it = np.intersect1d(s.t_ns, true.t_ns, assume_unique=True,
                                       return_indices=True)
            err = np.linalg.norm(s.position[ie, :2] - true.position[it, :2], axis=1) * 1000.0
            axes[2].plot(_t(d, s.t_ns[ie]), err, color=colour, linestyle=style,
                         linewidth=1.0, label=_name(items, i, f'|{name} - true|'))
    axes[2].axhline(0.0, label='desired (0)', **DESIRED)
    axes[0].set_ylabel('ZMP_x [mm]')
    axes[1].set_ylabel('ZMP_y [mm]')
    axes[2].set_ylabel('|estimate - true|_xy [mm]')
    axes[2].set_xlabel('time [s]')
    for ax in axes:
        _shade(ax, items)
        _legend(ax)
    return fig


def fig_stability(items: Items) -> Figure:
    """The stability margin of /stability (distance of the ZMP to the polygon's edge) [mm]."""
    have = [(i, label, d) for i, (label, d) in enumerate(items)
            if d.run.stability is not None and d.run.stability.value('margin') is not None]
    if not have:
        raise Unavailable("stability margin: /stability with 'margin' not recorded")
    fig, axes = _figure(1, "Stability margin (not in the paper): ZMP distance to the support "
                        "polygon's nearest edge", height=4.0)
    ax = axes[0]
    _shade(ax, items)
    ax.axhline(0.0, color='tab:red', linewidth=1.2, gid='limit', label='tipping limit (0)')
    for i, _label, d in have:
        st = d.run.stability
        ax.plot(_t(d, st.t_ns), st.value('margin') * 1000.0, color=_colour(i), linewidth=1.0,
                label=_name(items, i, 'margin'))
    ax.set_ylabel('margin [mm]')
    ax.set_xlabel('time [s]')
    _legend(ax)
    return fig


def fig_speed_scaling(items: Items) -> Figure:
    """The speed-scaling factor f while a plan executes (/controller/status), with why."""
    from .metrics import speed_scaling_series
    have = [(i, label, d, speed_scaling_series(d.run)) for i, (label, d) in enumerate(items)]
    have = [h for h in have if h[3] is not None]
    if not have:
        raise Unavailable('speed scaling: /controller/status reports no executing plan')
    fig, axes = _figure(1, 'Speed scaling (not in the paper): plan time advanced per sim time',
                        height=4.0)
    ax = axes[0]
    _shade(ax, items)
    for i, _label, d, (t_ns, f, why) in have:
        ax.plot(_t(d, t_ns), f, color=_colour(i), linewidth=1.0, drawstyle='steps-post',
                label=_name(items, i, 'f'))
        for reason, marker in (('zmp_margin', 'v'), ('reach', 'o'), ('bearing', 's'),
                               ('acceleration', '^'), ('joint_limit', 'x')):
            at = [k for k, w in enumerate(why) if w == reason]
            if at:
                ax.plot(_t(d, t_ns[at]), f[at], marker, color=_colour(i), markersize=3,
                        linestyle='none', label=f'{_name(items, i, "f")}: {reason}')
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel('f [-]')
    ax.set_xlabel('time [s]')
    _legend(ax)
    return fig


def fig_orientation_error(items: Items) -> Figure:
    """The tool's orientation error: the angle of the rotation from the reference orientation
    (/reference) to the ground truth's (/ground_truth/ee_pose) [mrad]."""
    have = [(i, label, d) for i, (label, d) in enumerate(items)
            if d.tracking is not None and d.tracking.orientation_error is not None]
    if not have:
        raise Unavailable('tool orientation error: ' + '; '.join(
            f"{label}: {d.reasons.get('tracking') or 'no orientation recorded'}"
            for label, d in items))
    fig, axes = _figure(1, 'Tool orientation error (not in the paper): angle from the '
                        'reference orientation to the ground truth', height=4.0)
    ax = axes[0]
    _shade(ax, items)
    ax.axhline(0.0, label='desired (0)', **DESIRED)
    for i, _label, d in have:
        tr = d.tracking
        ax.plot(_t(d, tr.t_ns), tr.orientation_error * 1000.0, color=_colour(i),
                linewidth=1.0, label=_name(items, i, 'orientation error'))
    ax.set_ylabel('orientation error [mrad]')
    ax.set_xlabel('time [s]')
    _legend(ax)
    return fig


def fig_top_view(items: Items) -> Figure:
    """The run from above in odom: the base's path (/odom) with heading arrows, the tool's
    path (ground truth) and its reference."""
    have = [(i, label, d) for i, (label, d) in enumerate(items)
            if d.base_path is not None or d.tracking is not None]
    if not have:
        raise Unavailable('top view: ' + '; '.join(
            f"{label}: {d.reasons.get('tracking') or 'no /odom'}" for label, d in items))
    fig = Figure(figsize=(11.0, 6.0), layout='constrained')
    ax = fig.subplots(1, 1)
    fig.suptitle('Top view (odom; not in the paper): base path with heading arrows, tool path '
                 'and its reference', fontsize=12)
    reference_done = False
    for i, _label, d in have:
        colour = _colour(i)
        tr = d.tracking
        if tr is not None:
            if not reference_done:
                ax.plot(tr.ref_position[:, 0], tr.ref_position[:, 1], label='tool reference',
                        **DESIRED)
                reference_done = True
            ax.plot(tr.position[:, 0], tr.position[:, 1], color=colour, linewidth=1.2,
                    label=_name(items, i, 'tool (ground truth)'))
        odom = d.base_path
        if odom is not None and len(odom):
            xy = odom.position[:, :2]
            ax.plot(xy[:, 0], xy[:, 1], color=colour, linewidth=1.0, linestyle='-.',
                    label=_name(items, i, 'base (/odom)'))
            t = _t(d, odom.t_ns)
            picks = np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, 1.0))
            picks = picks[picks < len(t)]
            yaw = odom.yaw[picks]
            ax.quiver(xy[picks, 0], xy[picks, 1], np.cos(yaw), np.sin(yaw), color=colour,
                      angles='xy', scale_units='xy', scale=25.0, width=0.0025,
                      label=_name(items, i, 'base heading (every 1 s)'))
            ax.plot(xy[0, 0], xy[0, 1], 'o', color=colour, markerfacecolor='none',
                    label=_name(items, i, 'base start'))
    ax.set_xlabel('x_odom [m]')
    ax.set_ylabel('y_odom [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, linewidth=0.4, alpha=0.5)
    _legend(ax)
    return fig


# name (file stem) -> (function, caption for the report)
FIGURES: dict[str, tuple[Callable[[Items], Figure], str]] = {
    'fig05_position': (fig5_position, 'Fig. 5: end-effector position command (/reference) vs '
                       'response (/ground_truth/ee_pose), odom.'),
    'fig06_velocity': (fig6_velocity, 'Fig. 6: end-effector velocity command vs response '
                       '(ground-truth positions differentiated by central differences).'),
    'fig07_position_error': (fig7_position_error, 'Fig. 7: position error ground truth - '
                             'command at equal stamps [mm]; grey: acceleration phases.'),
    'fig08_velocity_error': (fig8_velocity_error, 'Fig. 8: velocity error [m/s].'),
    'fig09_acceleration': (fig9_acceleration, 'Fig. 9: acceleration commands (/reference); '
                           'the dash-dot lines are the phase threshold of the metrics.'),
    'fig10_zmp_x': (fig10_zmp_x, 'Fig. 10: ZMP_x in base_link, true (CoP) and DOB estimate '
                    '(/zmp, what the paper plots) vs ZMP_des,x, and the error.'),
    'fig11_zmp_angle': (fig11_zmp_angle, 'Fig. 11: ZMP angle atan2(y, x) from the base x-axis '
                        'and its deviation from the desired angle.'),
    'fig12_base_velocity': (fig12_base_velocity, 'Fig. 12: base velocity v0 command '
                            '(/controller/base_command) vs response (/odom twist), and error.'),
    'fig13_zmp_path': (fig13_zmp_path, 'Fig. 13: ZMP path in base_link seen from above on the '
                       'support polygon (/support_polygon), and zoomed on ZMP_des.'),
    'zmp_estimate': (fig_zmp_estimate, 'ZMP estimates (DOB and classic) vs the ground-truth '
                     'centre of pressure moved into base_link with /odom of the same stamp.'),
    'stability_margin': (fig_stability, 'Stability margin from /stability.'),
    'speed_scaling': (fig_speed_scaling, 'Speed scaling: the factor f by which the controller '
                      'advanced along its plan (1: at the planned pace), with the reason when it '
                      'was below 1 (ZMP margin, reach, bearing, acceleration preview).'),
    'orientation_error': (fig_orientation_error, 'Tool orientation error: the angle of the '
                          'rotation from /reference to /ground_truth/ee_pose [mrad].'),
    'top_view': (fig_top_view, 'Top view in odom: base path (/odom) with heading arrows every '
                 'second, tool path (ground truth) and its reference.'),
}


def make_figures(items: Items) -> tuple[dict[str, Figure], dict[str, str]]:
    """Every figure the runs' data allow: ``({name: Figure}, {name: why skipped})``."""
    figures, skipped = {}, {}
    for name, (fn, _caption) in FIGURES.items():
        try:
            figures[name] = fn(items)
        except Unavailable as exc:
            skipped[name] = str(exc)
        except Exception as exc:      # one bad figure must not cost the others and the report
            skipped[name] = f'failed: {type(exc).__name__}: {exc}'
    return figures, skipped


def save_figures(items: Items, directory: str | Path, dpi: int = 110
                 ) -> tuple[dict[str, Path], dict[str, str]]:
    """Draw and write every figure as ``directory/NAME.png``; ``({name: path}, skipped)``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    figures, skipped = make_figures(items)
    for name, fig in figures.items():
        path = directory / f'{name}.png'
        fig.savefig(path, dpi=dpi)
        paths[name] = path
    return paths, skipped
