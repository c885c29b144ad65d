"""Opt-in profiling of a node process: per-tick callback time and cProfile (bench/bench_loop.py).

Environment switches: ``ZMP_TIMING_DIR`` (per-tick callback and publish times, one .npz per
node) and ``ZMP_PROFILE`` (cProfile of the spin, ``{pid}`` replaced by the process id).
"""
from __future__ import annotations

import os
import time

import numpy as np
from rclpy.node import Node

from .cdr import stamp_ns


class CallbackTiming:
    """Per-tick callback time of one node, for bench/bench_loop.py (off unless asked for).

    Wraps every subscription callback of `node` with perf_counter and adds its duration to the
    tick of the message's stamp (``header.stamp``, or ``clock`` for /clock): in lockstep every
    callback a node runs for tick t_k carries stamp t_k, so a bucket is that node's whole work
    for the tick, in this process or in a composed one. ``dump()`` writes
    ``<dir>/<node>.npz`` (stamps [ns], per-tick callback time [us], per-callback counts, and
    per published topic the count and median / mean wall time of ``publish`` [us]).
    """

    def __init__(self, node: Node, directory: str):
        self._perf = time.perf_counter
        self.node = node
        self.directory = directory
        self.ticks: dict[int, float] = {}
        self.calls = 0
        self.publish_us: dict[str, list] = {}
        for sub in list(node.subscriptions):
            sub.callback = self._wrap(sub.callback)
        for pub in list(node.publishers):
            pub.publish = self._wrap_publish(pub.topic_name, pub.publish)

    def _wrap_publish(self, topic: str, publish):
        """publish() with its wall time kept per topic: across processes Fast DDS delivers
        inside the call, and on two cores the woken reader preempts the publisher there."""
        perf, times = self._perf, self.publish_us.setdefault(topic, [])

        def timed_publish(msg):
            t0 = perf()
            try:
                return publish(msg)
            finally:
                times.append((perf() - t0) * 1e6)
        return timed_publish

    def _wrap(self, callback):
        perf, ticks = self._perf, self.ticks

        def timed(msg):
            t0 = perf()
            try:
                return callback(msg)
            finally:
                dt = (perf() - t0) * 1e6
                if isinstance(msg, bytes):      # a raw subscription: the header's stamp
                    try:
                        key = stamp_ns(msg)
                    except Exception:  # noqa: BLE001 -- not a stamped message
                        key = -1
                else:
                    header = getattr(msg, 'header', None)
                    stamp = header.stamp if header is not None else getattr(msg, 'clock', None)
                    key = stamp.sec * 1_000_000_000 + stamp.nanosec if stamp is not None \
                        else -1
                ticks[key] = ticks.get(key, 0.0) + dt
                self.calls += 1
        return timed

    def dump(self) -> None:
        os.makedirs(self.directory, exist_ok=True)
        keys = sorted(k for k in self.ticks if k >= 0)
        topics = sorted(t for t, v in self.publish_us.items() if v)
        np.savez(os.path.join(self.directory, f'{self.node.get_name()}.npz'),
                 stamps=np.array(keys, dtype=np.int64),
                 us=np.array([self.ticks[k] for k in keys]), calls=np.array(self.calls),
                 publish_topics=np.array(topics, dtype=str),
                 publish_count=np.array([len(self.publish_us[t]) for t in topics]),
                 publish_median_us=np.array([np.median(self.publish_us[t]) for t in topics]),
                 publish_mean_us=np.array([np.mean(self.publish_us[t]) for t in topics]))


def attach_timing(node: Node) -> CallbackTiming | None:
    """A CallbackTiming on `node` when the environment names ZMP_TIMING_DIR, else None."""
    directory = os.environ.get('ZMP_TIMING_DIR')
    return CallbackTiming(node, directory) if directory else None


def spin_profiled(executor) -> None:
    """executor.spin(), under cProfile when ZMP_PROFILE names a file (written at the end;
    ``{pid}`` in the name is replaced by the process id)."""
    path = os.environ.get('ZMP_PROFILE')
    if not path:
        executor.spin()
        return
    import cProfile
    profile = cProfile.Profile()
    try:
        profile.runcall(executor.spin)
    finally:
        profile.dump_stats(path.replace('{pid}', str(os.getpid())))
