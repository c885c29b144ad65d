"""core.input_sync: one answer per state stamp, lockstep waiting for every input of a stamp,
realtime answering at once with the newest inputs at or before the state, stale ones named."""
import pytest

from zmp_mm_control.core.input_sync import REPEAT, InputSync, StampPairer, Tick

MS = 1_000_000
REQ = ('state', 'odom', 'zmp', 'com')


def feed(sync, kinds, stamp, state_last=True):
    """Store every kind at `stamp` (the state last, as the plant's state comes with odom
    first in these tests) and return the decisions after each."""
    out = []
    for k in kinds:
        sync.store(k, stamp, f'{k}@{stamp // MS}')
        out.append(sync.next(k == 'state'))
    return out


def test_lockstep_waits_for_every_input_of_the_stamp_and_answers_once():
    s = InputSync('lockstep', REQ, 20 * MS)
    assert feed(s, ('state', 'odom', 'zmp'), 1 * MS) == [None, None, None]
    tick = feed(s, ('com',), 1 * MS)[0]
    assert tick == Tick(1 * MS, {k: f'{k}@1' for k in REQ})
    s.mark_answered(1 * MS)
    # the plant re-publishes the state it waits on: the same answer again, no new tick
    s.store('state', 1 * MS, 'again')
    assert s.next(True) == REPEAT
    # late inputs of the answered tick do nothing, and are not pending for later
    s.store('zmp', 1 * MS, 'late')
    assert s.next(False) is None
    assert feed(s, REQ, 2 * MS)[-1] == Tick(2 * MS, {k: f'{k}@2' for k in REQ})


def test_lockstep_answers_the_newest_complete_stamp_and_never_goes_back():
    s = InputSync('lockstep', REQ, 20 * MS)
    feed(s, ('state', 'odom'), 1 * MS)              # stamp 1 never completes
    feed(s, ('state', 'odom', 'zmp'), 2 * MS)
    tick = feed(s, ('com',), 2 * MS)[0]
    assert tick.stamp == 2 * MS
    s.mark_answered(2 * MS)
    s.store('zmp', 1 * MS, 'z')
    s.store('com', 1 * MS, 'c')
    assert s.next(False) is None                    # stamp 1 is behind the answer


def test_realtime_answers_at_once_and_names_the_stale_inputs():
    s = InputSync('realtime', REQ, 20 * MS)
    s.store('zmp', 1 * MS, 'z1')
    s.store('com', 1 * MS, 'c1')
    s.store('odom', 30 * MS, 'o30')
    s.store('state', 30 * MS, 's30')
    tick = s.next(True)
    # the ZMP and COM of 1 ms are 29 ms older than the state: stale (watchdog 20 ms)
    assert tick == Tick(30 * MS, {'state': 's30', 'odom': 'o30', 'zmp': None, 'com': None},
                        'zmp,com')
    s.mark_answered(30 * MS)
    s.store('zmp', 31 * MS, 'z31')
    s.store('com', 31 * MS, 'c31')
    s.store('odom', 32 * MS, 'o32')
    s.store('state', 32 * MS, 's32')
    assert s.next(True) == Tick(32 * MS, {'state': 's32', 'odom': 'o32', 'zmp': 'z31',
                                          'com': 'c31'})


def test_realtime_never_takes_an_input_from_the_states_future():
    s = InputSync('realtime', ('state', 'odom', 'zmp'), 20 * MS)
    s.store('zmp', 5 * MS, 'z5')
    s.store('zmp', 12 * MS, 'z12')        # newer than the state answered below
    s.store('odom', 10 * MS, 'o10')
    s.store('state', 10 * MS, 's10')
    assert s.next(True).inputs['zmp'] == 'z5'


def test_realtime_pairs_the_joints_with_their_own_odometry():
    s = InputSync('realtime', ('state', 'odom'), 20 * MS)
    s.store('odom', 1 * MS, 'o1')
    s.store('state', 1 * MS, 's1')
    s.mark_answered(s.next(True).stamp)
    s.store('state', 2 * MS, 's2')        # its odometry is on its way: wait for it
    assert s.next(True) is None
    s.store('odom', 2 * MS, 'o2')
    assert s.next(False) == Tick(2 * MS, {'state': 's2', 'odom': 'o2'})


def test_a_restarted_plant_is_answered_from_scratch():
    s = InputSync('lockstep', ('state', 'odom'), 20 * MS)
    feed(s, ('odom', 'state'), 50 * MS)
    s.mark_answered(50 * MS)
    assert not s.restart_if_back(60 * MS)
    assert s.restart_if_back(1 * MS) and s.answered is None
    assert feed(s, ('odom', 'state'), 1 * MS)[-1].stamp == 1 * MS


def test_pending_inputs_are_bounded():
    s = InputSync('lockstep', ('state', 'odom'), 20 * MS, pending_limit=5)
    for k in range(20):
        s.store('state', k * MS, k)            # no odometry ever: nothing completes
        assert s.next(True) is None
    assert len(s._pending['state']) == 5


def test_bad_configurations_are_refused():
    with pytest.raises(ValueError, match='mode'):
        InputSync('fast', ('state', 'odom'), 1)
    with pytest.raises(ValueError, match="'odom'"):
        InputSync('lockstep', ('state',), 1)


def test_stamp_pairer_pairs_by_exact_stamp_and_names_what_it_drops():
    p = StampPairer(window=3)
    assert p.arrive(1 * MS, 'joint', 'j1') == ('wait', None, [])
    assert p.arrive(1 * MS, 'odom', 'o1') == ('pair', ('j1', 'o1'), [])
    p.processed(1 * MS)
    # the lockstep plant re-sends the state just processed: answer again; its odometry: nothing
    assert p.arrive(1 * MS, 'joint', 'j1') == ('repeat', None, [])
    assert p.arrive(1 * MS, 'odom', 'o1') == ('wait', None, [])
    action, _, drops = p.arrive(0, 'joint', 'old')
    assert action == 'wait' and drops[0][0] == 'out_of_order'
    # odometry first, two joints of one stamp, then a pair that purges older unpaired ones
    assert p.arrive(2 * MS, 'odom', 'o2')[0] == 'wait'
    assert p.arrive(3 * MS, 'joint', 'j3')[0] == 'wait'
    action, _, drops = p.arrive(3 * MS, 'joint', 'j3b')
    assert action == 'wait' and drops == [('inconsistent', 'two joint messages stamped '
                                           f'{3 * MS} ns')]
    action, pair, drops = p.arrive(4 * MS, 'odom', 'o4')
    assert action == 'wait'
    action, pair, drops = p.arrive(4 * MS, 'joint', 'j4')
    assert action == 'pair' and pair == ('j4', 'o4')
    assert sorted(d[0] for d in drops) == ['unpaired', 'unpaired']   # o2 and j3 never paired


def test_stamp_pairer_bounds_what_waits():
    p = StampPairer(window=2)
    drops = [d for k in range(5) for d in p.arrive(k * MS, 'joint', k)[2]]
    assert [d[0] for d in drops] == ['unpaired'] * 3
    with pytest.raises(ValueError, match='kind'):
        p.arrive(9, 'zmp', None)


def test_realtime_period_answers_at_most_once_a_period_with_the_time_elapsed():
    """realtime at a 4 ms period, states every 1 ms: answers at 0, 4, 8 ... ms, each tick
    integrating over the 4 ms since the last answer (the first over the nominal dt)."""
    s = InputSync('realtime', ('state', 'odom'), 20 * MS, period_ns=4 * MS)
    answered = []
    for k in range(13):
        for kind in ('odom', 'state'):
            s.store(kind, k * MS, f'{kind}{k}')
        tick = s.next(True)
        if isinstance(tick, Tick):
            answered.append((tick.stamp // MS, tick.dt(0.001, 0.02)))
            s.mark_answered(tick.stamp)
    assert answered == [(0, 0.001), (4, 0.004), (8, 0.004), (12, 0.004)]


def test_tick_dt_is_the_elapsed_time_within_nominal_and_limit():
    assert Tick(5, {}).dt(0.001, 0.02) == 0.001                      # the first tick
    assert Tick(5, {}, elapsed_ns=3 * MS).dt(0.001, 0.02) == pytest.approx(0.003)
    assert Tick(5, {}, elapsed_ns=MS // 2).dt(0.001, 0.02) == 0.001   # never below nominal
    assert Tick(5, {}, elapsed_ns=90 * MS).dt(0.001, 0.02) == 0.02    # nor beyond the limit
    # lockstep ticks carry no elapsed time: their dt is the nominal one, exactly
    s = InputSync('lockstep', ('state', 'odom'), 20 * MS)
    for k in (1, 2):
        for kind in ('odom', 'state'):
            s.store(kind, k * MS, kind)
        tick = s.next(True)
        s.mark_answered(tick.stamp)
    assert tick.dt(0.001, 0.02) == 0.001


def test_stamp_pairer_in_realtime_skips_what_a_newer_state_overtook():
    p = StampPairer(window=10, realtime=True, period_ns=4 * MS)
    assert p.arrive(0, 'joint', 'j0')[0] == 'wait'
    action, pair, drops = p.arrive(0, 'odom', 'o0')
    assert (action, pair, drops) == ('pair', ('j0', 'o0'), [])
    p.processed(0)
    # within the period of the last processed: skipped (not 'unpaired', no warning)
    p.arrive(2 * MS, 'joint', 'j2')
    action, _, drops = p.arrive(2 * MS, 'odom', 'o2')
    assert action == 'wait' and [k for k, _ in drops] == ['skipped']
    # a joint state whose odometry was overwritten in the reader: skipped when a newer pairs
    p.arrive(4 * MS, 'joint', 'j4')
    p.arrive(5 * MS, 'joint', 'j5')
    action, pair, drops = p.arrive(5 * MS, 'odom', 'o5')
    assert (action, pair) == ('pair', ('j5', 'o5'))
    assert [k for k, _ in drops] == ['skipped']
    # lockstep keeps calling that 'unpaired'
    q = StampPairer(window=10)
    q.arrive(4 * MS, 'joint', 'j4')
    q.arrive(5 * MS, 'joint', 'j5')
    assert [k for k, _ in q.arrive(5 * MS, 'odom', 'o5')[2]] == ['unpaired']
