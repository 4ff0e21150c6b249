"""Where the work runs: the engine's own local cluster (a scheduler in this process and
``dask worker`` processes it starts, watches and restarts), the connection to an existing
scheduler, and a view of the workers (which have the ``timing`` resource, on which host).

A local cluster never gives up on its own workers while it can still start them: a worker
process that is alive is starting (however slow the machine), one that exits is started
again at once, and only :data:`START_ATTEMPTS` exits in a row before the process ever
joined the scheduler end the run, with the error the process printed last.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from rmpbench.engine.task import TIMING, EngineError
from rmpbench.engine.worker import NOTES, PARENT_PID, death_notes
from rmpbench.errors import ConfigError

#: Exits in a row of a local worker process that never joined the scheduler, after which
#: the engine gives up on it (a count, not a time: a slow start is waited for).
START_ATTEMPTS = 3
#: Protocols whose address is HOST:PORT over TCP (the others are passed to dask unchecked).
_TCP_PROTOCOLS = ("tcp", "tls", "ws", "wss")
_PROTOCOLS = (*_TCP_PROTOCOLS, "inproc", "ucx")
#: Deaths of a local worker while a task ran on it that make the scheduler fail the task
#: (KilledWorker); the engine fails a task that kills workers sooner, saying how they died
#: (:data:`rmpbench.engine.core.KILLS_TO_FAIL`): a task the scheduler had queued on a worker
#: another task killed runs again, uncounted by the engine, counted by the scheduler.
ALLOWED_FAILURES = 3


def check_address(address: str) -> str:
    """A scheduler address as ``PROTOCOL://HOST:PORT`` (``tcp://`` when none is given).

    Raises:
        ValueError: ``address`` is not of that form (what is wrong is named).
    """
    text = address.strip()
    full = text if "://" in text else f"tcp://{text}"
    parts = urlsplit(full)
    if parts.scheme not in _PROTOCOLS:
        raise ConfigError(f"{address!r}: unknown protocol {parts.scheme!r} (tcp://HOST:PORT)")
    if parts.scheme in _TCP_PROTOCOLS:
        try:
            port = parts.port
        except ValueError:
            port = None
        bad = not parts.hostname or any(c.isspace() for c in full) or parts.path not in ("", "/")
        if bad or port is None:
            raise ConfigError(
                f"{address!r} is not a scheduler address: expected PROTOCOL://HOST:PORT, "
                "e.g. tcp://127.0.0.1:8786"
            )
    return full.rstrip("/")


def connect(address: str, timeout: float) -> Any:
    """A dask Client of the scheduler at ``address``; a refused port fails at once, a
    scheduler that does not answer after ``timeout`` seconds fails then."""
    from distributed import Client

    hint = (
        "start one with `dask scheduler` and workers with `dask worker "
        f"{address} --nthreads 1 --resources {TIMING}=1`"
    )
    parts = urlsplit(address)
    if parts.scheme in _TCP_PROTOCOLS:
        try:
            socket.create_connection((parts.hostname, parts.port), timeout=timeout).close()
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
            raise EngineError(f"scheduler: cannot connect to {address} ({why}); {hint}") from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise EngineError(f"scheduler: cannot connect to {address} ({exc}); {hint}") from None


@dataclass(frozen=True)
class WorkerView:
    """The workers at one moment: addresses with and without the timing resource, and each
    worker's host (its machine's name where it told it, else the IP address it serves on),
    name, nanny (None: started with ``--no-nanny``), when the scheduler last heard from it
    (its heartbeat, on the scheduler's clock, seconds), its threads and its units of the
    timing resource."""

    timing: tuple[str, ...]
    other: tuple[str, ...]
    host: dict[str, str]
    name: dict[str, str]
    nanny: dict[str, str | None]
    last_seen: dict[str, float]
    nthreads: dict[str, int] = field(default_factory=dict)
    units: dict[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, info: dict[str, dict], machines: dict[str, str] | None = None) -> WorkerView:
        """From ``Client.scheduler_info()["workers"]``; ``machines``: the machine's name of
        each worker that told it (:func:`~rmpbench.engine.worker.machine_plugin`), its host
        then (two IP addresses of one machine are one host)."""
        machines = machines or {}
        units = {a: float((w.get("resources") or {}).get(TIMING, 0) or 0) for a, w in info.items()}
        timing = tuple(a for a in info if units[a] > 0)
        return cls(
            timing=timing,
            other=tuple(a for a in info if a not in timing),
            host={a: str(machines.get(a) or w.get("host", a)) for a, w in info.items()},
            name={a: str(w.get("name", a)) for a, w in info.items()},
            nanny={a: w.get("nanny") for a, w in info.items()},
            last_seen={a: float(w.get("last_seen") or 0.0) for a, w in info.items()},
            nthreads={a: int(w.get("nthreads") or 1) for a, w in info.items()},
            units=units,
        )

    @property
    def workers(self) -> tuple[str, ...]:
        return (*self.timing, *self.other)

    def timed_at_once(self, addr: str) -> int:
        """How many timed tasks (one unit of the timing resource each) worker ``addr`` can
        run at the same time: its threads, or its units, whichever is fewer."""
        return min(self.nthreads.get(addr, 1), math.floor(self.units.get(addr, 0.0)))

    def check_timing_hosts(self) -> None:
        """Refuse a host on which two timed tasks could run at the same time: two workers
        with the timing resource, or one with two units and two threads; a timing worker
        with less than one unit is refused too (no timed task could ever run on it).

        Raises:
            EngineError: naming the host, its timing workers, their threads and units.
        """
        by_host: dict[str, list[str]] = {}
        for addr in self.timing:
            by_host.setdefault(self.host[addr], []).append(addr)
        for host, addrs in by_host.items():
            at_once = sum(self.timed_at_once(a) for a in addrs)
            if at_once <= 1 and all(self.units[a] >= 1 for a in addrs):
                continue
            each = ", ".join(
                f"{a} ({self.nthreads.get(a, 1)} thread(s), {TIMING}={self.units[a]:g})"
                for a in sorted(addrs)
            )
            if at_once > 1:
                why = (
                    f"{at_once} timed cases could run at the same time on host {host} "
                    f"(workers with the '{TIMING}' resource: {each}): their times would "
                    "overlap"
                )
            else:
                why = f"a worker on host {host} has less than one unit of '{TIMING}': {each}"
            raise EngineError(
                f"scheduler: {why}; start one timing worker per host, with "
                f"--nthreads 1 --resources {TIMING}=1 (the others without --resources)"
            )


def _joined_plugin() -> Any:
    """A new :class:`_Joined` (a dask SchedulerPlugin; made here so that importing this
    module does not import distributed)."""
    from distributed.diagnostics.plugin import SchedulerPlugin

    class Joined(_Joined, SchedulerPlugin):
        pass

    return Joined()


class _Joined:
    """A scheduler plugin of the local cluster: which worker names are registered now, with
    which pid, and every pid that ever registered (a process that exits without having
    registered died while starting)."""

    name = "rmpbench-joined"

    def __init__(self) -> None:
        self.live: dict[str, int | None] = {}
        self.pids: set[int] = set()
        self._names: dict[str, str] = {}  # address -> name
        self._lock = threading.Lock()

    def add_worker(self, scheduler: Any, worker: str) -> None:
        ws = scheduler.workers[worker]
        with self._lock:
            self._names[worker] = str(ws.name)
            self.live[str(ws.name)] = ws.pid
            self.pids.add(ws.pid)

    def remove_worker(self, scheduler: Any, worker: str, **kwargs: Any) -> None:
        with self._lock:
            name = self._names.pop(worker, None)
            if name is not None:
                self.live.pop(name, None)

    def seen(self) -> tuple[dict[str, int | None], set[int]]:
        with self._lock:
            return dict(self.live), set(self.pids)


@dataclass(frozen=True)
class Death:
    """A local worker process that died at work: its name, its exit status (negative: the
    signal that killed it), the dask key of the task it was running ("" when none), and
    where in Python it crashed (the last frames that ``faulthandler`` wrote)."""

    worker: str
    returncode: int | None
    task: str = ""
    stack: str = ""

    @property
    def how(self) -> str:
        """E.g. "killed by SIGSEGV (exit code -11)"."""
        return _exit_status(self.returncode)


@dataclass
class _Process:
    """One local worker: its name, role and current process."""

    name: str
    timed: bool
    log: Path
    popen: subprocess.Popen | None = None
    failed_starts: int = 0

    @property
    def role(self) -> str:
        return f"the timing worker ({self.name})" if self.timed else f"worker {self.name}"


class LocalWorkers:
    """A scheduler on the loopback interface in this process and ``jobs`` single-threaded
    ``dask worker`` processes (the first with the timing resource) that this object starts,
    watches (:meth:`supervise`) and restarts. Each worker process is in its own session (a
    terminal's Ctrl-C goes to the client only) and dies with this process."""

    def __init__(self, jobs: int, start_attempts: int = START_ATTEMPTS) -> None:
        self.jobs, self.start_attempts = jobs, start_attempts
        self.address = ""
        self._scheduler: Any = None
        self._joined = _joined_plugin()
        self._dir = Path(tempfile.mkdtemp(prefix="rmpbench-workers-"))
        self._procs = [
            _Process(f"rmpbench-{i}", i == 0, self._dir / f"rmpbench-{i}.log") for i in range(jobs)
        ]
        self.deaths: list[Death] = []  # since the engine last took them

    def start(self) -> str:
        """Start the scheduler and the worker processes; the scheduler's address."""
        import dask
        from distributed import Scheduler, SpecCluster

        options = {
            "host": "127.0.0.1",
            "port": 0,
            "dashboard": False,
            "dashboard_address": "127.0.0.1:0",  # its HTTP server (health, metrics)
            "plugins": [self._joined],
        }
        # a task whose worker dies twice is failed (KilledWorker), not retried further
        with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
            self._scheduler = SpecCluster(
                scheduler={"cls": Scheduler, "options": options},
                workers={},
                silence_logs=logging.ERROR,
            )
        self.address = self._scheduler.scheduler_address
        for proc in self._procs:
            self._launch(proc)
        return self.address

    def _launch(self, proc: _Process) -> None:
        command = [sys.executable, "-m", "dask", "worker", self.address, "--name", proc.name]
        command += ["--nthreads", "1", "--no-nanny", "--memory-limit", "0"]
        command += ["--host", "127.0.0.1", "--no-dashboard", "--preload", "rmpbench.engine"]
        command += ["--local-directory", str(self._dir / proc.name)]
        if proc.timed:
            command += ["--resources", f"{TIMING}=1"]
        env = {**os.environ, PARENT_PID: str(os.getpid()), "PYTHONPATH": client_path()}
        env[NOTES] = str(self._dir / f"{proc.name}.notes")
        death_notes(env[NOTES], None)  # removes what an earlier process left
        with open(proc.log, "wb") as log:
            proc.popen = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=log,
                env=env,
                start_new_session=True,
            )

    def supervise(self) -> None:
        """Start again every worker process that has exited and left the scheduler.

        Raises:
            EngineError: a worker exited :attr:`start_attempts` times in a row without ever
                joining the scheduler; the message holds the last error it printed.
        """
        live, pids = self._joined.seen()
        for proc in self._procs:
            popen = proc.popen
            if popen is None or popen.poll() is None or proc.name in live:
                continue  # alive (starting or working), or not yet removed by the scheduler
            if popen.pid in pids:
                proc.failed_starts = 0  # it had joined: a death at work, not at start
                self.deaths.append(self._death(proc, popen.returncode))
            else:
                proc.failed_starts += 1
                if proc.failed_starts >= self.start_attempts:
                    raise EngineError(
                        f"local cluster: {proc.role} died {proc.failed_starts} times while "
                        f"starting: {_last_error(proc.log, popen.returncode)}"
                    )
            self._launch(proc)

    def _death(self, proc: _Process, returncode: int | None) -> Death:
        """How ``proc``'s process died, from the notes it left (:mod:`.worker`)."""
        return Death(proc.name, **death_notes(str(self._dir / f"{proc.name}.notes"), returncode))

    def kill(self, name: str) -> bool:
        """SIGKILL the process of worker ``name`` (:meth:`supervise` starts it again)."""
        for proc in self._procs:
            if proc.name == name and proc.popen is not None and proc.popen.poll() is None:
                proc.popen.kill()
                return True
        return False

    def close(self) -> None:
        """End the worker processes (they hold nothing: results are back in the client),
        then the scheduler; remove the workers' folder."""
        for proc in self._procs:
            if proc.popen is not None and proc.popen.poll() is None:
                proc.popen.kill()
        for proc in self._procs:
            if proc.popen is not None:
                proc.popen.wait()
        if self._scheduler is not None:
            try:
                self._scheduler.close()
            except Exception:  # pragma: no cover - closing never fails the run
                pass
            self._scheduler = None
        shutil.rmtree(self._dir, ignore_errors=True)


def client_path() -> str:
    """PYTHONPATH for a local worker: the folders on this process's sys.path outside the
    Python installation (its script's folder, the working directory, PYTHONPATH, a test
    runner's additions), then PYTHONPATH as it is, so that a worker imports every module a
    task's function or argument comes from, as the client does."""
    own = (sys.prefix, sys.base_prefix)
    folders = [os.path.abspath(p or os.curdir) for p in sys.path]
    folders = [p for p in folders if os.path.isdir(p) and not p.startswith(own)]
    extra = os.environ.get("PYTHONPATH", "")
    return os.pathsep.join(dict.fromkeys([*folders, *([extra] if extra else [])]))


def _exit_status(returncode: int | None) -> str:
    """A process's end in words: "killed by SIGSEGV (exit code -11)", "exit status 3"."""
    if returncode is not None and returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"killed by {name} (exit code {returncode})"
    return f"exit status {returncode}"


def _last_error(log: Path, returncode: int | None) -> str:
    """What a worker process that exited printed last (its exception's line, if any)."""
    status = _exit_status(returncode)
    try:
        with open(log, "rb") as fh:
            fh.seek(max(0, log.stat().st_size - 16384))
            lines = [ln.strip() for ln in fh.read().decode(errors="replace").splitlines()]
    except OSError:
        lines = []
    lines = [ln for ln in lines if ln]
    errors = [ln for ln in lines if "Error" in ln or "Exception" in ln]
    last = (errors or lines or ["(it printed nothing)"])[-1]
    return f"{last[:400]} ({status})"


def valid_timeout(value: float | None, name: str) -> float | None:
    """``value`` as seconds if it is a number > 0 (inf: no limit), None as None; else a
    ValueError naming ``name``."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigError(f"{name}: must be a number of seconds > 0, got {value!r}")
    return float(value)
