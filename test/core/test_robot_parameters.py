"""The robot's facts come from the URDF (RobotModel): they agree with the README's Table I."""
import numpy as np
import pytest

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.robot_parameters import ARM_HOME, RobotParameters

# The README's Table I and arm dimensions, written down independently of the URDF [SI].
TABLE_I = {
    'wheel_gauge': 0.5, 'wheel_radius': 0.1, 'total_mass': 44.4, 'wheel_inertia': 0.01,
    'yaw_inertia': 3.2883, 'base_mass': 27.0, 'arm_mass': 17.4,
    'link_masses': {'arm_link_1': 4.0, 'arm_link_2': 4.0, 'arm_link_3': 3.0,
                    'arm_link_4': 2.5, 'arm_link_5': 2.0, 'arm_link_6': 1.2, 'arm_link_7': 0.7},
    'shoulder_height': 0.6, 'upper_arm_length': 0.4, 'forearm_length': 0.4,
    'wrist_length': 0.15,
}


def test_urdf_matches_table_i():
    computed = RobotParameters.from_model(RobotModel.from_urdf()).as_dict()
    written = TABLE_I
    assert set(computed) == set(written)
    np.testing.assert_allclose(ARM_HOME, [0.0, 0.5, 0.0, -1.2, 0.0, 0.7, 0.0])
    for key, value in computed.items():
        if isinstance(value, dict):
            for k, v in value.items():
                assert written[key][k] == pytest.approx(v, abs=1e-3), f'{key}.{k}'
        else:
            assert written[key] == pytest.approx(value, abs=1e-3), key


def test_support_polygon_holds_desired_zmp_with_room():
    """Wheels at the axle, casters ahead: (0.2, 0) is at least 0.15 m inside every edge."""
    urdf = RobotModel.from_urdf().urdf
    points = [urdf.joint(n).xyz[:2] for n in ('left_wheel_joint', 'right_wheel_joint',
                                               'caster_1_joint', 'caster_2_joint')]
    pts = np.array(points)
    centre = pts.mean(axis=0)
    order = np.argsort(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))
    poly = pts[order]
    zmp = np.array([0.2, 0.0])
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        edge = b - a
        normal = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)   # outward for CCW
        assert (a - zmp) @ normal > 0.15
