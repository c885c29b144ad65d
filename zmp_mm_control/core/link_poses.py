"""Link placements of the nominal robot from its joint positions (what robot_state_publisher does).

Every URDF joint gives one transform, its parent link to its child link: fixed joints a constant
one, moving joints (revolute, continuous, prismatic) one that follows the joint position. The
root link (``base_link``) is placed in ``odom`` by the base pose. Computed with pinocchio's
forward kinematics of the full nominal model (wheels included), so the transforms are those of
the model the controller and observer use (``model.py`` removes the wheels, whose angles do not
matter there).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

MOVING_TYPES = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class UrdfJoint:
    """One joint of the URDF: its name, type and the links it connects."""
    name: str
    type: str
    parent: str
    child: str


@dataclass(frozen=True)
class Transform:
    """parent_T_child: the child frame's origin [m] and orientation (x, y, z, w) in the parent."""
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def parse_urdf_tree(urdf_text: str) -> tuple[str, list[str], list[UrdfJoint]]:
    """(root link, every link in file order, every joint in file order) of a URDF."""
    try:
        robot = ET.fromstring(urdf_text)
    except ET.ParseError as exc:
        raise ValueError(f'the robot description is not valid XML ({exc})') from None
    links = [str(e.get('name')) for e in robot.findall('link')]
    joints = []
    for e in robot.findall('joint'):
        parent, child = e.find('parent'), e.find('child')
        if parent is None or child is None:
            raise ValueError(f"URDF joint '{e.get('name')}' lacks a parent or child link")
        joints.append(UrdfJoint(str(e.get('name')), str(e.get('type')),
                                str(parent.get('link')), str(child.get('link'))))
    children = {j.child for j in joints}
    roots = [link for link in links if link not in children]
    if len(roots) != 1:
        raise ValueError(f'the URDF must have exactly one root link, found {roots}')
    return roots[0], links, joints


def _transform(parent: str, child: str, placement: pin.SE3) -> Transform:
    x, y, z, qx, qy, qz, qw = pin.SE3ToXYZQUAT(placement).tolist()
    return Transform(parent, child, (x, y, z), (qx, qy, qz, qw))


class LinkPoses:
    """The link transforms of a URDF robot as functions of its joint positions.

    poses = LinkPoses(urdf_text)
    poses.static_transforms()                     # fixed joints, once
    poses.moving_transforms(names, positions)     # every moving joint, per state
    poses.link_placements(names, positions, base_position, base_orientation)  # in odom
    """

    def __init__(self, urdf_text: str):
        self.root, self.links, self.joints = parse_urdf_tree(urdf_text)
        self.model: pin.Model = pin.buildModelFromXML(urdf_text)   # fixed base: the root link
        self.data: pin.Data = self.model.createData()
        self._frame = {link: self.model.getFrameId(link, pin.FrameType.BODY)
                       for link in self.links}
        missing = [link for link, fid in self._frame.items() if fid >= self.model.nframes]
        if missing:
            raise ValueError(f'links {missing} have no frame in the pinocchio model')
        self.moving = [j for j in self.joints if j.type in MOVING_TYPES]
        self.fixed = [j for j in self.joints if j.type not in MOVING_TYPES]
        self._slots = {}   # joint name -> (index in q, nq of the joint)
        # parent_T_child of a moving joint = parentlink_T_parentjoint * liMi * joint_T_childlink
        self._chain = []
        for j in self.moving:
            jid = self.model.getJointId(j.name)
            joint = self.model.joints[jid]
            self._slots[j.name] = (joint.idx_q, joint.nq)
            parent_frame = self.model.frames[self._frame[j.parent]]
            child_frame = self.model.frames[self._frame[j.child]]
            if (parent_frame.parentJoint != self.model.parents[jid]
                    or child_frame.parentJoint != jid):
                raise ValueError(f"joint '{j.name}': the pinocchio model does not connect "
                                 f"'{j.parent}' to '{j.child}' through it")
            pre, post = parent_frame.placement.inverse(), child_frame.placement
            self._chain.append((j.parent, j.child, None if pre.isIdentity() else pre, jid,
                                None if post.isIdentity() else post))
        self._order: tuple[str, ...] | None = None
        self._order_slots: list[tuple[int, int, int]] = []   # (index in positions, idx_q, nq)
        self._q = pin.neutral(self.model)
        self._forward(self._q)
        self._static = [self._relative(j) for j in self.fixed]

    @property
    def moving_joint_names(self) -> list[str]:
        return [j.name for j in self.moving]

    def _forward(self, q: np.ndarray) -> None:
        pin.framesForwardKinematics(self.model, self.data, q)

    def _relative(self, joint: UrdfJoint) -> Transform:
        oMp = self.data.oMf[self._frame[joint.parent]]
        oMc = self.data.oMf[self._frame[joint.child]]
        return _transform(joint.parent, joint.child, oMp.actInv(oMc))

    def configuration(self, names: Sequence[str], positions: Sequence[float]) -> np.ndarray:
        """pinocchio's q for joint positions given by name (a continuous joint as cos, sin);
        other names are ignored. Raises ValueError naming the moving joints that are missing."""
        names = tuple(names)
        if names != self._order:
            index = {n: i for i, n in enumerate(names)}
            lacking = [j.name for j in self.moving if j.name not in index]
            if lacking:
                raise ValueError(f'joint positions lack {lacking} (got {list(names)})')
            self._order = names
            self._order_slots = [(index[j.name],) + self._slots[j.name] for j in self.moving]
        if len(positions) != len(names):
            raise ValueError(f'{len(names)} joint names but {len(positions)} positions')
        q = self._q
        for i, idx, nq in self._order_slots:
            angle = float(positions[i])
            if nq == 1:
                q[idx] = angle
            else:
                q[idx], q[idx + 1] = np.cos(angle), np.sin(angle)
        return q

    def static_transforms(self) -> list[Transform]:
        """parent_T_child of every fixed joint (independent of the joint positions)."""
        return list(self._static)

    def moving_transforms(self, names: Sequence[str], positions: Sequence[float]
                          ) -> list[Transform]:
        """parent_T_child of every moving joint at the given joint positions."""
        return [Transform(j.parent, j.child, (v[0], v[1], v[2]), (v[3], v[4], v[5], v[6]))
                for j, v in zip(self.moving, self.moving_xyzquat(names, positions),
                                strict=True)]

    def moving_xyzquat(self, names: Sequence[str], positions: Sequence[float]
                       ) -> list[list[float]]:
        """:meth:`moving_transforms` as ``[x, y, z, qx, qy, qz, qw]`` lists (the fast path)."""
        pin.forwardKinematics(self.model, self.data, self.configuration(names, positions))
        liMi = self.data.liMi
        out = []
        for _parent, _child, pre, jid, post in self._chain:
            m = liMi[jid]
            if pre is not None:
                m = pre * m
            if post is not None:
                m = m * post
            out.append(pin.SE3ToXYZQUAT(m).tolist())
        return out

    def link_placements(self, names: Sequence[str], positions: Sequence[float],
                        base_position: Sequence[float] = (0.0, 0.0, 0.0),
                        base_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
                        ) -> dict[str, pin.SE3]:
        """odom_T_link of every link, the root placed at the base pose (x, y, z, qx, qy, qz, qw)."""
        x, y, z, w = (float(v) for v in base_orientation)
        odom_T_root = pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(),
                              np.asarray(base_position, float))
        self._forward(self.configuration(names, positions))
        return {link: odom_T_root * self.data.oMf[fid] for link, fid in self._frame.items()}
