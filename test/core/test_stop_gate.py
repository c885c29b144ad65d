"""The ZMP shaping's stop gate (core/zmp_shaping.py): base motion that would wind an arm joint
into its stop is taken from the base's acceleration near the stop and its rate braked; motion
the other way, and everything away from the stops, passes unchanged."""
import numpy as np
import pytest

from zmp_mm_control.core.controller import ControllerConfig, WholeBodyController
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.types import Observation
from zmp_mm_control.core.zmp_shaping import STOP_GATE_FROM, STOP_GATE_FULL

PAPER_ARM = np.array([0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0])


@pytest.fixture(scope='module')
def ctrl():
    return WholeBodyController(RobotModel.from_urdf())


def _gate(ctrl, arm, a, v=(0.0, 0.0)):
    obs = Observation(t=0.0, arm_position=np.asarray(arm, float), arm_velocity=np.zeros(7),
                      wheel_velocity=np.zeros(2), base_pose=np.zeros(3),
                      base_velocity=np.asarray(v, float))
    q = np.concatenate([obs.base_pose, obs.arm_position])
    rd = ctrl._reduced_dynamics(q, np.concatenate([obs.base_velocity, np.zeros(7)]))
    out = ctrl.shaping._stop_gate(obs, rd, a[0], a[1], v[0], v[1], ControllerConfig())
    winding = -np.linalg.pinv(rd.J[:, 2:]).dot(rd.J[:, :2])
    # the winding keeps the tool still: J_arm W + J_base = 0 (the 6-d task has rank 6)
    assert np.allclose(rd.J[:, 2:].dot(winding) + rd.J[:, :2], 0.0, atol=1e-9)
    return out, winding


def test_away_from_the_stops_nothing_changes(ctrl):
    out, _ = _gate(ctrl, PAPER_ARM, (1.0, -2.0), (0.3, 0.4))
    assert out == (1.0, -2.0) and ctrl.shaping.stop_gate == 1.0


@pytest.mark.parametrize('gap, share', [(STOP_GATE_FULL - 0.01, 0.0),
                                        ((STOP_GATE_FROM + STOP_GATE_FULL) / 2, 0.5),
                                        (STOP_GATE_FROM + 0.01, 1.0)])
def test_yaw_winding_the_wrist_roll_into_its_stop_is_gated(ctrl, gap, share):
    """arm_joint_7 (the wrist roll, 1 rad per rad of base yaw with the tool held) `gap` inside
    its upper stop: the yaw acceleration that winds it there keeps `share` of itself, the
    other way it is untouched."""
    arm = PAPER_ARM.copy()
    upper = ctrl.model.limits.upper[6]
    arm[6] = upper - gap
    _, winding = _gate(ctrl, arm, (0.0, 0.0))
    assert abs(winding[6, 1]) > 0.5
    toward = np.sign(winding[6, 1])           # the base yaw rate's sign that winds it up
    (a_x, a_y), _ = _gate(ctrl, arm, (0.0, 2.0 * toward))
    assert a_y == pytest.approx(2.0 * toward * share) and a_x == 0.0
    (_, a_y), _ = _gate(ctrl, arm, (0.0, -2.0 * toward))
    assert a_y == -2.0 * toward
    # already turning that way: the rate is braked by what the gate takes
    (_, a_y), _ = _gate(ctrl, arm, (0.0, 0.0), (0.0, 0.4 * toward))
    damping = ControllerConfig().reverse_yaw_damping
    assert a_y == pytest.approx(-(1.0 - share) * damping * 0.4 * toward)
