"""Each solver configured for the test it faces: at every preset, every off-the-shelf
solver's own stopping test implies rmpbench's check, so that it passes the preset's check
(status solved and ‖x − x*‖∞ ≤ success_tol against the verified optimum) on ≥ 99.9 % of the
QPs of the joint-limit streams. The streams' hard QPs are kept whole (the neighbourhood of
step 1215 of five_star_joint5_limit, where the optimum sits on ub₅ = 0.012 with a multiplier
of 1.5e-6: an interior-point gap tolerance of 1e-10 leaves x₅ 4.8e-6 off the bound), the
rest by a stride. HiGHS's QP solver truly fails on some QPs: there the test asserts that
the failure carries HiGHS's own model status and log line, and that the other QPs pass."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench.presets import load_preset
from rmpbench.registry import solve_qp
from rmpbench.status import Status
from rmpbench.stream import SubproblemStream, solve_along, subproblems

PRESETS = ("paper", "high", "tight")
STREAMS = ("five_star_joint5_limit", "four_petals_joint5_limit")
#: every off-the-shelf solver the presets configure (cvxpy's two below, on fewer QPs)
SOLVERS = (
    "osqp", "clarabel", "proxqp", "piqp", "daqp", "quadprog", "scs",
    "daqp-native", "osqp-native", "proxqp-native",
    "daqp-compiled", "osqp-compiled", "quadprog-compiled",
)  # fmt: skip
CVXPY = ("cvxpy-clarabel", "cvxpy-osqp")
#: the share of QPs a solver must pass at its preset
SHARE = 0.999


#: the tolerances that decide "solved", per solver: every preset names each of them
NAMED = {
    "clarabel": ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"),
    "piqp": ("eps_abs", "eps_rel", "check_duality_gap", "eps_duality_gap_abs",
             "eps_duality_gap_rel"),
    "proxqp": ("eps_abs", "eps_rel", "check_duality_gap", "eps_duality_gap_abs",
               "eps_duality_gap_rel"),
    "osqp": ("eps_abs", "eps_rel", "check_dualgap", "polishing"),
    "scs": ("eps_abs", "eps_rel"),
    "daqp": ("primal_tol", "dual_tol"),
    "highs": ("primal_feasibility_tolerance", "dual_feasibility_tolerance",
              "qp_regularization_value"),
}  # fmt: skip
#: registry names configured as each library of NAMED
SAME = {
    "clarabel": ("clarabel", "cvxpy-clarabel"),
    "piqp": ("piqp",),
    "proxqp": ("proxqp", "proxqp-native"),
    "osqp": ("osqp", "osqp-native", "osqp-compiled", "cvxpy-osqp"),
    "scs": ("scs",),
    "daqp": ("daqp", "daqp-native", "daqp-compiled"),
    "highs": ("highs",),
}
#: the gap and feasibility tolerances of the interior-point and proximal methods
GAP = {
    "clarabel": ("tol_gap_abs", "tol_gap_rel", "tol_feas"),
    "piqp": ("eps_abs", "eps_duality_gap_abs"),
    "proxqp": ("eps_abs", "eps_duality_gap_abs"),
}


@pytest.mark.parametrize("preset", PRESETS)
def test_every_tolerance_is_named_and_gaps_follow_the_rule(preset):
    """Each preset names every tolerance of every solver, and the gap and feasibility
    tolerances of the interior-point and proximal methods are ≤ max(kkt_tol², 1e-13), with
    the solver's own timings on (PIQP and ProxQP time themselves only then)."""
    spec = load_preset(preset)
    for library, keys in NAMED.items():
        for solver in SAME[library]:
            missing = [k for k in keys if k not in spec.backends.get(solver, {})]
            assert not missing, f"{preset}: [backends.{solver}] names no {missing}"
    bound = max(spec.kkt_tol**2, 1e-13)
    for library, keys in GAP.items():
        for solver in SAME[library]:
            settings = spec.backends[solver]
            assert all(settings[k] <= bound * (1 + 1e-9) for k in keys), (preset, solver)
            if library != "clarabel":
                assert settings["compute_timings"] is True
                assert settings["check_duality_gap"] is True


def _selection(n: int, stride: int) -> np.ndarray:
    """The first steps, the neighbourhood of step 1215 whole, a stride over the rest."""
    keep = [np.arange(0, 40), np.arange(1180, 1260), np.arange(0, n, stride)]
    return np.unique(np.concatenate(keep))


@pytest.fixture(scope="module")
def streams() -> dict[str, SubproblemStream]:
    return {name: subproblems(name) for name in STREAMS}


def _passed(streams, solver: str, preset: str, stride: int) -> tuple[int, int, list[str]]:
    """(QPs passed, QPs, the first failure's message per stream) over both streams."""
    passed = total = 0
    messages = []
    for s in streams.values():
        sel = _selection(len(s), stride)
        along = solve_along(s, solver, preset, sel=sel, tier="python-api")
        passed += int(np.count_nonzero(along.passed))
        total += sel.size
        messages.append(along.message)
    return passed, total, messages


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("solver", SOLVERS)
def test_solver_passes_its_presets_check_on_the_joint_limit_streams(streams, solver, preset):
    passed, total, messages = _passed(streams, solver, preset, stride=25)
    assert passed >= SHARE * total, (
        f"{solver} at {preset}: {total - passed} of {total} QPs fail: {messages}"
    )


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("solver", CVXPY)
def test_cvxpy_passes_its_presets_check_on_the_hard_qps(streams, solver, preset):
    """cvxpy builds its model on every call (some 10 ms): the hard QPs and a wide stride."""
    passed, total, messages = _passed(streams, solver, preset, stride=500)
    assert passed >= SHARE * total, f"{solver} at {preset}: {messages}"


@pytest.mark.parametrize("preset", PRESETS)
def test_highs_fails_only_where_highs_says_so(streams, preset):
    """HiGHS's QP solver passes ≥ 99 % of the QPs, not 99.9 %: it truly fails on some. On
    step 14 of five_star_joint5_limit it stops with model status "Solve error" ("QP solver
    claims optimality, but with … dual infeasibilities"); on a few others (step 6000, ub₅ =
    3.7e-6) it reports "Optimal" with its log's P-D objective error as large as the
    objective, 2.6e-6 off x*, and rmpbench's check relabels the answer. Every QP it does
    not pass carries HiGHS's model status in its message; every answer it reports solved
    and rmpbench's check keeps passes."""
    spec = load_preset(preset)
    words = []
    for s in streams.values():
        sel = _selection(len(s), 25)
        along = solve_along(s, "highs", preset, sel=sel, tier="python-api")
        solved = along.status == Status.SOLVED
        assert np.all(along.passed[solved]), f"highs at {preset}: a solved answer is off x*"
        assert np.mean(along.passed) >= 0.99
        for k in sel[~along.passed]:
            sol = solve_qp("highs", s.qp(int(k)), preset=preset)
            assert not (sol.solved and np.max(np.abs(sol.x - s.x_ref[k])) <= spec.success_tol)
            assert "highs model status" in sol.message, sol.message
            words.append(sol.message)
    assert any("highs model status 'Solve error': QP solver claims optimality" in w for w in words)
