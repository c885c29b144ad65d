"""builtin_interfaces/Time <-> integer nanoseconds."""
from __future__ import annotations

from builtin_interfaces.msg import Time as TimeMsg


def stamp_to_ns(stamp: TimeMsg) -> int:
    """A message stamp in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int) -> TimeMsg:
    """Integer nanoseconds as a message stamp."""
    return TimeMsg(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def seconds_to_ns(t: float) -> int:
    """Seconds (float) rounded to integer nanoseconds."""
    return int(round(t * 1e9))
