"""QoS profiles of the package's topics (docs/conventions.md, "QoS")."""
from __future__ import annotations

from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

# Depth 1000 = 1 s at 1 kHz: a reliable reader that misses samples (a recorder starved of CPU for
# a while) gets them re-sent from the writer's history.
STATE_QOS = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE,
                       durability=QoSDurabilityPolicy.VOLATILE,
                       history=QoSHistoryPolicy.KEEP_LAST)
LATCHED_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
                         history=QoSHistoryPolicy.KEEP_LAST)
CLOCK_QOS = STATE_QOS
# Realtime readers of the 1 kHz topics: only the newest samples matter (a node that falls
# behind skips to the present instead of working through a backlog); best effort, so nothing
# old is re-sent. Depth 2: the joints and odometry of one stamp arrive one after the other.
LATEST_QOS = QoSProfile(depth=2, reliability=QoSReliabilityPolicy.BEST_EFFORT,
                        durability=QoSDurabilityPolicy.VOLATILE,
                        history=QoSHistoryPolicy.KEEP_LAST)


def input_qos(mode: str) -> QoSProfile:
    """The QoS of a node's 1 kHz inputs in `mode` ('lockstep': every sample, in order)."""
    return LATEST_QOS if mode == 'realtime' else STATE_QOS
