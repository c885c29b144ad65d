"""CPU scheduling of the graph's processes (Linux; elsewhere nothing is changed).

Realtime runs put the loop's nodes (``graph.LOOP``) under ``SCHED_FIFO``, as ros2_control's
controller manager does with its loop, and the background nodes (``graph.BACKGROUND``) at a
higher niceness, their session's scheduler autogroup included (docs/speed.md).
"""
from __future__ import annotations

import os
import sys

#: the environment variable that asks a node process for SCHED_FIFO at its value (1-99)
RT_PRIORITY_ENV = 'ZMP_RT_PRIORITY'


def apply_rt_priority(environ=os.environ) -> int:
    """Put this process's threads (and so every thread it starts later) under SCHED_FIFO at
    the priority `environ` [RT_PRIORITY_ENV] asks for; call it before the middleware starts
    its threads. Returns the priority in force (0: normal scheduling). Refused (no rtprio
    limit, no CAP_SYS_NICE) it says so on stderr, with the fix, and the node runs on."""
    text = environ.get(RT_PRIORITY_ENV, '').strip()
    if not text:
        return 0
    try:
        priority = int(text)
        if not 1 <= priority <= 99:
            raise ValueError
    except ValueError:
        print(f'[WARN] {RT_PRIORITY_ENV}={text!r} is not a priority in 1..99: normal '
              'scheduling', file=sys.stderr, flush=True)
        return 0
    if not hasattr(os, 'SCHED_FIFO'):
        return 0
    try:
        for tid in os.listdir('/proc/self/task'):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, ValueError) as exc:
        print(f'[WARN] SCHED_FIFO priority {priority} refused ({exc}): normal scheduling; the '
              'realtime loop may miss its watchdog on a busy machine. Allow it with an rtprio '
              f'limit (ulimit -r {priority}, or /etc/security/limits.conf) or CAP_SYS_NICE',
              file=sys.stderr, flush=True)
        return 0
    return priority


def lower_autogroup(pid: int, nice: int) -> None:
    """Give the session of `pid` (it leads its own) the niceness `nice` too: with the kernel's
    scheduler autogroups on (the default of most distributions), every session is a group that
    competes with the others at the group's niceness, and a process's own niceness only ranks
    it inside its group, so a background node in its own session took a full share from the
    loop's nodes. Raising it needs no privilege; with autogroups off there is nothing to do."""
    try:
        with open(f'/proc/{pid}/autogroup', 'w') as f:
            f.write(str(int(nice)))
    except OSError:
        pass
