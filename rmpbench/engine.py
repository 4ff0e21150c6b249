"""The one execution engine: dask.distributed, on a local cluster or an existing one.

- ``Engine(jobs=N)`` starts a local cluster of N single-threaded worker processes on the
  loopback interface; the first has the ``timing`` resource, the others do untimed work.
- ``Engine(scheduler="tcp://HOST:8786")`` uses a cluster started with the standard commands
  (``dask scheduler``; ``dask worker tcp://HOST:8786 --nthreads 1 --resources timing=1`` on
  one worker per host, more workers without the resource for untimed work).

Timing stays honest: a timed task needs one unit of the ``timing`` resource, so timed tasks
run one at a time per host (one timing worker per host); untimed tasks (subproblem streams,
reference solves, JIT warm-ups) go to the workers without it, or to a timing worker when there
are none. The client keeps at most one task per slot in flight, so a worker that dies takes
only its own task with it: the scheduler retries that task elsewhere, and after
``distributed.scheduler.allowed-failures`` deaths (1 on a local cluster) the task's result is
the :class:`TaskFailed` the caller records.

Workers return results to the client, which writes the store: no shared file system is
needed. A local cluster's workers die with the client (Linux ``PR_SET_PDEATHSIG``, and dask's
own parent watch), SIGKILL included. Each task reports the worker's host, CPU model, numba
cache folder and the seconds numba spent compiling during the task (``jit_seconds``).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

from rmpbench.errors import RmpbenchError

TIMING = "timing"
#: Seconds to wait for a timing worker to join an existing cluster.
WAIT_FOR_WORKERS = 60.0
#: Seconds after which a local worker missing from the scheduler is replaced.
REVIVE_AFTER = 20.0


class EngineError(RmpbenchError):
    """The cluster cannot run the work (no scheduler, no timing worker): exit status 2."""


class TaskFailed(RmpbenchError):
    """A task whose worker died (and died again on the retry), or that could not run."""


# ------------------------------------------------------------------------- worker side


class _JitClock:
    """Seconds numba spent compiling in this process (the ``numba:compile`` event)."""

    def __init__(self) -> None:
        self.total = 0.0
        self._lock = threading.Lock()
        self._installed = False

    def install(self) -> None:
        with self._lock:
            if self._installed:
                return
            from numba.core import event

            clock = self

            class Listener(event.Listener):
                def __init__(self) -> None:
                    self._depth = 0
                    self._start = 0.0

                def on_start(self, ev: Any) -> None:
                    if self._depth == 0:
                        self._start = time.perf_counter()
                    self._depth += 1

                def on_end(self, ev: Any) -> None:
                    self._depth -= 1
                    if self._depth == 0:
                        clock.total += time.perf_counter() - self._start

            event.register("numba:compile", Listener())
            self._installed = True


JIT = _JitClock()


@cache
def host_info() -> dict[str, Any]:
    """This process's host name, CPU model, cores and numba cache folder."""
    from rmpbench.environment import cpu_model, package_versions

    try:
        import numba

        cache_dir = numba.config.CACHE_DIR or "(numba's default: __pycache__ beside the code)"
    except Exception:  # pragma: no cover - numba is a dependency
        cache_dir = ""
    return {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "numba_cache_dir": cache_dir,
        "versions": dict(package_versions()),
    }


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:
        return f"pid {os.getpid()}"


def run_task(fn: Callable[..., dict], args: tuple, custom_solvers: dict | None = None) -> dict:
    """Run ``fn(*args)`` on a worker: register ``custom_solvers`` (solvers registered in the
    client from outside rmpbench) when the worker lacks them, and add to the result a
    ``"worker"`` entry: host, CPU, worker address, pid, JIT seconds, the task's seconds and
    the worker process's CPU seconds during it."""
    JIT.install()
    if custom_solvers:
        from rmpbench.registry import available_solvers, register

        have = set(available_solvers())
        for name, solver in custom_solvers.items():
            if name not in have:
                register(solver)
    jit0 = JIT.total
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args)
    out["worker"] = {
        **host_info(),
        "worker": _worker_address(),
        "pid": os.getpid(),
        "jit_seconds": JIT.total - jit0,
        "task_seconds": time.perf_counter() - t0,
        # CPU seconds of the worker process during the task: with other load on the host,
        # task_seconds grows and this does not
        "cpu_seconds": time.process_time() - c0,
    }
    return out


def _die_with_parent() -> None:
    """Linux: have the kernel SIGKILL this process when its parent (the client) dies."""
    parent = os.environ.get("RMPBENCH_PARENT_PID")
    if not sys.platform.startswith("linux") or not parent:
        return
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != int(parent):  # the parent died before prctl
        os._exit(1)


def dask_setup(worker: Any) -> None:
    """Preload of a local cluster's workers: die with the client, leave Ctrl-C to it, and
    start the JIT clock."""
    _die_with_parent()
    with contextlib.suppress(ValueError):  # only possible in the main thread
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    JIT.install()


# ------------------------------------------------------------------------- client side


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
        after: keys of tasks that must have finished first (their results are not passed).
        info: anything the caller wants back with the result.
    """

    key: str
    fn: Callable[..., dict]
    args: tuple = ()
    timed: bool = True
    after: tuple[str, ...] = ()
    info: Any = None
    refs: tuple[str, ...] = field(init=False, default=())

    def __post_init__(self) -> None:
        self.refs = tuple(a.key for a in self.args if isinstance(a, Ref))


class Engine:
    """A dask client on a local cluster (``jobs`` worker processes) or on ``scheduler``."""

    def __init__(self, jobs: int = 1, scheduler: str | None = None) -> None:
        if jobs < 1:
            raise ValueError(f"jobs: must be ≥ 1, got {jobs!r}")
        self.jobs = jobs
        self.scheduler = scheduler
        self.client: Any = None
        self.cluster: Any = None
        self._values: dict[str, Any] = {}
        self._requeued: set[str] = set()
        self._gone: dict[str, float] = {}  # local worker name -> when it left the scheduler

    # ------------------------------------------------------------------------ lifecycle

    def __enter__(self) -> Engine:
        import dask
        from distributed import Client

        for name in ("distributed", "tornado", "bokeh"):
            logging.getLogger(name).setLevel(logging.ERROR)
        try:
            if self.scheduler:
                try:
                    self.client = Client(self.scheduler, timeout="20s")
                except (OSError, TimeoutError) as exc:
                    raise EngineError(
                        f"scheduler: cannot connect to {self.scheduler} ({exc}); start one with "
                        "`dask scheduler` and workers with `dask worker "
                        f"{self.scheduler} --nthreads 1 --resources {TIMING}=1`"
                    ) from None
            else:
                with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
                    self.cluster = _local_cluster(self.jobs)
                self.client = Client(self.cluster)
            self._wait_for_timing_worker()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Cancel what is still running, close the client and a local cluster."""
        with contextlib.suppress(Exception):
            if self.client is not None:
                self.client.close(timeout=10)
        with contextlib.suppress(Exception):
            if self.cluster is not None:
                self.cluster.close(timeout=10)
        self.client = self.cluster = None

    def _wait_for_timing_worker(self) -> None:
        deadline = time.monotonic() + (WAIT_FOR_WORKERS if self.scheduler else 120.0)
        while True:
            timed, _ = self.workers()
            if timed:
                return
            if time.monotonic() > deadline:
                raise EngineError(
                    f"scheduler: no worker of {self.scheduler or 'the local cluster'} has the "
                    f"'{TIMING}' resource; start one per host with `dask worker "
                    f"{self.scheduler or 'tcp://HOST:8786'} --nthreads 1 --resources "
                    f"{TIMING}=1`"
                )
            time.sleep(0.2)

    def workers(self) -> tuple[list[str], list[str]]:
        """Addresses of the workers with the timing resource and of the others."""
        info = self.client.scheduler_info(n_workers=-1)["workers"]
        timed = [a for a, w in info.items() if (w.get("resources") or {}).get(TIMING, 0) >= 1]
        other = [a for a in info if a not in timed]
        return timed, other

    def describe(self) -> str:
        """One line: where the work runs."""
        timed, other = self.workers()
        where = self.scheduler or f"a local cluster of {self.jobs} worker process(es)"
        return f"{where}: {len(timed)} timing worker(s), {len(other)} for untimed work"

    # ---------------------------------------------------------------------------- running

    def provide(self, key: str, value: Any) -> None:
        """A result known without running a task (e.g. read from the store) for :class:`Ref`
        arguments; it is sent to the cluster once, when a task first needs it."""
        self._values[key] = value

    def run(
        self,
        tasks: Iterable[Task],
        on_done: Callable[[Task, dict | TaskFailed], None],
        custom_solvers: dict | None = None,
    ) -> None:
        """Run ``tasks`` (in their order, as their dependencies allow) and call
        ``on_done(task, result)`` in the client as each finishes; ``result`` is the task's dict
        or a :class:`TaskFailed`. Ctrl-C cancels what is in flight and re-raises."""
        from distributed import wait
        from distributed.client import FuturesCancelledError

        pending = list(tasks)
        needed: dict[str, int] = {}
        for t in pending:
            for k in t.refs:
                needed[k] = needed.get(k, 0) + 1
        futures: dict[str, Any] = {}  # key -> future of a finished or running task
        finished: dict[str, bool] = {k: True for k in self._values}  # key -> succeeded
        inflight: dict[Any, tuple[Task, bool]] = {}  # future -> (task, on a timing slot)
        refreshed = 0.0
        timed_workers: list[str] = []
        other_workers: list[str] = []
        seen_timing = time.monotonic()
        completed: list[tuple[Task, dict | TaskFailed]] = []  # finished, not yet reported
        try:
            while pending or inflight or completed:
                if time.monotonic() - refreshed > 2.0 or not (timed_workers or other_workers):
                    self._revive()
                    timed_workers, other_workers = self.workers()
                    refreshed = time.monotonic()
                    if timed_workers:
                        seen_timing = refreshed
                    elif refreshed - seen_timing > WAIT_FOR_WORKERS:
                        raise EngineError(
                            f"scheduler: no worker with the '{TIMING}' resource for "
                            f"{WAIT_FOR_WORKERS:g} s (the cluster lost its timing workers); "
                            "the finished cases are stored: start a timing worker and resume"
                        )
                free = {True: max(1, len(timed_workers)), False: len(other_workers)}
                for _, on_timing in inflight.values():
                    free[on_timing] -= 1
                ready, still = [], []
                for t in pending:
                    deps = (*t.refs, *t.after)
                    if any(d in finished and not finished[d] for d in deps):
                        on_done(t, TaskFailed(f"{t.key}: a task it needs failed"))
                        finished[t.key] = False
                        self._release(t, needed, futures)
                    elif all(d in finished for d in deps):
                        ready.append(t)
                    else:
                        still.append(t)
                # timed tasks on timing slots, untimed ones on the other workers; untimed
                # tasks fill timing slots that no ready timed task wants
                placed: list[tuple[Task, bool]] = []
                waiting_timed = False
                for t in ready:
                    if t.timed and free[True] > 0:
                        placed.append((t, True))
                        free[True] -= 1
                    elif not t.timed and free[False] > 0:
                        placed.append((t, False))
                        free[False] -= 1
                    else:
                        waiting_timed |= t.timed
                if not waiting_timed:
                    chosen = {id(t) for t, _ in placed}
                    for t in ready:
                        if free[True] <= 0:
                            break
                        if not t.timed and id(t) not in chosen:
                            placed.append((t, True))
                            free[True] -= 1
                keep = {id(t) for t in (*ready, *still)} - {id(t) for t, _ in placed}
                pending = [t for t in pending if id(t) in keep]  # in their order
                for t, on_timing in placed:
                    where = timed_workers if on_timing else other_workers
                    fut = self._submit(t, futures, where, custom_solvers)
                    inflight[fut] = (t, on_timing)
                # the results are handed over (and stored) once the next tasks are on their
                # way, so that the workers do not wait for the client's writes
                for t, result in completed:
                    on_done(t, result)
                completed = []
                if not inflight:
                    if pending:  # waiting on nothing: dependencies that never ran
                        for t in pending:
                            on_done(t, TaskFailed(f"{t.key}: its dependencies never ran"))
                        pending = []
                    break
                try:
                    done, _ = wait(list(inflight), timeout=2.0, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    continue
                except FuturesCancelledError:
                    # the scheduler dropped a task, e.g. for "lost dependencies" (the data it
                    # needed went with a worker): run it again, once, with its data sent anew
                    pending[:0] = self._requeue(inflight, futures, needed, finished, on_done)
                    continue
                for fut in done:
                    t, _ = inflight.pop(fut)
                    try:
                        result: dict | TaskFailed = fut.result()
                        ok = True
                    except Exception as exc:
                        result = TaskFailed(_describe_failure(exc))
                        ok = False
                    finished[t.key] = ok
                    if needed.get(t.key):
                        futures[t.key] = fut
                    self._release(t, needed, futures)
                    completed.append((t, result))
        except BaseException:
            with contextlib.suppress(Exception):
                self.client.cancel(list(inflight) + list(futures.values()), force=True)
            raise

    def _submit(self, t: Task, futures: dict, where: list[str], custom: dict | None):
        args = []
        for a in t.args:
            if isinstance(a, Ref):
                if a.key not in futures:
                    futures[a.key] = self.client.scatter(self._values[a.key], hash=False)
                args.append(futures[a.key])
            else:
                args.append(a)
        opts: dict[str, Any] = {"pure": False, "key": f"{t.key}-{os.urandom(4).hex()}"}
        if t.timed:
            opts["resources"] = {TIMING: 1}
        elif where:
            opts["workers"] = where
            opts["allow_other_workers"] = True
        return self.client.submit(run_task, t.fn, tuple(args), custom, **opts)

    def _requeue(
        self, inflight: dict, futures: dict, needed: dict, finished: dict, on_done
    ) -> list[Task]:
        """The tasks of the cancelled futures in ``inflight``, to run again: each at most once
        (a second cancellation is recorded as a failure), the data of their references sent
        again (a provided value is scattered anew; a reference to a task whose result is
        lost fails the task)."""
        again = []
        for fut in [f for f in inflight if f.status == "cancelled"]:
            t, _ = inflight.pop(fut)
            lost = [k for k in t.refs if k not in self._values and k in futures]
            lost = [k for k in lost if futures[k].status != "finished"]
            if t.key in self._requeued or lost:
                finished[t.key] = False
                on_done(t, TaskFailed(f"{t.key}: cancelled by the scheduler (lost data)"))
                self._release(t, needed, futures)
                continue
            self._requeued.add(t.key)
            for k in t.refs:
                if k in self._values:
                    futures.pop(k, None)
            again.append(t)
        return again

    def _revive(self) -> None:
        """Local cluster: replace a worker process that has been gone from the scheduler for
        :data:`REVIVE_AFTER` seconds. Its nanny normally starts a new one within seconds, but
        gives up (or hangs) when the new process dies while starting, e.g. at once on a case
        that kills it."""
        if self.cluster is None:
            return
        live = set(self.client.scheduler_info(n_workers=-1)["workers"])
        now = time.monotonic()
        gone = {
            name
            for name, nanny in self.cluster.workers.items()
            if getattr(nanny, "worker_address", None) not in live
        }
        self._gone = {n: self._gone.get(n, now) for n in gone}
        stale = [n for n, since in self._gone.items() if now - since > REVIVE_AFTER]
        if not stale:
            return
        for name in stale:
            nanny = self.cluster.workers.pop(name)
            del self._gone[name]
            with contextlib.suppress(Exception):
                self.cluster.sync(nanny.close, timeout=5)
        with contextlib.suppress(Exception):
            self.cluster.sync(self.cluster._correct_state_internal)

    @staticmethod
    def _release(t: Task, needed: dict[str, int], futures: dict) -> None:
        for k in t.refs:
            needed[k] -= 1
            if needed[k] == 0:
                futures.pop(k, None)


def _describe_failure(exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return (
            "the worker running this case died, and died again when the case was retried "
            f"(KilledWorker: {exc})"
        )
    if name == "CancelledError":
        return "cancelled"
    return f"{name}: {exc}"


def _local_cluster(jobs: int) -> Any:
    from distributed import Nanny, Scheduler, SpecCluster

    env = {"RMPBENCH_PARENT_PID": str(os.getpid())}

    def worker(timed: bool) -> dict:
        return {
            "cls": Nanny,
            "options": {
                "nthreads": 1,
                "resources": {TIMING: 1} if timed else {},
                "memory_limit": 0,
                "host": "127.0.0.1",
                "silence_logs": logging.ERROR,
                "preload": ["rmpbench.engine"],
                "env": env,
            },
        }

    return SpecCluster(
        scheduler={
            "cls": Scheduler,
            "options": {
                "host": "127.0.0.1",
                "port": 0,
                "dashboard": False,
                "dashboard_address": "127.0.0.1:0",  # its HTTP server (health, metrics)
            },
        },
        workers={f"rmpbench-{i}": worker(i == 0) for i in range(jobs)},
        silence_logs=logging.ERROR,
    )
