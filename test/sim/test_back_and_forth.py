"""Goals back and forth (0.2 m along x at the generator's default limits, 0.25 m/s and 1 m/s^2,
0.3 s apart), the soak's motion, in-process: the base's reach oscillation that holding the ZMP
excites must be damped, not pumped. With the first ZMP shaping (undamped but for 0.01 s of
(v0 - v0_cmd)) the base reached 2 m/s and the robot tipped on the third goal."""
import numpy as np

from zmp_mm_control.core.stability import StabilityGains
from zmp_mm_control.core.trajectory import Limits
from zmp_mm_control.sim.closed_loop import ClosedLoop, straight_line
from zmp_mm_control.sim.scenario import GENERATOR_LIMITS, first_tip, load_scenario

GOALS = 8


def test_goals_back_and_forth_do_not_pump_the_base():
    sc = load_scenario('paper')
    loop = ClosedLoop(sc.initial_arm_positions, sc.model_errors, stability=StabilityGains())
    try:
        limits = Limits(**GENERATOR_LIMITS)
        log = loop.run(straight_line(loop.start_sample(), (0, 0, 0), limits), 1.0)
        peaks = []
        for k in range(GOALS):
            traj = straight_line(loop.start_sample(), (0.2 * (-1) ** k, 0, 0), limits)
            n = len(log.t)
            loop.run(traj, traj.duration + 0.3, log=log, start_time=loop.state.t)
            peaks.append(float(np.abs(np.asarray(log.base_velocity)[n:, 0]).max()))
        a = log.arrays()
        print(f'\nbase speed peak per goal [m/s]: {np.round(peaks, 3).tolist()}; least true-CoP '
              f'margin {np.nanmin(a["margin"]) * 1e3:.0f} mm')
        assert first_tip(log) is None
        assert np.nanmin(a['margin']) > 0.1
        assert max(peaks[-3:]) <= 1.05 * max(peaks[:3])      # not growing goal after goal
        assert set(a['mode']) == {'tracking'}
    finally:
        loop.close()
