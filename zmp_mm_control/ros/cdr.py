"""Reading the lockstep inputs straight from their serialized (CDR) form.

rclpy turns every message it takes into Python objects: an Odometry is 15 of them plus two
36-double numpy arrays (about 50 us of CPU), a JointState a header, nine strings and three
arrays. The controller and the ZMP observer need a few numbers of each, every tick; they
subscribe with ``raw=True`` and read those numbers here with ``struct`` (a few us).

The layout is plain CDR (XCDR1, what rmw_fastrtps writes): a 4-byte encapsulation header
(``00 01`` little endian), then the fields in order, each aligned to its size relative to the
end of that header; strings are a uint32 length (with the NUL) and the bytes; sequences a
uint32 count and the elements. Anything else (big endian, a short buffer) raises
``CdrError``; the callers then fall back to ``rclpy.serialization.deserialize_message``.
"""
from __future__ import annotations

import struct

import numpy as np

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_D3 = struct.Struct('<3d')
_D7 = struct.Struct('<7d')
_D6 = struct.Struct('<6d')
_LE = b'\x00\x01'
HEADER = 4           # encapsulation


class CdrError(ValueError):
    """Not a little-endian CDR buffer of the expected layout."""


def _check(data: bytes) -> None:
    if len(data) < HEADER + 12 or data[:2] != _LE:
        raise CdrError('not little-endian CDR')


def _skip_string(data: bytes, o: int) -> int:
    """Offset (relative to the body) after the string at `o`."""
    o = (o + 3) & ~3
    (n,) = _U32.unpack_from(data, HEADER + o)
    return o + 4 + n


def _header(data: bytes) -> tuple[int, int]:
    """(stamp [ns], body offset after header.frame_id)."""
    sec, nanosec = _STAMP.unpack_from(data, HEADER)
    return sec * 1_000_000_000 + nanosec, _skip_string(data, 8)


def stamp_ns(data: bytes) -> int:
    """header.stamp [ns] of any message that starts with a std_msgs/Header."""
    _check(data)
    sec, nanosec = _STAMP.unpack_from(data, HEADER)
    return sec * 1_000_000_000 + nanosec


def read_string(data: bytes, o: int) -> tuple[str, int]:
    o = (o + 3) & ~3
    (n,) = _U32.unpack_from(data, HEADER + o)
    start = HEADER + o + 4
    return data[start:start + max(n - 1, 0)].decode(), o + 4 + n


def _doubles(data: bytes, o: int) -> tuple[np.ndarray, int]:
    o = (o + 3) & ~3
    (n,) = _U32.unpack_from(data, HEADER + o)
    o += 4
    if n == 0:
        return np.empty(0), o
    o = (o + 7) & ~7
    end = o + 8 * n
    if HEADER + end > len(data):
        raise CdrError('sequence beyond the buffer')
    return np.frombuffer(data, dtype='<f8', count=n, offset=HEADER + o), end


class JointStateReader:
    """sensor_msgs/JointState: stamp, names, position, velocity, effort.

    The names are decoded once per distinct name block (the plant's never change): a block
    equal to the last one reuses its names.
    """

    def __init__(self):
        self._names_bytes = None
        self._names: tuple[str, ...] = ()

    def read(self, data: bytes):
        """(stamp [ns], names, position, velocity, effort); arrays are read-only views."""
        _check(data)
        stamp, o = _header(data)
        o = (o + 3) & ~3
        (count,) = _U32.unpack_from(data, HEADER + o)
        start = o
        o += 4
        end = o
        for _ in range(count):
            end = _skip_string(data, end)
        block = data[HEADER + start:HEADER + end]
        if block != self._names_bytes:
            names, p = [], o
            for _ in range(count):
                name, p = read_string(data, p)
                names.append(name)
            self._names_bytes, self._names = block, tuple(names)
        position, o = _doubles(data, end)
        velocity, o = _doubles(data, o)
        effort, o = _doubles(data, o)
        return stamp, self._names, position, velocity, effort


def read_odometry(data: bytes):
    """nav_msgs/Odometry: (stamp [ns], position (x, y, z), orientation (x, y, z, w),
    linear (x, y, z), angular (x, y, z)) as tuples of floats (twist in the child frame)."""
    _check(data)
    stamp, o = _header(data)
    o = _skip_string(data, o)             # child_frame_id
    o = (o + 7) & ~7
    if HEADER + o + 8 * (7 + 36 + 6) > len(data):
        raise CdrError('Odometry shorter than its layout')
    pose = _D7.unpack_from(data, HEADER + o)
    twist = _D6.unpack_from(data, HEADER + o + 8 * (7 + 36))
    return stamp, pose[:3], pose[3:], twist[:3], twist[3:]


def read_point_stamped(data: bytes):
    """geometry_msgs/PointStamped: (stamp [ns], (x, y, z))."""
    _check(data)
    stamp, o = _header(data)
    o = (o + 7) & ~7
    if HEADER + o + 24 > len(data):
        raise CdrError('PointStamped shorter than its layout')
    return stamp, _D3.unpack_from(data, HEADER + o)


def read_reference(data: bytes):
    """trajectory_msgs/MultiDOFJointTrajectory as /reference carries it: (stamp [ns], the
    first point's first transform (tx, ty, tz, qx, qy, qz, qw), its first velocity (6,) or
    None, its first acceleration (6,) or None), or (stamp, None, None, None) without a point
    or transform."""
    _check(data)
    stamp, o = _header(data)
    o = (o + 3) & ~3
    (n_joints,) = _U32.unpack_from(data, HEADER + o)
    o += 4
    for _ in range(n_joints):
        o = _skip_string(data, o)
    o = (o + 3) & ~3
    (n_points,) = _U32.unpack_from(data, HEADER + o)
    o += 4
    if n_points == 0:
        return stamp, None, None, None
    o = (o + 3) & ~3
    (n_tf,) = _U32.unpack_from(data, HEADER + o)
    o += 4
    if n_tf == 0:
        return stamp, None, None, None
    o = (o + 7) & ~7
    tf = _D7.unpack_from(data, HEADER + o)
    o += 8 * 7 * n_tf
    out = [stamp, tf]
    for _ in range(2):                    # velocities, accelerations (Twist: 6 doubles)
        o = (o + 3) & ~3
        (n,) = _U32.unpack_from(data, HEADER + o)
        o += 4
        if n == 0:
            out.append(None)
            continue
        o = (o + 7) & ~7
        out.append(_D6.unpack_from(data, HEADER + o))
        o += 8 * 6 * n
    if HEADER + o > len(data):
        raise CdrError('MultiDOFJointTrajectory shorter than its layout')
    return tuple(out)
