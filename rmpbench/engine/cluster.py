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
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from rmpbench.engine.task import TIMING, EngineError
from rmpbench.engine.worker import PARENT_PID

#: Exits in a row of a local worker process that never joined the scheduler, after which
#: the engine gives up on it (a count, not a time: a slow start is waited for).
START_ATTEMPTS = 3
#: Protocols whose address is HOST:PORT over TCP (the others are passed to dask unchecked).
_TCP_PROTOCOLS = ("tcp", "tls", "ws", "wss")
_PROTOCOLS = (*_TCP_PROTOCOLS, "inproc", "ucx")


def check_address(address: str) -> str:
    """A scheduler address as ``PROTOCOL://HOST:PORT`` (``tcp://`` when none is given).

    Raises:
        ValueError: ``address`` is not of that form (what is wrong is named).
    """
    text = address.strip()
    full = text if "://" in text else f"tcp://{text}"
    parts = urlsplit(full)
    if parts.scheme not in _PROTOCOLS:
        raise ValueError(f"{address!r}: unknown protocol {parts.scheme!r} (tcp://HOST:PORT)")
    if parts.scheme in _TCP_PROTOCOLS:
        try:
            port = parts.port
        except ValueError:
            port = None
        bad = not parts.hostname or any(c.isspace() for c in full) or parts.path not in ("", "/")
        if bad or port is None:
            raise ValueError(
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
    worker's host (the IP address it serves on), name, nanny (None: started with
    ``--no-nanny``) and when the scheduler last heard from it (its heartbeat, on the
    scheduler's clock, seconds)."""

    timing: tuple[str, ...]
    other: tuple[str, ...]
    host: dict[str, str]
    name: dict[str, str]
    nanny: dict[str, str | None]
    last_seen: dict[str, float]

    @classmethod
    def of(cls, info: dict[str, dict]) -> WorkerView:
        """From ``Client.scheduler_info()["workers"]``."""
        timing = tuple(a for a, w in info.items() if (w.get("resources") or {}).get(TIMING, 0) > 0)
        return cls(
            timing=timing,
            other=tuple(a for a in info if a not in timing),
            host={a: str(w.get("host", a)) for a, w in info.items()},
            name={a: str(w.get("name", a)) for a, w in info.items()},
            nanny={a: w.get("nanny") for a, w in info.items()},
            last_seen={a: float(w.get("last_seen") or 0.0) for a, w in info.items()},
        )

    @property
    def workers(self) -> tuple[str, ...]:
        return (*self.timing, *self.other)

    def check_timing_hosts(self) -> None:
        """Refuse two timing workers on one host: their timed tasks would run side by side.

        Raises:
            EngineError: naming the host and its timing workers.
        """
        by_host: dict[str, list[str]] = {}
        for addr in self.timing:
            by_host.setdefault(self.host[addr], []).append(addr)
        for host, addrs in by_host.items():
            if len(addrs) > 1:
                raise EngineError(
                    f"scheduler: {len(addrs)} workers with the '{TIMING}' resource on host "
                    f"{host} ({', '.join(sorted(addrs))}): their timed cases would run side by "
                    "side and their times overlap; start one timing worker per host (the "
                    "others without --resources)"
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
        with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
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
            else:
                proc.failed_starts += 1
                if proc.failed_starts >= self.start_attempts:
                    raise EngineError(
                        f"local cluster: {proc.role} died {proc.failed_starts} times while "
                        f"starting: {_last_error(proc.log, popen.returncode)}"
                    )
            self._launch(proc)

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


def _last_error(log: Path, returncode: int | None) -> str:
    """What a worker process that exited printed last (its exception's line, if any)."""
    if returncode is not None and returncode < 0:
        status = f"killed by {signal.Signals(-returncode).name}"
    else:
        status = f"exit status {returncode}"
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
        raise ValueError(f"{name}: must be a number of seconds > 0, got {value!r}")
    return float(value)
