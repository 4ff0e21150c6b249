"""The engine's schedule (placement, dependencies, retries, time limits) through its public
:class:`rmpbench.engine.Schedule`, and the retry of a task the scheduler cancels through
:meth:`rmpbench.engine.Engine.run` on a real local cluster."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from rmpbench.engine import Engine, Ref, Schedule, Task, TaskFailed, TaskTimedOut


def _start(plan, placed):
    """Hand the placed tasks to a pretend cluster (their keys are their handles)."""
    for t, on_timing in placed:
        plan.start(t.key, t, on_timing)
    return [(t.key, on_timing) for t, on_timing in placed]


def test_timed_tasks_take_timing_slots_and_untimed_ones_fill_only_what_no_timed_task_wants():
    tasks = [Task("t1", dict), Task("u1", dict, timed=False), Task("t2", dict)]
    tasks.append(Task("u2", dict, timed=False))
    plan = Schedule(tasks)
    # one timing slot, one other: t1 on timing, u1 on the other; t2 waits, and so u2 may
    # not take a timing slot away from it
    assert _start(plan, plan.place(1, 1)) == [("t1", True), ("u1", False)]
    assert plan.place(1, 1) == [], "both slots are in flight"
    plan.collect("t1", {})
    assert _start(plan, plan.place(1, 1)) == [("t2", True)]
    plan.collect("t2", {})
    plan.collect("u1", {})
    # no timed task left: the untimed one may take the timing slot
    assert _start(plan, plan.place(1, 0)) == [("u2", True)]
    plan.collect("u2", {})
    assert [t.key for t, _ in plan.reports()] == ["t1", "t2", "u1", "u2"]
    assert plan.over


def test_a_failed_argument_fails_its_dependents_and_a_failed_predecessor_only_orders():
    a, b = Task("a", dict), Task("b", dict, (Ref("a"),))
    c, d = Task("c", dict, after=("b",)), Task("d", dict)
    plan = Schedule([a, b, c, d])
    assert _start(plan, plan.place(2, 0)) == [("a", True), ("d", True)]
    plan.collect("a", TaskFailed("a: boom"))
    # b fails with its argument a; c only waited for b (a warm-up, say) and now runs
    assert _start(plan, plan.place(2, 0)) == [("c", True)]
    reported = {t.key: r for t, r in plan.reports()}
    assert isinstance(reported["a"], TaskFailed)
    assert "a task it needs failed" in str(reported["b"])
    assert "c" not in reported
    assert plan.unneeded == ["a"], "a's result is needed by no waiting task"


def test_ready_tasks_without_a_free_slot_wait_and_unreachable_ones_fail():
    waits = Task("waits", dict)
    plan = Schedule([waits])
    assert plan.place(0, 0) == []  # no worker yet (e.g. restarting)
    assert plan.abandon() is False and plan.pending == [waits], "it waits for a worker"
    orphan = Task("orphan", dict, after=("never-given",))
    plan = Schedule([orphan])
    assert plan.place(1, 1) == []
    assert plan.abandon() is True and plan.over is False
    ((task, result),) = plan.reports()
    assert task is orphan and "its dependencies never ran" in str(result)
    assert plan.over


def test_a_cancelled_task_runs_again_once_then_fails_and_lost_computed_input_fails_it():
    x = Task("x", dict, (Ref("stream"),))
    plan = Schedule([x], provided=["stream"])
    assert _start(plan, plan.place(1, 0)) == [("x", True)]
    assert plan.cancelled("x", lost=[]) is x, "run again once"
    assert _start(plan, plan.place(1, 0)) == [("x", True)]
    assert plan.cancelled("x", lost=[]) is None, "not retried for ever"
    ((_, result),) = plan.reports()
    assert isinstance(result, TaskFailed) and "cancelled by the scheduler" in str(result)
    y = Task("y", dict, (Ref("computed"),))
    plan = Schedule([Task("computed", dict), y])
    _start(plan, plan.place(1, 0))
    plan.collect("computed", {})
    assert _start(plan, plan.place(1, 0)) == [("y", True)]
    assert plan.cancelled("y", lost=["computed"]) is None, "its input is gone"
    assert isinstance(plan.reports()[-1][1], TaskFailed)


def test_a_task_stopped_at_its_limit_fails_those_sharing_its_fate_unrun_not_the_others():
    # a solver's JIT warm-up that hung: its case would hang too; another solver's case runs
    def plan_of(warm_result: TaskFailed) -> tuple[list, dict]:
        warm = Task("warm", dict, timed=False, time_limit=5.0)
        case = Task("case", dict, after=("warm",), shares_fate=("warm",))
        other = Task("other", dict, after=("warm",))
        plan = Schedule([warm, case, other])
        assert _start(plan, plan.place(1, 1)) == [("warm", False)]
        plan.collect("warm", warm_result)
        placed = _start(plan, plan.place(2, 0))
        return placed, {t.key: r for t, r in plan.reports()}

    placed, reported = plan_of(TaskTimedOut("warm", 5.0))
    assert placed == [("other", True)]
    assert isinstance(reported["case"], TaskTimedOut), reported["case"]
    assert str(reported["case"]).startswith("case: not run: warm was stopped at its time limit")
    # a warm-up that failed otherwise (its worker crashed) only orders: the case runs
    placed, reported = plan_of(TaskFailed("warm: its worker died"))
    assert placed == [("case", True), ("other", True)] and "case" not in reported


def test_only_a_task_seen_running_longer_than_its_limit_is_overdue():
    limited, free = Task("limited", dict, time_limit=5.0), Task("free", dict)
    plan = Schedule([limited, free])
    _start(plan, plan.place(2, 0))
    assert plan.overdue(now=1e9) == [], "not seen on a worker: its clock has not started"
    plan.running("limited", "tcp://w:1", now=100.0)
    plan.running("free", "tcp://w:2", now=100.0)
    assert plan.overdue(now=105.0) == []
    ((handle, flight),) = plan.overdue(now=105.5)
    assert handle == "limited" and flight.worker == "tcp://w:1"
    with pytest.raises(ValueError, match="time_limit"):
        Task("bad", dict, time_limit=0.0)


def test_a_compilation_under_way_counts_only_up_to_its_workers_last_heartbeat():
    """A worker said "compiling" at t = 10 s (the engine's clock) and then went silent (its
    task in compiled code that holds the GIL: "compiling ended" can never be sent): from its
    last heartbeat, seen at t = 12 s, the task's time counts against its limit again."""
    from rmpbench.engine.compiling import CompileClock

    clock = CompileClock()
    clock.report("k", 1.5, compiling=True, now=10.0)  # 1.5 s finished, one under way since 10
    clock.hear({"w": 5.0}, now=12.0)  # a heartbeat the engine has not seen before
    clock.hear({"w": 5.0}, now=13.0)  # the same heartbeat, no news
    clock.hear({"w": 5.0}, now=14.0)  # still none
    assert clock.seconds("k", 20.0, "w") == pytest.approx(1.5 + 2.0)
    # a worker that is heard from compiles up to now
    clock.hear({"w": 6.0}, now=19.5)
    assert clock.seconds("k", 20.0, "w") == pytest.approx(1.5 + 9.5)
    clock.report("k", 1.5, compiling=False, now=20.0)  # over: only what it reported
    assert clock.seconds("k", 20.0, "w") == pytest.approx(1.5)
    clock.hear({}, now=21.0)  # the worker left; a task that never reported compiled nothing
    assert clock.seconds("other", 21.0, "w") == 0.0
    clock.forget("k")
    assert clock.seconds("k", 21.0, "w") == 0.0


@pytest.mark.slow
def test_a_task_that_kills_its_worker_runs_again_with_its_data_and_twice_is_failed(tmp_path):
    # one worker: the task's provided data goes with it, so the worker's death loses none;
    # the engine counts the workers a task killed (each worker notes the task it runs)
    def die(marker: str, times: int, value: dict) -> dict:
        """Kill this worker the first ``times`` calls (counted in ``marker``)."""
        path = Path(marker)
        calls = len(path.read_text().split()) if path.exists() else 0
        with open(path, "a") as fh:
            fh.write(f"{os.getpid()}\n")
        if calls < times:
            os.kill(os.getpid(), signal.SIGKILL)
        return {"v": value["v"]}

    once, always = tmp_path / "once", tmp_path / "always"
    results = {}
    with Engine(jobs=1) as engine:
        engine.provide("stream", {"v": 42})
        for key, marker, times in (("once", once, 1), ("always", always, 9)):
            task = Task(key, die, (str(marker), times, Ref("stream")))
            engine.run([task], lambda t, r: results.setdefault(t.key, r))
    assert results["once"]["v"] == 42, "ran again, with the provided value"
    assert len(once.read_text().split()) == 2
    assert isinstance(results["always"], TaskFailed)
    message = str(results["always"])
    assert message.startswith("always: its worker process died while running it")
    assert "killed by SIGKILL (exit code -9)" in message, message
    assert "2 time(s)" in message, message
    assert len(always.read_text().split()) == 2, "once again, not for ever"
