"""config/robot.yaml (the README's Table I) agrees with the URDF the model loads."""
import numpy as np
import pytest
import yaml

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.robot_parameters import ARM_HOME, RobotParameters
from zmp_mm_control.paths import config_path


def test_config_matches_urdf():
    computed = RobotParameters.from_model(RobotModel.from_urdf()).as_dict()
    written = yaml.safe_load(config_path('robot.yaml').read_text())['robot']
    np.testing.assert_allclose(written['arm_home'], ARM_HOME)
    for key, value in computed.items():
        if isinstance(value, dict):
            for k, v in value.items():
                assert written[key][k] == pytest.approx(v, abs=1e-3), f'{key}.{k}'
        else:
            assert written[key] == pytest.approx(value, abs=1e-3), key


def test_support_polygon_holds_desired_zmp_with_room():
    """Wheels at the axle, casters ahead: (0.2, 0) is at least 0.15 m inside every edge."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(RobotModel.from_urdf().urdf_text)
    points = []
    for j in root.findall('joint'):
        if j.get('name') in ('left_wheel_joint', 'right_wheel_joint', 'caster_1_joint',
                             'caster_2_joint'):
            x, y, _ = (float(v) for v in j.find('origin').get('xyz').split())
            points.append((x, y))
    pts = np.array(points)
    centre = pts.mean(axis=0)
    order = np.argsort(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))
    poly = pts[order]
    zmp = np.array([0.2, 0.0])
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        edge = b - a
        normal = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)   # outward for CCW
        assert (a - zmp) @ normal > 0.15
