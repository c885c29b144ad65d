"""A short soak (bench/soak.py's run_soak, 20 s of sim time): the recorded lockstep graph,
composed, goals back and forth; nothing lost by the recorder, memory bounded, every goal
succeeded, no tip. The long run is ``scripts/bench soak`` (docs/faults.md)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'bench'))

import soak  # noqa: E402

SIM_SECONDS = 20.0
WARMUP = 5.0            # [s sim] imports, first allocations, DDS discovery, the first goals
# [MB] RSS growth of a process from the end of the warm-up to the end (15 s of sim, 15 000
# ticks). A leak of one small message (~1 kB) per tick would be 15 MB here; what a healthy run
# shows is allocator and DDS-history noise (< 1 MB measured). Generous so that a noisy machine
# never fails it, tight enough to catch a per-tick leak of a message's size.
MAX_GROWTH_MB = 20.0


def test_short_soak_loses_nothing_bounded_memory_every_goal_succeeds(tmp_path):
    r = soak.run_soak(SIM_SECONDS, composed=True, warmup=WARMUP, window=5.0,
                      sample_period=0.5, progress_period=20.0, bag_dir=tmp_path / 'bag',
                      wall_timeout=600)
    print(r.table())
    b = r.bag
    assert not r.dead, r.dead
    assert b is not None and b.warnings == [], b
    assert r.steps == int(SIM_SECONDS * 1000)
    # the recorder: every state from its first one to the plant's last, once each in order
    assert b.last_ns == r.steps * soak.DT_NS
    assert b.missing == 0 and b.gaps == 0 and b.out_of_order == 0, b
    # from t = 0: the plant holds its first state until the recorder subscribes (graph.py)
    assert b.startup == 0 and b.first_ns == 0, b
    assert b.distinct == r.steps + 1
    for name, m in r.memory().items():
        assert m['growth'] < MAX_GROWTH_MB, (name, m)
    assert not r.tipped and not r.braked, (r.tipped, r.braked)
    assert r.goals_sent >= 4 and r.goals_succeeded == r.goals_accepted == r.goals_sent, (
        r.goals_sent, r.goals_accepted, r.goals_succeeded, r.goals_other)
    assert not r.goals_other
