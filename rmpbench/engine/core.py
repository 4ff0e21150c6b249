"""The :class:`Engine`: a dask client on the engine's own local cluster or on an existing
scheduler, and the loop that runs a list of tasks over a :class:`Schedule`."""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Iterable
from typing import Any

from rmpbench.engine.cluster import (
    Death,
    LocalWorkers,
    WorkerView,
    check_address,
    connect,
    valid_timeout,
)
from rmpbench.engine.compiling import CompileClock
from rmpbench.engine.interrupts import HeldSignals
from rmpbench.engine.schedule import Flight, Schedule
from rmpbench.engine.task import TIMING, EngineError, Ref, Task, TaskFailed, TaskTimedOut
from rmpbench.engine.worker import (
    DEATH_TOPIC,
    JIT_TOPIC,
    MACHINE_KEY,
    machine_plugin,
    notes_plugin,
    run_task,
    stop_worker_process,
)
from rmpbench.errors import ConfigError

#: Seconds an existing cluster may be without the workers the waiting tasks need (timing
#: workers for timed tasks, any worker for the others) before the run stops (--worker-timeout).
WORKER_TIMEOUT = 60.0
#: Seconds between two looks at the cluster while nothing finishes (a pace, not a limit).
POLL_SECONDS = 1.0
#: Seconds closing the client may take before it is dropped (closing never fails a run).
CLOSE_SECONDS = 10.0


class Engine:
    """A dask client on a local cluster (``jobs`` worker processes) or on ``scheduler``.

    ``need_timing``: wait at the start for a worker with the timing resource (False for work
    with no timed task, e.g. an untimed sweep). ``worker_timeout``: seconds an existing
    cluster may lack the workers the work needs, at the start and during the run, before
    the run stops with an :class:`EngineError` (default :data:`WORKER_TIMEOUT`); the
    engine's own local cluster has no such limit: it waits for its workers as long as they
    are starting, and stops only when one cannot start (:mod:`rmpbench.engine.cluster`).
    """

    def __init__(
        self,
        jobs: int = 1,
        scheduler: str | None = None,
        need_timing: bool = True,
        worker_timeout: float | None = None,
    ) -> None:
        if jobs < 1:
            raise ConfigError(f"jobs: must be ≥ 1, got {jobs!r}")
        self.jobs = jobs
        self.scheduler = check_address(scheduler) if scheduler else None
        self.need_timing = need_timing
        timeout = valid_timeout(worker_timeout, "worker_timeout")
        self.worker_timeout = WORKER_TIMEOUT if timeout is None else timeout
        self.client: Any = None
        self.local: LocalWorkers | None = None
        self._values: dict[str, Any] = {}  # provided results
        self._results: dict[str, Any] = {}  # computed results that waiting tasks need
        self._jit = CompileClock()  # dask key -> compile seconds; workers' heartbeats
        self._signals = HeldSignals()
        self._custom: dict | None = None
        self._had_workers = time.monotonic()
        self._pins: dict[Any, frozenset[str]] = {}  # future → the workers it was placed on
        self._unpinned: set[str] = set()  # tasks stranded once: submitted without a place
        self._deaths: list[Death] = []  # local workers that died at work, not yet accounted
        self._kills: dict[str, list[Death]] = {}  # dask key -> the deaths it caused

    # ------------------------------------------------------------------------ lifecycle

    def __enter__(self) -> Engine:
        _quiet_dask(logging.ERROR)
        self._signals.install()
        try:
            if self.scheduler:
                self.client = connect(self.scheduler, self.worker_timeout)
            else:
                from distributed import Client

                self.local = LocalWorkers(self.jobs)
                self.client = Client(self.local.start())
            self.client.subscribe_topic(JIT_TOPIC, self._on_jit)
            if self.scheduler:
                self._watch_workers()
            self._wait_for_workers()
        except BaseException:
            self.close()
            self._signals.release()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
        self._signals.release()

    def close(self) -> None:
        """Close the client and a local cluster (what still runs is dropped); what dask
        logs from here on is not shown: closing never fails a run, and a connection that a
        closing worker drops is logged by dask as an error with its traceback."""
        _quiet_dask(logging.CRITICAL)
        with contextlib.suppress(Exception):
            if self.client is not None:
                self.client.close(timeout=CLOSE_SECONDS)
        if self.local is not None:
            self.local.close()
        self.client = self.local = None

    def _watch_workers(self) -> None:
        """On an existing cluster: have each worker tell its machine's name
        (:func:`~rmpbench.engine.worker.machine_plugin`), and each nanny how its worker
        process dies (:func:`~rmpbench.engine.worker.notes_plugin`; it restarts the workers
        once). A cluster that refuses them runs on: its hosts are then its IP addresses,
        its deaths told by the scheduler only ("KilledWorker"), without the signal."""
        self.client.subscribe_topic(DEATH_TOPIC, self._on_death)
        for plugin in (machine_plugin, notes_plugin):
            with contextlib.suppress(Exception):
                self.client.register_plugin(plugin())

    def _on_death(self, event: tuple[float, dict]) -> None:
        """A nanny's word on how its worker process died (in the client's event loop)."""
        msg = event[1]
        self._deaths.append(
            Death(str(msg["worker"]), msg["returncode"], str(msg["task"]), str(msg["stack"]))
        )

    def _on_jit(self, event: tuple[float, dict]) -> None:
        """A task's compile seconds so far (in the client's event loop)."""
        msg = event[1]
        self._jit.report(
            str(msg["key"]), float(msg["seconds"]), bool(msg.get("compiling")), time.monotonic()
        )

    def _wait_for_workers(self) -> None:
        """Until the work can start: every worker of a local cluster; on an existing one, a
        timing worker (or, without ``need_timing``, any worker)."""
        self._had_workers = time.monotonic()
        while True:
            view = self._view()
            if self.local is not None:
                ready = len(view.workers) >= self.jobs  # the plan sees what a run will have
            else:
                ready = bool(view.timing or (view.workers and not self.need_timing))
            if ready:
                view.check_timing_hosts()
                return
            self._give_up_after_timeout(wanted_timing=self.need_timing)
            time.sleep(0.2)

    def _view(self) -> WorkerView:
        """The workers now (a local cluster's dead workers started again first)."""
        self._signals.check()
        if self.local is not None:
            self.local.supervise()
            self._deaths += self.local.deaths
            self.local.deaths.clear()
        info = self.client.scheduler_info(n_workers=-1)["workers"]
        machines = {} if self.local else self.client.get_metadata([MACHINE_KEY], default={})
        return WorkerView.of(info, machines)

    def _give_up_after_timeout(self, wanted_timing: bool, running: bool = False) -> None:
        """An existing cluster without the workers the work needs for ``worker_timeout``
        (at the start, or ``running``)."""
        if self.local is not None:
            return  # the local cluster's own workers are started again until they cannot
        if time.monotonic() - self._had_workers <= self.worker_timeout:
            return
        where, waited = self.scheduler, f"{self.worker_timeout:g} s (--worker-timeout)"
        start = f"`dask worker {where} --nthreads 1"
        if not wanted_timing:
            raise EngineError(f"scheduler: {where} has had no worker for {waited}; start {start}`")
        if running:
            raise EngineError(
                f"scheduler: no worker with the '{TIMING}' resource for {waited} (the cluster "
                "lost its timing workers); the finished cases are stored: start a timing "
                "worker and resume"
            )
        raise EngineError(
            f"scheduler: no worker of {where} has the '{TIMING}' resource (waited {waited}); "
            f"start one per host with {start} --resources {TIMING}=1`"
        )

    def workers(self) -> tuple[list[str], list[str]]:
        """Addresses of the workers with the timing resource and of the others."""
        view = self._view()
        return list(view.timing), list(view.other)

    def describe(self) -> str:
        """One line: where the work runs."""
        timed, other = self.workers()
        where = self.scheduler or f"a local cluster of {self.jobs} worker process(es)"
        return f"{where}: {len(timed)} timing worker(s), {len(other)} for untimed work"

    # ---------------------------------------------------------------------------- running

    def provide(self, key: str, value: Any) -> None:
        """A result known without running a task (e.g. read from the store) for :class:`Ref`
        arguments; it is sent with each task that needs it."""
        self._values[key] = value

    def run(
        self,
        tasks: Iterable[Task],
        on_done: Callable[[Task, dict | TaskFailed], None],
        custom_solvers: dict | None = None,
    ) -> None:
        """Run ``tasks`` (in their order, as their dependencies allow) and call
        ``on_done(task, result)`` in the client as each finishes; ``result`` is the task's dict
        or a :class:`TaskFailed` (a :class:`TaskTimedOut` past the task's time limit).
        Ctrl-C cancels what is in flight and re-raises."""
        plan, self._custom = Schedule(tasks, provided=self._values), custom_solvers
        try:
            while not plan.over:
                view = self._refresh(plan)
                for task, on_timing in plan.place(len(view.timing), len(view.other)):
                    plan.start(self._submit(task, on_timing, view), task, on_timing)
                # results are handed over (and stored) once the next tasks are on their way,
                # so that the workers do not wait for the client's writes
                for task, result in plan.reports():
                    on_done(task, result)
                if plan.inflight:
                    self._collect(plan, self._wait(plan))
                elif not plan.abandon():  # ready tasks wait for workers (e.g. restarting)
                    self._pause()
        except BaseException:
            _quiet_dask(logging.CRITICAL)  # the run ends: dropped connections are expected
            with contextlib.suppress(Exception):
                self.client.cancel(list(plan.inflight), force=True)
            raise
        finally:
            self._results.clear()

    def _refresh(self, plan: Schedule) -> WorkerView:
        """The workers now, checked (one timing worker per host; workers for the waiting
        work), and the tasks past their time limit stopped."""
        view = self._view()
        view.check_timing_hosts()
        self._jit.hear(view.last_seen, time.monotonic())
        wants_timing = plan.wants_timing
        if view.timing or (view.workers and not wants_timing):
            self._had_workers = time.monotonic()
        else:
            self._give_up_after_timeout(wants_timing, running=True)
        self._stop_overdue(plan, view)
        self._fail_killers(plan)
        self._unpin_stranded(plan, view)
        return view

    def _submit(self, task: Task, on_timing: bool, view: WorkerView) -> Any:
        """Hand ``task`` to the cluster. A result it needs goes with it, from the client
        (the cluster keeps no result: one on a worker that dies would be lost, or computed
        again by the scheduler on the dying workers, and fail tasks that were innocent)."""
        args = [self._value(a.key) if isinstance(a, Ref) else a for a in task.args]
        opts: dict[str, Any] = {"pure": False, "key": f"{task.key}-{os.urandom(4).hex()}"}
        if task.timed:
            opts["resources"] = {TIMING: 1}
        elif task.key not in self._unpinned:  # placed where the plan counted it
            where = view.timing if on_timing else view.other
            if where:
                opts["workers"] = list(where)
                opts["allow_other_workers"] = True
        fut = self.client.submit(run_task, task.fn, tuple(args), self._custom, **opts)
        if "workers" in opts:
            self._pins[fut] = frozenset(opts["workers"])
        return fut

    def _unpin_stranded(self, plan: Schedule, view: WorkerView) -> None:
        """Tasks placed on workers that have all left (died, restarted): the scheduler keeps
        them waiting for those addresses even with other workers allowed, so each is
        cancelled and submitted again, without a place (the scheduler's own count of the
        workers that die running it then stops a task that kills every worker)."""
        for fut, pins in list(self._pins.items()):
            if fut not in plan.inflight or fut.done():
                self._pins.pop(fut, None)
            elif not pins & set(view.workers):
                self._pins.pop(fut, None)
                self.client.cancel([fut], force=True)
                task = plan.cancelled(fut, [], counts=False)
                if task is not None:
                    self._unpinned.add(task.key)

    def _fail_killers(self, plan: Schedule) -> None:
        """Account the local workers that died at work to the task each was running; a task
        that killed :data:`KILLS_TO_FAIL` workers is stopped and failed with how they died
        (the other tasks the scheduler had on those workers run again, uncounted)."""
        running = {fut.key for fut in plan.inflight}
        while self._deaths:  # (a nanny's word arrives in the client's event loop)
            death = self._deaths.pop(0)
            if death.task in running:  # not a worker the engine restarted at a time limit
                self._kills.setdefault(death.task, []).append(death)
        for fut in list(plan.inflight):
            kills = self._kills.get(fut.key, [])
            if len(kills) >= KILLS_TO_FAIL and not fut.done():
                self.client.cancel([fut], force=True)
                task = plan.inflight[fut].task
                plan.collect(fut, TaskFailed(_killed(task.key, kills)))
                self._pins.pop(fut, None)

    def _value(self, key: str) -> Any:
        """The result ``key`` (computed in this run, or provided)."""
        return self._results[key] if key in self._results else self._values[key]

    def _wait(self, plan: Schedule) -> list[Any]:
        """The futures in flight that are done (or cancelled) after at most a poll."""
        from distributed import wait
        from distributed.client import FuturesCancelledError

        futures = list(plan.inflight)
        with contextlib.suppress(TimeoutError, FuturesCancelledError):
            wait(futures, timeout=POLL_SECONDS, return_when="FIRST_COMPLETED")
        self._signals.check()
        return [f for f in futures if f.done()]

    def _pause(self) -> None:
        """Nothing in flight, tasks waiting for workers: look again after a poll."""
        time.sleep(POLL_SECONDS)
        self._signals.check()

    def _collect(self, plan: Schedule, done: list[Any]) -> None:
        for fut in done:
            if fut.status == "cancelled":
                self._retry(plan, fut)
                continue
            key = plan.inflight[fut].task.key
            try:
                result: dict | TaskFailed = fut.result()
            except Exception as exc:
                kills = self._kills.get(fut.key, [])
                result = TaskFailed(_killed(key, kills) if kills else _describe_failure(exc))
            fut.release()  # the result is here: the cluster keeps nothing (see _submit)
            task = plan.collect(fut, result)
            self._jit.forget(fut.key)
            self._kills.pop(fut.key, None)
            if plan.needed[task.key] > 0 and not isinstance(result, TaskFailed):
                self._results[task.key] = result
        while plan.unneeded:
            self._results.pop(plan.unneeded.pop(), None)

    def _retry(self, plan: Schedule, fut: Any) -> None:
        """A future the scheduler cancelled: its task runs again, once."""
        plan.cancelled(fut, [])

    def _stop_overdue(self, plan: Schedule, view: WorkerView) -> None:
        """Stop the tasks that have run longer than their time limit: cancel each, restart
        its worker process (the only way to end compiled code that holds the GIL), report a
        :class:`TaskTimedOut` (never retried)."""
        limited = [h for h, f in plan.inflight.items() if f.task.time_limit is not None]
        if not limited:
            return
        where = {k: addr for addr, keys in self.client.processing().items() for k in keys}
        now = time.monotonic()
        for fut in limited:
            worker = where.get(fut.key)
            plan.running(fut, worker, now, self._jit.seconds(fut.key, now, worker))
        for fut, flight in plan.overdue(now):
            if fut.done():
                continue  # it finished meanwhile: collected next
            self.client.cancel([fut], force=True)
            self._jit.forget(fut.key)
            note = self._restart_worker(flight, view)
            plan.collect(fut, TaskTimedOut(flight.task.key, flight.task.time_limit, note))

    def _restart_worker(self, flight: Flight, view: WorkerView) -> str:
        """Kill the process of the worker running ``flight`` (a local cluster, or a nanny
        starts it again); what could not be done, as a note for the message."""
        addr = flight.worker or ""
        if self.local is not None:
            self.local.kill(view.name.get(addr, ""))
            return ""
        if not view.nanny.get(addr):
            return f"worker {addr} has no nanny: it could not be restarted and runs on"
        try:
            self.client.run(stop_worker_process, workers=[addr], nanny=True)
        except Exception as exc:
            return f"restarting worker {addr} failed ({type(exc).__name__}: {exc})"
        return ""


#: Worker processes a task may kill (they died while it ran: a segfault, an abort) before
#: the engine fails it, saying how they died (local workers, and nannies that took
#: rmpbench's plugin).
KILLS_TO_FAIL = 2


def _killed(key: str, kills: list[Death]) -> str:
    """Why task ``key`` failed: the worker processes that died running it."""
    how = sorted({d.how for d in kills})
    where = kills[-1].stack
    text = (
        f"{key}: its worker process died while running it, {' and '.join(how)}, "
        f"{len(kills)} time(s), each on a new process"
    )
    return f"{text}; where: {where}" if where else text


def _quiet_dask(level: int) -> None:
    """Show only what dask, tornado and bokeh log at ``level`` or above."""
    for name in ("distributed", "tornado", "bokeh"):
        logging.getLogger(name).setLevel(level)


def _describe_failure(exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return (
            "every worker that ran it died (the scheduler's count of retries reached; "
            f"see the workers' logs for how they died) (KilledWorker: {exc})"
        )
    if name == "CancelledError":
        return "cancelled"
    return f"{name}: {exc}"
