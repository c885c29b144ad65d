"""Foxglove messages (foxglove-sdk) of the live view, from plain numbers (no ROS types here).

Channels (Foxglove topics) and what each draws; docs/view.md:

- ``/tf`` (foxglove.FrameTransforms): ``odom`` -> ``base_link`` (REP 105, from /odom) and
  ``base_link`` -> every link (the nominal model's forward kinematics of /joint_states);
- ``/view/robot`` (foxglove.SceneUpdate): one entity per link, its shapes in ``base_link``;
- ``/view/zmp``, ``/view/cop``, ``/view/com``: spheres (the COM with a line down to the floor);
- ``/view/support_polygon``, ``/view/planned_path``: line loops / strips.
"""
from __future__ import annotations

import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from .robot_shapes import LinkShape, quaternion_xyzw

ROBOT_TOPIC = '/view/robot'
TF_TOPIC = '/tf'
MARKER_TOPICS = ('/view/zmp', '/view/cop', '/view/com', '/view/support_polygon',
                 '/view/planned_path')

ZMP_COLOR = (0.9, 0.1, 0.1, 1.0)          # estimate (/zmp): red
COP_COLOR = (0.1, 0.75, 0.2, 1.0)         # truth (/ground_truth/cop): green
COM_COLOR = (0.15, 0.35, 0.95, 1.0)       # /com: blue
POLYGON_COLOR = (0.95, 0.8, 0.1, 1.0)
PATH_COLOR = (0.1, 0.8, 0.85, 1.0)
MARKER_DIAMETER = 0.05                    # [m] ZMP / CoP / COM spheres
LINE_THICKNESS = 3.0                      # [px] (scale-invariant lines)
MAX_PATH_POINTS = 2000                    # a longer /planned_path is decimated to this


def timestamp(ns: int) -> Timestamp:
    return Timestamp(sec=int(ns // 1_000_000_000), nsec=int(ns % 1_000_000_000))


def color(rgba) -> Color:
    r, g, b, a = rgba
    return Color(r=float(r), g=float(g), b=float(b), a=float(a))


def _vector_quaternion(T: np.ndarray) -> tuple[Vector3, Quaternion]:
    x, y, z, w = quaternion_xyzw(T[:3, :3])
    return (Vector3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            Quaternion(x=x, y=y, z=z, w=w))


def pose(T: np.ndarray) -> Pose:
    position, orientation = _vector_quaternion(T)
    return Pose(position=position, orientation=orientation)


def point_pose(xyz) -> Pose:
    return Pose(position=Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


def frame_transform(ns: int, parent: str, child: str, T: np.ndarray) -> FrameTransform:
    translation, rotation = _vector_quaternion(T)
    return FrameTransform(timestamp=timestamp(ns), parent_frame_id=parent, child_frame_id=child,
                          translation=translation, rotation=rotation)


def transforms(ns: int, odom_T_base: np.ndarray | None,
               link_poses: dict[str, np.ndarray] | None, base_frame: str = 'base_link',
               odom_frame: str = 'odom') -> FrameTransforms:
    """``odom`` -> ``base_link`` (when known) and ``base_link`` -> each link."""
    out = []
    if odom_T_base is not None:
        out.append(frame_transform(ns, odom_frame, base_frame, odom_T_base))
    for link, T in (link_poses or {}).items():
        if link != base_frame:
            out.append(frame_transform(ns, base_frame, link, T))
    return FrameTransforms(transforms=out)


def robot_update(ns: int, shape_poses: list[tuple[LinkShape, np.ndarray]],
                 frame: str = 'base_link') -> SceneUpdate:
    """One entity per link (id ``link/<name>``) with its shapes placed in `frame`."""
    by_link: dict[str, dict[str, list]] = {}
    for shape, T in shape_poses:
        prims = by_link.setdefault(shape.link, {'cubes': [], 'cylinders': [], 'spheres': []})
        size = Vector3(x=shape.size[0], y=shape.size[1], z=shape.size[2])
        if shape.kind == 'box':
            prims['cubes'].append(CubePrimitive(pose=pose(T), size=size, color=color(shape.color)))
        elif shape.kind == 'cylinder':
            prims['cylinders'].append(CylinderPrimitive(pose=pose(T), size=size, bottom_scale=1.0,
                                                        top_scale=1.0, color=color(shape.color)))
        else:
            prims['spheres'].append(SpherePrimitive(pose=pose(T), size=size,
                                                    color=color(shape.color)))
    stamp = timestamp(ns)
    return SceneUpdate(entities=[
        SceneEntity(timestamp=stamp, frame_id=frame, id=f'link/{link}', frame_locked=True, **p)
        for link, p in by_link.items()])


def sphere_update(ns: int, entity_id: str, frame: str, xyz, rgba,
                  drop_to_floor: bool = False) -> SceneUpdate:
    """A sphere at `xyz` in `frame`; with `drop_to_floor` a line down to z = 0 under it."""
    d = MARKER_DIAMETER
    lines = []
    if drop_to_floor:
        lines.append(LinePrimitive(
            type=LinePrimitiveLineType.LineStrip, pose=point_pose((0, 0, 0)),
            thickness=LINE_THICKNESS / 2, scale_invariant=True, color=color(rgba),
            points=[Point3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                    Point3(x=float(xyz[0]), y=float(xyz[1]), z=0.0)]))
    return SceneUpdate(entities=[SceneEntity(
        timestamp=timestamp(ns), frame_id=frame, id=entity_id, frame_locked=True,
        spheres=[SpherePrimitive(pose=point_pose(xyz), size=Vector3(x=d, y=d, z=d),
                                 color=color(rgba))],
        lines=lines)])


def line_update(ns: int, entity_id: str, frame: str, points, rgba,
                closed: bool = False) -> SceneUpdate:
    """A line strip (or, `closed`, a loop) through `points` (n x 3) in `frame`."""
    points = np.asarray(points, float).reshape(-1, 3)
    if len(points) > MAX_PATH_POINTS:
        keep = np.unique(np.linspace(0, len(points) - 1, MAX_PATH_POINTS).round().astype(int))
        points = points[keep]
    kind = LinePrimitiveLineType.LineLoop if closed else LinePrimitiveLineType.LineStrip
    return SceneUpdate(entities=[SceneEntity(
        timestamp=timestamp(ns), frame_id=frame, id=entity_id, frame_locked=True,
        lines=[LinePrimitive(type=kind, pose=point_pose((0, 0, 0)), thickness=LINE_THICKNESS,
                             scale_invariant=True, color=color(rgba),
                             points=[Point3(x=float(x), y=float(y), z=float(z))
                                     for x, y, z in points])])])
