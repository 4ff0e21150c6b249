"""bench.md's tables from a bench result: ratios within a tier and only among accurate
answers, the targets against their limits, the front, and the committed reference bench."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rmpbench.report.bench import front_table, loop_table, render_bench, stream_table, targets

BENCH = Path(__file__).resolve().parent.parent / "reports" / "reference" / "bench" / "bench.json"


def _ns(median: float) -> dict[str, float]:
    return {"median": median, "p50": median, "p99": 2 * median, "max": 3 * median}


def _stream_row(solver, ns, passed=1.0, tier="compiled", start="warm", stream="s", err=1e-16):
    return {"stream": stream, "solver": solver, "tier": tier, "start": start, "problems": 100,
            "capped": False, "solved": 1.0, "passed": passed, "worst_x_error": err,
            "p99_x_error": err, "iterations_mean": 1.0, "ns_per_qp": _ns(ns)}  # fmt: skip


def _loop_row(solver, ns, tier="compiled", failed=0, scenario="s"):
    return {"scenario": scenario, "solver": solver, "tier": tier, "steps": 100,
            "failed_steps": failed, "ns_per_step": _ns(ns), "solve_latency_ns": _ns(ns / 2),
            "iterations_mean": 1.0}  # fmt: skip


def test_a_fast_inaccurate_solver_is_not_the_yardstick_of_the_stream_ratios():
    rows = [
        _stream_row("fast-but-wrong", 100, passed=0.76),
        _stream_row("exact", 300),
        _stream_row("slower", 600),
        _stream_row("api", 9000, tier="python-api"),
        _stream_row("exact", 400, start="cold"),
    ]
    table = stream_table(rows, "s").set_index(["tier", "start", "solver"])
    warm = table.loc[("compiled", "warm")]
    assert warm.loc["exact", "× fastest in tier"] == "1"
    assert warm.loc["slower", "× fastest in tier"] == "2"
    assert warm.loc["fast-but-wrong", "× fastest in tier"] == "not ranked (76% within tol)"
    assert list(warm.index) == ["exact", "slower", "fast-but-wrong"]  # ranked ones first
    # tiers and starts are ranked apart
    assert table.loc[("python-api", "warm", "api"), "× fastest in tier"] == "1"
    assert table.loc[("compiled", "cold", "exact"), "× fastest in tier"] == "1"


def test_loops_rank_only_clean_loops_of_accurate_solvers():
    rows = [
        _loop_row("fast-but-wrong", 100),
        _loop_row("failing", 150, failed=3),
        _loop_row("exact", 500),
        _loop_row("slower", 1500),
    ]
    accuracy = {("fast-but-wrong", "compiled"): 0.5, ("exact", "compiled"): 1.0}
    table = loop_table(rows, "s", accuracy).set_index("solver")
    assert table.loc["exact", "× fastest in tier"] == "1"
    assert table.loc["slower", "× fastest in tier"] == "3"
    assert table.loc["failing", "× fastest in tier"] == "not ranked (failed steps)"
    assert table.loc["fast-but-wrong", "× fastest in tier"] == "not ranked (50% within tol)"


def _result(fixed_ns: float, e47_ns: float, structured_ns: float) -> dict:
    return {
        "streams": [{"name": "s", "problems": 100, "tau": 0.001}],
        "stream_rows": [
            _stream_row("daqp-compiled", 300),
            _stream_row("dual-newton", structured_ns),
        ],
        "loop_rows": [_loop_row("daqp-compiled", 450), _loop_row("dual-newton", 200)],
        "fixed_cost_ns": {"median": fixed_ns},
        "ns_per_iteration": [{"method": "E47", "ns_per_iteration": e47_ns}],
    }


LIMITS = {"daqp_loop_overhead_ns": 200, "fixed_cost_ns": 200, "e47_ns_per_iteration": 60,
          "structured_qp_ratio": 0.4, "structured_loop_ratio": 0.6,
          "structured_worst_error": 1e-13}  # fmt: skip


def test_targets_are_met_below_their_limits_and_missed_above():
    met = targets(_result(fixed_ns=150, e47_ns=55, structured_ns=90), LIMITS).set_index("target")
    missed = targets(_result(fixed_ns=250, e47_ns=70, structured_ns=150), LIMITS)
    missed = missed.set_index("target")
    fixed = next(t for t in met.index if t.startswith("fixed cost"))
    assert met.loc[fixed, "measured"] == "150 ns" and met.loc[fixed, "met"] == "yes"
    assert missed.loc[fixed, "met"] == "no"
    e47 = next(t for t in met.index if t.startswith("E47"))
    assert (met.loc[e47, "met"], missed.loc[e47, "met"]) == ("yes", "no")
    qp = "dual-newton warm ns/QP ≤ 0.4× daqp-compiled's (s)"
    assert met.loc[qp, "measured"] == "0.30×" and met.loc[qp, "met"] == "yes"
    assert missed.loc[qp, "measured"] == "0.50×" and missed.loc[qp, "met"] == "no"
    loop = "dual-newton closed loop ≤ 0.6× daqp-compiled's"
    assert met.loc[loop, "measured"] == "0.44×" and met.loc[loop, "met"] == "yes"
    # 450 ns per step against 300 + 200 ns
    daqp = next(t for t in met.index if t.startswith("daqp-compiled closed loop"))
    assert met.loc[daqp, "limit"] == "500 ns" and met.loc[daqp, "met"] == "yes"


def test_the_bench_front_keeps_the_points_no_other_beats():
    rows = []
    for solver, point, ns, err in (
        ("E47", "tol=0.01", 100, 1e-2),
        ("E47", "tol=1e-06", 300, 1e-6),
        ("E47", "tol=1e-10", 900, 1e-10),
        ("M6", "tol=1e-06", 400, 1e-6),  # slower than E47 at the same error
        ("daqp-compiled", "", 350, 1e-16),  # exact and faster than E47 at 1e-10
    ):
        rows.append({**_stream_row(solver, ns, err=err), "point": point})
    table = front_table(rows).set_index(["solver", "setting"])
    on = set(table[table["on front"]].index)
    assert on == {("E47", "tol=0.01"), ("E47", "tol=1e-06"), ("daqp-compiled", "preset high")}


@pytest.fixture(scope="module")
def committed():
    assert BENCH.is_file(), "the reference bench (reports/reference/bench/bench.json) is missing"
    return json.loads(BENCH.read_text())


def test_the_committed_bench_renders_every_stream_and_section(committed):
    md = render_bench(committed)
    assert committed["streams"], "the committed bench has no streams"
    for s in committed["streams"]:
        assert f"## Stream `{s['name']}`: per-QP solve" in md
        assert f"### `{s['name']}`: closed loop" in md
    for heading in ("## Targets", "## Fixed cost", "## Batch", "## Scaling", "## Start-up"):
        assert heading in md


def _abi(null_c: float, example: float | None = 150.0) -> dict:
    ns = {"null C": null_c, "null numba": 10.0, "dual-newton": 100.0}
    if example is not None:
        ns["example C"] = example
    abi = {"stream": "s", "problems": 100, "rows": {k: k for k in ns}, "compiler": "cc",
           "repeats": 3, "ns_per_qp": ns, "solved": dict.fromkeys(ns, 1.0), "note": "",
           "overhead_ns": null_c - 10.0}  # fmt: skip
    if example is not None:
        abi["example_ratio"] = example / 100.0
        abi["example_max_x_difference"] = 1e-15
    return abi


def test_the_abi_row_reports_the_overhead_and_the_example_against_its_limits():
    limits = {**LIMITS, "abi_overhead_ns": 25, "example_c_ratio": 1.5}
    met = targets({**_result(150, 55, 90), "abi": _abi(30.0, 140.0)}, limits).set_index("target")
    missed = targets({**_result(150, 55, 90), "abi": _abi(40.0, 160.0)}, limits)
    missed = missed.set_index("target")
    abi = "C ABI per call ≤ the null kernel + 25 ns (null C solver)"
    assert (met.loc[abi, "measured"], met.loc[abi, "met"]) == ("20.0 ns", "yes")
    assert (missed.loc[abi, "measured"], missed.loc[abi, "met"]) == ("30.0 ns", "no")
    example = "example C solver ns/QP ≤ 1.5× dual-newton's"
    assert (met.loc[example, "measured"], met.loc[example, "met"]) == ("1.40×", "yes")
    assert missed.loc[example, "met"] == "no"
    md = render_bench({**_committed_like(), "abi": _abi(30.0, 140.0)})
    assert "**ABI overhead per call: 20.0 ns**" in md and "1.40× dual-newton's time" in md


def test_without_a_c_compiler_the_abi_row_says_so():
    no_cc = {"stream": "s", "problems": 100, "rows": {}, "note": "no C compiler (cc or gcc) on "
             "PATH: the C ABI was not measured"}  # fmt: skip
    md = render_bench({**_committed_like(), "abi": no_cc})
    assert "Not measured: no C compiler (cc or gcc) on PATH" in md
    assert not any(t.startswith("C ABI") for t in targets({**_result(150, 55, 90), "abi": no_cc},
                                                           LIMITS)["target"])  # fmt: skip


def test_the_abi_measurement_builds_and_times_the_null_solver(monkeypatch):
    from rmpbench.bench import abi
    from rmpbench.scenario import load_scenario
    from rmpbench.stream import subproblems

    if abi.compiler() is None:
        pytest.skip("no C compiler: the row says so (test above)")
    # the example's source of this checkout (an installed rmpbench, as tox's, has none)
    source = Path(__file__).resolve().parents[1] / "examples" / "c_solver" / "dual_newton.c"
    monkeypatch.setattr(abi, "EXAMPLE_SOURCE", source)
    result = abi.abi_overhead(subproblems(load_scenario("four_petals"), max_steps=200), 1)
    assert result["solved"] == dict.fromkeys(abi.ROWS, 1.0)
    assert set(result["ns_per_qp"]) == set(abi.ROWS) and result["note"] == ""
    assert result["example_max_x_difference"] <= 1e-12  # the C port gives dual-newton's x
    monkeypatch.setattr(abi, "EXAMPLE_SOURCE", source.with_name("absent.c"))
    without = abi.abi_overhead(subproblems(load_scenario("four_petals"), max_steps=5), 1)
    assert "example C" not in without["ns_per_qp"] and "not measured" in without["note"]
    monkeypatch.setattr(abi, "compiler", lambda: None)
    missing = abi.abi_overhead(subproblems(load_scenario("four_petals"), max_steps=5), 1)
    assert "ns_per_qp" not in missing and "no C compiler" in missing["note"]


def _committed_like() -> dict:
    """The committed reference bench (every section render_bench needs)."""
    return json.loads(BENCH.read_text())


def test_the_start_up_table_has_a_row_per_solver_with_its_cold_wall_cpu_and_cached_seconds():
    from rmpbench.report.bench import _bench_startup

    run = {"process_s": 50.0, "import_s": 1.0, "first_solve_E47_s": 9.0}
    jit = {
        "solvers": ["E47", "daqp-compiled"],
        "first_run": {
            **run,
            "first_track_s": {"E47": 30.0, "daqp-compiled": 12.5},
            "first_track_cpu_s": {"E47": 29.0, "daqp-compiled": 11.25},
        },
        "cached_run": {
            "process_s": 2.0,
            "import_s": 0.9,
            "first_solve_E47_s": 0.02,
            "first_track_s": {"E47": 0.5, "daqp-compiled": 0.25},
        },
    }
    rows = {line.split("|")[1].strip(): line for line in _bench_startup(jit) if "|" in line}
    cells = [c.strip() for c in rows["first closed loop, daqp-compiled"].split("|")[2:5]]
    assert cells == ["12.50", "11.2", "0.25"]
    del jit["first_run"]["first_track_cpu_s"]  # a bench.json of before the CPU seconds
    rows = {line.split("|")[1].strip(): line for line in _bench_startup(jit) if "|" in line}
    assert [c.strip() for c in rows["first closed loop, E47"].split("|")[2:5]] == [
        "30.00",
        "–",
        "0.50",
    ]


def test_a_start_up_study_that_failed_is_a_line_of_the_bench_not_its_end():
    """A fresh process that exits with an error (e.g. a solver it cannot see) leaves the bench
    a 'Not measured' line with the process's last message, not a traceback."""
    from rmpbench.report.bench import _bench_startup

    run = {"process_s": 1.0, "error": "exit status 1: KeyError: 'mine'"}
    lines = _bench_startup({"solvers": ["E47"], "first_run": run, "cached_run": dict(run)})
    text = "\n".join(lines)
    assert "Not measured: first_run: exit status 1: KeyError: 'mine'" in text
    assert "|" not in text  # no table of figures that were not measured
