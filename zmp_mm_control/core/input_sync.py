"""Input pairing for a node that answers every state of the plant once (the controller).

Inputs arrive one message at a time, each stamped with the sim time t_k [ns] it describes:
``store(kind, stamp, value)``; after each, ``next(state_arrived)`` says what to do.

- lockstep: the newest state stamp for which every required input is present is answered, once;
  a state re-published with the stamp already answered (the lockstep plant repeating the state
  whose command was lost) gets the same answer again (``REPEAT``), the core is not stepped twice.
- realtime: each new state is answered on its arrival with the newest other inputs stamped at
  or before it (never one from the state's future); an input older than ``watchdog_ns`` is
  stale (its value None, its kind named in ``Tick.stale``). The joints are paired with the
  odometry of their own stamp when it is here (a state with an older odometry waits for its
  own, unless that would leave it older than the watchdog). ``period_ns``: a state newer than
  the last answer by less than that is not answered (the node runs at that rate; the plant
  applies the newest command meanwhile).

Plain data; the node decodes, hands over and publishes.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

LOCKSTEP, REALTIME = 'lockstep', 'realtime'
PENDING_LIMIT = 200   # [stamps] inputs kept per kind while waiting for the rest of a tick


@dataclass(frozen=True)
class Tick:
    """Answer the state of `stamp` with `inputs` (kind -> value; None: stale)."""
    stamp: int
    inputs: dict
    stale: str = ''         # the stale kinds, comma-separated ('' if none)
    # sim time since the last answer (0: the first, and lockstep); not part of equality
    elapsed_ns: int = field(default=0, compare=False)

    def dt(self, nominal: float, limit: float) -> float:
        """The control period of this tick [s]: the sim time since the last answer (a
        realtime node that skipped states integrates over what it skipped), within
        [nominal, limit]; `nominal` for the first tick."""
        if self.elapsed_ns <= 0:
            return nominal
        return min(max(self.elapsed_ns * 1e-9, nominal), limit)


REPEAT = 'repeat'           # re-publish the answer already given to this stamp


class InputSync:
    """The pairing policy above; ``mark_answered(stamp)`` once a tick's answer is out."""

    def __init__(self, mode: str, required: tuple, watchdog_ns: int,
                 pending_limit: int = PENDING_LIMIT, period_ns: int = 0):
        if mode not in (LOCKSTEP, REALTIME):
            raise ValueError(f"mode must be '{LOCKSTEP}' or '{REALTIME}', got {mode!r}")
        if 'state' not in required or 'odom' not in required:
            raise ValueError(f"required inputs must include 'state' and 'odom', got {required}")
        self.mode = mode
        self.required = tuple(required)
        self.watchdog_ns = int(watchdog_ns)
        self.pending_limit = int(pending_limit)
        self.period_ns = int(period_ns)     # realtime: states closer to the last answer wait
        self._pending: dict[str, OrderedDict] = {k: OrderedDict() for k in self.required}
        self._latest: dict[str, tuple] = {}
        self._used: dict[str, tuple] = {}   # realtime: kind -> (stamp, value) last answered with
        self.answered: int | None = None    # the stamp of the last answer

    def mark_answered(self, stamp: int) -> None:
        self.answered = int(stamp)

    def restart_if_back(self, stamp: int) -> bool:
        """A state stamped before the last answer (a restarted plant): forget and answer the
        new time line from scratch. True if it did."""
        if self.answered is None or stamp >= self.answered:
            return False
        self.answered = None
        for pending in self._pending.values():
            pending.clear()
        return True

    def store(self, kind: str, stamp: int, value) -> None:
        self._latest[kind] = (stamp, value)
        if kind not in self._pending:
            return                    # not an input of the tick (kept as the newest only)
        if self.answered is not None and stamp <= self.answered:
            # an input of a tick already answered (the lockstep plant re-publishing the state
            # it waits on, and the observer's answers to it): kept out of the pending inputs,
            # or the next tick would find that stamp complete again and step a second time
            return
        pending = self._pending[kind]
        pending[stamp] = value
        while len(pending) > self.pending_limit:
            pending.popitem(last=False)

    def next(self, state_arrived: bool = False) -> Tick | str | None:
        """What to do after an input arrived (`state_arrived`: it was the state): a Tick,
        REPEAT, or None (wait)."""
        if 'state' not in self._latest:
            return None
        stamp = self._latest['state'][0]
        if self.answered is not None and stamp <= self.answered:
            return REPEAT if state_arrived and stamp == self.answered else None
        if self.mode == LOCKSTEP:
            return self._lockstep()
        if self.answered is not None and stamp - self.answered < self.period_ns:
            return None       # realtime: within the control period of the last answer
        return self._realtime(stamp)

    def _lockstep(self) -> Tick | None:
        answered = self.answered
        for stamp in reversed(self._pending['state']):
            if answered is not None and stamp <= answered:
                break         # never a second answer (and core step) for a stamp
            if all(stamp in self._pending[k] for k in self.required):
                inputs = {k: self._pending[k][stamp] for k in self.required}
                self._drop_through(stamp)
                return Tick(stamp, inputs)
        return None

    def _realtime(self, stamp: int) -> Tick | None:
        limit = self.watchdog_ns
        # The joints and the odometry of one instant: the newest state whose odometry (same
        # stamp, published with it) is here. Paired with an older odometry, the tool seen from
        # a base that moved on is millimetres off: kp times that is a jolt.
        odoms = self._pending['odom']
        if 'odom' in self._latest and stamp not in odoms:
            answered = self.answered if self.answered is not None else -1
            paired = [s for s in self._pending['state'] if s in odoms and s > answered]
            if not paired or stamp - paired[-1] > limit:
                return None   # its odometry is on its way (its arrival answers)
            stamp = paired[-1]
        inputs: dict = {}
        stale: list[str] = []
        for kind in self.required:
            chosen = self._input_at(kind, stamp)
            if chosen is None or stamp - chosen[0] > limit:
                stale.append(kind)
                inputs[kind] = None
            else:
                inputs[kind] = chosen[1]
                self._used[kind] = chosen
        self._drop_through(stamp)
        elapsed = 0 if self.answered is None else stamp - self.answered
        return Tick(stamp, inputs, ','.join(stale), elapsed)

    def _input_at(self, kind: str, stamp: int):
        """(stamp, value) of the newest input of `kind` stamped at or before `stamp`, never one
        from the state's future (a controller that lags the plant gets inputs newer than the
        state it answers: a reference 20 ms ahead is 5 mm ahead at 0.25 m/s)."""
        best = self._used.get(kind)
        candidates = list(self._pending[kind].items())
        if kind in self._latest:       # an input may come after its own tick's answer
            candidates.append(self._latest[kind])
        for s, value in candidates:
            if s <= stamp and (best is None or s > best[0]):
                best = (s, value)
        return best

    def _drop_through(self, stamp: int) -> None:
        for pending in self._pending.values():
            while pending and next(iter(pending)) <= stamp:
                pending.popitem(last=False)


class StampPairer:
    """Joints and odometry paired by exact stamp (the ZMP observer's pairing).

    ``arrive(t_ns, kind, value)`` -> (action, pair, drops): action 'pair' with (joints, odom)
    of one stamp, newer than the last processed; 'repeat': the joints of the stamp processed
    last came again (the lockstep plant re-publishing the state it waits on: answer again, no
    second update); 'wait': kept until its partner comes, or ignored. ``drops`` lists (kind,
    reason) of what was thrown away: 'out_of_order' (not newer than the last processed),
    'inconsistent' (a second message of a kind with one stamp), 'unpaired' (no partner within
    `window` messages, or older than a stamp that was paired). ``processed(t_ns)`` once a pair
    is used. `realtime`: readers keep only the newest samples, so a message whose partner was
    overwritten is expected: 'skipped' instead of 'unpaired'; so is a pair within `period_ns`
    of the last processed (the node runs at that rate).
    """

    KINDS = ('joint', 'odom')

    def __init__(self, window: int, realtime: bool = False, period_ns: int = 0):
        self.window = int(window)
        self._unpaired = 'skipped' if realtime else 'unpaired'
        self.period_ns = int(period_ns) if realtime else 0
        self._pending: dict[str, dict] = {k: {} for k in self.KINDS}
        self.last_ns: int | None = None

    def processed(self, t_ns: int) -> None:
        self.last_ns = int(t_ns)

    def arrive(self, t_ns: int, kind: str, value) -> tuple[str, tuple | None, list]:
        if kind not in self._pending:
            raise ValueError(f"kind must be one of {self.KINDS}, got {kind!r}")
        drops: list[tuple[str, str]] = []
        if t_ns == self.last_ns:
            return ('repeat' if kind == 'joint' else 'wait'), None, drops
        if self.last_ns is not None and t_ns <= self.last_ns:
            drops.append(('out_of_order', f'{kind} stamped {t_ns} ns is not newer than the '
                          f'last processed state ({self.last_ns} ns)'))
            return 'wait', None, drops
        mine = self._pending[kind]
        other = self._pending['odom' if kind == 'joint' else 'joint']
        partner = other.pop(t_ns, None)
        if partner is None:
            if t_ns in mine:
                drops.append(('inconsistent', f'two {kind} messages stamped {t_ns} ns'))
            mine[t_ns] = value
            while len(mine) > self.window:
                oldest = min(mine)
                del mine[oldest]
                drops.append((self._unpaired, f'{kind} stamped {oldest} ns found no partner within '
                              f'{self.window} messages'))
            return 'wait', None, drops
        pair = (value, partner) if kind == 'joint' else (partner, value)
        if self.last_ns is not None and t_ns - self.last_ns < self.period_ns:
            drops.append(('skipped', f'state stamped {t_ns} ns is within the period of the '
                          f'last processed ({self.last_ns} ns)'))
            self._forget_before(t_ns + 1, drops)
            return 'wait', None, drops
        self._forget_before(t_ns, drops)
        return 'pair', pair, drops

    def _forget_before(self, t_ns: int, drops: list) -> None:
        for table, what in ((self._pending['joint'], 'joint_states'),
                            (self._pending['odom'], 'odom')):
            for stale in [s for s in table if s < t_ns]:
                del table[stale]
                drops.append((self._unpaired,
                              f'{what} stamped {stale} ns never found its partner'))
