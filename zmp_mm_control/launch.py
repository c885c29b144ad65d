"""Start the package's nodes as separate processes and stop them by pid.

There is no ``ros2 launch`` on PyPI; this is the small piece of it the scripts and the tests
need. Every process of a graph shares one ROS domain and localhost-only discovery.
"""
from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from .scheduling import RT_PRIORITY_ENV, lower_autogroup

DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / 'zmp_mm_control_domains'
# Fast DDS maps a domain id to UDP ports; ids up to 232 are valid. 0 is left to the user.
DOMAIN_RANGE = range(10, 230)


class DomainLease:
    """A ROS domain id no other lease on this machine holds (an flock'ed file per id)."""

    def __init__(self, preferred: int | None = None):
        DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
        candidates = list(DOMAIN_RANGE)
        start = (os.getpid() * 7 + int(time.monotonic() * 1000)) % len(candidates)
        order = candidates[start:] + candidates[:start]
        if preferred is not None:
            order = [preferred] + [d for d in order if d != preferred]
        for domain_id in order:
            handle = open(DOMAIN_LOCK_DIR / f'{domain_id}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id = domain_id
            self._handle: IO | None = handle
            return
        raise RuntimeError(f'no free ROS domain id in {DOMAIN_RANGE}')

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def ros_environment(domain_id: int, base: dict | None = None) -> dict:
    """The environment for a node of the graph: its domain, localhost-only discovery."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    # The PyPI ROS wheels keep their ament index under the interpreter's prefix.
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
    return env


def ros_args(params: dict | None = None, params_files: Iterable[str | Path] = (),
             remaps: dict | None = None) -> list[str]:
    """``--ros-args`` for a node: parameter files first, then ``-p`` overrides, then remaps."""
    args = ['--ros-args']
    for path in params_files:
        args += ['--params-file', str(path)]
    for name, value in (params or {}).items():
        args += ['-p', f'{name}:={format_parameter(value)}']
    for src, dst in (remaps or {}).items():
        args += ['-r', f'{src}:={dst}']
    return args


def format_parameter(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(format_parameter(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


@dataclass
class NodeProcess:
    """One node running in its own process, its output in a log file."""
    name: str
    popen: subprocess.Popen
    log_path: Path
    _log: IO = field(repr=False, default=None)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def send(self, sig: int) -> None:
        if self.alive():
            os.kill(self.pid, sig)

    def stop(self, timeout: float = 5.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each given `timeout` [s]; returns the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not self.alive():
                break
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                continue
        code = self.popen.wait()
        if self._log is not None:
            self._log.close()
            self._log = None
        return code


def start_node(executable: str, domain_id: int, log_dir: str | Path,
               params: dict | None = None, params_files: Iterable[str | Path] = (),
               remaps: dict | None = None, name: str | None = None,
               extra_args: Iterable[str] = (), env: dict | None = None,
               nice: int = 0, rt_priority: int = 0) -> NodeProcess:
    """Start ``zmp_mm_control.nodes.<executable>`` with this interpreter in its own process
    (`nice` > 0: at that lower CPU priority, as a background task; `rt_priority` > 0: its
    threads under SCHED_FIFO at that priority, set by the node itself, ``ros/runtime.py``).

    `executable` is a console_scripts name (``plant``, ``controller`` ...) or a module path
    (``package.module``) for test helpers.
    """
    module = executable if '.' in executable else f'zmp_mm_control.nodes.{executable}'
    name = name or executable.rsplit('.', 1)[-1]
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f'{name}.log'
    log = open(log_path, 'w')
    cmd = [sys.executable, '-m', module, *extra_args,
           *ros_args(params, params_files, remaps)]
    env = ros_environment(domain_id, env)
    env.pop(RT_PRIORITY_ENV, None)
    if rt_priority > 0:
        env[RT_PRIORITY_ENV] = str(int(rt_priority))
    popen = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             env=env, start_new_session=True)
    if nice > 0:
        os.setpriority(os.PRIO_PROCESS, popen.pid, os.getpriority(os.PRIO_PROCESS, 0) + nice)
        lower_autogroup(popen.pid, nice)
    return NodeProcess(name=name, popen=popen, log_path=log_path, _log=log)


class ProcessGraph:
    """Processes started together and stopped together (reverse order), every one by pid."""

    def __init__(self, domain_id: int, log_dir: str | Path):
        self.domain_id = domain_id
        self.log_dir = Path(log_dir)
        self.nodes: dict[str, NodeProcess] = {}

    def start(self, executable: str, **kwargs) -> NodeProcess:
        node = start_node(executable, self.domain_id, self.log_dir, **kwargs)
        self.nodes[node.name] = node
        return node

    def dead(self) -> list[NodeProcess]:
        return [n for n in self.nodes.values() if not n.alive()]

    def stop(self, timeout: float = 5.0) -> dict[str, int]:
        return {name: node.stop(timeout) for name, node in reversed(list(self.nodes.items()))}

    def __enter__(self) -> ProcessGraph:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
