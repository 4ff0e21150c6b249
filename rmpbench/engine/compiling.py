"""How long a task has spent compiling, as its worker told: the seconds numba compiles do
not count against a task's time limit, but only up to its worker's last heartbeat."""

from __future__ import annotations


class CompileClock:
    """The compile seconds each task reported and each worker's last heartbeat, on the
    engine's clock (``now``: seconds of ``time.monotonic``)."""

    def __init__(self) -> None:
        self._tasks: dict[str, tuple[float, float | None]] = {}  # key → seconds, since when
        # it compiles now (None: not compiling)
        self._heard: dict[str, tuple[float, float]] = {}  # worker → its last heartbeat (the
        # scheduler's clock) and when the engine first saw that heartbeat (the engine's)

    def report(self, key: str, seconds: float, compiling: bool, now: float) -> None:
        """Task ``key`` has compiled ``seconds`` so far, and is compiling at ``now`` or not."""
        self._tasks[key] = (float(seconds), now if compiling else None)

    def forget(self, key: str) -> None:
        """Task ``key`` is over."""
        self._tasks.pop(key, None)

    def hear(self, last_seen: dict[str, float], now: float) -> None:
        """Note each worker's heartbeat (``last_seen``: worker → the scheduler's time of its
        last one) that is new at ``now``; forget the workers that are gone."""
        for addr, seen in last_seen.items():
            if self._heard.get(addr, (None,))[0] != seen:
                self._heard[addr] = (seen, now)
        for addr in set(self._heard) - set(last_seen):
            del self._heard[addr]

    def seconds(self, key: str, now: float, worker: str | None) -> float:
        """Seconds task ``key`` has spent compiling at ``now``, as far as its worker told.

        A compilation under way counts only up to the worker's last heartbeat: a worker
        that compiles is heard from (compiling is Python code, which lets the worker's
        event loop run); one whose task entered compiled code that holds the GIL is not,
        and its "compiling" would otherwise never end (the message that it ended cannot
        leave the process)."""
        seconds, since = self._tasks.get(key, (0.0, None))
        if since is None:
            return seconds
        heard = self._heard.get(worker or "", (0.0, now))[1]
        return seconds + max(0.0, min(now, heard) - since)
