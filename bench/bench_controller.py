"""Controller benchmark: WholeBodyController.step time (median, p90, p99, max), pinocchio share.

    .venv/bin/python bench/bench_controller.py [--repeat N] [--profile]
    scripts/bench controller [-- --repeat 3 --profile]

The states come from a recorded-like run: the in-process ClosedLoop (PyBullet world, default
model errors) follows a 1 m line with the base driving (1 s hold first, as the closed-loop test
does); every tick's observation, reference and base command is recorded. The timed rows replay
those ticks into a fresh controller, so the world's time is not counted and every row sees the
same states.

Rows (one run; these machines are shared and noisy: read medians and ratios, not the tail of a
single run as a property of the code):
- ``step``: the whole controller step (perf_counter around ``step``), median / p90 / p99 / max.
- ``step, per-tick min of N``: each tick's fastest of the N replays (same states, same work):
  what is left when another process's preemption of one replay is filtered out.
- ``step, manipulability ticks`` / ``other ticks``: the same split by whether the observer ran.
- ``manipulability observer``: its work alone, on the ticks it runs.
- ``pinocchio share``: a second replay with every pinocchio call timed separately (a thin timing
  wrapper around each ``pin.*`` function the core calls): time inside pinocchio / step time.
``--profile`` adds a cProfile of one replay (top functions by own time).
"""
from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from a checkout

ARM_HOME = [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]   # as test_controller_closed_loop.py
DT = 1e-3
OBSERVER_METHODS = ('update', 'advance')   # what the controller calls on its observer


def record_line_run() -> tuple[list, float]:
    """(ticks, sim seconds): (observation, reference, base_command) of every controller tick."""
    from zmp_mm_control.core.trajectory import Limits
    from zmp_mm_control.sim.closed_loop import ClosedLoop, straight_line
    from zmp_mm_control.sim.model_errors import ModelErrors
    limits = Limits(linear_velocity=0.3, linear_acceleration=1.0, linear_jerk=50.0,
                    angular_velocity=0.5, angular_acceleration=2.0, angular_jerk=50.0)
    loop = ClosedLoop(ARM_HOME, ModelErrors.default())
    ticks = []
    step = loop.controller.step

    def recording_step(obs, reference, base_command, dt):
        ticks.append((obs, reference, base_command))
        return step(obs, reference, base_command, dt)

    loop.controller.step = recording_step
    line = straight_line(loop.start_sample(), [1.0, 0.0, 0.0], limits)
    seconds = float(line.breakpoints()[-1]) + 1.5
    loop.run(line, seconds, start_time=1.0)
    loop.close()
    return ticks, seconds


def _controller():
    from zmp_mm_control.core.controller import WholeBodyController
    from zmp_mm_control.core.model import RobotModel
    return WholeBodyController(RobotModel.from_urdf())


def _percentiles(samples_s) -> dict:
    a = np.asarray(samples_s) * 1e6
    if a.size == 0:
        return dict(n=0, median=np.nan, p90=np.nan, p99=np.nan, max=np.nan)
    return dict(n=a.size, median=float(np.median(a)), p90=float(np.percentile(a, 90)),
                p99=float(np.percentile(a, 99)), max=float(a.max()))


def replay_timed(ticks) -> dict:
    """Step times [s] of every tick, and the observer's time on the ticks it ran."""
    ctrl = _controller()
    observer_time = [0.0]
    depth = [0]            # update() calls iterate(): count the outermost call only

    def timed(method):
        def wrapper(*args, **kwargs):
            depth[0] += 1
            t0 = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    observer_time[0] += time.perf_counter() - t0
        return wrapper

    for name in OBSERVER_METHODS:
        if hasattr(ctrl.manipulability, name):
            setattr(ctrl.manipulability, name, timed(getattr(ctrl.manipulability, name)))
    step_s, observer_s, observer_ran = [], [], []
    modes = set()
    for obs, reference, base_command in ticks:
        observer_time[0] = 0.0
        t0 = time.perf_counter()
        cmd = ctrl.step(obs, reference, base_command, DT)
        step_s.append(time.perf_counter() - t0)
        modes.add(cmd.mode)
        observer_ran.append(observer_time[0] > 0)
        if observer_time[0] > 0:
            observer_s.append(observer_time[0])
    ran = np.array(observer_ran)
    step_s = np.array(step_s)
    return dict(step=step_s, step_observer=step_s[ran], step_other=step_s[~ran],
                observer=np.array(observer_s), modes=modes)


class _TimedPinocchio:
    """Stands in for the ``pinocchio`` module: every function times itself into ``total``
    (classes such as SE3 or Quaternion pass through untimed: constructing them is cheap)."""

    def __init__(self, module):
        self._module = module
        self.total = 0.0
        self.calls = 0

    def __getattr__(self, name):
        attr = getattr(self._module, name)
        if not callable(attr) or isinstance(attr, type):   # constants, enums, SE3, ...
            return attr
        proxy = self

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return attr(*args, **kwargs)
            finally:
                proxy.total += time.perf_counter() - t0
                proxy.calls += 1
        self.__dict__[name] = timed      # later look-ups skip __getattr__
        return timed


def replay_pinocchio_share(ticks) -> dict:
    """A replay with every pinocchio call of the core timed: the share of the step in it."""
    import pinocchio

    from zmp_mm_control.core import controller, manipulability, model, opspace
    modules = [m for m in (controller, manipulability, model, opspace) if hasattr(m, 'pin')]
    timed = _TimedPinocchio(pinocchio)
    saved = {m: m.pin for m in modules}
    try:
        for m in modules:
            m.pin = timed
        ctrl = _controller()
        step_total = 0.0
        timed.total, timed.calls = 0.0, 0
        for obs, reference, base_command in ticks:
            t0 = time.perf_counter()
            ctrl.step(obs, reference, base_command, DT)
            step_total += time.perf_counter() - t0
    finally:
        for m, pin in saved.items():
            m.pin = pin
    return dict(share=timed.total / step_total, calls_per_tick=timed.calls / len(ticks),
                pin_us_per_tick=timed.total / len(ticks) * 1e6,
                step_us_per_tick=step_total / len(ticks) * 1e6)


def profile(ticks, top: int = 25) -> str:
    ctrl = _controller()
    profiler = cProfile.Profile()
    profiler.enable()
    for obs, reference, base_command in ticks:
        ctrl.step(obs, reference, base_command, DT)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats('tottime').print_stats(top)
    return out.getvalue()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='bench_controller', description=__doc__.split('\n')[0])
    parser.add_argument('--repeat', type=int, default=3,
                        help='timed replays; the one with the lowest median is shown '
                        '(default 3)')
    parser.add_argument('--profile', action='store_true', help='also print a cProfile')
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    ticks, seconds = record_line_run()
    print(f'controller benchmark: {len(ticks)} ticks recorded from a 1 m line in the closed loop '
          f'({seconds:.2f} s sim, recorded in {time.perf_counter() - t0:.1f} s wall), '
          f'replayed {args.repeat}x', flush=True)
    runs = [replay_timed(ticks) for _ in range(max(1, args.repeat))]
    run = min(runs, key=lambda r: float(np.median(r['step'])))
    share = replay_pinocchio_share(ticks)

    floor = np.min([r['step'] for r in runs], axis=0)   # per tick, over the replays
    rows = [('step (all ticks)', _percentiles(run['step'])),
            (f'step, per-tick min of {len(runs)}', _percentiles(floor)),
            ('step, manipulability ticks', _percentiles(run['step_observer'])),
            ('step, other ticks', _percentiles(run['step_other'])),
            ('manipulability observer alone', _percentiles(run['observer']))]
    print(f"\n{'[us]':<32}{'n':>6}{'median':>9}{'p90':>9}{'p99':>9}{'max':>9}")
    for label, p in rows:
        print(f"{label:<32}{p['n']:>6}{p['median']:>9.1f}{p['p90']:>9.1f}{p['p99']:>9.1f}"
              f"{p['max']:>9.1f}")
    print(f"\npinocchio share of the step: {share['share'] * 100:.1f} % "
          f"({share['pin_us_per_tick']:.1f} of {share['step_us_per_tick']:.1f} us per tick, mean, "
          f"{share['calls_per_tick']:.1f} calls per tick; timed-wrapper replay)")
    p99 = _percentiles(run['step'])['p99']
    print(f"target p99 < 250 us: {'met' if p99 < 250 else 'NOT met'} ({p99:.1f} us); "
          f"modes seen: {sorted(run['modes'])}")
    all_medians = ', '.join(f"{np.median(r['step']) * 1e6:.1f}" for r in runs)
    print(f'step medians of the {len(runs)} replays [us]: {all_medians}')
    if args.profile:
        print('\ncProfile of one replay (own time):')
        print(profile(ticks))
    return 0


if __name__ == '__main__':
    sys.exit(main())
