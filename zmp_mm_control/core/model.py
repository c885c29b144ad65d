"""The nominal robot as the controller and observer believe it: a pinocchio model.

Generalized coordinates ``q = [x0, y0, psi0, q1 .. q7]`` (10): the base as three virtual
joints (prismatic x, prismatic y, revolute z, in ``odom``) and the seven arm joints. The wheels
are locked out of the model (their mass and inertia ride on the base); they are the actuators
of the base, see ``diffdrive.py``. Velocities ``v = dq/dt`` with the same layout.
"""
from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

ARM_JOINTS = tuple(f'arm_joint_{i}' for i in range(1, 8))
WHEEL_JOINTS = ('left_wheel_joint', 'right_wheel_joint')
JOINT_NAMES = ARM_JOINTS + WHEEL_JOINTS    # the order of /joint_states and /joint_commands
NQ = 10                                     # [x0, y0, psi0, q1..q7]
BASE = slice(0, 3)
ARM = slice(3, 10)
EE_FRAME = 'ee_link'
BASE_FRAME = 'base_link'




@dataclass(frozen=True)
class ArmFriction:
    """The arm joints' Coulomb friction as identified on the robot (the plant's true friction by
    default, the observer's and the controller's model of it)."""

    static: float = 0.5                 # [N m] a joint at rest holds up to this
    dynamic: float = 0.3                # [N m] a moving joint
    stiction_velocity: float = 1e-3     # [rad/s] slower = at rest


ARM_FRICTION = ArmFriction()


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint: origin in its parent link [m, rad]; limits (inf when absent)."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float


@dataclass(frozen=True)
class UrdfFacts:
    """What the package reads from a URDF besides pinocchio's model: joints and the origin of
    each link's first collision geometry (xyz, rpy), by name."""

    joints: dict[str, UrdfJoint]
    collision_origins: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]

    def joint(self, name: str) -> UrdfJoint:
        """The joint called `name`; ValueError naming it when the URDF lacks it."""
        if name not in self.joints:
            raise ValueError(f'URDF lacks joint {name!r}')
        return self.joints[name]

    @property
    def wheel_gauge(self) -> float:
        """W [m]: distance between the driven wheels' axle origins."""
        left, right = (self.joint(n).xyz for n in WHEEL_JOINTS)
        return math.dist(left, right)

    @property
    def wheel_axle_height(self) -> float:
        """[m] the wheels' axle above the base origin (on the ground): the wheel radius."""
        return self.joint(WHEEL_JOINTS[0]).xyz[2]

    @property
    def wheel_effort_limit(self) -> float:
        """[N m] a driven wheel's torque limit."""
        return self.joint(WHEEL_JOINTS[0]).effort


def _triple(text: str | None) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in (text or '0 0 0').split())
    return x, y, z


def _xyz_rpy(elem) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    origin = elem.find('origin') if elem is not None else None
    if origin is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return _triple(origin.get('xyz')), _triple(origin.get('rpy'))


def _limit(limit, key: str) -> float:
    default = -math.inf if key == 'lower' else math.inf
    return default if limit is None or limit.get(key) is None else float(limit.get(key))


def _link(joint, tag: str) -> str:
    elem = joint.find(tag)
    if elem is None or not elem.get('link'):
        raise ValueError(f"URDF joint {joint.get('name')!r} lacks its {tag}")
    return str(elem.get('link'))


@functools.lru_cache(maxsize=8)
def parse_urdf(urdf_text: str) -> UrdfFacts:
    """The URDF's joints and collision origins (parsed once per text)."""
    root = ET.fromstring(urdf_text)
    joints = {}
    for j in root.findall('joint'):
        xyz, rpy = _xyz_rpy(j)
        limit = j.find('limit')
        name = str(j.get('name'))
        joints[name] = UrdfJoint(
            name=name, type=str(j.get('type')), parent=_link(j, 'parent'),
            child=_link(j, 'child'), xyz=xyz, rpy=rpy, lower=_limit(limit, 'lower'),
            upper=_limit(limit, 'upper'), effort=_limit(limit, 'effort'),
            velocity=_limit(limit, 'velocity'))
    collisions = {str(link.get('name')): _xyz_rpy(link.find('collision'))
                  for link in root.findall('link') if link.find('collision') is not None}
    return UrdfFacts(joints=joints, collision_origins=collisions)


def _planar_root() -> pin.JointModelComposite:
    root = pin.JointModelComposite(3)
    root.addJoint(pin.JointModelPX())
    root.addJoint(pin.JointModelPY())
    root.addJoint(pin.JointModelRZ())
    return root


@dataclass(frozen=True)
class JointLimits:
    """Arm joint limits from the URDF: position [rad], velocity [rad/s], effort [N m]."""
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class RobotModel:
    """pinocchio model + data of the nominal robot (10 dof), with the quantities the core needs.

    Follows pinocchio's style: one constant ``model``, one workspace ``data``; the methods
    compute on ``data`` and return copies.
    """

    def __init__(self, urdf_text: str):
        self.urdf_text = urdf_text
        self.urdf = parse_urdf(urdf_text)
        self.wheel_radius = self.urdf.wheel_axle_height        # [m]
        self.wheel_gauge = self.urdf.wheel_gauge               # [m]
        self.wheel_effort_limit = self.urdf.wheel_effort_limit  # [N m]
        full = pin.buildModelFromXML(urdf_text, _planar_root())
        wheel_ids = [full.getJointId(name) for name in WHEEL_JOINTS]
        self.wheel_axle_inertia = float(np.mean(
            [full.inertias[j].inertia[1, 1] for j in wheel_ids]))   # [kg m^2] about the axle
        self.model: pin.Model = pin.buildReducedModel(full, wheel_ids, pin.neutral(full))
        self.data: pin.Data = self.model.createData()
        assert self.model.nq == NQ and self.model.nv == NQ, (self.model.nq, self.model.nv)
        self.ee_frame_id = self.model.getFrameId(EE_FRAME)
        self.base_frame_id = self.model.getFrameId(BASE_FRAME)
        idx = [self.model.getJointId(n) for n in ARM_JOINTS]
        lower = self.model.lowerPositionLimit[ARM]
        upper = self.model.upperPositionLimit[ARM]
        self.limits = JointLimits(lower=np.array(lower), upper=np.array(upper),
                                  velocity=np.array(self.model.velocityLimit[ARM]),
                                  effort=np.array(self.model.effortLimit[ARM]))
        assert idx == list(range(2, 9)), idx
        self.total_mass = float(sum(i.mass for i in self.model.inertias))
        self.gravity = float(-self.model.gravity.linear[2])   # [m/s^2]
        ee = self.model.frames[self.ee_frame_id]
        self.tool_joint = ee.parentJoint                      # the link that holds a payload
        self._tool_placement = pin.SE3(ee.placement)          # ee_link in that joint's frame
        self._tool_inertia = pin.Inertia(self.model.inertias[self.tool_joint])
        # [m, m c] in ee_link -> [m, m c] in the tool joint's frame (ee_link is not rotated)
        assert np.allclose(ee.placement.rotation, np.eye(3))
        self.tool_lever_map = np.eye(4)
        self.tool_lever_map[1:, 0] = ee.placement.translation
        self._nominal_mass = self.total_mass
        self.payload_mass = 0.0                               # [kg] set_payload's
        self.payload_com = np.zeros(3)                        # [m] in ee_link

    def set_payload(self, mass: float, com) -> None:
        """A point mass `mass` [kg] held at `com` [m] in ee_link, added to the nominal tool link
        (0: none). Every dynamics and mass call after this includes it."""
        com = np.asarray(com, float)
        if not (math.isfinite(mass) and mass >= 0 and com.shape == (3,)
                and np.all(np.isfinite(com))):
            raise ValueError(f'payload: mass {mass} must be >= 0 [kg], com {com} finite [m]')
        lever = self._tool_placement.act(com)
        self.model.inertias[self.tool_joint] = self._tool_inertia + pin.Inertia(
            float(mass), lever, np.zeros((3, 3)))
        self.payload_mass = float(mass)
        self.payload_com = com.copy()
        self.total_mass = self._nominal_mass + float(mass)

    @classmethod
    def from_urdf(cls, path: str | Path | None = None) -> RobotModel:
        if path is None:
            from ..paths import urdf_path  # the package's nominal robot
            path = urdf_path()
        return cls(Path(path).read_text())

    # --- joint-space dynamics ---------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """A(q) [kg, kg m, kg m^2], symmetric (10 x 10)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Coriolis, centrifugal and gravity generalized forces h(q, v) [N, N m]."""
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    # --- kinematics -------------------------------------------------------------------
    def ee_placement(self, q: np.ndarray) -> pin.SE3:
        """odom_T_ee: end-effector placement in odom."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[self.ee_frame_id])

    def frame_placement(self, q: np.ndarray, frame: str) -> pin.SE3:
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[self.model.getFrameId(frame)])

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6 x 10 Jacobian of the tool [linear; angular] in odom axes (at the tool point)."""
        return pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id,
                                        pin.LOCAL_WORLD_ALIGNED).copy()

    def ee_velocity(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """[linear [m/s]; angular [rad/s]] of the tool point in odom axes."""
        return self.ee_jacobian(q) @ v

    def ee_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Jdot v: the tool point's classical acceleration at zero joint acceleration [m/s^2]."""
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(NQ))
        pin.updateFramePlacements(self.model, self.data)
        a = pin.getFrameClassicalAcceleration(self.model, self.data, self.ee_frame_id,
                                              pin.LOCAL_WORLD_ALIGNED)
        return np.concatenate([a.linear, a.angular])

    # --- mass distribution ------------------------------------------------------------
    def center_of_mass(self, q: np.ndarray) -> np.ndarray:
        """Whole-robot centre of mass in odom [m]."""
        return pin.centerOfMass(self.model, self.data, q).copy()

    def link_coms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per body: masses [kg] (n,) and centres of mass in odom [m] (n, 3); bodies with mass."""
        pin.forwardKinematics(self.model, self.data, q)
        masses, coms = [], []
        for j in range(1, self.model.njoints):
            inertia = self.model.inertias[j]
            if inertia.mass <= 0:
                continue
            masses.append(inertia.mass)
            coms.append(self.data.oMi[j].act(inertia.lever))
        return np.array(masses), np.array(coms)

    # --- helpers ----------------------------------------------------------------------
    @staticmethod
    def configuration(base_xy_yaw, arm_q) -> np.ndarray:
        """q from a base pose (x [m], y [m], yaw [rad]) and 7 arm angles [rad]."""
        return np.concatenate([np.asarray(base_xy_yaw, float), np.asarray(arm_q, float)])

    def random_configuration(self, rng: np.random.Generator, base_span: float = 2.0) -> np.ndarray:
        base = np.array([rng.uniform(-base_span, base_span), rng.uniform(-base_span, base_span),
                         rng.uniform(-np.pi, np.pi)])
        arm = rng.uniform(self.limits.lower, self.limits.upper)
        return self.configuration(base, arm)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading [rad] of a rotation given as a quaternion (REP 103: about z)."""
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
