"""The worker side: the preload of rmpbench's workers (:func:`dask_setup`), the wrapper every
task runs in (:func:`run_task`: the worker's host, CPU, pid, JIT and CPU seconds with the
result) and the numba compile clock (:data:`JIT`).

This module imports only the standard library at import time, so that a worker's start-up
(the preload) costs nothing beyond what its tasks import.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from functools import cache
from typing import Any

#: Environment variable holding the pid of the process whose death ends a local worker.
PARENT_PID = "RMPBENCH_PARENT_PID"
#: Environment variable of a worker process: the path prefix of its notes for the engine,
#: read when the process dies: ``.task.THREAD`` (the dask key of the task each thread runs)
#: and ``.fault`` (``faulthandler``'s dump of where a fatal signal hit: SIGSEGV, ...).
NOTES = "RMPBENCH_WORKER_NOTES"
_FAULT_FILE: list[Any] = []  # the open .fault file (faulthandler writes to its descriptor)
#: Event topic on which a nanny with rmpbench's plugin (:func:`notes_plugin`) tells the
#: engine how its worker process died (:func:`death_notes`).
DEATH_TOPIC = "rmpbench-death"


#: Event topic on which a task tells the engine how long numba has compiled during it (time
#: limits do not count compilation: it depends on the machine and its cache, not the case).
JIT_TOPIC = "rmpbench-jit"


class _JitClock:
    """Seconds numba spent compiling in this process (the ``numba:compile`` event), and
    since the current task began (:meth:`begin`); each compilation's start and end is told
    to the engine (:data:`JIT_TOPIC`) when the process is a dask worker."""

    def __init__(self) -> None:
        self.total = 0.0
        self.mark = 0.0
        self._lock = threading.Lock()
        self._installed = False

    def begin(self) -> None:
        """A task begins: its compile seconds count from here."""
        self.install()
        self.mark = self.total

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
                        clock.tell(compiling=True)
                    self._depth += 1

                def on_end(self, ev: Any) -> None:
                    self._depth -= 1
                    if self._depth == 0:
                        clock.total += time.perf_counter() - self._start
                        clock.tell(compiling=False)

            event.register("numba:compile", Listener())
            self._installed = True

    def tell(self, compiling: bool) -> None:
        """Tell the engine this task's compile seconds so far, and whether it compiles now."""
        try:
            from distributed import get_worker

            worker = get_worker()
            key = worker.get_current_task()
        except Exception:  # not in a dask task
            return
        if key is not None:
            message = {"key": str(key), "seconds": self.total - self.mark, "compiling": compiling}
            worker.log_event(JIT_TOPIC, message)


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
    ``"worker"`` entry: host, CPU, worker address, pid, JIT seconds, the task's seconds,
    the worker process's CPU seconds during it, and when it started and ended
    (``started_at``, ``ended_at``: [s] since the epoch, by the worker's host clock)."""
    JIT.begin()
    watch_faults()
    _note_task(True)
    try:
        return _run(fn, args, custom_solvers)
    finally:
        _note_task(False)


def _note_task(running: bool) -> None:
    """Write the dask key of the task this thread runs to the worker's notes (remove it when
    the task ended), so that the engine knows which task was running if the process dies."""
    notes = os.environ.get(NOTES)
    if not notes:
        return
    path = f"{notes}.task.{threading.get_ident()}"
    if not running:
        with contextlib.suppress(OSError):
            os.remove(path)
        return
    with contextlib.suppress(Exception):
        from distributed import get_worker

        key = str(get_worker().get_current_task() or "")
        with open(path, "w") as fh:
            fh.write(key)


def _run(fn: Callable[..., dict], args: tuple, custom_solvers: dict | None) -> dict:
    if custom_solvers:
        from rmpbench.registry import available_solvers, register

        have = set(available_solvers())
        for name, solver in custom_solvers.items():
            if name not in have:
                register(solver)
    jit0 = JIT.total
    started = time.time()  # [s] since the epoch: when the task ran (rmpbench.timeline)
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args)
    seconds = time.perf_counter() - t0
    out["worker"] = {
        **host_info(),
        "worker": _worker_address(),
        "pid": os.getpid(),
        "jit_seconds": JIT.total - jit0,
        "task_seconds": seconds,
        # CPU seconds of the worker process during the task: with other load on the host,
        # task_seconds grows and this does not
        "cpu_seconds": time.process_time() - c0,
        "started_at": started,
        "ended_at": started + seconds,
    }
    return out


def _die_with_parent() -> None:
    """Linux: have the kernel SIGKILL this process when its parent (the client) dies."""
    parent = os.environ.get(PARENT_PID)
    if not sys.platform.startswith("linux") or not parent:
        return
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != int(parent):  # the parent died before prctl
        os._exit(1)


def dask_setup(worker: Any) -> None:
    """Preload of rmpbench's local workers (``--preload rmpbench.engine``): die with the
    client and leave Ctrl-C to it. Nothing else: numba and the JIT clock are loaded by the
    first task (:func:`run_task`), so that a worker starts fast."""
    _die_with_parent()
    with contextlib.suppress(ValueError):  # only possible in the main thread
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_faults()


def watch_faults() -> None:
    """Once per process, with :data:`NOTES` set: have ``faulthandler`` write where a fatal
    signal hits (the thread's Python frames) to the notes' ``.fault`` file."""
    notes = os.environ.get(NOTES)
    if notes and not _FAULT_FILE:
        import faulthandler

        with contextlib.suppress(OSError):
            _FAULT_FILE.append(open(notes + ".fault", "w"))  # kept open: faulthandler writes
            faulthandler.enable(file=_FAULT_FILE[0], all_threads=True)


def death_notes(notes: str, returncode: int | None) -> dict[str, Any]:
    """How the worker process with notes ``notes`` died, and remove the notes: its exit
    status, the dask key of the task it was running ("" when none, or when several ran and
    none is known to have faulted) and where it crashed (:func:`fault_frames`)."""
    import glob

    def take(path: str) -> str:
        try:
            with open(path, errors="replace") as fh:
                return fh.read()
        except OSError:
            return ""
        finally:
            with contextlib.suppress(OSError):
                os.remove(path)

    tasks = {p.rsplit(".", 1)[1]: take(p).strip() for p in glob.glob(f"{notes}.task.*")}
    thread, stack = fault_frames(take(notes + ".fault"))
    task = tasks.get(thread, "") if thread else ""
    if not thread and len(tasks) == 1:  # no dump (e.g. SIGKILL): the one task running
        (task,) = tasks.values()
    return {"returncode": returncode, "task": task, "stack": stack}


def fault_frames(text: str, frames: int = 3) -> tuple[str, str]:
    """The faulting thread of a ``faulthandler`` dump (its ident, as ``threading.get_ident``
    in decimal; "" when the dump names none) and its innermost ``frames`` Python frames
    with the fault's name: e.g. "Segmentation fault at File ".../loop.py", line 161 in
    solve_sequence; ..."; "" for an empty dump."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    fault = next((ln.removeprefix("Fatal Python error: ") for ln in lines if "Fatal" in ln), "")
    start = next((i for i, ln in enumerate(lines) if ln.startswith("Current thread ")), -1)
    thread = str(int(lines[start].split()[2], 16)) if start >= 0 else ""
    stack = []
    for ln in lines[start + 1 :]:
        if not ln.startswith("File "):
            if stack:
                break  # the next thread's block
            continue
        stack.append(ln)
    stack = stack[:frames]
    if not stack:
        return thread, fault
    return thread, f"{fault} at {'; '.join(stack)}" if fault else "; ".join(stack)


#: Scheduler metadata (``Client.get_metadata``) under which each worker with rmpbench's
#: worker plugin (:func:`machine_plugin`) files its machine's name by its address: an IP
#: address does not name a machine (workers of one machine may serve on several).
MACHINE_KEY = "rmpbench-machine"


def machine_plugin() -> Any:
    """A dask WorkerPlugin for an existing cluster: each worker files its machine's name
    (``socket.gethostname()``) with the scheduler (:data:`MACHINE_KEY`) when it starts."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class Machine(WorkerPlugin):
        name = "rmpbench-machine"
        idempotent = True

        async def setup(self, worker: Any) -> None:
            keys = [MACHINE_KEY, str(worker.address)]
            await worker.scheduler.set_metadata(keys=keys, value=socket.gethostname())

    return Machine()


def notes_plugin() -> Any:
    """A dask NannyPlugin for an existing cluster: the nanny's worker process notes its task
    and where a fatal signal hit (:data:`NOTES`, in the nanny's folder), and the nanny tells
    the engine how the process died (:data:`DEATH_TOPIC`) before starting a new one. Made
    here so that importing this module does not import distributed."""
    from distributed.diagnostics.plugin import NannyPlugin

    class Notes(NannyPlugin):
        name = "rmpbench-notes"
        restart = True  # the worker process starts again with the notes set
        idempotent = True  # once per nanny, however many runs connect

        def setup(self, nanny: Any) -> None:
            # the nanny's pid: nannies on one host may share their folder
            notes = os.path.join(nanny.local_directory, f"rmpbench-worker-{os.getpid()}")
            nanny.env[NOTES] = notes
            forward = nanny._on_worker_exit

            async def on_exit(exitcode: int | None) -> None:
                msg = {**death_notes(notes, exitcode), "worker": str(nanny.address)}
                with contextlib.suppress(Exception):
                    await nanny.scheduler.log_event(topic=DEATH_TOPIC, msg=msg)
                await forward(exitcode)

            nanny._on_worker_exit = on_exit

    return Notes()


def stop_worker_process(dask_worker: Any) -> int | None:
    """Run on a worker's nanny (``Client.run(..., nanny=True)``): SIGKILL the worker process
    it watches, which the nanny then starts anew; the pid killed, or None."""
    pid = dask_worker.pid
    if pid:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    return pid
