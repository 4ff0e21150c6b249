"""The engine's recovery from a task the scheduler cancels (e.g. "lost dependencies")."""

from __future__ import annotations

from rmpbench.engine import Engine, Ref, Task, TaskFailed


class _Future:
    def __init__(self, status: str) -> None:
        self.status = status


def _engine() -> Engine:
    engine = Engine.__new__(Engine)  # no cluster: only the bookkeeping is under test
    engine._values = {"stream": {"files": {}}}
    engine._requeued = set()
    return engine


def test_a_cancelled_task_runs_again_once_with_its_provided_data_sent_anew():
    engine = _engine()
    task = Task("xval", dict, (Ref("stream"),))
    futures = {"stream": _Future("finished")}
    needed, finished, reported = {"stream": 1}, {}, []
    inflight = {_Future("cancelled"): (task, True), _Future("pending"): (Task("t", dict), True)}
    again = engine._requeue(inflight, futures, needed, finished, lambda t, r: reported.append(r))
    assert again == [task] and reported == []
    assert "stream" not in futures  # scattered again at the next submit
    assert [t.key for t, _ in inflight.values()] == ["t"]  # the running one is left alone
    # cancelled a second time: recorded as failed, not retried for ever
    inflight = {_Future("cancelled"): (task, True)}
    again = engine._requeue(inflight, futures, needed, finished, lambda t, r: reported.append(r))
    assert again == [] and finished["xval"] is False
    assert len(reported) == 1 and isinstance(reported[0], TaskFailed)
    assert needed["stream"] == 0


def test_a_cancelled_task_whose_computed_input_is_lost_fails():
    engine = _engine()
    task = Task("xval", dict, (Ref("computed"),))
    futures = {"computed": _Future("lost")}
    needed, finished, reported = {"computed": 1}, {}, []
    inflight = {_Future("cancelled"): (task, True)}
    again = engine._requeue(inflight, futures, needed, finished, lambda t, r: reported.append(r))
    assert again == [] and finished["xval"] is False and isinstance(reported[0], TaskFailed)
