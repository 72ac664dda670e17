"""Time limits for the parts of a pick attempt that run user code or heavy maths (estimation,
planning), and the phase an attempt is in, for a campaign's watchdog.

The limit is a POSIX interval timer (SIGALRM) in the main thread: it interrupts Python code, sleeps and
lock waits. Code that blocks SIGALRM or never returns to the interpreter is not interrupted; campaigns
catch that case from the parent process (the worker is killed and replaced, see tasks.campaign.watchdog).
Outside the main thread (or off POSIX) no in-process limit can be kept: attempts run unlimited there.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

# Setting up a bin (building and settling it, the segmenter's templates) is heavier than one attempt's
# phase: it gets SETUP_FACTOR times the attempt limit, and at least SETUP_MIN_S seconds.
SETUP_PHASES = ("reset", "templates")
SETUP_FACTOR = 10.0
SETUP_MIN_S = 30.0


def phase_limit(name: str | None, attempt_limit: float) -> float:
    """The time limit of phase `name` under the attempt time limit (0: none)."""
    if attempt_limit <= 0 or name not in SETUP_PHASES:
        return attempt_limit
    return max(SETUP_MIN_S, SETUP_FACTOR * attempt_limit)


PhaseListener = Callable[[str | None], None]
_listener: PhaseListener | None = None


class AttemptTimeout(BaseException):
    """A phase of an attempt ran past its limit. A BaseException, so that the `except Exception` of
    code that records an estimator's errors does not swallow it."""

    def __init__(self, phase: str, limit: float) -> None:
        super().__init__(f"{phase} ran past the {limit:g} s attempt time limit")
        self.phase, self.limit = phase, limit


def set_phase_listener(listener: PhaseListener | None) -> None:
    """Be told the phase each attempt enters (None when it leaves): a campaign worker's heartbeat."""
    global _listener
    _listener = listener


def can_limit_here() -> bool:
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


@contextmanager
def phase(name: str, limit: float, attempt_limit: float | None = None) -> Iterator[None]:
    """Run the block as attempt phase `name`, raising AttemptTimeout after `limit` seconds (0: none);
    `attempt_limit`: the attempt's whole limit that `limit` is what is left of (the error names it)."""
    if _listener is not None:
        _listener(name)
    armed = limit > 0 and can_limit_here()
    if armed:

        def expire(_signum: int, _frame: object) -> None:
            raise AttemptTimeout(name, attempt_limit or limit)

        previous = signal.signal(signal.SIGALRM, expire)
        signal.setitimer(signal.ITIMER_REAL, limit)
    try:
        yield
    finally:
        if armed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        if _listener is not None:
            _listener(None)
