"""The bookkeeping of one :meth:`rmpbench.engine.Engine.run`, without dask: which tasks wait,
which run, which finished (and whether they succeeded), which results the caller has not
had yet, and which data no waiting task needs any more.

The engine drives it in a loop: :meth:`Schedule.place` the ready tasks on the free slots,
:meth:`Schedule.start` each with the engine's handle (a dask future), hand the
:meth:`Schedule.reports` to the caller, then :meth:`Schedule.collect` what finished,
:meth:`Schedule.cancelled` what the scheduler dropped, :meth:`Schedule.overdue` what ran
past its time limit.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable, Iterable
from dataclasses import dataclass

from rmpbench.engine.task import Task, TaskFailed, TaskTimedOut


@dataclass
class Flight:
    """A task handed to the cluster: on a timing slot or not, since when (the engine's clock,
    seconds) it runs on a worker, and which (None: not seen running yet), and the seconds of
    that not counted against its time limit (numba compiling)."""

    task: Task
    on_timing: bool
    started: float | None = None
    worker: str | None = None
    excluded: float = 0.0


class Schedule:
    """The state of one run of ``tasks``; ``provided`` are keys whose results are known
    without running a task (:meth:`rmpbench.engine.Engine.provide`)."""

    def __init__(self, tasks: Iterable[Task], provided: Iterable[str] = ()) -> None:
        self.pending: list[Task] = list(tasks)
        self.provided = set(provided)
        self.finished: dict[str, bool] = dict.fromkeys(self.provided, True)
        self.inflight: dict[Hashable, Flight] = {}
        self.needed = Counter(k for t in self.pending for k in t.refs)
        self.retried: set[str] = set()
        self.timed_out: dict[str, TaskTimedOut] = {}  # key -> why it was stopped
        self.unneeded: list[str] = []  # data keys no waiting task needs (the engine drops)
        self._reports: list[tuple[Task, dict | TaskFailed]] = []

    @property
    def over(self) -> bool:
        """Nothing waits, runs or is left to report."""
        return not (self.pending or self.inflight or self._reports)

    @property
    def wants_timing(self) -> bool:
        """A timed task waits for or holds a timing slot."""
        return any(t.timed for t in self.pending) or any(
            f.on_timing for f in self.inflight.values()
        )

    def place(self, timing_slots: int, other_slots: int) -> list[tuple[Task, bool]]:
        """The ready tasks to hand to the cluster now, each with whether it takes a timing
        slot, given the slots of the workers with and without the timing resource (less
        those in flight): timed tasks on timing slots, untimed ones on the others; untimed
        tasks fill timing slots that no ready timed task wants. Tasks keep their order."""
        free = {True: timing_slots, False: other_slots}
        for f in self.inflight.values():
            free[f.on_timing] -= 1
        ready = self._ready()
        placed: list[tuple[Task, bool]] = []
        timed_waits = False
        for t in ready:
            if free[t.timed] > 0:
                placed.append((t, t.timed))
                free[t.timed] -= 1
            else:
                timed_waits |= t.timed
        chosen = {id(t) for t, _ in placed}
        for t in [] if timed_waits else ready:
            if free[True] <= 0:
                break
            if not t.timed and id(t) not in chosen:
                placed.append((t, True))
                chosen.add(id(t))
                free[True] -= 1
        self.pending = [t for t in self.pending if id(t) not in chosen]
        return placed

    def _ready(self) -> list[Task]:
        """Pending tasks whose dependencies all finished; a task whose argument (a Ref) failed
        is finished as failed. A task it only waits for (``after``) orders, and may fail: a
        JIT warm-up that crashed its worker leaves its solver's cases to compile for
        themselves (and crash on their own), not the other solvers' cases; one stopped at
        its time limit fails the tasks that ``shares_fate`` with it, unrun."""
        ready = []
        for t in list(self.pending):
            hung = [self.timed_out[k] for k in t.shares_fate if k in self.timed_out]
            if any(self.finished.get(k) is False for k in t.refs):
                self.pending.remove(t)
                self._finish(t, TaskFailed(f"{t.key}: a task it needs failed"))
            elif hung:
                self.pending.remove(t)
                self._finish(t, hung[0].passed_on(t.key))
            elif all(k in self.finished for k in t.needs):
                ready.append(t)
        return ready

    def start(self, handle: Hashable, task: Task, on_timing: bool) -> None:
        """``task`` was handed to the cluster as ``handle``."""
        self.inflight[handle] = Flight(task, on_timing)

    def running(
        self, handle: Hashable, worker: str | None, now: float, excluded: float = 0.0
    ) -> None:
        """``handle`` runs on ``worker`` (None: not yet, as far as the scheduler says), and
        ``excluded`` seconds of it so far do not count against its time limit."""
        flight = self.inflight.get(handle)
        if flight is None:
            return
        if worker is not None and flight.started is None:
            flight.started, flight.worker = now, worker
        flight.excluded = excluded

    def overdue(self, now: float) -> list[tuple[Hashable, Flight]]:
        """The tasks in flight that have run on a worker longer than their time limit (the
        excluded seconds not counted)."""
        return [
            (h, f)
            for h, f in self.inflight.items()
            if f.task.time_limit is not None
            and f.started is not None
            and now - f.started - f.excluded > f.task.time_limit
        ]

    def collect(self, handle: Hashable, result: dict | TaskFailed) -> Task:
        """``handle`` finished with ``result`` (its dict, or why it failed)."""
        task = self.inflight.pop(handle).task
        self._finish(task, result)
        return task

    def cancelled(
        self,
        handle: Hashable,
        lost: Iterable[str],
        why: str = "cancelled by the scheduler",
        counts: bool = True,
    ) -> Task | None:
        """The scheduler dropped ``handle``. It runs again, first of the pending tasks: once
        (``counts``), or whenever the cause was not its own (not ``counts``), unless ``lost``
        names data it needs whose result is gone for good: then it fails. Returns the task
        to run again, or None."""
        task = self.inflight.pop(handle).task
        if (counts and task.key in self.retried) or list(lost):
            self._finish(task, TaskFailed(f"{task.key}: {why}"))
            return None
        if counts:
            self.retried.add(task.key)
        self.pending.insert(0, task)
        return task

    def abandon(self) -> bool:
        """Nothing in flight: fail the pending tasks if none of them is ready (they wait on
        dependencies that never ran). False when ready tasks wait for a free slot."""
        if self._ready():
            return False
        for t in self.pending:
            self._finish(t, TaskFailed(f"{t.key}: its dependencies never ran"))
        self.pending = []
        return True

    def reports(self) -> list[tuple[Task, dict | TaskFailed]]:
        """The finished tasks with their results, not yet handed to the caller."""
        out, self._reports = self._reports, []
        return out

    def _finish(self, task: Task, result: dict | TaskFailed) -> None:
        self.finished[task.key] = not isinstance(result, TaskFailed)
        if isinstance(result, TaskTimedOut) and result.key == task.key:
            self.timed_out[task.key] = result
        self._reports.append((task, result))
        for k in task.refs:
            self.needed[k] -= 1
            if self.needed[k] == 0:
                self.unneeded.append(k)
