"""/planned_trajectory (trajectory_msgs/MultiDOFJointTrajectory) to and from its CDR bytes.

A plan of a 30 s goal is ~1650 points; rclpy's message objects for it cost the generator
~106 ms to build and the controller ~71 ms to deserialize (plus ~15 ms to read), which stalled
the controller's loop past the realtime plant's watchdog at every goal. Here the points are
written with ``struct`` and read as strided numpy views (well under a millisecond).

Layout (XCDR1 little endian, as in ``cdr.py``): header (stamp, frame_id), joint_names, then
the points, each: transforms (count, Transform = 7 doubles), velocities (count, Twist = 6
doubles), accelerations (count, Twist), time_from_start (int32 sec, uint32 nanosec); doubles
aligned to 8 from the end of the encapsulation header. Only points with exactly one transform,
velocity and acceleration are read here (what the generator sends); anything else raises
``CdrError`` and the caller falls back to ``rclpy.serialization``.
"""
from __future__ import annotations

import struct

import numpy as np

from ..core.sampled_trajectory import PlanSamples
from .cdr import HEADER, CdrError, read_string

_LE_HEADER = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


def _align(o: int, n: int) -> int:
    return (o + n - 1) & ~(n - 1)


def _point_layout(o: int) -> tuple[tuple[int, ...], int]:
    """Offsets (body-relative) of one point starting at `o`: (transform count, transform
    doubles, velocity count, velocity doubles, acceleration count, acceleration doubles,
    time) and the offset after it."""
    c_tf = _align(o, 4)
    tf = _align(c_tf + 4, 8)
    c_v = tf + 56
    v = _align(c_v + 4, 8)
    c_a = v + 48
    a = _align(c_a + 4, 8)
    t = a + 48
    return (c_tf, tf, c_v, v, c_a, a, t), t + 8


def decode_plan(data: bytes) -> tuple[int, str, list[str], PlanSamples]:
    """(header stamp [ns], frame_id, joint_names, samples) of a serialized plan; offsets are
    relative to the end of the encapsulation header, as in ``cdr.py``."""
    if len(data) < HEADER + 16 or data[:2] != b'\x00\x01':
        raise CdrError('not little-endian CDR')
    sec, nanosec = _STAMP.unpack_from(data, HEADER)
    frame_id, o = read_string(data, 8)
    o = _align(o, 4)
    (n_names,) = _U32.unpack_from(data, HEADER + o)
    o += 4
    names = []
    for _ in range(n_names):
        name, o = read_string(data, o)
        names.append(name)
    o = _align(o, 4)
    (n,) = _U32.unpack_from(data, HEADER + o)
    if n == 0:
        raise CdrError('no points')
    first, end = _point_layout(o + 4)
    rest, end1 = _point_layout(end)           # the points after the first share one layout
    if HEADER + end + (end1 - end) * (n - 1) > len(data):
        raise CdrError('short buffer')
    rows = np.empty((n, 20))                  # t, 7 transform, 6 twist, 6 acceleration
    counts = np.empty((n, 3), dtype=np.uint32)
    _read_points(data, first, 1, 0, rows[:1], counts[:1])
    if n > 1:
        _read_points(data, rest, n - 1, end1 - end, rows[1:], counts[1:])
    if not np.all(counts == 1):
        raise CdrError('a point without exactly one transform, velocity and acceleration')
    samples = PlanSamples(times=rows[:, 0].copy(), positions=rows[:, 1:4].copy(),
                          quaternions=rows[:, 4:8].copy(),
                          linear_velocities=rows[:, 8:11].copy(),
                          angular_velocities=rows[:, 11:14].copy(),
                          linear_accelerations=rows[:, 14:17].copy(),
                          angular_accelerations=rows[:, 17:20].copy())
    return sec * 1_000_000_000 + nanosec, frame_id, names, samples


def _read_points(data: bytes, layout: tuple[int, ...], n: int, stride: int, rows: np.ndarray,
                 counts: np.ndarray) -> None:
    """`n` points of one `layout`, `stride` bytes apart, into rows (t, 19 doubles) and the
    three counts (strided views on `data`, nothing copied per point)."""
    c_tf, tf, c_v, v, c_a, a, t = layout

    def view(dtype: str, off: int, k: int) -> np.ndarray:
        return np.ndarray((n, k), dtype=dtype, buffer=data, offset=HEADER + off,
                          strides=(stride, np.dtype(dtype).itemsize))

    for j, off in enumerate((c_tf, c_v, c_a)):
        counts[:, j] = view('<u4', off, 1)[:, 0]
    time = view('<i4', t, 2)
    rows[:, 0] = time[:, 0] + time[:, 1].astype(np.uint32) * 1e-9
    rows[:, 1:8] = view('<f8', tf, 7)
    rows[:, 8:14] = view('<f8', v, 6)
    rows[:, 14:20] = view('<f8', a, 6)


def encode_plan(stamp_ns: int, samples: PlanSamples, frame_id: str = 'odom',
                joint_names: tuple[str, ...] = ('ee_link',)) -> bytes:
    """The CDR bytes of the MultiDOFJointTrajectory holding `samples` from `stamp_ns`."""
    body = bytearray()

    def put(fmt: str, *values, align: int = 1) -> None:
        body.extend(b'\x00' * (_align(len(body), align) - len(body)))
        body.extend(struct.pack('<' + fmt, *values))

    def put_string(s: str) -> None:
        raw = s.encode() + b'\x00'
        put('I', len(raw), align=4)
        body.extend(raw)

    put('iI', stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
    put_string(frame_id)
    put('I', len(joint_names), align=4)
    for name in joint_names:
        put_string(name)
    t = np.asarray(samples.times, float)
    put('I', len(t), align=4)
    ns = np.rint(t * 1e9).astype(np.int64)
    rows = np.hstack([np.asarray(x, float).reshape(len(t), -1) for x in (
        samples.positions, samples.quaternions, samples.linear_velocities,
        samples.angular_velocities, samples.linear_accelerations,
        samples.angular_accelerations)]).tolist()
    for k, row in enumerate(rows):
        put('I', 1, align=4)
        put('7d', *row[0:7], align=8)
        put('I', 1, align=4)
        put('6d', *row[7:13], align=8)
        put('I', 1, align=4)
        put('6d', *row[13:19], align=8)
        s = int(ns[k])
        put('iI', s // 1_000_000_000, s % 1_000_000_000, align=4)
    return _LE_HEADER + bytes(body)
