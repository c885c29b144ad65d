"""A fixed subset of the random-goal campaign (seed 1, sim/campaign.py): 20 short goals the
generator accepts (plan <= 2.5 s: up to 1 m/s and 3 m/s^2, random orientations near the start's,
random model errors), each run in-process with the default controller (2 s hold, the goal, 2 s
after it): the robot must stay upright with the true CoP at least MIN_MARGIN inside the support
polygon, the tool within MAX_ERROR_ACCEL of its reference while accelerating, and the goal must
complete. The whole campaign: scripts/bench random_goals."""
import pytest

from zmp_mm_control.sim.campaign import draw_goal, run_goal

SEED = 1
#: The first 20 goals of seed 1 whose plan lasts at most MAX_PLAN seconds.
#: (37 and 99 left it when the generator's stability check re-timed them: 2.59 and 2.74 s)
GOALS = (15, 19, 21, 25, 36, 52, 58, 69, 77, 113, 120, 130, 141, 144, 147, 149, 157, 165, 179,
         192)
MAX_PLAN = 2.5          # [s]
MIN_MARGIN = 0.0366     # [m] least true-CoP margin to the support polygon's edges (measured:
                        # 55.0 mm, goal 1:141)
MAX_ERROR_ACCEL = 0.80e-3   # [m] tool error while accelerating (measured: at most 0.53 mm, 1:141)


@pytest.mark.slow
def test_default_controller_survives_short_random_goals():
    goals = [draw_goal(SEED, i) for i in GOALS]
    assert all(g.plan_duration <= MAX_PLAN for g in goals)     # the subset is what it says
    failures = []
    lines = []
    for g in goals:
        r = run_goal(g, controller='default')
        lines.append(f'{g.name:>7} {r.outcome:>10} margin {r.min_margin * 1e3:7.1f} mm, tool '
                     f'error accel {r.max_error_accel * 1e3:6.1f} mm, completion '
                     f'{r.completion_ratio:.3f}: {g.describe()}')
        if r.fell or r.outcome != 'ok' or not r.min_margin >= MIN_MARGIN \
                or not r.max_error_accel <= MAX_ERROR_ACCEL:
            failures.append(lines[-1])
    print('\n' + '\n'.join(lines))
    assert not failures, f'{len(failures)} of {len(goals)} goals:\n' + '\n'.join(failures)
