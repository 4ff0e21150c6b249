"""The one execution engine: dask.distributed, on a local cluster or an existing one.

- ``Engine(jobs=N)`` starts the engine's own local cluster: a scheduler in this process and
  N single-threaded ``dask worker`` processes on the loopback interface; the first has the
  ``timing`` resource, the others do untimed work. The engine starts a worker again as soon
  as it exits, waits for a starting worker however slow the machine is, and gives up only
  when one exits :data:`~rmpbench.engine.cluster.START_ATTEMPTS` times in a row before it
  joined (the error it printed is in the message).
- ``Engine(scheduler="tcp://HOST:8786")`` uses a cluster started with the standard commands
  (``dask scheduler``; ``dask worker tcp://HOST:8786 --nthreads 1 --resources timing=1`` on
  one worker per host, more workers without the resource for untimed work). A cluster
  without the workers the work needs for ``worker_timeout`` seconds stops the run.

Timing stays honest: a timed task needs one unit of the ``timing`` resource, and the engine
refuses a host on which two timed tasks could run at once (two timing workers, or one with
two units and two threads; at the start and during the run), so timed tasks run one at a
time per host; untimed tasks (subproblem streams, reference solves, JIT warm-ups) go to the
workers without it, or to a timing worker when there are none.

A bad task harms only itself. The client keeps at most one task per slot in flight, and
the cluster keeps no result: the client holds each result that waiting tasks need and sends
it with each of them, so a worker that dies loses nothing another task needs. The scheduler
retries a task whose worker died; each worker notes the task it runs, and a task that
killed :data:`~rmpbench.engine.core.KILLS_TO_FAIL` worker processes fails with how they
died (e.g. "killed by SIGSEGV (exit code -11)") and where (``faulthandler``'s innermost
Python frames). On an existing cluster the nannies tell it (rmpbench's nanny plugin,
registered once per nanny: it restarts the worker process once); a worker without a nanny
is only counted by the scheduler (``distributed.scheduler.allowed-failures``).
Every task with a ``time_limit`` (every case and JIT warm-up of a run) that runs longer on
its worker is stopped by restarting that worker, and reported as :class:`TaskTimedOut`; the
tasks that share its fate (a solver's cases, after its warm-up) fail with it, unrun.

Workers return results to the client, which writes the store: no shared file system is
needed. A local cluster's workers die with the client (Linux ``PR_SET_PDEATHSIG``), SIGKILL
included. Each task reports the worker's host, CPU model, numba cache folder and the
seconds numba spent compiling during the task (``jit_seconds``).

Modules: :mod:`~rmpbench.engine.task` (Task, Ref, the errors), :mod:`~rmpbench.engine.worker`
(the worker side; the preload ``rmpbench.engine`` runs its :func:`dask_setup`),
:mod:`~rmpbench.engine.cluster` (local workers, connecting, the view of the workers),
:mod:`~rmpbench.engine.schedule` (the bookkeeping of a run), :mod:`~rmpbench.engine.compiling`
(the compile seconds that do not count against a time limit), :mod:`~rmpbench.engine.core`
(the Engine and its loop), :mod:`~rmpbench.engine.interrupts` (Ctrl-C at safe points).
"""

from __future__ import annotations

from rmpbench.engine.cluster import check_address
from rmpbench.engine.core import WORKER_TIMEOUT, Engine
from rmpbench.engine.schedule import Schedule
from rmpbench.engine.task import TIMING, EngineError, Ref, Task, TaskFailed, TaskTimedOut
from rmpbench.engine.worker import JIT, dask_setup, host_info, run_task

__all__ = [
    "JIT",
    "TIMING",
    "WORKER_TIMEOUT",
    "Engine",
    "EngineError",
    "Ref",
    "Schedule",
    "Task",
    "TaskFailed",
    "TaskTimedOut",
    "check_address",
    "dask_setup",
    "host_info",
    "run_task",
]
