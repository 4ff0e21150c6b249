"""dask.distributed: a scheduler and two workers started here with the documented commands, on
loopback; a worker killed mid-run; a solver that kills its worker (issue 11, items 1, 2, 8); a
task past its time limit ended through its worker's nanny.

Waits are on progress (a process alive, a file written), bounded only by :data:`PATIENCE`,
which turns a hang into a failure and is never reached by a sound run, however slow."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import rmpbench
from rmpbench.cli import main

pytestmark = pytest.mark.slow
#: Seconds a wait on a process started here may last before the test fails as hung.
PATIENCE = 600.0

RUN = ["--scenarios", "four_petals", "--solvers", "E47,daqp", "--quick"]
RUN += ["--no-front", "--no-paper"]  # the main set: the subject is where it runs
SWEEP = ["--scenarios", "five_star", "--solvers", "E47,daqp", "--grid", "lam=0,4"]
SWEEP += ["--grid", "tau=0.02"]


def _sched(address: str) -> list[str]:
    return ["--scheduler", address]


NOT_TIMES = ["scenario", "solver", "tier", "status", "drift_norm", "max_position_error"]
NOT_TIMES += ["iterations_mean", "failed_steps"]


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


@pytest.fixture(scope="module")
def cluster():
    """`dask scheduler` and two `dask worker`s (one with the timing resource) on loopback."""
    yield from _cluster()


@pytest.fixture
def fresh_cluster():
    """A cluster of its own for one test (none of its workers killed before)."""
    yield from _cluster()


def _cluster():
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    common = ["--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"]
    procs.append(_dask("worker", address, *common, "--resources", "timing=1", "--name", "t"))
    procs.append(_dask("worker", address, *common, "--name", "u"))
    try:
        deadline = time.monotonic() + PATIENCE
        while True:  # until the scheduler answers and both workers joined
            assert all(p.poll() is None for p in procs), "a dask process ended"
            assert time.monotonic() < deadline, "the cluster did not start"
            try:
                with Client(address, timeout="5s") as client:
                    if len(client.scheduler_info(n_workers=-1)["workers"]) == 2:
                        break
            except OSError:
                pass
            time.sleep(0.5)
        yield address
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
        for p in procs:
            p.wait()


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The same run and sweep on a local cluster of one worker."""
    root = tmp_path_factory.mktemp("local")
    assert main(["run", *RUN, "--out", str(root / "run")]) == 0
    assert main(["sweep", *SWEEP, "--out", str(root / "sweep")]) == 0
    return root


def _not_times(path: Path, name: str) -> pd.DataFrame:
    df = pd.read_parquet(path / "results" / f"{name}.parquet")
    cols = [c for c in NOT_TIMES if c in df.columns]
    if name == "sweep":
        cols = ["lam", "tau", *cols]
    if name == "xval":
        cols = ["scenario", "solver", "tier", "status", "success_rate", "x_error_worst"]
    return df[cols].sort_values(cols[:4]).reset_index(drop=True)


def test_a_run_on_the_cluster_gives_the_tables_of_a_local_run(cluster, local, tmp_path):
    out = tmp_path / "run"
    assert main(["run", *RUN, "--out", str(out), "--scheduler", cluster]) == 0
    for name in ("tracking", "xval", "drift"):
        if name == "drift":
            a = pd.read_parquet(local / "run" / "results" / "drift.parquet")
            b = pd.read_parquet(out / "results" / "drift.parquet")
            pd.testing.assert_frame_equal(a, b)
        else:
            pd.testing.assert_frame_equal(_not_times(local / "run", name), _not_times(out, name))
    cases = pd.read_parquet(out / "results" / "cases.parquet")
    timed = cases[cases.timed.astype(bool)]
    assert set(timed.kind) == {"track", "xval"}
    assert timed.worker.nunique() == 1, "timed cases all on the timing worker"
    warm = cases[cases.kind == "warmup"]
    assert len(warm) and set(warm.worker).isdisjoint(timed.worker), "untimed work elsewhere"
    assert cases.host.notna().all() and cases.cpu.notna().all()


def test_a_sweep_on_the_cluster_gives_the_table_of_a_local_sweep(cluster, local, tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", *SWEEP, "--out", str(out), "--scheduler", cluster]) == 0
    pd.testing.assert_frame_equal(_not_times(local / "sweep", "sweep"), _not_times(out, "sweep"))


def test_a_worker_killed_mid_run_has_its_case_retried_and_the_run_completes(
    cluster, local, tmp_path
):
    from distributed import Client

    out = tmp_path / "run"
    deadline = time.monotonic() + PATIENCE
    # the client is connected before the run starts: a poll is then a few ms, and the run's
    # timed cases (some take 0.1 s at --quick) cannot all end between the first and the kill
    with Client(cluster, timeout=PATIENCE) as client:
        cmd = [sys.executable, "-m", "rmpbench.cli", "run", *RUN, "--out", str(out)]
        proc = subprocess.Popen(
            [*cmd, *_sched(cluster)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        # killed while it runs a timed case (the engine's dask key: the case key, a suffix),
        # once one timed case is stored; the timing worker is looked up at each poll (the
        # engine's nanny plugin may have restarted it when the run started)
        while True:
            timing, keys = _timing_worker(client)
            stored = list(out.glob("cases/track__*.json"))
            if stored and (running := _timed_keys(keys)):
                break
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.005)
        timing_pid = client.run(os.getpid, workers=[timing])[timing]
        os.kill(timing_pid, signal.SIGKILL)  # its nanny starts a new one
    lost = running[0].rsplit("-", 1)[0]
    _, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 0, err
    cases = pd.read_parquet(out / "results" / "cases.parquet")
    expected = pd.read_parquet(local / "run" / "results" / "cases.parquet")
    cases = cases[cases.kind != "warmup"]
    assert set(cases.key) == set(expected[expected.kind != "warmup"].key)
    assert (cases.status != "error").all()
    # the case the kill cut short ran again, to its end, in another process
    retried = cases.set_index("key").loc[lost]
    status = expected.set_index("key").loc[lost, "status"]
    assert retried.status == status and retried.pid != timing_pid, retried
    # every timed case after the kill ran in one process: the restarted timing worker
    timed = cases[cases.timed.astype(bool)]
    after = timed[timed.pid != timing_pid]
    assert lost in set(after.key) and after.pid.nunique() == 1
    assert len(timed[timed.pid == timing_pid]), "timed cases ran before the kill"
    pd.testing.assert_frame_equal(
        _not_times(local / "run", "tracking"), _not_times(out, "tracking")
    )


def _timing_worker(client) -> tuple[str, list]:
    """The address of the worker with the timing resource ("" while there is none) and the
    keys it is processing."""
    info = client.scheduler_info(n_workers=-1)["workers"]
    # none while the nanny plugin restarts it at the run's start
    timing = next((a for a, w in info.items() if w.get("resources", {}).get("timing")), "")
    # every worker's (one named may be gone by now: the nanny plugin restarts it at start)
    return timing, client.processing().get(timing)


def _timed_keys(keys) -> list[str]:
    """The dask keys of timed cases among ``keys`` (closed loops and cross-validations)."""
    return [str(k) for k in keys or () if str(k).startswith(("track__", "xval__"))]


def test_a_solver_that_kills_its_worker_is_retried_then_recorded_and_the_run_goes_on(tmp_path):
    class Suicidal:
        name = "suicidal"
        family = "qpsolvers"

        def solve(self, qp, settings, warm_start=None):
            os.kill(os.getpid(), signal.SIGKILL)

    rmpbench.register(Suicidal())
    try:
        # daqp beside it: a solver with no compiled kernel, so no JIT warm-up to wait for
        args = ["run", "--scenarios", "four_petals", "--solvers", "suicidal,daqp", "--quick"]
        args += ["--no-front", "--no-paper"]  # the subject is the main set's two cases
        assert main([*args, "--jobs", "2", "--out", str(tmp_path)]) == 0
    finally:
        rmpbench.registry.unregister("suicidal")
    cases = pd.read_parquet(tmp_path / "results" / "cases.parquet").set_index("key")
    for key in ("track__four_petals__suicidal__python-api__r0", "xval__four_petals__suicidal"):
        assert cases.loc[key, "status"] == "error"
        assert "killed by SIGKILL (exit code -9)" in cases.loc[key, "message"]
        assert "2 time(s)" in cases.loc[key, "message"]
    ok = cases[cases.solver == "daqp"]
    main_set = {"track__four_petals__daqp__python-api__r0", "xval__four_petals__daqp"}
    assert main_set <= set(ok.index), "its closed loop and cross-validation"
    assert (ok.status == "ok").all(), ok.message.to_dict()


def test_a_task_past_its_time_limit_is_ended_through_its_workers_nanny(fresh_cluster, tmp_path):
    cluster = fresh_cluster
    from rmpbench.engine import Engine, Task, TaskTimedOut

    attempts = tmp_path / "attempts"

    def spin(attempts: str) -> dict:
        import numba

        with open(attempts, "a") as fh:
            fh.write(f"{os.getpid()}\n")

        @numba.njit
        def endless(n):  # compiled, holding the GIL
            x = 0.0
            for i in range(n):
                x += (i % 7) * 1e-12
            return x

        return {"x": endless(2**62)}

    def pid() -> dict:
        return {"pid": os.getpid()}

    results = {}
    with Engine(scheduler=cluster) as engine:
        tasks = [Task("spin", spin, (str(attempts),), time_limit=2.0), Task("next", pid)]
        engine.run(tasks, lambda t, r: results.setdefault(t.key, r))
    assert isinstance(results["spin"], TaskTimedOut), results["spin"]
    ran = attempts.read_text().split()
    assert len(ran) == 1, "not retried"
    assert results["next"]["pid"] != int(ran[0]), "the nanny started a new worker process"
