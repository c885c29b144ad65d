"""``/tf`` and ``/tf_static`` in a bag, computed from the recorded ``/joint_states`` and ``/odom``.

What robot_state_publisher would have published beside the run, so that Foxglove (3D panel) and
tf2 users see the robot move in the bag: per state (a ``/joint_states`` and an ``/odom`` with
the same header stamp) one ``tf2_msgs/msg/TFMessage`` on ``/tf`` holding ``odom -> base_link``
(the ``/odom`` pose) and every moving joint's parent link -> child link, stamped with the
state's stamp; once, on ``/tf_static`` (latched), every fixed joint's transform. The transforms
are the nominal URDF's forward kinematics (:mod:`zmp_mm_control.core.link_poses`).

No tf2 Python package is on PyPI, so the message is serialized here (plain little-endian CDR,
as :mod:`zmp_mm_control.ros.cdr` reads it) and its schema is built from the installed
geometry_msgs definitions (:func:`~zmp_mm_control.bag.types.definition_from_text`).

    attach_tf(writer)      # a BagWriter: /tf follows every /joint_states + /odom it writes
"""
from __future__ import annotations

import struct
from collections.abc import Callable, Iterable

from ..core.link_poses import LinkPoses, Transform
from ..ros.cdr import CdrError, JointStateReader, read_odometry
from .types import default_qos_dict, definition_from_text

TF_TOPIC = '/tf'
TF_STATIC_TOPIC = '/tf_static'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
TF_MSG_TEXT = 'geometry_msgs/TransformStamped[] transforms\n'
# RIHS01 of tf2_msgs/msg/TFMessage (Jazzy); test/bag/test_tf.py checks it against rosbags.
TF_TYPE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
ODOM_FRAME = 'odom'
PENDING = 4096      # states kept waiting for their other half: a burst queues a topic ahead

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_D7 = struct.Struct('<7d')


def tf_definition() -> str:
    """The ``ros2msg`` schema text of tf2_msgs/msg/TFMessage."""
    return definition_from_text(TF_TYPE, TF_MSG_TEXT)


def _string(out: bytearray, text: str) -> None:
    raw = text.encode('utf-8') + b'\0'
    out += b'\0' * (-(len(out) - 4) % 4)
    out += _U32.pack(len(raw)) + raw


class TfSerializer:
    """TFMessages of a fixed list of (parent, child) frames: the CDR bytes are laid out once
    and each message only fills in the stamp and the 7 numbers of every transform."""

    def __init__(self, frames: Iterable[tuple[str, str]]):
        self.frames = list(frames)
        out = bytearray(b'\x00\x01\x00\x00')
        out += _U32.pack(len(self.frames))
        self._stamps, self._values = [], []
        for parent, child in self.frames:
            out += b'\0' * (-(len(out) - 4) % 4)
            self._stamps.append(len(out))
            out += bytes(_STAMP.size)
            _string(out, parent)
            _string(out, child)
            out += b'\0' * (-(len(out) - 4) % 8)
            self._values.append(len(out))
            out += bytes(_D7.size)
        self._template = bytes(out)

    def serialize(self, stamp_ns: int, values: Iterable[Iterable[float]]) -> bytes:
        """The message stamped `stamp_ns`; `values`: per frame x, y, z, qx, qy, qz, qw."""
        out = bytearray(self._template)
        sec, nanosec = stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000
        for at in self._stamps:
            _STAMP.pack_into(out, at, sec, nanosec)
        n = 0
        for at, v in zip(self._values, values, strict=False):
            _D7.pack_into(out, at, *v)
            n += 1
        if n != len(self.frames):
            raise ValueError(f'{n} transforms for {len(self.frames)} frames')
        return bytes(out)


def serialize_tf(stamp_ns: int, transforms: Iterable[Transform]) -> bytes:
    """A TFMessage (CDR, little endian) of `transforms`, every one stamped `stamp_ns`."""
    transforms = list(transforms)
    return TfSerializer((t.parent, t.child) for t in transforms).serialize(
        stamp_ns, [(*t.translation, *t.rotation) for t in transforms])


class TfTap:
    """Pairs the /joint_states and /odom a BagWriter writes by stamp and writes their /tf."""

    def __init__(self, writer, urdf_text: str, joint_states: str = '/joint_states',
                 odom: str = '/odom', warn: Callable[[str], None] | None = None):
        self.writer = writer
        self.poses = LinkPoses(urdf_text)
        self.joint_states_topic, self.odom_topic = joint_states, odom
        self.warn = warn or (lambda text: None)
        self._reader = JointStateReader()
        self._joints: dict[int, tuple[int, tuple, object]] = {}
        self._odom: dict[int, tuple[int, tuple, tuple]] = {}
        self._last_stamp: int | None = None
        self._warned: set[str] = set()
        self._static_written = False
        self.states = 0
        self._tf = TfSerializer([(ODOM_FRAME, self.poses.root)]
                                + [(j.parent, j.child) for j in self.poses.moving])
        qos = default_qos_dict(reliable=True, depth=100)
        latched = default_qos_dict(reliable=True, transient_local=True, depth=1)
        definition = tf_definition()
        writer.add_topic(TF_TOPIC, TF_TYPE, [qos], TF_TYPE_HASH, definition)
        writer.add_topic(TF_STATIC_TOPIC, TF_TYPE, [latched], TF_TYPE_HASH, definition)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.warn(text)

    def on_joint_states(self, log_time_ns: int, data: bytes) -> None:
        try:
            stamp, names, position, _, _ = self._reader.read(data)
        except (CdrError, struct.error) as exc:
            self._warn_once('js', f'/tf: a /joint_states message does not decode ({exc}); '
                                  'such states get no /tf')
            return
        if self._last_stamp is not None and stamp <= self._last_stamp:
            return      # a re-published state, or one older than the last written
        odom = self._odom.pop(stamp, None)
        if odom is None:
            self._keep(self._joints, stamp, (log_time_ns, names, position.copy()))
            return
        self._emit(stamp, max(log_time_ns, odom[0]), names, position, odom[1], odom[2])

    def on_odom(self, log_time_ns: int, data: bytes) -> None:
        try:
            stamp, position, orientation, _, _ = read_odometry(data)
        except (CdrError, struct.error) as exc:
            self._warn_once('odom', f'/tf: an /odom message does not decode ({exc}); such '
                                    'states get no /tf')
            return
        if self._last_stamp is not None and stamp <= self._last_stamp:
            return
        joints = self._joints.pop(stamp, None)
        if joints is None:
            self._keep(self._odom, stamp, (log_time_ns, position, orientation))
            return
        self._emit(stamp, max(log_time_ns, joints[0]), joints[1], joints[2], position,
                   orientation)

    @staticmethod
    def _keep(pending: dict, stamp: int, value) -> None:
        pending[stamp] = value
        while len(pending) > PENDING:
            pending.pop(min(pending))

    def _emit(self, stamp: int, log_time_ns: int, names, positions, position,
              orientation) -> None:
        try:
            moving = self.poses.moving_xyzquat(names, positions)
        except ValueError as exc:
            self._warn_once('names', f'/tf: {exc}; such states get no /tf')
            return
        if not self._static_written:
            self.writer._write(TF_STATIC_TOPIC, log_time_ns,
                               serialize_tf(stamp, self.poses.static_transforms()))
            self._static_written = True
        base = (*position, *orientation)
        self.writer._write(TF_TOPIC, log_time_ns, self._tf.serialize(stamp, [base, *moving]))
        self._last_stamp = stamp
        self.states += 1
        for pending in (self._joints, self._odom):   # older halves will never pair now
            for old in [s for s in pending if s <= stamp]:
                del pending[old]


def attach_tf(writer, urdf_text: str | None = None,
              warn: Callable[[str], None] | None = None) -> TfTap:
    """Make `writer` (a :class:`~zmp_mm_control.bag.writer.BagWriter`) write /tf and
    /tf_static for the /joint_states and /odom written to it; `urdf_text` defaults to the
    package's nominal robot."""
    if urdf_text is None:
        from ..paths import urdf_path
        urdf_text = urdf_path().read_text(encoding='utf-8')
    tap = TfTap(writer, urdf_text, warn=warn)
    writer.add_tap(tap.joint_states_topic, tap.on_joint_states)
    writer.add_tap(tap.odom_topic, tap.on_odom)
    return tap
