"""Ctrl-C and SIGTERM held until a safe point of the engine.

A KeyboardInterrupt raised inside one of dask's blocking calls can leave dask's event loop
running a callback on a half-made call (distributed's "NameError: cannot access free
variable 'future'" traceback, printed before rmpbench's own message). While the engine
holds the signals, a first Ctrl-C or SIGTERM is only noted, and raised where the engine
checks (:meth:`HeldSignals.check`, between dask calls, at least once a poll); a second one
is raised at once, so that a user can always get out.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class HeldSignals:
    """SIGINT and SIGTERM noted while installed, delivered by :meth:`check` or
    :meth:`release` to the handlers they replaced. Only in the main thread (elsewhere
    signals cannot be handled, and nothing changes)."""

    def __init__(self) -> None:
        self._previous: dict[int, Any] = {}
        self._pending: int | None = None

    def install(self) -> HeldSignals:
        if threading.current_thread() is threading.main_thread() and not self._previous:
            for signum in _SIGNALS:
                self._previous[signum] = signal.signal(signum, self._note)
        return self

    def _note(self, signum: int, frame: Any) -> None:
        if self._pending is None:
            self._pending = signum
            return
        self._deliver(signum)  # a second signal: now

    def check(self) -> None:
        """Raise a signal that arrived (through its own handler), if one did."""
        if self._pending is not None:
            self._deliver(self._pending)

    def release(self) -> None:
        """Put the previous handlers back, then deliver a signal that arrived."""
        pending = self._pending
        self._restore()
        if pending is not None:
            self._deliver(pending)

    def _restore(self) -> dict[int, Any]:
        previous, self._previous = self._previous, {}
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        self._pending = None
        return previous

    def _deliver(self, signum: int) -> None:
        handler = self._restore().get(signum, signal.getsignal(signum))
        if callable(handler):
            handler(signum, None)
        elif handler == signal.SIG_DFL:
            signal.raise_signal(signum)
