"""The run's plan (issue #27, item 2): a solver's timed cases wait for that solver's JIT
warm-up only, so the timing worker starts timing a solver while the other warm-ups compile
on the other cores; the warm-ups come in the order of the timed cases."""

from __future__ import annotations

from types import SimpleNamespace

from rmpbench.cases import CaseSettings
from rmpbench.engine import Schedule
from rmpbench.run import CaseSet, RunConfig, _plan


def _tasks(tmp_path):
    config = RunConfig(
        scenarios=["four_petals_fast"],
        case_sets=[CaseSet("run", ("four_petals_fast",), ("M4", "E47", "daqp"), ())],
        settings=CaseSettings(preset="paper"),
        out=str(tmp_path / "run"),
    )
    engine = SimpleNamespace(workers=lambda: (["timing"], ["other"]), provide=lambda *a: None)
    plan = _plan(config, config.sources())
    return plan(config.cases(), set(), None, engine)


def test_a_timed_case_waits_for_its_own_solvers_warm_up_only(tmp_path):
    tasks = _tasks(tmp_path)
    warm = [t.key for t in tasks if t.key.startswith("warmup__")]
    timed = [t for t in tasks if t.timed]
    first_solvers = list(dict.fromkeys(t.info.solver for t in timed if t.after))
    assert warm == [f"warmup__{s}" for s in first_solvers] == ["warmup__M4", "warmup__E47"]
    for t in timed:
        solver = t.info.solver
        expected = (f"warmup__{solver}",) if solver in ("M4", "E47") else ()
        assert t.after == expected == t.shares_fate, t.key

    # at the start the python-api solver's timed case (no warm-up) takes the timing worker
    # and M4's warm-up the other; once it is done, M4's timed cases are ready while E47's
    # warm-up compiles, and none of E47's is
    schedule = Schedule(tasks)
    placed = schedule.place(timing_slots=1, other_slots=1)
    assert [(t.key, on_timing) for t, on_timing in placed] == [
        ("warmup__M4", False),
        ("track__four_petals_fast__daqp__python-api__r0", True),
    ]
    for t, on_timing in placed:
        schedule.start(t.key, t, on_timing)
    schedule.collect("warmup__M4", {"row": {}})
    placed = schedule.place(timing_slots=0, other_slots=1)
    assert [t.key for t, _ in placed] == ["warmup__E47"]
    ready = {t.info.solver for t in schedule._ready() if t.timed}
    assert "M4" in ready and "E47" not in ready
