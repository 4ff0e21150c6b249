"""A real `rmpbench run` process killed with SIGKILL at a random point, then resumed; no
orphans; Ctrl-C (issue 10, items 4 and 9).

Waits are on progress (a process alive, a record stored), bounded only by :data:`PATIENCE`,
which turns a hang into a failure and is never reached by a sound run, however slow."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from rmpbench.cli import main
from rmpbench.results import META_COLUMNS

pytestmark = pytest.mark.slow
#: Seconds a wait on a process started here may last before the test fails as hung.
PATIENCE = 600.0
#: Seconds killed processes get to end (they end within milliseconds; this bound decides
#: only how long a test that finds an orphan takes to fail).
DEATH_SECONDS = 60.0

# solvers whose Python loops fit the loop budget many times over: a loop over it is sampled,
# and a sampled loop has no drift (osqp's was sampled in one of two runs on a busy machine)
ARGS = ["--scenarios", "four_petals,five_star", "--solvers", "E47,daqp", "--quick"]
ARGS += ["--no-front", "--no-paper"]  # the main set's cases are enough to interrupt
SEED = 20261214
TRACKING = ["scenario", "solver", "tier", "status", "drift_norm", "max_position_error"]
TRACKING += ["iterations_mean", "iterations_max", "failed_steps"]
XVAL = ["scenario", "solver", "tier", "status", "problems", "success_rate", "x_error_median"]
XVAL += ["x_error_worst", "objective_gap_worst", "violation_worst", "iterations_mean"]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "rmpbench.cli", *args]


def descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    out: set[int] = set()
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in out:
                out.add(child)
                todo.append(child)
    return out


def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def wait_for_records(out: Path, proc: subprocess.Popen, count: int = 1) -> None:
    """Wait while ``proc`` runs until ``out`` holds ``count`` case records."""
    deadline = time.monotonic() + PATIENCE
    while len(list(out.glob("cases/*.json"))) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no progress"
        time.sleep(0.02)


def wait_dead(pids: set[int]) -> set[int]:
    """The processes of ``pids`` still alive after :data:`DEATH_SECONDS` (none as soon as
    they have all ended)."""
    deadline = time.monotonic() + DEATH_SECONDS
    while time.monotonic() < deadline:
        left = {p for p in pids if alive(p)}
        if not left:
            return left
        time.sleep(0.05)
    return {p for p in pids if alive(p)}


def _tables(out: Path) -> dict[str, pd.DataFrame]:
    r = out / "results"
    tracking = pd.read_parquet(r / "tracking.parquet")
    xval = pd.read_parquet(r / "xval.parquet")
    drift = pd.read_parquet(r / "drift.parquet")
    streams = pd.read_parquet(r / "streams.parquet")
    steps = pd.read_parquet(r / "xval_steps.parquet")
    tables = {
        "tracking": tracking[TRACKING],
        "xval": xval[XVAL],
        "drift": drift,
        "streams": streams[["scenario", "status", "problems", "active_fraction"]],
        "xval_steps": steps.drop(columns=["time_s", "internal_s"])
        .sort_values(["scenario", "solver", "k"])
        .reset_index(drop=True),
    }
    # where and from what the rows were made may differ (the resumed process may run from a
    # checkout, the first from an installed copy); the results may not
    return {k: t.drop(columns=list(META_COLUMNS), errors="ignore") for k, t in tables.items()}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    assert main(["run", *ARGS, "--out", str(out)]) == 0
    return out


def test_sigkill_at_a_random_point_then_resume_gives_the_uninterrupted_tables(
    uninterrupted, tmp_path
):
    out = tmp_path / "part"
    proc = subprocess.Popen(
        _cli("run", *ARGS, "--jobs", "2", "--out", str(out)),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    total = len(list((uninterrupted / "cases").glob("*.json")))
    # killed at a random point: after a random number of stored cases (not a random time,
    # which on a fast machine could fall after the end and on a slow one before the start)
    wait_for_records(out, proc, random.Random(SEED).randint(1, total - 1))
    kids = descendants(proc.pid)
    assert len(kids) >= 2, "the run's worker processes"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    # item 4: its workers end with it, and nothing is written after its death
    stored = sorted(p.name for p in out.rglob("*") if p.is_file())
    assert wait_dead(kids) == set(), "orphaned workers"
    assert sorted(p.name for p in out.rglob("*") if p.is_file()) == stored
    records = list((out / "cases").glob("*.json"))
    assert 0 < len(records) < total, "killed part-way"
    res = subprocess.run(
        _cli("run", *ARGS, "--jobs", "2", "--out", str(out), "--resume"),
        capture_output=True,
        text=True,
        timeout=PATIENCE,
    )
    assert res.returncode == 0, res.stderr
    want, got = _tables(uninterrupted), _tables(out)
    for name in want:
        pd.testing.assert_frame_equal(
            want[name].reset_index(drop=True), got[name].reset_index(drop=True), obj=name
        )


def _as_in_a_terminal() -> None:
    """Ctrl-C's default in the child, as in a terminal's foreground job (a shell's background
    job, e.g. a CI script's, starts its children with SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_everything_and_says_how_to_resume(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        _cli("run", *ARGS, "--jobs", "2", "--out", str(out)),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_as_in_a_terminal,
    )
    wait_for_records(out, proc)
    kids = descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends to its foreground group
    _, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "--resume" in err and str(out) in err
    assert "Traceback" not in err
    assert wait_dead(kids) == set(), "processes left after Ctrl-C"
    hint = err.strip().splitlines()[-1].split()
    assert hint[:2] == ["rmpbench", "run"] and hint[-1] == "--resume"
