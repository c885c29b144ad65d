"""The ZMP shift rows agree with the ZMP of eqs. 9-10 (centroidal form) to the linearisation."""
import numpy as np

from zmp_mm_control.core.controller import NU, WholeBodyController
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.zmp import ZmpCalculator, to_base_frame
from zmp_mm_control.core.zmp_feedforward import zmp_shift_rows


def test_shift_rows_match_the_zmp_of_eqs_9_10():
    model = RobotModel.from_urdf()
    controller = WholeBodyController(model)
    calc = ZmpCalculator(model)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = model.random_configuration(rng)
        nu = rng.normal(scale=0.3, size=NU)
        nud = rng.normal(scale=0.3, size=NU)
        rd = controller.reduced_dynamics(q, nu)
        R, r0 = zmp_shift_rows(model.model, model.data, q, rd.qdot, rd.S, rd.Sdot_nu,
                               model.total_mass, model.gravity)
        sums = calc.sums_centroidal(q, rd.qdot, rd.S @ nud + rd.Sdot_nu)
        shift = (to_base_frame(sums.zmp, q) - to_base_frame(sums.com, q))[:2]
        # the only approximation: p_z' dropped from the denominator (|p_z'| << m g)
        rel = abs(sums.momentum_rate[2]) / (model.total_mass * model.gravity)
        np.testing.assert_allclose(R @ nud + r0, shift, atol=2 * rel * np.abs(shift).max() + 1e-9)
