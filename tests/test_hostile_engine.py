"""Hostile cases of the engine (issue 19 items 4, 8, 13, 17, 24, 26; issue 22's slow machine):
each one broke a run, hung it or printed a traceback before the engine was rebuilt.

Slow machines are simulated, not waited for: a ``sitecustomize`` module on the workers'
PYTHONPATH makes a worker process sleep (or fail) while it starts, as a loaded or broken
machine would; external clusters are started with the documented ``dask`` commands.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from rmpbench.cli import main
from rmpbench.engine import Engine, EngineError, Ref, Task, TaskFailed, TaskTimedOut

#: A generous bound for waits on processes this module starts (never reached on a sound run;
#: it turns a hang into a failure).
PATIENCE = 600.0

_SITECUSTOMIZE = '''
"""Written by tests/test_hostile_engine.py: a worker process that starts slowly or not at all."""
import os, sys, time
_how = os.environ.get("RMPBENCH_TEST_WORKER_START")
_cmd = " ".join(getattr(sys, "orig_argv", sys.argv))
if _how and ("spawn_main" in _cmd or " worker " in _cmd):  # a dask worker process
    _folder, _free, _what = _how.split(os.pathsep)
    _starts = len(os.listdir(_folder))
    open(os.path.join(_folder, f"start-{os.getpid()}"), "w").close()
    if _starts >= int(_free):
        if _what == "fail":
            sys.stderr.write("ImportError: this worker cannot start (a broken environment)\\n")
            sys.stderr.flush()
            os._exit(3)
        time.sleep(float(_what))
'''


def _worker_start(monkeypatch, tmp_path: Path, free: int, what: str) -> Path:
    """From the ``free``-th start on, each worker process sleeps ``what`` seconds while it
    starts, or fails (``what="fail"``). Returns the folder counting the starts."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(_SITECUSTOMIZE)
    starts = tmp_path / "starts"
    starts.mkdir()
    path = os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])])
    monkeypatch.setenv("PYTHONPATH", path)
    monkeypatch.setenv(
        "RMPBENCH_TEST_WORKER_START", os.pathsep.join([str(starts), str(free), what])
    )
    return starts


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dask", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    for p in procs:
        p.wait()


def _timing_workers(address: str) -> int:
    from distributed import Client

    with Client(address, timeout=PATIENCE) as client:
        info = client.scheduler_info(n_workers=-1)["workers"]
    return sum(bool((w.get("resources") or {}).get("timing")) for w in info.values())


def _until(condition, procs: list[subprocess.Popen]) -> None:
    """Wait while ``procs`` live until ``condition()`` holds."""
    deadline = time.monotonic() + PATIENCE
    while not condition():
        assert all(p.poll() is None for p in procs), "a dask process ended"
        assert time.monotonic() < deadline, "waited too long"
        time.sleep(0.1)


@pytest.fixture
def cluster():
    """A `dask scheduler` on loopback: (address, start_worker(*options), processes)."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]

    def reachable() -> bool:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return True
        except OSError:
            return False

    def start_worker(*options: str) -> None:
        common = ["--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"]
        procs.append(_dask("worker", address, *common, *options))

    try:
        _until(reachable, procs)
        yield address, start_worker, procs
    finally:
        _stop(procs)


QUICK_RUN = ["run", "--scenarios", "four_petals", "--solvers", "daqp", "--quick"]


# --------------------------------------------------------------- one per host


@pytest.mark.slow
def test_two_timing_workers_on_one_host_are_refused(cluster, tmp_path, capsys):
    address, start_worker, procs = cluster
    start_worker("--resources", "timing=1", "--name", "t1")
    start_worker("--resources", "timing=1", "--name", "t2")
    _until(lambda: _timing_workers(address) == 2, procs)
    out = tmp_path / "run"
    assert main([*QUICK_RUN, "--scheduler", address, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"2 timed cases could run at the same time on host {socket.gethostname()}" in err
    assert not list(out.glob("cases/*.json")), "no case was timed beside another"


@pytest.mark.slow
def test_a_second_timing_worker_joining_during_the_run_stops_it(cluster, tmp_path):
    address, start_worker, procs = cluster
    start_worker("--resources", "timing=1", "--name", "t1")
    _until(lambda: _timing_workers(address) == 1, procs)
    flag = tmp_path / "go"

    def hold(flag: str) -> dict:
        while not os.path.exists(flag):  # until the second timing worker is there
            time.sleep(0.05)
        return {}

    reported = []
    with Engine(scheduler=address) as engine:

        def second_worker() -> None:
            start_worker("--resources", "timing=1", "--name", "t2")
            _until(lambda: len(engine.workers()[0]) == 2, procs)
            flag.touch()

        threading.Thread(target=second_worker, daemon=True).start()
        with pytest.raises(EngineError, match="2 timed cases could run at the same time"):
            engine.run([Task("held", hold, (str(flag),))], lambda t, r: reported.append(r))
    assert reported == [], "a time taken beside a second timing worker is not reported"


# ------------------------------------------------------------ time limits


@pytest.mark.slow
def test_a_task_past_its_time_limit_is_ended_even_in_compiled_code_and_not_retried(tmp_path):
    attempts = tmp_path / "attempts"

    def spin(attempts: str) -> dict:
        import numba

        with open(attempts, "a") as fh:
            fh.write(f"{os.getpid()}\n")

        @numba.njit
        def endless(n):  # compiled, holds the GIL: nothing in the process can stop it
            x = 0.0
            for i in range(n):
                x += (i % 7) * 1e-12
            return x

        return {"x": endless(2**62)}

    def pid() -> dict:
        return {"pid": os.getpid()}

    results = {}
    with Engine(jobs=1) as engine:
        tasks = [Task("spin", spin, (str(attempts),), time_limit=2.0), Task("next", pid)]
        engine.run(tasks, lambda t, r: results.setdefault(t.key, r))
    assert isinstance(results["spin"], TaskTimedOut) and results["spin"].limit == 2.0
    assert isinstance(results["spin"], TaskFailed)
    assert "time limit of 2 s" in str(results["spin"])
    ran = attempts.read_text().split()
    assert len(ran) == 1, "a timed-out task is not retried"
    assert isinstance(results["next"], dict), "the run goes on"
    assert results["next"]["pid"] != int(ran[0]), "on a new worker process"


@pytest.mark.slow
def test_numba_compiling_on_a_slow_machine_does_not_count_against_the_time_limit():
    limit = 2.0

    def compile_a_while(limit: float) -> dict:
        import numba

        start = time.perf_counter()
        while time.perf_counter() - start < 3 * limit:  # compile for 3 limits' worth
            numba.njit(lambda x: x + 1.0)(1.0)  # a new function: compiled anew
        return {}

    results = {}
    with Engine(jobs=1) as engine:
        warm = Task("import numba", lambda: __import__("numba") and {})
        task = Task("compiles", compile_a_while, (limit,), time_limit=limit)
        engine.run([warm, task], lambda t, r: results.setdefault(t.key, r))
    assert isinstance(results["compiles"], dict), results["compiles"]
    assert results["compiles"]["worker"]["jit_seconds"] > limit, "it did compile past the limit"


@pytest.mark.slow
def test_a_case_past_its_time_limit_is_stored_with_status_time_limit(tmp_path):
    """A cross-validation whose solver never returns is ended at the case time limit (its
    worker restarted) and stored as "time_limit"; the run goes on and stores the rest."""
    limit = 12.0
    import rmpbench
    from rmpbench.cases import CaseSettings
    from rmpbench.run import CaseSet, RunConfig, execute
    from rmpbench.scenario import scenario_source
    from rmpbench.store import Store

    class NeverReturns:
        name, family = "never-returns", "plugin"

        def solve(self, qp, settings, warm_start=None):
            time.sleep(3600)

    text = scenario_source("four_petals").data.decode().replace("T = 15.0", "T = 0.2")
    text = text.replace("size = 0.1 ", f"size = {0.1 * 0.2 / 15} ")  # the path's speed kept
    toml = tmp_path / "brief.toml"
    toml.write_text(text)
    rmpbench.register(NeverReturns(), replace=True)
    try:
        config = RunConfig(
            scenarios=[str(toml)],
            case_sets=[CaseSet("run", ("brief",), (), ("never-returns", "daqp"))],
            # far above what the other cases take on a slow, busy machine (a first task
            # imports the solvers; 2 s stopped the stream there, and 5 s on a machine 4.5
            # times slower than when idle, where 10 s did not): only the hang reaches it
            settings=CaseSettings(preset="paper", case_time_limit=limit),
            out=str(tmp_path / "run"),
        )
        execute(config)
    finally:
        rmpbench.registry.unregister("never-returns")
    records = {r["key"]: r for r in Store(tmp_path / "run").records()}
    hung = records["xval__brief__never-returns"]
    assert hung["status"] == "time_limit", hung["message"]
    assert f"time limit of {limit:g} s" in hung["message"]
    assert records["xval__brief__daqp"]["status"] == "ok"


# ------------------------------------------------------------ a bad address


def test_a_scheduler_address_that_is_not_one_is_refused_before_anything_is_made(tmp_path, capsys):
    out = tmp_path / "run"
    for bad in ("not a url", "tcp://127.0.0.1", "tcp://127.0.0.1:99999", "http://x:1"):
        assert main([*QUICK_RUN, "--scheduler", bad, "--out", str(out)]) == 2, bad
        err = capsys.readouterr().err
        assert "--scheduler" in err and "Traceback" not in err, err
        assert not out.exists(), f"{bad}: --out was created"
    sweep = ["sweep", "--grid", "lam=0,1", "--scheduler", "not a url", "--out", str(out)]
    assert main(sweep) == 2 and "--scheduler" in capsys.readouterr().err
    assert not out.exists()


# ------------------------------------------------- untimed needs no timing


@pytest.mark.slow
def test_an_untimed_sweep_runs_on_a_cluster_without_a_timing_worker(cluster, tmp_path):
    address, start_worker, procs = cluster
    start_worker("--name", "untimed")

    def one_worker() -> bool:
        from distributed import Client

        with Client(address, timeout=PATIENCE) as client:
            return len(client.scheduler_info(n_workers=-1)["workers"]) == 1

    _until(one_worker, procs)
    out = tmp_path / "sweep"
    args = ["sweep", "--scenarios", "five_star", "--solvers", "daqp", "--untimed"]
    args += ["--grid", "lam=0,4", "--grid", "tau=0.02", "--scheduler", address, "--out", str(out)]
    assert main(args) == 0
    table = pd.read_parquet(out / "results" / "sweep.parquet")
    assert sorted(table["lam"]) == [0, 4] and (table["status"] == "ok").all()


# --------------------------------------------------------------- Ctrl-C

_CTRL_C = """
import os, signal, sys, threading, time
from rmpbench.engine import Engine, Task

# Ctrl-C as in a terminal's foreground job (a shell's background job starts with it ignored)
signal.signal(signal.SIGINT, signal.default_int_handler)

def nap(seconds):
    time.sleep(seconds)
    return {}

if __name__ == "__main__":
    with Engine(jobs=1) as engine:
        def on_done(task, result):
            # the client's event loop busy for 3 s, and Ctrl-C 1.5 s from now: the engine's
            # next dask call waits behind the busy loop when the interrupt comes
            engine.client.loop.add_callback(time.sleep, 3.0)
            threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGINT)).start()
        try:
            engine.run([Task("quick", nap, (0,)), Task("long", nap, (600,))], on_done)
        except KeyboardInterrupt:
            print("interrupted cleanly", file=sys.stderr)
"""


@pytest.mark.slow
def test_ctrl_c_while_the_client_is_busy_prints_no_dask_traceback(tmp_path):
    script = tmp_path / "ctrl_c.py"
    script.write_text(textwrap.dedent(_CTRL_C))
    res = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=PATIENCE
    )
    assert "interrupted cleanly" in res.stderr, res.stderr[-3000:]
    assert "Traceback" not in res.stderr and "NameError" not in res.stderr, res.stderr[-3000:]


# ------------------------------------------------------------ refused port


def test_a_refused_scheduler_port_fails_at_once_saying_so():
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    with pytest.raises(EngineError, match="refused") as caught, Engine(scheduler=address):
        pass
    assert "Timed out" not in str(caught.value), "it did not wait for a timeout"


# ------------------------------------------------------------------ a slow machine


@pytest.mark.slow
def test_a_local_worker_slower_to_restart_than_the_old_limits_is_waited_for(tmp_path, monkeypatch):
    # the first start is quick; every later one takes 25 s (the old engine replaced a
    # worker missing for 20 s, and gave up after 60 s without a timing worker)
    _worker_start(monkeypatch, tmp_path, free=1, what="25")
    died = tmp_path / "died"

    def die_once(died: str) -> dict:
        if not os.path.exists(died):
            Path(died).write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return {"pid": os.getpid()}

    results = []
    with Engine(jobs=1) as engine:
        engine.run([Task("case", die_once, (str(died),))], lambda t, r: results.append(r))
    assert isinstance(results[0], dict), results[0]
    assert results[0]["pid"] != int(died.read_text()), "it ran again on the restarted worker"


@pytest.mark.slow
def test_a_local_worker_that_cannot_start_stops_the_run_with_its_error(tmp_path, monkeypatch):
    starts = _worker_start(monkeypatch, tmp_path, free=0, what="fail")
    with pytest.raises(EngineError) as caught, Engine(jobs=1):
        pass
    message = str(caught.value)
    assert "the timing worker (rmpbench-0) died 3 times while starting" in message
    assert "ImportError: this worker cannot start (a broken environment)" in message
    assert len(os.listdir(starts)) == 3, "three starts, then the engine gave up"


def test_an_external_cluster_without_workers_stops_after_the_worker_timeout(cluster):
    address, _, _ = cluster
    with (
        pytest.raises(EngineError, match=r"--worker-timeout"),
        Engine(scheduler=address, worker_timeout=1.0),
    ):
        pass


# ----------------------- found on the way: provided values of one shape shared one dask key


@pytest.mark.slow
def test_provided_values_of_the_same_shape_each_reach_their_own_task():
    # a resume provides every stored stream as {"files": {...}}; scattered as a dict, each
    # went to the dask key "files", so two provided values alive at once were one: here a
    # task that needs two; in a run, cross-validations of two scenarios in flight together
    # (several timing hosts, on a resume), where it is a race
    def show(a: dict, b: dict) -> dict:
        return {"got": [a, b]}

    got = []
    with Engine(jobs=1) as engine:
        engine.provide("stream__a", {"files": {"streams/a.npz": 1}})
        engine.provide("stream__b", {"files": {"streams/b.npz": 2}})
        task = Task("xval", show, (Ref("stream__a"), Ref("stream__b")))
        engine.run([task], lambda t, r: got.append(r["got"]))
    assert got == [[{"files": {"streams/a.npz": 1}}, {"files": {"streams/b.npz": 2}}]]


@pytest.mark.slow
def test_a_task_its_workers_cannot_import_fails_with_the_reason_and_the_run_ends(
    tmp_path, monkeypatch
):
    # the client imports the task's module; the file is gone before a worker reads the task,
    # so each worker that receives it dies unpickling it (and is started again)
    (tmp_path / "gone_module.py").write_text("def work():\n    return {'ok': True}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import gone_module

    (tmp_path / "gone_module.py").unlink()
    results = []
    with Engine(jobs=1) as engine:
        engine.run([Task("gone", gone_module.work, ())], lambda t, r: results.append(r))
    (result,) = results
    assert isinstance(result, TaskFailed)
    assert "left the cluster twice" in str(result) or "died" in str(result), result
    sys.modules.pop("gone_module", None)


def test_local_workers_import_what_the_client_imports(tmp_path, monkeypatch):
    (tmp_path / "here_module.py").write_text(
        "import os\n\ndef work():\n    return {'pid': os.getpid()}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    import here_module

    results = []
    with Engine(jobs=1) as engine:
        engine.run([Task("here", here_module.work, ())], lambda t, r: results.append(r))
    (result,) = results
    assert not isinstance(result, TaskFailed), result
    assert result["pid"] != os.getpid()
    sys.modules.pop("here_module", None)


# --------------------------------------------------------- a bad solver harms only itself

#: A C-ABI solver (rmpbench_solver.h) that answers the box's midpoint, and from its
#: NTH call in a process does WHAT: hangs in a loop, or writes through a null pointer.
_BAD_C = """\
#include <stdlib.h>
#include "rmpbench_solver.h"
RMPBENCH_DECLARE(bad);
RMPBENCH_DEFINE_ABI_VERSION(bad);
static int calls = 0;
void *bad_setup(int n, int m, const double *s, int k) {
    (void)s; (void)k;
    int *ws = malloc(2 * sizeof(int));
    ws[0] = n; ws[1] = m;
    return ws;
}
int bad_solve(void *p, const double *H, const double *c, const double *J, const double *rdot,
              const double *lb, const double *ub, double *x, double *y, int warm,
              rmpbench_info *info) {
    int *ws = p;
    (void)H; (void)c; (void)J; (void)rdot; (void)warm; (void)info;
    if (++calls >= NTH) { WHAT; }
    for (int i = 0; i < ws[0]; i++) x[i] = 0.5 * (lb[i] + ub[i]);
    for (int r = 0; r < ws[1]; r++) y[r] = 0.0;
    return RMPBENCH_SOLVED;
}
void bad_free(void *p) { free(p); }
"""
HANG = "volatile int spin = 1; while (spin) {}"
SEGFAULT = "*(volatile int *)0 = 1"


def _bad_library(folder: Path, what: str, nth: int) -> Path:
    """libbad.so in ``folder``: the solver of :data:`_BAD_C`, built with gcc."""
    import shutil

    import rmpbench

    gcc = shutil.which("gcc")
    if gcc is None:
        if os.environ.get("CI") == "true":
            pytest.fail("gcc is not on PATH (CI=true: every machine of the project has gcc)")
        pytest.skip("gcc is not on PATH: these tests build a C-ABI library")
    source = folder / "bad.c"
    source.write_text(_BAD_C.replace("NTH", str(nth)).replace("WHAT", what))
    out = folder / "libbad.so"
    include = rmpbench.c_abi_header().parent
    cmd = [gcc, "-O1", "-std=c11", "-Wall", "-fPIC", "-shared", f"-I{include}"]
    subprocess.run([*cmd, "-o", str(out), str(source)], check=True, capture_output=True)
    return out


_RUN_BAD = """
import sys
from rmpbench.cases import CaseSettings
from rmpbench.registry import register_c_solver
from rmpbench.run import CaseSet, RunConfig, execute

library, scenario, name, out, jobs, limit = sys.argv[1:]
assert register_c_solver("bad-c", library, "bad") is not None
config = RunConfig(
    scenarios=[scenario],
    case_sets=[CaseSet("run", (name,), (), ("bad-c", "daqp-compiled"))],
    settings=CaseSettings(preset="high", quick=True, case_time_limit=float(limit)),
    out=out,
    jobs=int(jobs),
)
execute(config)
"""


def _run_beside_daqp(tmp_path: Path, library: Path, jobs: int, limit: float) -> dict:
    """Cross-validate bad-c (``library``) and daqp-compiled on a 1 s four-petal path,
    --quick, on a local cluster of ``jobs`` workers, in a process of its own; the records
    by solver."""
    from rmpbench.scenario import scenario_source
    from rmpbench.store import Store

    text = scenario_source("four_petals").data.decode()
    text = text.replace("T = 15.0", "T = 1.0").replace("size = 0.1 ", f"size = {0.1 / 15} ")
    scenario = tmp_path / "short.toml"
    scenario.write_text(text)
    script, out = tmp_path / "run_bad.py", tmp_path / "run"
    script.write_text(_RUN_BAD)
    args = [str(library), str(scenario), "short", str(out), str(jobs), str(limit)]
    res = subprocess.run(
        [sys.executable, str(script), *args], capture_output=True, text=True, timeout=PATIENCE
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return {(r["kind"], r.get("solver", "")): r for r in Store(out).records()}


def _assert_innocent(records: dict) -> None:
    """daqp-compiled's cross-validation and the stream ran well, every QP answered."""
    assert records[("stream", "")]["status"] == "ok", records[("stream", "")]["message"]
    xval = records[("xval", "daqp-compiled")]
    assert xval["status"] == "ok", xval["message"]
    assert xval["success_rate"] == 1.0 and xval["problems"] > 0, xval


@pytest.mark.slow
def test_a_solver_that_hangs_in_its_warm_up_is_stopped_and_the_others_run(tmp_path):
    # from its 5th call: in the warm-up's compiled-tier loop, where compiled code holds the
    # GIL (the worker is not heard from); a limit far above what the other tasks take (it
    # passed on a machine some 4.5 times slower than when idle, the numba cache empty)
    limit = 15.0
    records = _run_beside_daqp(tmp_path, _bad_library(tmp_path, HANG, 5), jobs=2, limit=limit)
    _assert_innocent(records)
    hung = records[("xval", "bad-c")]
    assert hung["status"] == "time_limit", hung["message"]
    assert f"warmup__bad-c was stopped at its time limit of {limit:g} s" in hung["message"]


@pytest.mark.slow
def test_a_segfaulting_solver_is_failed_naming_sigsegv_and_harms_no_other(tmp_path):
    # one worker: the stream's result was held on it, and died with it (issue 28 item 2);
    # no warm-up (it needs a second worker): the crash comes in bad-c's cross-validation
    records = _run_beside_daqp(tmp_path, _bad_library(tmp_path, SEGFAULT, 3), jobs=1, limit=600)
    _assert_innocent(records)
    crashed = records[("xval", "bad-c")]
    assert crashed["status"] == "error"
    message = crashed["message"]
    assert message.startswith("xval__short__bad-c: its worker process died while running it")
    assert "killed by SIGSEGV" in message, message
    assert "(exit code -11)" in message and "2 time(s)" in message, message
    assert "Segmentation fault at File" in message, "where it crashed: " + message
    assert "cannot import" not in message and "lost data" not in message


@pytest.mark.slow
def test_a_result_others_need_outlives_the_worker_that_computed_it(tmp_path):
    # the worker that computed the stream is killed (as a crashing solver's case would kill
    # it) before the task that needs the stream runs: the stream is not lost, nor computed
    # again on the cluster (where a second death would have failed it and its dependants)
    runs = tmp_path / "runs"

    def stream(runs: str) -> dict:
        with open(runs, "a") as fh:
            fh.write(f"{os.getpid()}\n")
        return {"value": 42}

    def kill_it(runs: str) -> dict:
        os.kill(int(Path(runs).read_text().split()[0]), signal.SIGKILL)
        return {}

    def use(result: dict) -> dict:
        return {"got": result["value"]}

    results = {}
    tasks = [
        Task("stream", stream, (str(runs),), timed=False),
        Task("kill", kill_it, (str(runs),), timed=False, after=("stream",)),
        Task("use", use, (Ref("stream"),), after=("kill",)),
    ]
    with Engine(jobs=2) as engine:
        engine.run(tasks, lambda t, r: results.setdefault(t.key, r))
    assert results["use"]["got"] == 42, results["use"]
    assert len(runs.read_text().split()) == 1, "the stream ran once"


def _view(**workers: dict):
    from rmpbench.engine.cluster import WorkerView

    return WorkerView.of({f"tcp://{a}": {"name": a, **w} for a, w in workers.items()})


@pytest.mark.parametrize(
    "workers",
    [
        # one worker, two threads, two units: two timed cases at once in one process
        {"w1": {"host": "10.0.0.1", "nthreads": 2, "resources": {"timing": 2}}},
        # two timing workers on one host, whatever their threads
        {
            "w1": {"host": "10.0.0.1", "nthreads": 1, "resources": {"timing": 1}},
            "w2": {"host": "10.0.0.1", "nthreads": 4, "resources": {"timing": 1}},
        },
        # a fraction of a unit: no timed case could ever run there
        {"w1": {"host": "10.0.0.1", "nthreads": 1, "resources": {"timing": 0.5}}},
    ],
)
def test_a_host_that_could_run_two_timed_cases_at_once_is_refused(workers):
    with pytest.raises(EngineError, match=r"host 10\.0\.0\.1") as caught:
        _view(**workers).check_timing_hosts()
    assert "--nthreads 1 --resources timing=1" in str(caught.value)


def test_one_timed_case_at_a_time_per_host_passes():
    view = _view(
        # two units but one thread, or two threads but one unit: one timed case at a time
        a={"host": "10.0.0.1", "nthreads": 1, "resources": {"timing": 2}},
        b={"host": "10.0.0.2", "nthreads": 2, "resources": {"timing": 1}},
        c={"host": "10.0.0.2", "nthreads": 2, "resources": {}},
    )
    view.check_timing_hosts()
    assert (view.timed_at_once("tcp://a"), view.timed_at_once("tcp://b")) == (1, 1)
    assert view.timing == ("tcp://a", "tcp://b") and view.other == ("tcp://c",)


@pytest.mark.slow
def test_a_worker_with_two_threads_and_two_timing_units_is_refused(cluster, tmp_path, capsys):
    address, start_worker, procs = cluster
    start_worker("--nthreads", "2", "--resources", "timing=2", "--name", "t2")
    _until(lambda: _timing_workers(address) == 1, procs)
    out = tmp_path / "run"
    assert main([*QUICK_RUN, "--scheduler", address, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"2 timed cases could run at the same time on host {socket.gethostname()}" in err, err
    assert not list(out.glob("cases/*.json")), "no case was timed beside another"


@pytest.mark.slow
def test_on_an_existing_cluster_the_nanny_tells_the_signal(cluster):
    address, start_worker, procs = cluster
    start_worker("--resources", "timing=1", "--name", "t1")
    _until(lambda: _timing_workers(address) == 1, procs)

    def segfault() -> dict:
        import ctypes

        ctypes.string_at(0)  # reads address 0: SIGSEGV
        return {}

    results = {}
    with Engine(scheduler=address) as engine:
        engine.run([Task("crash", segfault)], lambda t, r: results.setdefault(t.key, r))
    message = str(results["crash"])
    assert message.startswith("crash: its worker process died while running it")
    assert "killed by SIGSEGV (exit code -11)" in message, message
    # failed once it killed two processes or more (the scheduler of an existing cluster may
    # give its own allowed-failures one more try than the engine's local cluster)
    kills = re.search(r"(\d+) time\(s\)", message)
    assert kills and int(kills.group(1)) >= 2 and "in segfault" in message, message


def test_workers_of_one_machine_on_two_addresses_are_one_host():
    from rmpbench.engine.cluster import WorkerView

    info = {
        "tcp://127.0.0.1:1": {"host": "127.0.0.1", "nthreads": 1, "resources": {"timing": 1}},
        "tcp://192.0.2.2:2": {"host": "192.0.2.2", "nthreads": 1, "resources": {"timing": 1}},
    }
    WorkerView.of(info).check_timing_hosts()  # two addresses, as far as dask can tell
    machines = dict.fromkeys(info, "vm")  # what each worker told (machine_plugin)
    with pytest.raises(EngineError, match="2 timed cases could run at the same time on host vm"):
        WorkerView.of(info, machines).check_timing_hosts()


def _other_address() -> str | None:
    """An address of this machine other than loopback, or None."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # no packet is sent: only the route is looked up
            address = s.getsockname()[0]
        except OSError:
            return None
    return None if address.startswith("127.") else address


@pytest.mark.slow
def test_two_timing_workers_of_one_machine_on_two_addresses_are_refused(cluster, tmp_path, capsys):
    other = _other_address()
    if other is None:
        pytest.skip("this machine has no address but loopback")
    address, start_worker, procs = cluster
    start_worker("--resources", "timing=1", "--name", "t1")
    start_worker("--resources", "timing=1", "--name", "t2", "--host", other)
    _until(lambda: _timing_workers(address) == 2, procs)
    out = tmp_path / "run"
    assert main([*QUICK_RUN, "--scheduler", address, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"2 timed cases could run at the same time on host {socket.gethostname()}" in err, err
    assert not list(out.glob("cases/*.json")), "no case was timed beside another"


_FAULT = """
import ctypes, os, sys, threading
from rmpbench.engine import worker

notes = os.environ[worker.NOTES]
worker.watch_faults()
open(notes + ".task.12345", "w").write("beside-1")  # a task of another thread, innocent
open(f"{notes}.task.{threading.get_ident()}", "w").write("crash-2")
ctypes.string_at(0)
"""


def test_a_death_is_charged_to_the_task_of_the_thread_that_faulted(tmp_path):
    from rmpbench.engine.worker import NOTES, death_notes

    notes = str(tmp_path / "w.notes")
    env = {**os.environ, NOTES: notes}
    res = subprocess.run([sys.executable, "-c", _FAULT], env=env, timeout=PATIENCE)
    assert res.returncode == -signal.SIGSEGV
    told = death_notes(notes, res.returncode)
    assert told["task"] == "crash-2", told
    assert told["stack"].startswith("Segmentation fault at File "), told
    assert "in string_at" in told["stack"], told
    assert not list(tmp_path.glob("w.notes*")), "the notes are removed once read"
