"""The run's plan: no timed case runs beside a JIT warm-up (numba compiling on the other
core slowed a compiled loop up to 1.9x, docs/cluster.md), so the warm-ups take every
worker first, in the order of the timed cases, and a solver's cases share its warm-up's
fate."""

from __future__ import annotations

from types import SimpleNamespace

from rmpbench.cases import CaseSettings
from rmpbench.engine import Schedule
from rmpbench.run import CaseSet, RunConfig, _plan


def _tasks(tmp_path, scenarios=("four_petals_fast",), solvers=("M4", "dual-newton", "daqp")):
    config = RunConfig(
        scenarios=list(scenarios),
        case_sets=[CaseSet("run", tuple(scenarios), solvers, ())],
        settings=CaseSettings(preset="paper"),
        out=str(tmp_path / "run"),
    )
    engine = SimpleNamespace(workers=lambda: (["timing"], ["other"]), provide=lambda *a: None)
    plan = _plan(config, config.sources())
    return plan(config.cases(), set(), None, engine)


def test_warm_ups_take_both_workers_first_and_no_timed_case_runs_beside_one(tmp_path):
    tasks = _tasks(tmp_path)
    warm = [t.key for t in tasks if t.key.startswith("warmup__")]
    assert warm == ["warmup__M4", "warmup__dual-newton"]  # the order of the timed cases
    for t in (t for t in tasks if t.timed):
        assert set(t.after) == set(warm), t.key
        own = (f"warmup__{t.info.solver}",) if t.info.solver in ("M4", "dual-newton") else ()
        assert t.shares_fate == own, t.key

    schedule = Schedule(tasks)
    placed = schedule.place(timing_slots=1, other_slots=1)
    assert [(t.key, on_timing) for t, on_timing in placed] == [
        ("warmup__M4", False),
        ("warmup__dual-newton", True),
    ]
    for t, on_timing in placed:
        schedule.start(t.key, t, on_timing)
    schedule.collect("warmup__M4", {"row": {}})
    # M4 is compiled, dual-newton still compiling: the free worker takes untimed work only
    assert not any(t.timed for t in schedule._ready())
    schedule.collect("warmup__dual-newton", {"row": {}})
    assert any(t.timed for t in schedule._ready())


def test_solvers_that_share_their_compiled_code_compile_it_once(tmp_path):
    """The six PLPE methods share their state classes, so the closed loop and the stream
    pass numba compiles for one serve all six: the later methods' warm-ups wait for the
    first one's and load its code from the cache; another solver's warm-up waits for none."""
    solvers = ("M4", "dual-newton", "E47", "M6", "daqp")
    tasks = {t.key: t for t in _tasks(tmp_path, solvers=solvers)}
    assert tasks["warmup__M4"].after == ()
    assert tasks["warmup__dual-newton"].after == ()
    assert tasks["warmup__E47"].after == ("warmup__M4",)
    assert tasks["warmup__M6"].after == ("warmup__M4",)

    schedule = Schedule(list(tasks.values()))
    placed = schedule.place(timing_slots=1, other_slots=1)
    assert [t.key for t, _ in placed] == ["warmup__M4", "warmup__dual-newton"]
    for t, on_timing in placed:
        schedule.start(t.key, t, on_timing)
    assert not [t.key for t in schedule._ready() if t.key.startswith("warmup__")]
    schedule.collect("warmup__M4", {"row": {}})
    ready = [t.key for t in schedule._ready() if t.key.startswith("warmup__")]
    assert ready == ["warmup__E47", "warmup__M6"]


def test_the_warm_ups_compile_one_scenario_of_each_qp_class_of_the_run(tmp_path):
    """The cost form's dense H is a specialisation of its own: its warm-up is compiled with
    the others, not in the first timed case of a cost-form scenario."""
    names = ("four_petals_fast", "five_star", "four_petals_cost")
    warm = [t for t in _tasks(tmp_path, names) if t.key.startswith("warmup__")]
    assert len(warm) == 2
    for t in warm:
        scenarios = t.args[0]
        assert [(s.name, s.task.form) for s in scenarios] == [
            ("four_petals_fast", "equality"),
            ("four_petals_cost", "cost"),
        ]
