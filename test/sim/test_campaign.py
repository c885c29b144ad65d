"""The campaign's goal generator (sim/campaign.py), no simulation: seeded reproducibility,
every goal accepted by the trajectory generator's validation, everything within its ranges."""
import inspect
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zmp_mm_control.core.trajectory import quat_conjugate, quat_multiply, rotvec_from_quat
from zmp_mm_control.sim.campaign import (
    CONTROLLERS,
    CompletionWatch,
    GoalRanges,
    RunOptions,
    _run_plan,
    closed_loop_kwargs,
    controller_options,
    draw_goal,
    draw_goals,
    start_pose,
    validate,
)
from zmp_mm_control.sim.closed_loop import ClosedLoop
from zmp_mm_control.sim.model_errors import ModelErrors, apply_model_errors

RANGES = GoalRanges()
N = 30


@pytest.fixture(scope='module')
def goals():
    return draw_goals(N, seed=1)


def test_same_seed_and_index_give_the_same_goal_whatever_else_is_drawn(goals):
    assert draw_goal(1, 7) == goals[7]
    assert draw_goals(3, seed=1, first=5) == goals[5:8]
    assert draw_goal(2, 7) != goals[7]
    assert goals[7] != goals[8]


def test_every_goal_is_accepted_by_the_generators_validation(goals):
    for g in goals:
        verdict = validate(g.to_goal(), g.limits, g.start_position, g.start_quaternion,
                           g.base_pose, g.arm_positions)
        assert verdict.accepted, (g.name, verdict.code, verdict.reason)
        assert verdict.trajectory.duration == pytest.approx(g.plan_duration, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), index=st.integers(0, 10 ** 6))
def test_any_seed_draws_an_accepted_goal(seed, index):
    g = draw_goal(seed, index)
    verdict = validate(g.to_goal(), g.limits, g.start_position, g.start_quaternion,
                       g.base_pose, g.arm_positions)
    assert verdict.accepted, (g.name, verdict.reason)


def test_limits_waypoints_and_orientations_stay_within_the_ranges(goals):
    r = RANGES
    p0, q0 = start_pose()
    counts = set()
    for g in goals:
        lim = g.limits
        assert r.linear_velocity[0] <= lim.linear_velocity <= r.linear_velocity[1] <= 1.0
        assert r.linear_acceleration[0] <= lim.linear_acceleration \
            <= r.linear_acceleration[1] <= 3.0
        assert r.angular_velocity[0] <= lim.angular_velocity <= r.angular_velocity[1]
        assert r.angular_acceleration[0] <= lim.angular_acceleration \
            <= r.angular_acceleration[1]
        assert lim.linear_jerk == r.linear_jerk and lim.angular_jerk == r.angular_jerk
        n = len(g.positions)
        counts.add(n)
        assert 1 <= n <= 6 and len(g.quaternions) == len(g.stops) == n
        assert g.stops[-1]
        for p, q in zip(g.positions, g.quaternions, strict=False):
            assert np.linalg.norm(np.subtract(p, p0)) <= r.radius
            assert abs(p[1] - p0[1]) <= r.lateral and r.height[0] <= p[2] <= r.height[1]
            assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
            turn = np.linalg.norm(rotvec_from_quat(quat_multiply(np.asarray(q),
                                                                 quat_conjugate(np.asarray(q0)))))
            assert turn <= r.yaw + r.tilt + 1e-9
        assert g.plan_duration > 0 and g.path_length > 0
    assert len(counts) >= 4                  # the waypoint count does vary


def test_model_errors_stay_within_the_ranges_and_build_a_plant(goals):
    r = RANGES
    payloads = []
    for g in goals:
        e = g.model_errors
        e.validate()
        assert set(e.com_offsets) == set(e.mass_scale) == set(e.inertia_scale) == {
            f'arm_link_{i}' for i in range(1, 8)}
        assert all(abs(c) <= r.com_offset for v in e.com_offsets.values() for c in v)
        assert all(r.mass_scale[0] <= s <= r.mass_scale[1] for s in e.mass_scale.values())
        assert all(r.inertia_scale[0] <= s <= r.inertia_scale[1]
                   for s in e.inertia_scale.values())
        assert r.payload_mass[0] <= e.payload_mass <= r.payload_mass[1]
        assert abs(e.payload_offset[0]) <= r.payload_offset_xy
        assert r.payload_offset_z[0] <= e.payload_offset[2] <= r.payload_offset_z[1]
        payloads.append(e.payload_mass)
    assert np.ptp(payloads) > 0.5 * (r.payload_mass[1] - r.payload_mass[0])
    from zmp_mm_control.core.model import RobotModel
    assert 'payload_link' in apply_model_errors(RobotModel.from_urdf().urdf_text,
                                                goals[0].model_errors)


def test_rejected_draws_are_drawn_again_and_counted():
    # lateral offsets up to 1.2 m: many draws need a joint beyond its margin (the tool far to
    # the side of a base that keeps its bearing band) and are rejected
    wide = GoalRanges(lateral=1.2)
    gs = draw_goals(10, seed=3, ranges=wide)
    assert sum(g.redraws for g in gs) >= 5
    for g in gs:
        assert validate(g.to_goal(), g.limits, g.start_position, g.start_quaternion,
                        g.base_pose, g.arm_positions).accepted
    # heights above the arm's reach (1.5 m): never accepted, the error names the goal
    with pytest.raises(RuntimeError, match=r'goal 3:0: no draw accepted in 5 .*OUT_OF_REACH'):
        draw_goal(3, 0, GoalRanges(height=(1.6, 1.7), max_draws=5))


def test_controller_presets_become_closed_loop_keyword_arguments():
    accepted = inspect.signature(ClosedLoop.__init__).parameters
    for name in CONTROLLERS:
        kwargs = closed_loop_kwargs(controller_options(name))
        assert set(kwargs) <= set(accepted), name
        assert kwargs['stability'] is not None
    paper = closed_loop_kwargs(controller_options('paper'))
    assert paper['zmp_shaping'] is False
    assert ('speed_scaling' in paper) == ('speed_scaling' in accepted)
    assert closed_loop_kwargs({'stability_enabled': False})['stability_enabled'] is False
    assert 'no_such_option' in closed_loop_kwargs({'no_such_option': 1})   # ClosedLoop refuses
    with pytest.raises(ValueError, match='unknown controller .*known'):
        controller_options('fast')


def _completion(fields: dict, start: float, duration: float, dt: float,
                chunk: int = 100) -> float:
    """CompletionWatch fed a log growing by `chunk` samples, as run_goal feeds it."""
    watch = CompletionWatch(start, duration, dt)
    log = SimpleNamespace(**{k: [] for k in fields})
    n = len(fields['t'])
    for k in range(0, n, chunk):
        for name, values in fields.items():
            getattr(log, name).extend(list(values[k:k + chunk]))
        watch(log)
    return watch.completion


def test_completion_time_is_read_from_the_log_when_it_has_the_trajectory_time():
    dt = 1e-3
    t = np.arange(0.0, 10.0, dt)
    start, duration = 2.0, 3.0
    # no scaling logged: the unscaled duration once the run got there
    assert _completion({'t': t}, start, duration, dt) == duration
    assert math.isnan(_completion({'t': t[t < 4.0]}, start, duration, dt))
    # half speed throughout: twice the plan's duration, in chunks of any size
    scaling = np.where(t >= start, 0.5, 0.0)
    for chunk in (1, 37, 100, len(t)):
        assert _completion({'t': t, 'speed_scaling': scaling}, start, duration, dt,
                           chunk) == pytest.approx(2 * duration, abs=2 * dt)
    tau = np.clip(0.5 * (t - start), 0.0, None)
    assert _completion({'t': t, 'plan_time': tau}, start, duration, dt) == \
        pytest.approx(2 * duration, abs=2 * dt)
    assert math.isnan(_completion({'t': t, 'plan_time': 0.1 * tau}, start, duration, dt))


def test_the_default_errors_are_within_the_ranges():
    # the ranges contain the plant's own default errors (docs/plant.md)
    d, r = ModelErrors.default(), RANGES
    assert all(abs(c) <= r.com_offset for v in d.com_offsets.values() for c in v)
    assert all(r.mass_scale[0] <= s <= r.mass_scale[1] for s in d.mass_scale.values())
    assert all(r.inertia_scale[0] <= s <= r.inertia_scale[1] for s in d.inertia_scale.values())
    assert r.payload_mass[0] <= d.payload_mass <= r.payload_mass[1]
    assert r.payload_offset_z[0] <= d.payload_offset[2] <= r.payload_offset_z[1]


def test_the_bench_offers_every_controller_preset():
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / 'bench' / 'bench_random_goals.py'
    spec = importlib.util.spec_from_file_location('bench_random_goals', path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert set(bench.ABLATION) == set(CONTROLLERS)
    assert bench.parse_option('zmp_shaping=false') == ('zmp_shaping', False)


class _StalledLoop:
    """ClosedLoop's surface that _run_plan uses: a plan that never advances (speed scaling
    at 0), ticks of dt; it stops the test if called more often than the limit allows."""

    def __init__(self, dt: float):
        self.dt, self.calls = dt, 0
        self.state = SimpleNamespace(t=0.0, tipped=False)
        self.follower = None

    def run(self, trajectory, seconds, log, start_time):
        self.calls += 1
        assert self.calls < 10_000, 'the goal run does not end'
        for _ in range(int(round(seconds / self.dt))):
            self.state.t += self.dt
            log.t.append(self.state.t)
            log.plan_time.append(0.0)


def test_a_stalled_goal_ends_unfinished_at_the_time_limit():
    # a limit 0.2 ms past a tick: 4 x 0.33355 s + 2 s = 3.3342 s
    loop = _StalledLoop(dt=1e-3)
    log = SimpleNamespace(t=[], plan_time=[])
    result: dict = {}
    outcome, detail = _run_plan(loop, log, SimpleNamespace(duration=0.33355), 0.0,
                                RunOptions(), result)
    assert outcome == 'unfinished' and '4 x its duration' in detail
    assert 4 * 0.33355 + 2.0 <= loop.state.t < 4 * 0.33355 + 2.0 + 1e-3


class _CrawlingLoop(_StalledLoop):
    """A loop whose follower's speed scaling reports a stall after 1 s of sim time."""

    def __init__(self, dt: float):
        super().__init__(dt)
        self.held = None
        scaling = SimpleNamespace(stalled=False,
                                  stall_reason=lambda: 'stalled: the plan advanced 0.01 s')
        self.follower = SimpleNamespace(done=False, scaling=scaling)

    def run(self, trajectory, seconds, log, start_time):
        super().run(trajectory, seconds, log, start_time)
        if self.follower.scaling.stalled:
            self.held = trajectory                 # the hold run after the abort
        self.follower.scaling.stalled = self.state.t >= 1.0 - 1e-9

    def start_sample(self):
        return SimpleNamespace(position=np.zeros(3), quaternion=np.array([0.0, 0.0, 0.0, 1.0]))


def test_a_stalled_plan_is_aborted_and_the_pose_held_as_the_node_does():
    loop = _CrawlingLoop(dt=1e-3)
    log = SimpleNamespace(t=[], plan_time=[])
    opts = RunOptions()
    outcome, detail = _run_plan(loop, log, SimpleNamespace(duration=5.0), 0.0, opts, {})
    assert outcome == 'aborted' and detail.startswith('stalled: the plan advanced'), detail
    assert loop.held is not None and loop.held.duration == 0.0     # a hold, not the plan
    # aborted at the first chunk boundary at or after the stall, then held for the tail
    assert 1.0 + opts.tail - 1e-6 <= loop.state.t <= 1.0 + opts.chunk + opts.tail + 1e-6


def test_disturbances_leave_the_goals_as_drawn_and_stay_within_their_ranges(goals):
    from dataclasses import replace

    from zmp_mm_control.sim.campaign import DISTURBED
    from zmp_mm_control.sim.disturbances import Payload, Push
    assert all(not g.disturbances for g in goals)       # off by default
    ranges = replace(RANGES, **DISTURBED)
    disturbed = draw_goals(N, seed=1, ranges=ranges)
    pushes = payloads = 0
    for g, d in zip(goals, disturbed, strict=True):
        # the same goal: its waypoints, limits and errors come from the goal's own stream
        assert replace(d, disturbances=g.disturbances) == g
        for e in d.disturbances:
            lo, hi = (t * d.plan_duration for t in ranges.disturbance_window)
            assert lo <= e.time <= hi
            if isinstance(e, Push):
                pushes += 1
                size = math.hypot(*e.impulse[:2])
                bounds = ranges.push_tool if e.at == 'tool' else ranges.push_base
                assert bounds[0] <= size <= bounds[1] and e.impulse[2] == 0.0
            else:
                assert isinstance(e, Payload)
                payloads += 1
                added = e.mass - d.model_errors.payload_mass
                assert ranges.pickup_mass[0] <= added <= ranges.pickup_mass[1]
        moved = d.disturbances_from(2.0)
        assert [e.time for e in moved] == [e.time + 2.0 for e in d.disturbances]
    # about half pushed, a third handed a payload (30 goals: binomial, 4 sigma)
    assert 15 - 11 <= pushes <= 15 + 11 and 10 - 10 < payloads <= 10 + 10
    assert 'push ' in ' '.join(g.describe() for g in disturbed)
