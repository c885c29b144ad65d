"""The PyBullet world: the true robot on flat ground, torque controlled, with friction.

Small interface, no rclpy: ``World(config, urdf_text)``, ``reset(...)``, ``step(effort)``,
``state()``. Joints in ``JOINT_NAMES`` order (7 arm joints, left wheel, right wheel).

Friction is PyBullet's velocity motor with ``targetVelocity = 0`` and a force limit: a Coulomb
friction that also sticks (``static_friction`` below ``stiction_velocity``, ``dynamic_friction``
above; by default the robot's ``ARM_FRICTION``).
The wheels get rolling resistance the same way, ``c_rr * N * R`` with N the wheel's normal force.

Disturbances (``sim/disturbances.py``, docs/disturbances.md): ``schedule(disturbances)`` for
timed pushes and payloads, ``push(...)`` and ``set_payload(...)`` from the next step on.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pybullet as p

from ..core.model import ARM_FRICTION, ARM_JOINTS, JOINT_NAMES, WHEEL_JOINTS, parse_urdf
from ..core.parameters import param
from ..core.small_arrays import all_finite, floats
from .disturbances import PUSH_POINTS, Disturbances, Payload, Push

N_JOINTS = len(JOINT_NAMES)
WHEEL_LINKS = ('left_wheel_link', 'right_wheel_link')
CASTER_LINKS = ('caster_1_link', 'caster_2_link')
PAYLOAD_RADIUS = 0.05        # [m] a held payload is a solid sphere this big (inertia 2/5 m r^2)
# [N] the fixed constraint that holds a payload to the tool: far above any load it carries
# (50 kg accelerated at a few g), so that it never gives way
PAYLOAD_MAX_FORCE = 1e5


@dataclass(frozen=True)
class PlantConfig:
    """Physics settings (unit, description and bounds in each field's metadata).

    Validated by ``validate()``. Exposed as the plant node's parameters of the same names
    except ``contact_stiffness``, ``contact_damping`` and ``gui`` (a node parameter itself).
    """

    dt: float = field(default=1e-3, metadata=param(
        's', 'physics step, one tick of sim time', minimum=0, exclusive_minimum=True,
        maximum=0.01, read_only=True))
    gravity: float = field(default=9.81, metadata=param(
        'm/s^2', 'gravitational acceleration', minimum=0, exclusive_minimum=True,
        read_only=True))
    static_friction: float = field(default=ARM_FRICTION.static, metadata=param(
        'N m', 'arm joint Coulomb friction below stiction_velocity', minimum=0, read_only=True))
    dynamic_friction: float = field(default=ARM_FRICTION.dynamic, metadata=param(
        'N m', 'arm joint Coulomb friction when moving (<= static_friction)', minimum=0,
        read_only=True))
    stiction_velocity: float = field(default=ARM_FRICTION.stiction_velocity, metadata=param(
        'rad/s', 'arm joint speed below which static friction holds', minimum=0,
        exclusive_minimum=True, read_only=True))
    rolling_resistance: float = field(default=0.01, metadata=param(
        '-', 'wheel rolling resistance coefficient c_rr (torque c_rr N R)', minimum=0,
        read_only=True))
    wheel_friction: float = field(default=1.0, metadata=param(
        '-', 'wheel-ground Coulomb friction coefficient', minimum=0, read_only=True))
    contact_stiffness: float = field(default=1e7, metadata=param(
        'N/m', 'wheel and caster contact stiffness (tyre compliance)', minimum=0,
        exclusive_minimum=True))
    contact_damping: float = field(default=2e4, metadata=param(
        'N s/m', 'wheel and caster contact damping (about critical for the robot)', minimum=0,
        exclusive_minimum=True))
    tilt_limit: float = field(default=0.1, metadata=param(
        'rad', 'base tilt from vertical reported as tipped', minimum=0, exclusive_minimum=True,
        read_only=True))
    lift_time: float = field(default=0.1, metadata=param(
        's sim time', 'a wheel off the ground this long is reported as tipped (a bounce '
        'unloads a light wheel for milliseconds)', minimum=0, exclusive_minimum=True,
        read_only=True))
    settle_time: float = field(default=0.3, metadata=param(
        's sim time', 'braked settling on the ground at start (before t = 0)', minimum=0,
        read_only=True))
    solver_iterations: int = field(default=100, metadata=param(
        '-', 'PyBullet constraint solver iterations', minimum=1, integer=True,
        read_only=True))
    gui: bool = field(default=False, metadata=param('-', 'open the PyBullet GUI'))

    def validate(self) -> None:
        positive = ('dt', 'gravity', 'stiction_velocity', 'tilt_limit', 'lift_time',
                    'contact_stiffness', 'contact_damping')
        non_negative = ('static_friction', 'dynamic_friction', 'rolling_resistance',
                        'wheel_friction', 'settle_time')
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == 'gui':
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f'plant parameter {f.name} must be a finite number, got {value!r}')
            if f.name in positive and value <= 0:
                raise ValueError(f'plant parameter {f.name} must be > 0, got {value}')
            if f.name in non_negative and value < 0:
                raise ValueError(f'plant parameter {f.name} must be >= 0, got {value}')
        if self.dt > 0.01:
            raise ValueError(f'plant parameter dt must be <= 0.01 s, got {self.dt}')
        if self.dynamic_friction > self.static_friction:
            raise ValueError('plant parameter dynamic_friction must be <= static_friction')
        if int(self.solver_iterations) < 1:
            raise ValueError('plant parameter solver_iterations must be >= 1')


@dataclass
class PlantState:
    """Ground truth at sim time t [s], read from the physics."""
    t: float
    position: np.ndarray            # (9,) joint angles [rad]
    velocity: np.ndarray            # (9,) [rad/s]
    effort: np.ndarray              # (9,) applied actuator torque [N m] (after saturation)
    base_position: np.ndarray       # (3,) base_link origin in odom [m]
    base_orientation: np.ndarray    # (4,) x y z w
    base_linear_velocity: np.ndarray   # (3,) of the base_link origin, odom axes [m/s]
    base_angular_velocity: np.ndarray  # (3,) odom axes [rad/s]
    ee_position: np.ndarray         # (3,) ee_link origin in odom [m]
    ee_orientation: np.ndarray      # (4,) x y z w
    cop: np.ndarray                 # (3,) centre of pressure on the ground, odom [m] (nan: none)
    normal_forces: dict = field(default_factory=dict)   # support link -> normal force [N]
    tilt: float = 0.0               # [rad] angle of base z from vertical
    tipped: bool = False
    braking: bool = False
    # pushes: 'tool' (ee_link origin) / 'base' (base_link origin) -> force [N], odom axes,
    # applied over the step that led to this state (like effort); empty: none
    external_forces: dict = field(default_factory=dict)
    payload_mass: float = 0.0       # [kg] held at the tool now (a disturbance, not model_errors)
    payload_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m] tool frame

    @property
    def base_yaw(self) -> float:
        x, y, z, w = floats(self.base_orientation)
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class World:
    """One PyBullet physics client with the ground plane and the true robot."""

    def __init__(self, urdf_text: str, config: PlantConfig = PlantConfig()):
        config.validate()
        self.config = config
        self.client = p.connect(p.GUI if config.gui else p.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix='zmp_plant_')
        urdf_file = Path(self._tmp.name) / 'true_robot.urdf'
        urdf_file.write_text(urdf_text)
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -config.gravity, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=config.dt,
                                    numSolverIterations=int(config.solver_iterations),
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        plane_shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        self.plane = p.createMultiBody(0, plane_shape, physicsClientId=c)
        p.changeDynamics(self.plane, -1, lateralFriction=1.0, physicsClientId=c)
        self.robot = p.loadURDF(str(urdf_file), [0, 0, 0], useFixedBase=False,
                                flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        self.joint_index = {}
        self.link_index = {}
        for j in range(p.getNumJoints(self.robot, physicsClientId=c)):
            info = p.getJointInfo(self.robot, j, physicsClientId=c)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        missing = [n for n in JOINT_NAMES if n not in self.joint_index]
        if missing:
            raise ValueError(f'URDF lacks joints {missing}')
        self.indices = [self.joint_index[n] for n in JOINT_NAMES]
        self.arm_indices = self.indices[:7]
        self.wheel_indices = self.indices[7:]
        self.effort_limit = np.array([p.getJointInfo(self.robot, j, physicsClientId=c)[10]
                                      for j in self.indices])
        self.ee_index = self.link_index['ee_link']
        self.support_links = {self.link_index[n]: n for n in WHEEL_LINKS + CASTER_LINKS}
        for link in [-1] + list(range(p.getNumJoints(self.robot, physicsClientId=c))):
            p.changeDynamics(self.robot, link, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0, physicsClientId=c)
        # Four support points on a rigid body are statically indeterminate: with rigid contacts
        # the solver shares the load arbitrarily (one wheel got a third of the other's, and
        # slipped). Compliant contacts, like tyres, make the share the physical one.
        compliance = dict(contactStiffness=config.contact_stiffness,
                          contactDamping=config.contact_damping)
        for name in WHEEL_LINKS:
            p.changeDynamics(self.robot, self.link_index[name],
                             lateralFriction=config.wheel_friction, rollingFriction=0.0,
                             spinningFriction=0.0, physicsClientId=c, **compliance)
        for name in CASTER_LINKS:   # passive casters: free to roll any way
            p.changeDynamics(self.robot, self.link_index[name], lateralFriction=0.0,
                             rollingFriction=0.0, spinningFriction=0.0, physicsClientId=c,
                             **compliance)
        # Wheel radius [m] = height of the wheel axle above the ground in the URDF.
        self.wheel_radius = _wheel_axle_height(urdf_text)
        dyn = p.getDynamicsInfo(self.robot, -1, physicsClientId=c)
        self._com_in_base = (dyn[3], dyn[4])   # base inertial frame in the base_link frame
        self._base_from_com = p.invertTransform(*self._com_in_base)
        self.t = 0.0
        self._normal = {name: 0.0 for name in WHEEL_LINKS + CASTER_LINKS}
        self._off_ground = {name: 0 for name in WHEEL_LINKS}
        self._tipped = False
        self._applied = np.zeros(N_JOINTS)
        self._braking = False
        self._k = 0                 # steps since reset: the step from t = k dt is step k
        self._schedule: list = []   # (first step, Push | Payload) not applied yet, by time
        self._pushes: list = []     # [link index, point, force (3,) N odom, steps left]
        self._external: dict = {}   # point -> force [N] of the last step (ground truth)
        self._payload: tuple | None = None   # (body, constraint, mass [kg], offset [m]) held
        # counts changes of the pushes acting or the payload: a reader compares one int a step
        self.disturbance_epoch = 0
        self.reset()

    # --- lifecycle --------------------------------------------------------------------
    def reset(self, arm_positions=None, base_xy_yaw=(0.0, 0.0, 0.0)) -> PlantState:
        """Put the robot at rest on the ground and let it settle, braked; t becomes 0.
        Disturbances are cleared: nothing scheduled, no push, no payload."""
        c = self.client
        self._clear_disturbances()
        arm = np.zeros(7) if arm_positions is None else np.asarray(arm_positions, float)
        if arm.shape != (7,) or not np.all(np.isfinite(arm)):
            raise ValueError(f'initial arm positions must be 7 finite angles, got {arm}')
        x, y, yaw = map(float, base_xy_yaw)
        orn = p.getQuaternionFromEuler([0, 0, yaw])
        com_pos, com_orn = p.multiplyTransforms([x, y, 0.0], orn, *self._com_in_base)
        p.resetBasePositionAndOrientation(self.robot, com_pos, com_orn, physicsClientId=c)
        p.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for j, q in zip(self.arm_indices, arm, strict=True):
            p.resetJointState(self.robot, j, q, 0.0, physicsClientId=c)
        for j in self.wheel_indices:
            p.resetJointState(self.robot, j, 0.0, 0.0, physicsClientId=c)
        self._tipped = False
        self._off_ground = {name: 0 for name in WHEEL_LINKS}
        for _ in range(int(round(self.config.settle_time / self.config.dt))):
            self._apply_brake()
            p.stepSimulation(physicsClientId=c)
            self._read_contacts()
        self.t = 0.0
        self._k = 0
        self._braking = False
        self._applied = np.zeros(N_JOINTS)
        self._tipped = False
        return self.state()

    def close(self) -> None:
        if self.client is not None:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = None
            self._tmp.cleanup()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # --- stepping ---------------------------------------------------------------------
    def saturate(self, effort: np.ndarray) -> np.ndarray:
        """Efforts clipped to the URDF limits [N m]."""
        # = np.clip(effort, -limit, limit), without np.clip's ~1 us of Python-level overhead
        limit = self.effort_limit
        return np.minimum(np.maximum(effort, -limit), limit)

    def step(self, effort: np.ndarray | None = None, brake: bool = False) -> PlantState:
        """Apply `effort` [N m] (9, JOINT_NAMES order; saturated) for one dt, or brake."""
        c = self.client
        if brake or effort is None:
            self._apply_brake()
            self._braking = True
        else:
            effort = np.asarray(effort, float)
            if effort.shape != (N_JOINTS,) or not all_finite(effort):
                raise ValueError(f'effort must be {N_JOINTS} finite torques, got {effort}')
            self._apply_friction()
            self._applied = self.saturate(effort)
            p.setJointMotorControlArray(self.robot, self.indices, p.TORQUE_CONTROL,
                                        forces=self._applied.tolist(), physicsClientId=c)
            self._braking = False
        if self._schedule or self._pushes:
            self._disturb()
        elif self._external:
            self._external = {}
            self.disturbance_epoch += 1
        p.stepSimulation(physicsClientId=c)
        self._k += 1
        self.t += self.config.dt
        self._read_contacts()
        return self.state()

    # --- disturbances -----------------------------------------------------------------
    def schedule(self, disturbances: Disturbances | None) -> None:
        """Apply `disturbances` at their sim times (on top of what is scheduled): an event is
        due in the first step that starts at t >= its time, and applied once."""
        if not disturbances:
            return
        dt = self.config.dt
        for event in disturbances:
            first = max(self._k, math.ceil(event.time / dt - 1e-9))
            self._schedule.append((first, event))
        self._schedule.sort(key=lambda item: item[0])    # stable: equal times keep their order

    def push(self, at: str, force, duration: float) -> None:
        """A force [N] (odom axes) at `at` ('tool': the ee_link origin, 'base': the base_link
        origin) over the next `duration` [s] (whole steps, at least one)."""
        if at not in PUSH_POINTS:
            raise ValueError(f'push point must be one of {list(PUSH_POINTS)}, got {at!r}')
        force = np.asarray(force, float)
        if force.shape != (3,) or not all_finite(force):
            raise ValueError(f'push force must be 3 finite numbers [N], got {force}')
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f'push duration must be > 0 [s], got {duration}')
        link = self.ee_index if at == 'tool' else -1
        self._pushes.append([link, at, force, self._push_steps(duration)])

    def _push_steps(self, duration: float) -> int:
        return max(1, int(round(duration / self.config.dt)))

    def set_payload(self, mass: float, offset=(0.0, 0.0, 0.0)) -> None:
        """From the next step: `mass` [kg] held rigidly at `offset` [m] in the tool frame
        (ee_link), replacing what was held; 0: put down. It starts with the tool's velocity
        (taken, not caught: no impulse)."""
        offset = np.asarray(offset, float)
        if not (math.isfinite(mass) and mass >= 0) or offset.shape != (3,) \
                or not all_finite(offset):
            raise ValueError(f'payload must be a mass >= 0 [kg] and a 3-vector offset [m], '
                             f'got {mass}, {offset}')
        c = self.client
        self._drop_payload()
        if mass == 0:
            return
        # A body of its own held by a fixed constraint, not a change of the tool link's mass:
        # PyBullet cannot move a link's centre of mass at run time, so an offset needs a body.
        ls = p.getLinkState(self.robot, self.ee_index, computeLinkVelocity=1,
                            computeForwardKinematics=1, physicsClientId=c)
        com_pos, com_orn, frame_pos, frame_orn, v_com, omega = ls[0], ls[1], ls[4], ls[5], \
            ls[6], ls[7]
        pos, _ = p.multiplyTransforms(frame_pos, frame_orn, offset.tolist(), [0, 0, 0, 1])
        visual = (p.createVisualShape(p.GEOM_SPHERE, radius=PAYLOAD_RADIUS,
                                      rgbaColor=[0.9, 0.5, 0.1, 1], physicsClientId=c)
                  if self.config.gui else -1)
        body = p.createMultiBody(baseMass=mass, baseCollisionShapeIndex=-1,
                                 baseVisualShapeIndex=visual, basePosition=pos,
                                 baseOrientation=frame_orn, physicsClientId=c)
        inertia = 0.4 * mass * PAYLOAD_RADIUS ** 2
        p.changeDynamics(body, -1, localInertiaDiagonal=[inertia] * 3, linearDamping=0.0,
                         angularDamping=0.0, physicsClientId=c)
        p.resetBaseVelocity(body, _point_velocity(v_com, omega, pos, com_pos).tolist(), omega,
                            physicsClientId=c)
        # constraint frames are relative to the link's centre of mass, not its URDF frame
        parent_pos, parent_orn = p.multiplyTransforms(*p.invertTransform(com_pos, com_orn),
                                                      pos, frame_orn)
        constraint = p.createConstraint(self.robot, self.ee_index, body, -1, p.JOINT_FIXED,
                                        [0, 0, 0], parent_pos, [0, 0, 0],
                                        parentFrameOrientation=parent_orn,
                                        childFrameOrientation=[0, 0, 0, 1], physicsClientId=c)
        p.changeConstraint(constraint, maxForce=PAYLOAD_MAX_FORCE, physicsClientId=c)
        self._payload = (body, constraint, float(mass), offset.copy())
        self.disturbance_epoch += 1

    def _drop_payload(self) -> None:
        if self._payload is not None:
            body, constraint, _, _ = self._payload
            p.removeConstraint(constraint, physicsClientId=self.client)
            p.removeBody(body, physicsClientId=self.client)
            self._payload = None
            self.disturbance_epoch += 1

    def _clear_disturbances(self) -> None:
        self._drop_payload()
        self._schedule, self._pushes, self._external = [], [], {}
        self.disturbance_epoch += 1

    def _disturb(self) -> None:
        """Due events, then the running pushes' forces for this step (PyBullet clears external
        forces after each step)."""
        c = self.client
        while self._schedule and self._schedule[0][0] <= self._k:
            _, event = self._schedule.pop(0)
            if isinstance(event, Push):
                n = self._push_steps(event.duration)    # the whole impulse in whole steps
                self.push(event.at, np.asarray(event.impulse) / (n * self.config.dt),
                          n * self.config.dt)
            elif isinstance(event, Payload):
                self.set_payload(event.mass, event.offset)
        external: dict = {}
        for push in self._pushes:
            link, at, force, _ = push
            if link == -1:
                com_pos, com_orn = p.getBasePositionAndOrientation(self.robot, physicsClientId=c)
                point = p.multiplyTransforms(com_pos, com_orn, *self._base_from_com)[0]
            else:
                point = p.getLinkState(self.robot, link, computeForwardKinematics=1,
                                       physicsClientId=c)[4]
            p.applyExternalForce(self.robot, link, force.tolist(), point, p.WORLD_FRAME,
                                 physicsClientId=c)
            external[at] = external[at] + force if at in external else force.copy()
            push[3] -= 1
        self._pushes = [push for push in self._pushes if push[3] > 0]
        if external.keys() != self._external.keys() or any(
                not np.array_equal(f, self._external[k]) for k, f in external.items()):
            self.disturbance_epoch += 1
        self._external = external

    def _apply_friction(self) -> None:
        cfg = self.config
        c = self.client
        static, dynamic, stiction = (cfg.static_friction, cfg.dynamic_friction,
                                     cfg.stiction_velocity)
        arm = [static if abs(s[1]) < stiction else dynamic
               for s in p.getJointStates(self.robot, self.arm_indices, physicsClientId=c)]
        wheels = [cfg.rolling_resistance * self._normal[name] * self.wheel_radius
                  for name in WHEEL_LINKS]
        p.setJointMotorControlArray(self.robot, self.indices, p.VELOCITY_CONTROL,
                                    targetVelocities=[0.0] * N_JOINTS, forces=arm + wheels,
                                    physicsClientId=c)

    def _apply_brake(self) -> None:
        """Arm joints held and wheels braked by velocity motors at the effort limits."""
        p.setJointMotorControlArray(self.robot, self.indices, p.VELOCITY_CONTROL,
                                    targetVelocities=[0.0] * N_JOINTS,
                                    forces=self.effort_limit.tolist(),
                                    physicsClientId=self.client)

    def _read_contacts(self) -> None:
        """Normal force per support link [N] and the centre of pressure (odom [m], nan: no
        contact) from the contact points of the last step."""
        normal = {name: 0.0 for name in self._normal}
        force_sum = 0.0
        mx = my = mz = 0.0          # sum fn * position [N m], in Python floats (few contacts)
        for cp in p.getContactPoints(self.robot, self.plane, physicsClientId=self.client):
            fn = cp[9]
            name = self.support_links.get(cp[3])
            if name is not None:
                normal[name] += fn
            force_sum += fn
            x, y, z = cp[6]          # contact position on the robot, odom [m]
            mx, my, mz = mx + fn * x, my + fn * y, mz + fn * z
        self._normal = normal
        self._cop = (np.array([mx / force_sum, my / force_sum, mz / force_sum])
                     if force_sum > 1e-9 else np.full(3, np.nan))
        for name in WHEEL_LINKS:
            self._off_ground[name] = self._off_ground[name] + 1 if normal[name] <= 0 else 0

    # --- reading ----------------------------------------------------------------------
    def state(self) -> PlantState:
        c = self.client
        joints = p.getJointStates(self.robot, self.indices, physicsClientId=c)
        position = np.array([s[0] for s in joints])
        velocity = np.array([s[1] for s in joints])
        if self._braking:
            applied = np.array([s[3] for s in joints])
        else:
            applied = self._applied.copy()
        com_pos, com_orn = p.getBasePositionAndOrientation(self.robot, physicsClientId=c)
        base_pos, base_orn = p.multiplyTransforms(com_pos, com_orn, *self._base_from_com)
        v_com, omega = p.getBaseVelocity(self.robot, physicsClientId=c)
        v_base = _point_velocity(v_com, omega, base_pos, com_pos)
        ee = p.getLinkState(self.robot, self.ee_index, computeForwardKinematics=1,
                            physicsClientId=c)
        # R[2, 2] of the row-major 3 x 3 rotation: the cosine of the base's tilt
        cos_tilt = p.getMatrixFromQuaternion(base_orn)[8]
        tilt = float(math.acos(max(-1.0, min(1.0, cos_tilt))))
        lift_steps = int(round(self.config.lift_time / self.config.dt))
        lifted = max(self._off_ground.values()) >= lift_steps   # a wheel off for lift_time
        if tilt > self.config.tilt_limit or lifted:
            self._tipped = True   # latched: a tipped robot stays reported as tipped
        return PlantState(t=self.t, position=position, velocity=velocity, effort=applied,
                          base_position=np.asarray(base_pos), base_orientation=np.asarray(base_orn),
                          base_linear_velocity=v_base, base_angular_velocity=np.array(omega),
                          ee_position=np.asarray(ee[4]), ee_orientation=np.asarray(ee[5]),
                          cop=self._cop.copy(), normal_forces=dict(self._normal), tilt=tilt,
                          tipped=self._tipped, braking=self._braking,
                          external_forces=dict(self._external), **self._payload_state())

    def _payload_state(self) -> dict:
        if self._payload is None:
            return {}
        return dict(payload_mass=self._payload[2], payload_offset=self._payload[3].copy())

    def model_configuration(self, state: PlantState | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The core model's (q, v): [x0, y0, psi0, q1..q7] and rates, from the ground truth."""
        s = self.state() if state is None else state
        # built from Python floats: np.concatenate of scalars and slices costs ~3x more
        x0, y0, _ = floats(s.base_position)
        vx, vy, _ = floats(s.base_linear_velocity)
        q = np.array([x0, y0, s.base_yaw, *floats(s.position)[:7]])
        v = np.array([vx, vy, floats(s.base_angular_velocity)[2], *floats(s.velocity)[:7]])
        return q, v


def _point_velocity(v_ref, omega, point, ref) -> np.ndarray:
    """Velocity [m/s] of a point of a rigid body, ``v_ref + omega x (point - ref)``, from 3-tuples
    (odom). Written out in floats: np.cross costs ~15 us of overhead on (3,) arrays."""
    wx, wy, wz = omega
    rx, ry, rz = point[0] - ref[0], point[1] - ref[1], point[2] - ref[2]
    return np.array([v_ref[0] + (wy * rz - wz * ry),
                     v_ref[1] + (wz * rx - wx * rz),
                     v_ref[2] + (wx * ry - wy * rx)])


def _wheel_axle_height(urdf_text: str) -> float:
    return parse_urdf(urdf_text).wheel_axle_height


__all__ = ['World', 'PlantConfig', 'PlantState', 'JOINT_NAMES', 'ARM_JOINTS', 'WHEEL_JOINTS']
