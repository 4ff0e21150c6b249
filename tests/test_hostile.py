"""Hostile cases: each test shows one way a run lost, falsified or crashed, found by trying to
break rmpbench as a hostile new user would (issue 19; item numbers are that issue's, "#17.5"
and "#20.8" are items of issues 17 and 20). The next round adds to this module.

The plug-ins are the package tests/hostile_plugins/rmpbench_evil.py, installed into a
temporary site folder with entry points (as tests/test_plugins.py does), or registered
in-process. The scenarios are the issue's recipe: the four-petal path with T = 0.5 s and
size = 0.003 m, run with ``--quick``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rmpbench
from rmpbench.checks import checked_status
from rmpbench.cli import main
from rmpbench.compare import compare_runs, load_run
from rmpbench.merge import merge_runs
from rmpbench.presets import load_preset
from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp
from rmpbench.registry import solve_qp, unregister
from rmpbench.results import write_results
from rmpbench.sample_problems import random_qps, rmp_qps
from rmpbench.scenario import load_scenario, scenario_source, with_changes
from rmpbench.status import Status
from rmpbench.store import Store, StoreError, to_json, write_atomic
from rmpbench.tracking import track

PLUGINS = Path(__file__).parent / "hostile_plugins"


def tiny_toml(folder: Path, name: str = "fps", **changes: str) -> Path:
    """The issue's scenario: four_petals with T = 0.5 s and size = 0.003 m, as a file;
    ``changes`` replace whole lines "KEY = ..." of the [scenario] or [path] table."""
    lines = []
    for line in scenario_source("four_petals").data.decode().splitlines():
        key = line.split("=", 1)[0].strip()
        if key == "T":
            line = "T = 0.5"
        elif key == "size":
            line = "size = 0.003"
        if key in changes:
            line = f"{key} = {changes.pop(key)}"
        lines.append(line)
    assert not changes, f"no such lines: {changes}"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _evil():
    spec = importlib.util.spec_from_file_location("rmpbench_evil", PLUGINS / "rmpbench_evil.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def register_solver():
    """register(solver) for the test, unregistered after it."""
    added: list[str] = []

    def add(solver) -> str:
        rmpbench.register(solver)
        added.append(solver.name)
        return solver.name

    yield add
    for name in added:
        unregister(name)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """A folder on sys.path holding the hostile plug-ins as an installed distribution."""
    root = tmp_path_factory.mktemp("site")
    shutil.copy(PLUGINS / "rmpbench_evil.py", root / "rmpbench_evil.py")
    info = root / "rmpbench_evil-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rmpbench-evil\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[rmpbench.solvers]\n"
        "evil-liar = rmpbench_evil:liar\n"
        "q__daqp = rmpbench_evil:key_separator\n"
        "evil-traversal = rmpbench_evil:traversal\n"
    )
    return root


def _cli(site: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), *sys.path]))
    return subprocess.run(
        [sys.executable, "-m", "rmpbench.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        check=False,
    )


# ------------------------------------------------------------------ names

BAD_SOLVER_NAMES = [
    "q__daqp",  # the key separator (item 1)
    "evil/../../x",  # a relative path (item 15)
    "a\\b",
    "..",
    "x..y",
    ".hidden",
    "",
    "   ",
    " daqp",
    "daqp\n",
    "a\x00b",
    "a\x1b[2Jb",
    "x" * 81,
]


@pytest.mark.parametrize("name", BAD_SOLVER_NAMES)
def test_a_solver_name_that_cannot_be_a_file_name_is_refused(name, register_solver):
    class Named:
        family = "plugin"

        def solve(self, qp, settings, warm_start=None):  # pragma: no cover - never called
            raise AssertionError

    Named.name = name
    with pytest.raises(ValueError, match="solver: the name") as err:
        register_solver(Named())
    from rmpbench.naming import NameRefused

    assert isinstance(err.value, NameRefused)
    assert name not in rmpbench.available_solvers()


@pytest.mark.parametrize("name", ["daqp", "E47", "cvxpy-clarabel", "scipy-slsqp", "my solver"])
def test_ordinary_solver_names_pass(name):
    from rmpbench.naming import check_name

    assert check_name("solver", name) == name


def test_scenario_names_keep_the_separator_but_not_control_characters(tmp_path):
    assert scenario_source(tiny_toml(tmp_path, "p__q")).name == "p__q"
    for bad in ("a\x01b", "   ", ".hidden"):
        with pytest.raises(ValueError, match="cannot be used"):
            scenario_source(tiny_toml(tmp_path, bad))
    from rmpbench.naming import check_scenario_name

    with pytest.raises(ValueError, match="scenario"):
        check_scenario_name("a/b")


_PART = st.text(alphabet="ab_-.", min_size=1, max_size=6)


@settings(max_examples=300, deadline=None)
@given(
    scenarios=st.lists(_PART, min_size=1, max_size=4, unique=True),
    solvers=st.lists(_PART, min_size=1, max_size=4, unique=True),
)
def test_no_two_cases_share_a_key_whatever_the_accepted_names(scenarios, solvers):
    from rmpbench.cases import Case, Kind
    from rmpbench.grid import Point
    from rmpbench.naming import check_name, check_scenario_name

    def accepted(check, names):
        out = []
        for name in names:
            try:
                out.append(check(name))
            except ValueError:
                pass
        return out

    scenarios = accepted(check_scenario_name, scenarios)
    solvers = accepted(lambda n: check_name("solver", n), solvers)
    cases = [Case(Kind.STREAM, s) for s in scenarios]
    cases += [Case(Kind.XVAL, s, v) for s in scenarios for v in solvers]
    cases += [
        Case(Kind.TRACK, s, v, tier, Point(), r)
        for s in scenarios
        for v in solvers
        for tier in ("compiled", "python-api")
        for r in (0, 1)
    ]
    keys = [c.key for c in cases]
    assert len(set(keys)) == len(keys)


def test_plugins_with_refused_names_are_listed_as_not_available(site, tmp_path):
    listing = _cli(site, "list", "solvers")
    assert listing.returncode == 0, listing.stderr[-2000:]
    lines = listing.stdout.splitlines()
    for entry, why in (("q__daqp", "'__'"), ("evil-traversal", "path separator")):
        line = next(x for x in lines if x.startswith(entry))
        assert "not available" in line and why in line, line
    assert any(x.startswith("evil-liar") and "plug-in from rmpbench-evil" in x for x in lines)
    # the reproduction: (p, q__daqp) and (p__q, daqp) would share a key; now the
    # solver is refused before anything runs, and nothing is written
    p, pq = tiny_toml(tmp_path, "p"), tiny_toml(tmp_path, "p__q")
    out = tmp_path / "run"
    run = _cli(site, "run", "--scenarios", f"{p},{pq}", "--solvers", "daqp,q__daqp",
               "--quick", "--jobs", "1", "--out", str(out))  # fmt: skip
    assert run.returncode == 2 and "q__daqp" in run.stderr
    assert not out.exists()


# ------------------------------------------------------ the loop trusts "solved"


def _answers(qp, ref, rng):
    """Right and wrong answers to ``qp``: the verified optimum, a point off Jx = rdot, a
    feasible point that is not optimal (a step along the null space of J, clipped into the
    box, then put back on Jx = rdot), one with NaN."""
    null = np.linalg.svd(qp.J)[2][qp.m :].T
    step = null @ rng.standard_normal(null.shape[1])
    feasible = np.clip(ref.x + 0.1 * step / np.max(np.abs(step)), qp.lb, qp.ub)
    return {
        "optimum": ref.x,
        "off the equality": ref.x + 1e-2 * rng.standard_normal(qp.n),
        "not optimal": feasible,
        "nan": np.full(qp.n, np.nan),
    }


def test_the_step_check_agrees_with_cross_validations_check(rmp_problems):
    """The post-pass of a closed loop (the kernel rmpbench.kkt.answer_residuals and
    verify's verdict) against rmpbench.checks (what cross-validation uses) on right and
    wrong answers, with and without the solver's dual: the same verdict, the constraint
    violation as numpy has it, and the verdict each answer was made for."""
    from rmpbench.kkt import answer_residuals, residual_work
    from rmpbench.verify import _verdict

    rng = np.random.default_rng(3)
    spec = load_preset("high")
    problems = [
        *zip(*rmp_problems, strict=True),
        *((qp, reference_qp(qp)) for qp in random_qps(30)),
    ]
    verdicts = set()
    for qp, ref in problems:
        work = residual_work(qp.n, qp.m)
        for what, x in _answers(qp, ref, rng).items():
            for dual in (None, ref.dual):
                out = np.zeros(5)
                given = np.full(qp.m, np.nan) if dual is None else dual
                arrays = (qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub, x, given)
                answer_residuals(*arrays, dual is not None, work, out)
                if what != "nan":
                    violation = max(qp.equality_residual(x), qp.bound_violation(x))
                    assert out[4] == pytest.approx(violation, rel=1e-12, abs=1e-15), what
                status, _, _ = checked_status(qp, x, Status.SOLVED, spec, dual)
                ours = _verdict(int(Status.SOLVED), out, spec.feasibility_tol, spec.kkt_tol)
                assert ours == int(status), (what, out)
                verdicts.add((what, status))
    # the answers cover every verdict: right ones pass, wrong ones do not
    assert ("optimum", Status.SOLVED) in verdicts
    assert ("off the equality", Status.FAILED) in verdicts
    assert ("not optimal", Status.INACCURATE) in verdicts
    assert all(s != Status.SOLVED for w, s in verdicts if w != "optimum")


def _zero_is_right(sc) -> np.ndarray:
    """Per step of a loop that never moves from θ(0): whether x = 0 passes
    rmpbench.checks on that step's QP, built here from eqs. (9)-(13) at θ = θ(0) (c = 0,
    J = 𝒥(θ(0)), rdot = ṙ_d(t_k) with κ = 0, the bounds of eq. (10))."""
    from rmpbench.tracking import reference_arrays

    rb, spec = sc.robot, load_preset("paper")
    assert sc.kappa == 0.0
    _, _, rdot_d = reference_arrays(sc)
    lb = np.maximum(rb.qd_min, sc.nu * (rb.q_min - rb.q0))
    ub = np.minimum(rb.qd_max, sc.nu * (rb.q_max - rb.q0))
    J = rb.jacobian(rb.q0)
    zero = np.zeros(rb.n)
    out = []
    for k in range(sc.steps):
        qp = make_qp(np.eye(rb.n), zero, J, rdot_d[k], lb, ub)
        out.append(checked_status(qp, zero, Status.SOLVED, spec)[0] == Status.SOLVED)
    return np.array(out)


def test_a_compiled_loop_that_lies_is_failed_step_by_step(tmp_path):
    """E47 with tol = 1e3 stops before its first iteration: x = 0 (its start) "solved" on
    every step. Each step on which x = 0 is not the answer must come out failed."""
    sc = load_scenario(tiny_toml(tmp_path))
    honest = track(sc, "daqp-compiled")
    assert not honest.failed and honest.n_failed_steps == 0
    liar = track(sc, "E47", tol=1e3)
    assert np.all(liar.theta_dot == 0.0)  # it did lie: the loop acted on x = 0
    assert liar.failed and "reported solved, but" in liar.message
    right = _zero_is_right(sc)
    assert 0 < np.count_nonzero(right) < 5  # at rest on the first steps only
    np.testing.assert_array_equal(liar.status == Status.SOLVED, right)


def test_a_python_api_liar_is_failed_and_never_crowned(tmp_path, register_solver):
    name = register_solver(_evil().Liar())
    sc = load_scenario(tiny_toml(tmp_path))
    tr = track(sc, name)
    assert tr.tier == "python-api" and tr.failed and "reported solved, but" in tr.message
    np.testing.assert_array_equal(tr.status == Status.SOLVED, _zero_is_right(sc))
    assert not track(sc, "daqp").failed


@pytest.mark.slow
def test_the_overview_does_not_crown_a_liar(site, tmp_path):
    out = tmp_path / "run"
    args = ["--solvers", "daqp,evil-liar", "--quick", "--no-front", "--jobs", "1"]
    run = _cli(site, "run", "--scenarios", str(tiny_toml(tmp_path)), *args, "--out", str(out))
    assert run.returncode == 0, run.stderr[-3000:]
    tracking = pd.read_csv(out / "results" / "tracking.csv").set_index("solver")
    assert tracking.loc["evil-liar", "status"] == "failed"
    assert tracking.loc["evil-liar", "failed_steps"] > 0
    assert tracking.loc["daqp", "status"] == "ok"
    report = (out / "report.md").read_text()
    line = next(x for x in report.splitlines() if x.startswith("- **python-api**"))
    assert "the fastest is `daqp`" in line and "Not ranked: `evil-liar`" in line, line


# ------------------------------------------------- compare's regressions


def _cases() -> dict[str, pd.DataFrame]:
    """The cases of a made-up run (what a run is read from), its closed loops and its
    cross-validations: E47 (compiled and python-api), daqp (python-api, with its own clock:
    the solver-internal tier) and cvxpy-osqp (the stream only), on scenarios s and t."""
    track, xval = [], []
    for sc in ("s", "t"):
        for solver, tier, secs in (
            ("E47", "compiled", 0.01),
            ("E47", "python-api", 1.0),
            ("daqp", "python-api", 1.2),
        ):
            internal = {"internal_total": 0.3, "clock": "solver"} if solver == "daqp" else {}
            track.append(
                {
                    "kind": "track",
                    "scenario": sc,
                    "solver": solver,
                    "tier": tier,
                    "point": "",
                    "repeat": 0,
                    "status": "ok",
                    "total_time": secs,
                    "steps": 500,
                    "drift_norm": 1e-3,
                    "max_position_error": 2e-3,
                    "host": "h",
                    "cpu": "cpu",
                    **internal,
                }
            )
        for solver, tier, rate, err in (
            ("E47", "compiled", 0.95, 2e-4),
            ("daqp", "python-api", 1.0, 1e-15),
            ("cvxpy-osqp", "python-api", 1.0, 1e-9),
        ):
            xval.append(
                {
                    "kind": "xval",
                    "scenario": sc,
                    "solver": solver,
                    "tier": tier,
                    "point": "",
                    "status": "ok",
                    "success_rate": rate,
                    "x_error_worst": err,
                    "host": "h",
                    "cpu": "cpu",
                }
            )
    return {"track": pd.DataFrame(track), "xval": pd.DataFrame(xval)}


def _made_up_run(folder: Path, cases: dict[str, pd.DataFrame]) -> Path:
    write_results(folder, {"cases": pd.concat(cases.values(), ignore_index=True)})
    return folder


def _compare(tmp_path, change) -> pd.DataFrame:
    a = _made_up_run(tmp_path / "a", _cases())
    cases = _cases()
    change(cases)
    b = _made_up_run(tmp_path / "b", cases)
    return compare_runs(load_run(a), load_run(b)).set_index(["scenario", "solver", "tier"])


def test_the_same_tables_are_no_regression(tmp_path):
    table = _compare(tmp_path, lambda t: None)
    assert not table.regression.any(), table["flags"].tolist()
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--fail-on-regression"]) == 0


def test_a_solver_missing_from_b_is_a_regression(tmp_path, capsys):
    def drop_e47(t):
        for name in t:
            t[name] = t[name][t[name].solver != "E47"]

    table = _compare(tmp_path, drop_e47)
    e47 = table.xs("E47", level="solver")
    assert len(e47) == 4 and e47.regression.all()
    assert e47["flags"].str.contains("missing in B!", regex=False).all()
    assert not table.drop(index="E47", level="solver").regression.any()
    args = ["compare", str(tmp_path / "a"), str(tmp_path / "b")]
    assert main([*args, "--fail-on-regression"]) == 1
    assert "B lacks every row of solver(s) E47" in capsys.readouterr().out


def test_a_scenario_or_one_case_missing_from_b_is_a_regression(tmp_path):
    def drop(t):
        t["track"] = t["track"][t["track"].scenario != "t"]
        t["xval"] = t["xval"][t["xval"].scenario != "t"]
        keep = ~((t["track"].solver == "E47") & (t["track"].tier == "python-api"))
        t["track"] = t["track"][keep]

    table = _compare(tmp_path, drop)
    assert table.xs("t", level="scenario").regression.all()
    assert table.loc[("s", "E47", "python-api"), "regression"]
    assert not table.loc[("s", "E47", "compiled"), "regression"]


def test_a_cross_validation_that_ended_in_error_is_a_regression(tmp_path):
    def error(t):
        xv = t["xval"]
        sel = (xv.scenario == "s") & (xv.solver == "daqp")
        xv.loc[sel, "status"] = "error"
        xv.loc[sel, ["success_rate", "x_error_worst"]] = np.nan

    table = _compare(tmp_path, error)
    row = table.loc[("s", "daqp", "python-api")]
    assert row.regression
    assert "success 1→NaN!" in row["flags"] and "xval status ok→error!" in row["flags"]


def test_a_stream_only_solver_is_compared_too(tmp_path):
    def worse(t):
        t["xval"].loc[t["xval"].solver == "cvxpy-osqp", "success_rate"] = 0.5

    table = _compare(tmp_path, worse)
    rows = table.xs("cvxpy-osqp", level="solver")
    assert len(rows) == 2 and rows.regression.all()
    assert rows["flags"].str.contains("success 1→0.5!", regex=False).all()


def test_a_rise_in_worst_error_or_a_drop_in_success_is_a_regression(tmp_path):
    def worse(t):
        xv = t["xval"]
        xv.loc[(xv.scenario == "s") & (xv.solver == "E47"), "x_error_worst"] = 2e-3
        xv.loc[(xv.scenario == "t") & (xv.solver == "E47"), "success_rate"] = 0.9
        xv.loc[(xv.scenario == "t") & (xv.solver == "daqp"), "x_error_worst"] = np.inf

    table = _compare(tmp_path, worse)
    s_e47 = table.loc[("s", "E47", "compiled")]
    assert s_e47.regression and "x_error_worst ×10.00!" in s_e47["flags"]
    t_e47 = table.loc[("t", "E47", "compiled")]
    assert t_e47.regression and "success 0.95→0.9!" in t_e47["flags"]
    assert table.loc[("t", "daqp", "python-api"), "regression"]
    assert not table.loc[("s", "daqp", "python-api"), "regression"]


def test_a_solver_only_in_b_is_flagged_not_a_regression(tmp_path):
    def more(t):
        extra = t["xval"][t["xval"].solver == "daqp"].assign(solver="osqp")
        t["xval"] = pd.concat([t["xval"], extra], ignore_index=True)

    table = _compare(tmp_path, more)
    osqp = table.xs("osqp", level="solver")
    assert (osqp["flags"] == "only in B").all() and not osqp.regression.any()


# ------------------------------------------------------------- a refused merge


def _fake_store(folder: Path, settings: dict, keys: list[str], host: str = "h") -> Path:
    store = Store(folder)
    fp = store.open(settings, config={"scenarios": []}, environment={"cpu": "cpu"})
    try:
        for key in keys:
            row = {"key": key, "kind": "track", "status": "ok", "host": host, "fingerprint": fp}
            store.write_case(row, {f"steps/{key}.npz": {"x": np.arange(3.0)}})
    finally:
        store.close()
    return folder


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_a_merge_refused_half_way_leaves_out_as_it_was(tmp_path):
    settings = {"preset": "paper", "solvers": ["E47"]}
    good = _fake_store(
        tmp_path / "good", settings, [f"track__s__E47__compiled__r{i}" for i in range(11)]
    )
    bad = _fake_store(tmp_path / "bad", settings, ["track__t__E47__compiled__r0"])
    # one record of another fingerprint, with its arrays, in an otherwise good source
    rec = json.loads((bad / "cases" / "track__t__E47__compiled__r0.json").read_text())
    rec.update(key="track__t__E47__compiled__r1", fingerprint="0123456789abcdef")
    write_atomic(bad / "cases" / "track__t__E47__compiled__r1.json", to_json(rec).encode())
    out = tmp_path / "out"
    with pytest.raises(StoreError, match="another fingerprint"):
        merge_runs(out, [good, bad])
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "good"]  # no partial folder
    # into an existing OUT: the refusal leaves it byte for byte
    merge_runs(out, [good])
    before = _tree(out)
    assert len([k for k in before if k.startswith("cases/")]) == 11
    assert main(["merge", str(out), str(good), str(bad)]) == 2
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "good", "out"]


def test_a_merge_into_an_existing_out_adds_to_it(tmp_path):
    settings = {"preset": "paper"}
    one = _fake_store(tmp_path / "one", settings, ["track__s__E47__compiled__r0"])
    two = _fake_store(tmp_path / "two", settings, ["track__s__E47__compiled__r0"], host="h2")
    out = tmp_path / "out"
    merge_runs(out, [one])
    counts = merge_runs(out, [two])
    assert counts["other_host"] == 1
    names = sorted(p.name for p in (out / "cases").glob("*.json"))
    assert names == ["track__s__E47__compiled__r0.json", "track__s__E47__compiled__r0@h2.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one", "out", "two"]


# ---------------------------------------------------------- the number of steps


def test_a_scenario_with_too_many_steps_is_refused_naming_t_tau_and_the_limit(tmp_path, capsys):
    huge = tiny_toml(tmp_path, "huge", T="1e6")
    with pytest.raises(ValueError) as err:
        load_scenario(huge)
    text = str(err.value)
    assert "T = 1e+06 s" in text and "tau = 0.001 s" in text
    assert "1,000,000" in text and "max_steps" in text and str(huge) in text
    out = tmp_path / "run"
    assert main(["run", "--scenarios", str(huge), "--quick", "--out", str(out)]) == 2
    assert "max_steps" in capsys.readouterr().err and not out.exists()
    with pytest.raises(ValueError, match="max_steps"):
        with_changes(load_scenario(tiny_toml(tmp_path)), T=2e3)


def test_the_limit_is_overridden_in_the_scenario_file(tmp_path):
    text = tiny_toml(tmp_path, "long", T="2000.0").read_text()
    path = tmp_path / "long.toml"
    with pytest.raises(ValueError, match="max_steps"):
        load_scenario(path)
    path.write_text(text.replace("[scenario]\n", "[scenario]\nmax_steps = 3000000\n"))
    sc = load_scenario(path)
    assert sc.steps == 2_000_000 and sc.max_steps == 3_000_000
    path.write_text(text.replace("[scenario]\n", "[scenario]\nmax_steps = 'lots'\n"))
    with pytest.raises(ValueError, match="max_steps must be an integer"):
        load_scenario(path)


# ------------------------------------------------------------ a tiny run, shared below


#: The tiny run is the main set alone: its subjects are names, folders and workers.
TINY_RUN_PARTS = ["--no-front", "--no-paper"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A ``--quick`` run of the issue's tiny scenario under a name that is HTML
    (item 27), with daqp."""
    root = tmp_path_factory.mktemp("tiny")
    scenario = tiny_toml(root, "<img src=x onerror=alert(1)>")
    out = root / "run"
    args = ["run", "--scenarios", str(scenario), "--solvers", "daqp", "--quick", "--jobs", "1"]
    assert main([*args, *TINY_RUN_PARTS, "--out", str(out)]) == 0
    return out


# -------------------------------------------------------- sweep folders


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sweep")
    out = root / "sweep"
    args = ["sweep", "--scenarios", str(tiny_toml(root)), "--solvers", "daqp", "--grid",
            "lam=0,2", "--jobs", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    return out


def test_report_rebuilds_an_interrupted_sweeps_table(tiny_sweep, tmp_path, capsys):
    folder = tmp_path / "sweep"
    shutil.copytree(tiny_sweep, folder)
    before = pd.read_parquet(folder / "results" / "sweep.parquet")
    for name in ("sweep.parquet", "sweep.csv"):
        (folder / "results" / name).unlink()  # as after an interruption
    assert main(["report", str(folder)]) == 0
    assert "sweep.parquet" in capsys.readouterr().out
    after = pd.read_parquet(folder / "results" / "sweep.parquet")
    assert len(after) == 2 and sorted(after["lam"]) == [0.0, 2.0]
    cols = ["lam", "drift_norm", "max_position_error", "status"]
    pd.testing.assert_frame_equal(after[cols], before[cols])


def test_merge_of_sweep_folders_writes_the_sweep_table(tiny_sweep, tmp_path):
    out = tmp_path / "merged"
    assert main(["merge", str(out), str(tiny_sweep)]) == 0
    table = pd.read_parquet(out / "results" / "sweep.parquet")
    assert len(table) == 2 and set(table["solver"]) == {"daqp"}


# ------------------------------------------------------- wrong-typed records


def test_a_record_with_wrong_typed_fields_is_unreadable_and_run_again(tiny_run, tmp_path, capsys):
    folder = tmp_path / "run"
    shutil.copytree(tiny_run, folder)
    rec = next((folder / "cases").glob("xval__*.json"))
    row = json.loads(rec.read_text())
    key = row["key"]
    row.update(status=5, success_rate="high")
    rec.write_text(json.dumps(row))
    store = Store(folder)
    with pytest.warns(UserWarning, match="field 'status' must be a string"):
        done = store.done_keys()
    assert key not in done  # --resume runs it again
    assert main(["report", str(folder)]) == 0
    err = capsys.readouterr().err
    assert str(rec) in err and "treated as missing" in err
    for field, value in (("success_rate", "high"), ("files", ["../../etc/passwd"])):
        row = json.loads((tiny_run / "cases" / rec.name).read_text())
        row[field] = value
        rec.write_text(json.dumps(row))
        with pytest.warns(UserWarning, match=field):
            assert key not in store.done_keys()


# ------------------------------------------------------ NaN and short answers


def test_nan_or_short_answers_are_failed_naming_the_solver(tmp_path, register_solver):
    evil = _evil()
    qp = rmp_qps(1)[0]
    for solver, problem in ((evil.NanAnswer(), "NaN"), (evil.ShortAnswer(), "shape (5,)")):
        name = register_solver(solver)
        sol = solve_qp(name, qp)
        assert sol.status == Status.FAILED and sol.x is None
        assert f"solver {name!r} returned" in sol.message and problem in sol.message
        tr = track(load_scenario(tiny_toml(tmp_path)), name)
        assert tr.failed and np.all(tr.theta_dot == 0.0) and np.all(np.isfinite(tr.theta))
        assert name in tr.message and problem in tr.message and "warm_start" not in tr.message


# ------------------------------------------------ scenario messages


def test_a_wrong_type_names_its_key_and_a_folder_is_not_missing(tmp_path):
    big = tiny_toml(tmp_path, "big", size='"big"')
    with pytest.raises(ValueError, match=r"\[path\] size must be a number, got 'big'"):
        load_scenario(big)
    folder = tmp_path / "dir.toml"
    folder.mkdir()
    with pytest.raises(ValueError, match="is a folder, not a scenario file"):
        load_scenario(folder)
    (tmp_path / "mine").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        load_scenario(tmp_path / "mine")


# ------------------------------------------------------ compare into read-only B


def test_compare_says_so_when_it_cannot_write(tiny_run, capsys, monkeypatch):
    target = tiny_run / "compare.md"
    real = Path.write_text

    def refuse(self, *args, **kwargs):
        if self == target:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", refuse)
    assert main(["compare", str(tiny_run), str(tiny_run)]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip().splitlines()[-1] != str(target)
    assert f"{target} was not written" in captured.err
    assert not target.exists()


# ------------------------------------------------------ export into a run folder


def test_export_into_a_run_folder_does_not_call_its_tables_qpbenchmark_results(tiny_run, tmp_path):
    from rmpbench.export import export_streams

    folder = tmp_path / "run"
    shutil.copytree(tiny_run, folder)
    scenario = tiny_toml(tmp_path)
    before = _tree(folder)
    with pytest.raises(ValueError, match="is the folder of a run or sweep"):  # #28 item 22
        export_streams([str(scenario)], folder, stride=5, quick=True)
    assert _tree(folder) == before
    target = folder / "qpbenchmark"  # a folder of its own, as the message advises
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        export_streams([str(scenario)], target, stride=5, quick=True)
    assert (folder / "results" / "timing.csv").is_file()  # the run's tables left alone
    (target / "results" / "rmp_streams.csv").write_text("problem,solver\n")
    with pytest.warns(UserWarning, match="earlier qpbenchmark run of this test set"):
        export_streams([str(scenario)], target, stride=5, quick=True)


# ---------------------------------------------- the console's workers table


def test_the_workers_table_after_a_resume_that_ran_cases(tiny_run, tmp_path, capsys):
    folder = tmp_path / "run"
    shutil.copytree(tiny_run, folder)
    config = json.loads((folder / "config.json").read_text())
    scenario = next(iter(config["scenario_files"].values()))
    (next((folder / "cases").glob("xval__*.json"))).unlink()
    args = ["run", "--scenarios", scenario, "--solvers", "daqp", "--quick", "--jobs", "1"]
    assert main([*args, *TINY_RUN_PARTS, "--out", str(folder), "--resume"]) == 0
    out = capsys.readouterr().out
    table = out.split("workers (JIT: seconds numba spent compiling):", 1)[1]
    rows = [line for line in table.splitlines() if line.startswith("| ") and "pid" in line]
    workers = pd.read_csv(folder / "results" / "workers.csv")
    assert len(rows) == len(workers) == 2  # the first run's worker and the resume's
    assert sum(int(r.split("|")[3]) for r in rows) == workers["cases"].sum()


# -------------------------------------------------- names in report.md


def test_report_md_shows_an_html_name_as_text_and_keeps_its_figures(tiny_run):
    from urllib.parse import unquote

    from markdown_it import MarkdownIt

    text = (tiny_run / "report.md").read_text()
    html = MarkdownIt("commonmark").enable("table").render(text)
    assert "<img src=x" not in html  # shown as text, never as an element
    assert "&lt;img src=x onerror=alert(1)&gt;" in html
    images = [line for line in text.splitlines() if line.startswith("![")]
    assert any("errors_" in line for line in images)
    for line in images:
        target = unquote(line.split("](", 1)[1].rstrip(")"))
        assert (tiny_run / target).is_file(), line
    page = (tiny_run / "report.html").read_text()
    assert page.count('<img src="data:') == len(images)
    assert "missing figure" not in page


# ----------------------------------------------------------- export's templates


def test_export_renders_its_files_from_the_packaged_templates(tmp_path):
    from rmpbench import export

    templates = Path(export.__file__).parent / "templates"
    assert (templates / "rmp_streams.py.j2").is_file()
    assert (templates / "export_readme.md.j2").is_file()
    path = export.export_streams([str(tiny_toml(tmp_path))], tmp_path / "x", stride=5)
    source = path.read_text()
    compile(source, str(path), "exec")  # valid Python
    assert 'SCENARIOS = ("fps",)' in source and "STRIDE = 5" in source
    readme = (path.parent / "README.md").read_text()
    assert "{{" not in readme and "{{" not in source
    assert "`optima.parquet` (Parquet)" in readme
