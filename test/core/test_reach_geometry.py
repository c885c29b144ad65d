"""The reach loop's arm geometry (core/zmp_shaping.py ``_ArmGeometry``) against pinocchio's
kinematics, and the reverse heading loop's weight and sign."""
import math

import numpy as np
import pinocchio as pin
import pytest

from zmp_mm_control.core.controller import ControllerConfig
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.zmp_shaping import (
    REACH_RADIAL_FULL,
    _ArmGeometry,
    _radial_share,
    _reverse_heading,
)

MODEL = RobotModel.from_urdf()
ARM = _ArmGeometry.of(MODEL)


def _joint(q, name):
    return MODEL.data.oMi[MODEL.model.getJointId(name)].translation.copy()


@pytest.mark.parametrize('seed', range(5))
def test_wrist_centre_and_distance_match_the_kinematics(seed):
    q = MODEL.random_configuration(np.random.default_rng(seed))
    pin.framesForwardKinematics(MODEL.model, MODEL.data, q)
    tool = MODEL.data.oMf[MODEL.ee_frame_id]
    wrist = tool.translation + tool.rotation @ ARM.wrist_in_tool
    np.testing.assert_allclose(wrist, _joint(q, 'arm_joint_6'), atol=1e-12)
    shoulder = _joint(q, 'arm_joint_2')
    assert ARM.wrist_distance(q[6]) == pytest.approx(np.linalg.norm(wrist - shoulder), abs=1e-12)
    assert shoulder[2] == pytest.approx(ARM.shoulder_height, abs=1e-12)   # on the base's axis


def test_reach_reference_ends_its_band_at_the_elbow_limits():
    cfg = ControllerConfig()
    # the paper's start: wrist 0.4 m out, 0.5 m above the shoulder: the reference is the start's
    assert ARM.reach_reference(0.4, 0.5, 0.1, cfg) == (0.4, 0.0)
    for height in (0.6, 0.7, -0.2):
        for start in (0.05, 0.4, 0.7):
            ref, rate = ARM.reach_reference(start, height, 0.1, cfg)
            # the horizontal reaches at which the elbow is at its limits (0: above the shoulder)
            far, near = (math.sqrt(max(ARM.wrist_distance(e) ** 2 - height ** 2, 0.0))
                         for e in (cfg.reach_elbow_min, cfg.reach_elbow_max))
            assert ref + cfg.reach_deadband <= far + 1e-12
            if ref != start:   # moved: one end of the band sits on an elbow limit
                assert min(abs(ref + cfg.reach_deadband - far),
                           abs(ref - cfg.reach_deadband - near)) < 1e-12
                h = 1e-6       # the rate is d ref / d height times the height's rate
                ahead, _ = ARM.reach_reference(start, height + h * 0.1, 0.1, cfg)
                assert rate == pytest.approx((ahead - ref) / h, rel=1e-4)


def test_reverse_heading_weights_motion_toward_the_base_back():
    cfg = ControllerConfig()
    assert _reverse_heading((0.3, 0.0), 0.0, cfg) == (0.0, 0.0)          # forward
    assert _reverse_heading((0.0, 0.3), 0.0, cfg) == (0.0, 0.0)          # sideways
    assert _reverse_heading((-1e-5, 0.0), 0.0, cfg) == (0.0, 0.0)        # at rest
    weight, error = _reverse_heading((-0.3, 0.0), 0.0, cfg)              # straight back
    assert (weight, error) == (pytest.approx(1.0), pytest.approx(0.0))
    weight, error = _reverse_heading((-0.3, 0.06), 0.0, cfg)    # back and left: turn right
    assert weight == pytest.approx(1.0) and error == pytest.approx(-math.atan2(0.06, 0.3))
    weight, _ = _reverse_heading((-0.3, 0.3 * math.tan(0.85)), 0.0, cfg)   # 49 degrees off
    assert weight == 0.0
    weight, _ = _reverse_heading((-0.3, 0.3 * math.tan(0.6)), 0.0, cfg)   # 34 degrees
    assert 0.0 < weight < 1.0
    assert _reverse_heading((-0.3, 0.0), 0.0, ControllerConfig(reverse_heading_gain=0.0)) \
        == (0.0, 0.0)


@pytest.mark.parametrize('bearing_deg', [0, 30, 60, 71, 80, 89, 91, 100, 120, 150, 180, -45,
                                         -100, -170])
def test_the_reach_loop_drives_the_way_that_shortens_the_reach(bearing_deg):
    # the tool fixed in odom at a bearing from the arm's mount: driving the base forward by
    # eps changes the reach by d, by geometry; the loop's forward share has the sign of -d
    # (positive: driving forward shortens it), full where |d / eps| >= REACH_RADIAL_FULL
    b, reach, eps = math.radians(bearing_deg), 0.7, 1e-6
    tool = np.array([math.cos(b), math.sin(b)]) * reach
    d = np.linalg.norm(tool - [eps, 0.0]) - reach
    share = _radial_share(b)
    assert share == pytest.approx(max(-1.0, min(1.0, -d / eps / REACH_RADIAL_FULL)), abs=1e-5)
    if abs(d / eps) >= REACH_RADIAL_FULL:
        assert abs(share) == 1.0 and share * d < 0
