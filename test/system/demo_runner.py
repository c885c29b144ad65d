"""Run scripts/demo's code (python -m zmp_mm_control.cli.demo) as a process group, killed by
pid on a timeout, and read what it wrote: exit code, output, metrics.json."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class DemoResult:
    code: int
    output: str
    out_dir: Path

    @property
    def metrics(self) -> dict:
        """{key: value} of analysis/metrics.json (values in the units the analysis states)."""
        data = json.loads((self.out_dir / 'analysis' / 'metrics.json').read_text())
        return {k: m['value'] for k, m in data['metrics'].items()}


def run_demo(out_dir: Path, *args: str, timeout: float = 900.0) -> DemoResult:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-m', 'zmp_mm_control.cli.demo',
                             '--output', str(out_dir), *args],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)       # the demo and every node it started
        output, _ = proc.communicate()
        raise AssertionError(f'demo {args} did not end in {timeout} s:\n{output[-3000:]}') \
            from None
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return DemoResult(proc.returncode, output, out_dir)
