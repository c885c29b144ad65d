"""A Ctrl-C must not land in the middle of a bag write.

Python raises ``KeyboardInterrupt`` on the main thread between any two bytecodes. When that is
inside ``mcap.Writer.add_message`` (which counts the message in its statistics before it adds
it to the chunk), the bag closes with MCAP statistics one message above what the file holds,
and ``metadata.yaml`` one below or equal: a composed run stopped with Ctrl-C showed 234103
counted and 234102 in the file. :func:`defer_sigint_during_writes` replaces Python's SIGINT
handler by one that, inside a :data:`GUARD`-ed section (a bag write, flush or close), only
notes the signal; the section raises the ``KeyboardInterrupt`` itself when it is done
(:func:`leave`). Outside such a section Ctrl-C behaves as before. rclpy's own signal handler
(which shuts the contexts down) stays in place and still runs first.
"""
from __future__ import annotations

import signal


class _Guard:
    """`depth` > 0: a bag write is under way; `pending`: a SIGINT arrived meanwhile."""
    __slots__ = ('depth', 'pending')

    def __init__(self):
        self.depth = 0
        self.pending = False


GUARD = _Guard()


def _handler(signum, frame) -> None:
    if GUARD.depth:
        GUARD.pending = True
        return
    signal.default_int_handler(signum, frame)


def leave() -> None:
    """End of a guarded section (after ``GUARD.depth -= 1``): raise a SIGINT that came in it."""
    if GUARD.pending and not GUARD.depth:
        GUARD.pending = False
        raise KeyboardInterrupt


def defer_sigint_during_writes() -> bool:
    """Install the deferring SIGINT handler (main thread only; idempotent). Returns False and
    changes nothing when SIGINT is not Python's default handler (someone chose another)."""
    current = signal.getsignal(signal.SIGINT)
    if current is _handler:
        return True
    if current is not signal.default_int_handler:
        return False
    # signal.signal() replaces the C-level handler as well: take rclpy's off first and put it
    # back on top, so that it still shuts the contexts down and then chains to this one.
    options = None
    try:
        from rclpy.signals import (
            SignalHandlerOptions,
            get_current_signal_handlers_options,
            install_signal_handlers,
            uninstall_signal_handlers,
        )
        options = get_current_signal_handlers_options()
        if options == SignalHandlerOptions.NO:
            options = None
    except ImportError:
        pass
    if options is not None:
        uninstall_signal_handlers()
    signal.signal(signal.SIGINT, _handler)
    if options is not None:
        install_signal_handlers(options)
    return True
