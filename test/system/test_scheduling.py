"""CPU scheduling of the graph's processes (zmp_mm_control/scheduling.py, graph.py): in
realtime the loop's nodes under SCHED_FIFO, the background ones niced with their autogroup."""
import os
import subprocess
import sys
import textwrap

import pytest

from zmp_mm_control.graph import BACKGROUND_NICE, LOOP, RT_PRIORITY, GraphOptions, node_specs
from zmp_mm_control.launch import DomainLease, start_node
from zmp_mm_control.scheduling import RT_PRIORITY_ENV, apply_rt_priority

linux = pytest.mark.skipif(not sys.platform.startswith('linux'), reason='Linux scheduling')

# a child that asks for the priority, then reports the policy of every thread it has, one
# started after the call included (as the middleware's threads are)
_CHILD = textwrap.dedent("""
    import os, threading
    from zmp_mm_control.scheduling import apply_rt_priority
    got = apply_rt_priority()
    seen = []
    ev = threading.Event()
    th = threading.Thread(target=lambda: (seen.append(os.sched_getscheduler(0)), ev.wait()))
    th.start()
    while not seen:
        pass
    ev.set(); th.join()
    print(got, os.sched_getscheduler(0) == os.SCHED_FIFO, seen[0] == os.SCHED_FIFO,
          os.sched_getparam(0).sched_priority)
""")


def _child(value: str | None) -> tuple[list[str], str]:
    env = dict(os.environ)
    env.pop(RT_PRIORITY_ENV, None)
    if value is not None:
        env[RT_PRIORITY_ENV] = value
    done = subprocess.run([sys.executable, '-c', _CHILD], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.split(), done.stderr


@linux
def test_a_node_asked_for_fifo_runs_under_it_or_says_why_not():
    out, err = _child('37')
    permitted = out[0] == '37'
    if permitted:   # this machine allows it (root, CAP_SYS_NICE or an rtprio limit)
        assert out == ['37', 'True', 'True', '37'] and err == ''
    else:           # refused: normal scheduling, and a warning that names the fix
        assert out == ['0', 'False', 'False', '0']
        assert 'SCHED_FIFO priority 37 refused' in err and 'ulimit -r 37' in err
    assert _child(None) == (['0', 'False', 'False', '0'], '')
    out, err = _child('150')
    assert out[0] == '0' and "ZMP_RT_PRIORITY='150' is not a priority in 1..99" in err


def test_apply_rt_priority_reads_only_its_variable():
    assert apply_rt_priority({}) == 0
    assert apply_rt_priority({RT_PRIORITY_ENV: '  '}) == 0


def test_realtime_puts_the_loop_under_fifo_and_nothing_else():
    for realtime, composed in ((True, False), (True, True), (False, False)):
        specs = node_specs(GraphOptions(realtime=realtime, composed=composed, record='/tmp/x',
                                        view=True, rt_priority=RT_PRIORITY))
        fifo = {s.executable: s.rt_priority for s in specs if s.rt_priority}
        niced = {s.executable for s in specs if s.nice}
        own = {s.executable for s in specs if s.own_process}     # out of a composed process
        assert own == ({'viewer', 'recorder', 'trajectory_generator'} if realtime
                       else {'viewer'})
        if realtime:
            assert fifo == dict.fromkeys(LOOP, RT_PRIORITY)
            assert niced == {'viewer', 'trajectory_generator'}      # not the recorder
        else:       # lockstep: nothing changes (the loop waits for its inputs anyway)
            assert fifo == {} and niced == set()
    assert not any(s.rt_priority for s in node_specs(GraphOptions(realtime=True)))


@linux
@pytest.mark.skipif(not os.path.exists('/proc/self/autogroup'),
                    reason='the kernel has no scheduler autogroups')
def test_a_background_node_is_niced_with_its_session_s_autogroup(tmp_path):
    # a node in its own session is its own autogroup: its niceness alone ranked it only
    # inside that group, and it took a full share from the loop's nodes
    with DomainLease() as lease:
        _check_autogroup(lease.domain_id, tmp_path)


def _check_autogroup(domain_id, tmp_path):
    node = start_node('zmp_mm_control.testing.relay', domain_id, tmp_path,
                      nice=BACKGROUND_NICE)
    try:
        with open(f'/proc/{node.pid}/autogroup') as f:
            group = f.read()
        assert group.strip().endswith(f'nice {BACKGROUND_NICE}'), group
    finally:
        node.stop(5.0)


@linux
def test_a_refused_priority_leaves_normal_scheduling_and_names_the_fix(monkeypatch, capsys):
    def refuse(*_args):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    assert apply_rt_priority({RT_PRIORITY_ENV: '50'}) == 0
    err = capsys.readouterr().err
    assert 'SCHED_FIFO priority 50 refused' in err and 'ulimit -r 50' in err
    assert 'CAP_SYS_NICE' in err
