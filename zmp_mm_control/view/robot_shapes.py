"""The robot as simple shapes placed by the nominal model's forward kinematics (ROS-free).

Each link's URDF ``<visual>`` geometry (box, cylinder, sphere; a link without a visual falls
back to its ``<collision>``; meshes are left out) becomes a :class:`LinkShape`.
:class:`RobotPoser` places them in ``base_link`` from the arm's joint angles with
``core.model.RobotModel`` (pinocchio), and turns the wheels by their angles about their axles.
The base's pose in ``odom`` is not applied here: it is the ``odom`` -> ``base_link`` transform.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..core.model import ARM, ARM_JOINTS, BASE_FRAME, NQ, WHEEL_JOINTS, RobotModel


@dataclass(frozen=True)
class LinkShape:
    """One link's visual: ``kind`` is 'box', 'cylinder' (axis z) or 'sphere'; ``size`` the full
    extents along x, y, z [m]; ``origin`` link_T_shape (4 x 4); ``color`` RGBA in [0, 1]."""
    link: str
    kind: str
    size: tuple[float, float, float]
    origin: np.ndarray
    color: tuple[float, float, float, float]


# URDF material names of this package's robot -> RGBA (the URDF declares them by name only)
MATERIAL_COLORS = {
    'grey': (0.55, 0.57, 0.6, 1.0),
    'orange': (0.95, 0.55, 0.15, 1.0),
    'dark': (0.15, 0.15, 0.17, 1.0),
    'black': (0.1, 0.1, 0.1, 1.0),
    'blue': (0.2, 0.4, 0.85, 1.0),
}
DEFAULT_COLOR = (0.7, 0.7, 0.72, 1.0)


def _floats(text: str | None, n: int, default: float = 0.0) -> tuple[float, ...]:
    if not text:
        return (default,) * n
    values = tuple(float(v) for v in text.split())
    if len(values) != n:
        raise ValueError(f'expected {n} numbers, got {text!r}')
    return values


def _origin(element: ET.Element | None) -> np.ndarray:
    """4 x 4 transform of a URDF ``<origin xyz rpy>`` (identity when absent)."""
    T = np.eye(4)
    if element is None:
        return T
    T[:3, :3] = pin.rpy.rpyToMatrix(*_floats(element.get('rpy'), 3))
    T[:3, 3] = _floats(element.get('xyz'), 3)
    return T


def _material_colors(root: ET.Element) -> dict[str, tuple]:
    colors = dict(MATERIAL_COLORS)
    for material in root.findall('material'):
        rgba = material.find('color')
        if rgba is not None and material.get('name'):
            colors[material.get('name')] = _floats(rgba.get('rgba'), 4, 1.0)
    return colors


def shapes_from_urdf(urdf_text: str) -> list[LinkShape]:
    """Every link's box / cylinder / sphere visuals, in URDF order; raises ValueError naming the
    link on a malformed geometry."""
    root = ET.fromstring(urdf_text)
    colors = _material_colors(root)
    shapes = []
    for link in root.findall('link'):
        name = link.get('name')
        elements = link.findall('visual') or link.findall('collision')
        for element in elements:
            geometry = element.find('geometry')
            if geometry is None:
                continue
            material = element.find('material')
            color = DEFAULT_COLOR
            if material is not None:
                inline = material.find('color')
                color = (_floats(inline.get('rgba'), 4, 1.0) if inline is not None
                         else colors.get(material.get('name'), DEFAULT_COLOR))
            try:
                shape = _shape(geometry)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"link '{name}': bad geometry ({exc})") from None
            if shape is not None:
                kind, size = shape
                shapes.append(LinkShape(name, kind, size, _origin(element.find('origin')),
                                        tuple(float(c) for c in color)))
    return shapes


def _shape(geometry: ET.Element) -> tuple[str, tuple[float, float, float]] | None:
    box = geometry.find('box')
    if box is not None:
        return 'box', _floats(box.get('size'), 3)
    cylinder = geometry.find('cylinder')
    if cylinder is not None:
        d = 2.0 * float(cylinder.get('radius'))
        return 'cylinder', (d, d, float(cylinder.get('length')))
    sphere = geometry.find('sphere')
    if sphere is not None:
        d = 2.0 * float(sphere.get('radius'))
        return 'sphere', (d, d, d)
    return None     # mesh: not drawn


def _joint_axes(urdf_text: str) -> dict[str, tuple[str, np.ndarray]]:
    """joint name -> (child link, unit axis in the child frame)."""
    out = {}
    for joint in ET.fromstring(urdf_text).findall('joint'):
        child, axis_element = joint.find('child'), joint.find('axis')
        axis = np.array(_floats(axis_element.get('xyz') if axis_element is not None else None, 3))
        if not np.any(axis):
            axis = np.array([1.0, 0.0, 0.0])      # URDF's default axis
        if child is not None:
            out[joint.get('name')] = (child.get('link'), axis / np.linalg.norm(axis))
    return out


class RobotPoser:
    """base_link_T_link of every link with shapes, from 7 arm angles and 2 wheel angles."""

    def __init__(self, urdf_text: str, model: RobotModel | None = None):
        self.model = model or RobotModel(urdf_text)
        self.shapes = shapes_from_urdf(urdf_text)
        pin_model = self.model.model
        self.links = list(dict.fromkeys(s.link for s in self.shapes))
        missing = [n for n in self.links if not pin_model.existFrame(n)]
        if missing:
            raise ValueError(f'links {missing} of the URDF are not frames of the model')
        self._frame_ids = {n: pin_model.getFrameId(n) for n in self.links}
        self._base_id = pin_model.getFrameId(BASE_FRAME)
        axes = _joint_axes(urdf_text)
        self._wheels = {axes[j][0]: axes[j][1] for j in WHEEL_JOINTS if j in axes}
        self._q = np.zeros(NQ)

    def link_poses(self, arm_q, wheel_angles=(0.0, 0.0)) -> dict[str, np.ndarray]:
        """link -> base_link_T_link (4 x 4) for the arm angles [rad] (order ARM_JOINTS) and the
        wheel angles [rad] (order WHEEL_JOINTS)."""
        arm_q = np.asarray(arm_q, float)
        if arm_q.shape != (len(ARM_JOINTS),) or not np.all(np.isfinite(arm_q)):
            raise ValueError(f'arm angles must be {len(ARM_JOINTS)} finite numbers, got {arm_q}')
        self._q[:] = 0.0
        self._q[ARM] = arm_q
        model, data = self.model.model, self.model.data
        pin.framesForwardKinematics(model, data, self._q)
        base_inv = data.oMf[self._base_id].inverse()
        poses = {n: (base_inv * data.oMf[f]).homogeneous for n, f in self._frame_ids.items()}
        for (link, axis), angle in zip(self._wheels.items(), wheel_angles, strict=False):
            if link in poses and np.isfinite(angle):
                spin = np.eye(4)
                spin[:3, :3] = pin.exp3(axis * float(angle))
                poses[link] = poses[link] @ spin
        return poses

    def shape_poses(self, arm_q, wheel_angles=(0.0, 0.0)) -> list[tuple[LinkShape, np.ndarray]]:
        """Every shape with base_link_T_shape (4 x 4)."""
        poses = self.link_poses(arm_q, wheel_angles)
        return [(s, poses[s.link] @ s.origin) for s in self.shapes]


def quaternion_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    q = pin.Quaternion(np.asarray(R, float))
    q.normalize()
    return float(q.x), float(q.y), float(q.z), float(q.w)
