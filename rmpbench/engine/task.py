"""The engine's vocabulary: a :class:`Task`, a :class:`Ref` to another task's result, and
what can become of a task or of the cluster (:class:`TaskFailed`, :class:`TaskTimedOut`,
:class:`EngineError`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rmpbench.errors import ConfigError, RmpbenchError

#: The dask resource a timed task needs: one unit per host, so timed tasks run one at a
#: time on each host.
TIMING = "timing"


class EngineError(RmpbenchError):
    """The cluster cannot run the work (no scheduler, no timing worker, two timing workers
    on one host, a local worker that cannot start): exit status 2."""


class TaskFailed(RmpbenchError):
    """A task whose worker died (and died again on the retry), or that could not run."""


class TaskTimedOut(TaskFailed):
    """A task stopped by the engine because it ran longer than its ``time_limit`` [s]; the
    worker process running it was restarted (compiled code holding the GIL cannot be
    interrupted from inside the process). It is never retried."""

    def __init__(self, key: str, limit: float, note: str = "", *, because: str = "") -> None:
        self.key, self.limit = key, limit
        message = because or (
            f"{key}: stopped at its time limit of {limit:g} s (numba compilation not counted; "
            "its worker was restarted)"
        )
        super().__init__(f"{message}; {note}" if note else message)

    def passed_on(self, key: str) -> TaskTimedOut:
        """The failure of task ``key``, not run because this task (which it ``shares_fate``
        with, e.g. its solver's JIT warm-up) ran past its limit: it would hang as this did."""
        why = (
            f"{key}: not run: {self.key} was stopped at its time limit of {self.limit:g} s "
            "(numba compilation not counted), and this task runs the same code"
        )
        return TaskTimedOut(self.key, self.limit, because=why)


@dataclass
class Ref:
    """An argument of a task that is the result of another task (by key)."""

    key: str


@dataclass
class Task:
    """One unit of work for the engine.

    Attributes:
        key: unique name.
        fn, args: what runs on the worker (``args`` may hold :class:`Ref` s).
        timed: needs the ``timing`` resource (runs alone on its host's timing worker).
        after: keys of tasks that must have finished first, well or not (their results are
            not passed).
        shares_fate: keys among ``after`` whose stop at their time limit fails this task
            too, unrun (a solver's JIT warm-up: its cases would hang as it did).
        info: anything the caller wants back with the result.
        time_limit: seconds the task may run on its worker (from when the scheduler hands it
            to the worker, numba compilation not counted: it depends on the machine and its
            cache); past it the engine restarts that worker and reports a
            :class:`TaskTimedOut`. None: no limit.
    """

    key: str
    fn: Callable[..., dict]
    args: tuple = ()
    timed: bool = True
    after: tuple[str, ...] = ()
    info: Any = None
    time_limit: float | None = None
    shares_fate: tuple[str, ...] = ()
    refs: tuple[str, ...] = field(init=False, default=())

    def __post_init__(self) -> None:
        if self.time_limit is not None and not self.time_limit > 0:
            raise ConfigError(f"time_limit: must be > 0 seconds or None, got {self.time_limit!r}")
        self.refs = tuple(a.key for a in self.args if isinstance(a, Ref))

    @property
    def needs(self) -> tuple[str, ...]:
        """Keys of every task this one waits for."""
        return (*self.refs, *self.after)
