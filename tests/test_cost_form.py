"""The differential-IK ("cost") form of the task: H = JᵀWJ + damping·I, c = −JᵀWṙ +
λ(θ − θ(0)), no equality rows, in every tier."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rmpbench.compiled.bundles import robot_bundle, scheme_bundle, step_buffers
from rmpbench.data import data_dir
from rmpbench.errors import ConfigError, NotApplicable
from rmpbench.presets import load_preset
from rmpbench.problem import QP
from rmpbench.reference import reference_qp
from rmpbench.registry import available_solvers, get_solver
from rmpbench.report.overview import ranking_table, sentences
from rmpbench.scenario import load_scenario
from rmpbench.scheme import build_step
from rmpbench.status import Status
from rmpbench.stream import solve_along, subproblems
from rmpbench.tracking import reference_arrays, track
from rmpbench.verdict import verdict

qpsolvers = pytest.importorskip("qpsolvers")

#: QPs of the short path every cross-check runs on (steps 0..STEPS−1 of the fast path).
STEPS = 200
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "scenarios"
TASK = '[task]\nform = "cost"\nweight = {weight}\ndamping = {damping}\n\n'


#: Velocity limits [rad/s] that the cost form's answers reach on the first steps (at 1.5 no
#: bound is active there): joints 1 and 3 at ±0.015.
SLOW = (
    "qd_max = [0.015, 1.5, 0.015, 1.5, 1.5, 1.5]\n"
    "qd_min = [-0.015, -1.5, -0.015, -1.5, -1.5, -1.5]\n"
)


def _cost_file(tmp_path, weight="1.0", damping="1e-2", *, slow=False) -> Path:
    """The fast four-petal scenario with a [task] table of the cost form (``slow``: with the
    velocity limits :data:`SLOW`)."""
    text = (data_dir("scenarios") / "four_petals_fast.toml").read_text()
    text = text.replace("[path]", TASK.format(weight=weight, damping=damping) + "[path]")
    if slow:
        text = text.replace("\n\n[task]", "\n" + SLOW + "\n[task]")
    path = tmp_path / "four_petals_fast_cost.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def cost_stream(tmp_path_factory):
    """The first STEPS QPs of the fast four-petal path in the cost form (joints 1 and 3 at
    their velocity limits on part of them), with an independent
    optimum of each: qpsolvers' quadprog on (H, c, lb, ub) with no equality rows."""
    sc = load_scenario(_cost_file(tmp_path_factory.mktemp("cost"), slow=True))
    assert sc.robot.qd_max[0] == 0.015
    stream = subproblems(sc, max_steps=STEPS)
    x_qp = np.array([_quadprog(stream.qp(k)) for k in range(len(stream))])
    return sc, stream, x_qp


def _quadprog(qp: QP) -> np.ndarray:
    """qpsolvers' quadprog on (H, c, lb, ub): the QP has no equality rows (A = None)."""
    return qpsolvers.solve_qp(qp.H, qp.c, lb=qp.lb, ub=qp.ub, solver="quadprog")


def _fd_jacobian(robot, q, h=1e-6):
    """The position Jacobian by central differences of the FK."""
    cols = [(robot.fk(q + h * e) - robot.fk(q - h * e)) / (2 * h) for e in np.eye(robot.n)]
    return np.array(cols).T


@pytest.mark.parametrize(
    ("path", "weight", "kappa"),
    [("four_petals_fast", "[1.0, 2.0, 0.5]", 3.0), ("panda", "1.0", 0.0)],
)
def test_cost_qp_is_the_weighted_least_squares_of_the_task(tmp_path, path, weight, kappa):
    """H, c, J, rdot and the bounds of build_step against numpy from a finite-difference
    Jacobian, at a θ away from θ(0) (so that λ(θ − θ(0)) and κ's feedback both count)."""
    if path == "panda":
        text = (EXAMPLES / "panda_four_petals_cost.toml").read_text()
        file = EXAMPLES / "panda_four_petals_cost.toml"
        assert 'form = "cost"' in text
    else:
        file = _cost_file(tmp_path, weight=weight, damping="3e-3")
    sc = load_scenario(file, kappa=kappa)
    rb = sc.robot
    W = np.diag([1.0, 2.0, 0.5]) if path != "panda" else np.eye(3)
    damping = 3e-3 if path != "panda" else 1e-3
    _, r_d, rdot_d = reference_arrays(sc, 500)
    k = 400
    theta = rb.q0 + np.random.default_rng(7).uniform(-0.2, 0.2, rb.n)
    qp, jac = step_buffers(rb.n, rb.m, 0)
    pos = np.zeros(rb.m)
    build_step(
        robot_bundle(rb),
        scheme_bundle(sc),
        theta,
        r_d[k],
        rdot_d[k],
        qp,
        pos,
        np.zeros((rb.n + 4, 6)),
        jac,
    )
    J = _fd_jacobian(rb, theta)
    rdot = rdot_d[k] + kappa * (r_d[k] - rb.fk(theta))
    np.testing.assert_allclose(qp.H, J.T @ W @ J + damping * np.eye(rb.n), atol=1e-8)
    c = -J.T @ W @ rdot + sc.lam * (theta - rb.q0)
    np.testing.assert_allclose(qp.c, c, atol=1e-8)
    assert qp.J.shape == (0, rb.n) and qp.rdot.shape == (0,)
    lb = np.maximum(rb.qd_min, sc.nu * (rb.q_min - theta))
    np.testing.assert_allclose(qp.lb, lb, rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(qp.H) >= damping * (1 - 1e-9))


def test_task_table_errors_name_the_key(tmp_path):
    cases = {
        '[task]\nform = "costs"\n\n': r"\[task\] form must be one of",
        '[task]\nform = "cost"\ndamping = 0.0\n\n': r"\[task\] damping must be > 0",
        '[task]\nform = "cost"\nweight = [1.0, 2.0]\n\n': r"\[task\] weight must be .* 3 numbers",
        '[task]\nform = "cost"\nweight = -1.0\n\n': r"\[task\] weight must be finite and ≥ 0",
        '[task]\nform = "cost"\nlambda = 1.0\n\n': (
            r"\[task\] has unknown key\(s\) lambda; valid keys: damping, form, weight"
        ),
        "[task]\ndamping = 1e-3\n\n": r"\[task\] \['damping'\] apply to form = \"cost\" only",
    }
    text = (data_dir("scenarios") / "four_petals_fast.toml").read_text()
    for table, message in cases.items():
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace("[path]", table + "[path]"))
        with pytest.raises(ConfigError, match=r"bad.toml: " + message):
            load_scenario(bad)


def test_equality_form_is_the_default_and_unchanged(tmp_path):
    """[task] form = "equality" gives the stream of a file without [task], bit for bit, with
    m = 3 equality rows and H = I."""
    text = (data_dir("scenarios") / "four_petals_fast.toml").read_text()
    explicit = tmp_path / "explicit.toml"
    explicit.write_text(text.replace("[path]", '[task]\nform = "equality"\n\n[path]'))
    a = subproblems("four_petals_fast", max_steps=30)
    b = subproblems(load_scenario(explicit), max_steps=30)
    for field in ("H", "c", "J", "rdot", "lb", "ub", "x_ref", "dual_ref", "theta"):
        assert np.array_equal(a.fields()[field], b.fields()[field]), field
    assert a.qps.J.shape[1] == 3 and np.array_equal(a.qps.H[5], np.eye(6))


def test_reference_satisfies_the_kkt_conditions_without_equality_rows(cost_stream):
    """x* of every QP: feasible, and the gradient Hx* + c is ≥ 0 at active lower bounds,
    ≤ 0 at active upper ones and 0 elsewhere; x* is quadprog's through qpsolvers."""
    _, stream, x_qp = cost_stream
    assert stream.dual_ref.shape == (len(stream), 0)
    worst = 0.0
    for k in range(len(stream)):
        H, c, _, _, lb, ub = stream.qp(k)
        x = stream.x_ref[k]
        g = H @ x + c
        scale = 1.0 + np.max(np.abs(c))
        assert np.all(x >= lb - 1e-12) and np.all(x <= ub + 1e-12)
        at_lo, at_hi = np.isclose(x, lb, rtol=0, atol=1e-12), np.isclose(x, ub, rtol=0, atol=1e-12)
        free = ~(at_lo | at_hi)
        assert np.all(np.abs(g[free]) <= 1e-10 * scale)
        assert np.all(g[at_lo] >= -1e-10 * scale) and np.all(g[at_hi] <= 1e-10 * scale)
        worst = max(worst, float(np.max(np.abs(x - x_qp[k]))))
    assert worst <= 1e-9
    assert stream.active_fraction > 0.1  # joints 1 and 3 reach their velocity limits


#: The kernels and the python-api solvers checked against the independent optimum, with
#: the distance each must reach [rad/s] (PLPE methods at tol 1e-9: ‖x − x*‖ ≲ tol/damping).
EXACT = ["daqp-compiled", "quadprog-compiled", "quadprog", "daqp"]
ITERATIVE = {"osqp-compiled": 1e-6, "osqp": 1e-6, "proxqp": 1e-6, "clarabel": 1e-5}
PLPE = ["94LVI", "E47", "M3", "M4", "M5", "M6"]


def _present(name):
    if name not in available_solvers():
        pytest.skip(f"{name} is not available here")


@pytest.mark.parametrize("name", EXACT + list(ITERATIVE))
def test_solvers_agree_with_quadprog_on_cost_form_qps(cost_stream, name):
    """Every answer of the pass (the compiled tier where the solver has a kernel) within the
    solver's accuracy of qpsolvers' quadprog, every QP solved."""
    _present(name)
    _, stream, x_qp = cost_stream
    along = solve_along(stream, name, "high", warm=True)
    assert np.all(along.status == Status.SOLVED), along.message
    err = float(np.max(np.abs(along.x - x_qp)))
    assert err <= ITERATIVE.get(name, 1e-9), err


@pytest.mark.parametrize("name", PLPE)
def test_plpe_methods_without_equality_rows_reach_the_optimum(cost_stream, name):
    """The six methods' LVI with no equality rows (M = H, Ω the bounds) at a tight tol, in
    the compiled tier, against quadprog, on every 4th QP. The cap is high: M3's step
    ρ = ‖e‖²/vᵀ(I+M⁻¹)v shrinks with H's smallest eigenvalue (the damping, 1e-2), and it
    takes up to some 1.7 million iterations where bounds become active."""
    _, stream, x_qp = cost_stream
    sel = slice(None, None, 4)
    along = solve_along(stream, name, "high", warm=True, tol=1e-9, max_iter=3_000_000, sel=sel)
    solved = along.status == Status.SOLVED
    assert float(np.max(np.abs(along.x[solved] - x_qp[sel][solved]))) <= 1e-6
    if name != "M6":
        assert solved.all(), along.message
        return
    # M6 breaks down (test_m6_breaks_down_where_the_papers_iteration_does): FAILED, never
    # a wrong answer; it solves the first QPs
    assert solved[:5].all() and np.all(along.status[~solved] == Status.FAILED)


def _m6_numpy(H, c, lb, ub, U, tol=1e-9, cap=10_000):
    """The paper's M6 (27) for M = H, q = c, Ω = [lb, ub] in numpy: U ← U − ρ(I + M⁻¹)e,
    ρ = ‖e‖²/(eᵀMe + ‖Mᵀe‖²), e = U − P_Ω(U − (MU + q)); (U, iterations, why it stopped)."""
    Minv = np.linalg.inv(H)
    with np.errstate(all="ignore"):
        for it in range(cap):
            e = U - np.clip(U - (H @ U + c), lb, ub)
            ee = e @ e
            if np.sqrt(ee) <= tol:
                return U, it, "converged"
            U = U - ee / (e @ H @ e + np.sum((H.T @ e) ** 2)) * (e + Minv @ e)
            if not np.all(np.isfinite(U)):
                return U, it, "breakdown"
    return U, cap, "cap"


def test_m6_breaks_down_where_the_papers_iteration_does(cost_stream):
    """On cost-form QP 20 (H's eigenvalues 1e-2 to 0.6; joint 3's bounds ±0.015 rad/s,
    x₃* = −0.0142) the literal M6 step overshoots until it is not finite: rmpbench's M6
    answers FAILED after as many iterations as the numpy iteration takes to break down,
    cold; on QP 8 both converge to x*."""
    _, stream, x_qp = cost_stream
    assert np.max(np.abs(x_qp[8])) > 1e-3
    for k, why in ((8, "converged"), (20, "breakdown")):
        qp = stream.qp(k)
        U, iterations, stopped = _m6_numpy(qp.H, qp.c, qp.lb, qp.ub, np.zeros(qp.n))
        assert stopped == why, (k, stopped)
        along = solve_along(stream, "M6", "high", warm=False, tol=1e-9, sel=slice(k, k + 1))
        if why == "breakdown":
            assert along.status[0] == Status.FAILED and along.iterations[0] == iterations
        else:
            assert along.status[0] == Status.SOLVED
            assert np.max(np.abs(along.x[0] - x_qp[k])) <= 1e-6
            assert np.max(np.abs(U - x_qp[k])) <= 1e-6


def test_closed_loop_tracks_with_an_error_by_design(cost_stream):
    """The compiled loop of daqp-compiled, osqp-compiled and E47 and the python-api loop of
    quadprog follow the stream's reference trajectory (each step the verified optimum);
    the tracking error is the FK's distance to r_d, nonzero by design."""
    sc, stream, _ = cost_stream
    _, r_d, _ = reference_arrays(sc, STEPS)
    err = np.linalg.norm(r_d - np.array([sc.robot.fk(q) for q in stream.theta]), axis=1)
    assert 1e-6 < err.max() < 1e-2
    # (solver, tier, accuracy of each step's θ̇ [rad/s]): θ drifts by at most τ·STEPS·that
    runs = [
        ("daqp-compiled", "compiled", 1e-9),
        ("osqp-compiled", "compiled", 1e-6),
        ("quadprog", "python-api", 1e-9),
    ]
    for name, tier, accuracy in runs:
        if name not in available_solvers():
            continue
        tr = track(sc, name, preset="high", tier=tier, max_steps=STEPS)
        assert np.all(tr.status == Status.SOLVED), (name, tr.message)
        drift = float(np.max(np.abs(tr.theta - stream.theta)))
        assert drift <= sc.tau * STEPS * accuracy, (name, drift)
        assert tr.metrics()["max_position_error"] == pytest.approx(err.max(), rel=1e-3)


def test_dual_newton_is_not_applicable_to_a_dense_h(cost_stream):
    """dual-newton answers n/a for the cost form: its state refuses the dense H, its
    python-api answer is NOT_APPLICABLE with no x, and so is a compiled pass."""
    sc, stream, _ = cost_stream
    entry = get_solver("dual-newton")
    with pytest.raises(NotApplicable):
        track(sc, "dual-newton", max_steps=20)
    sol = entry.solve(stream.qp(3), load_preset("paper").settings_for("dual-newton"))
    assert sol.status == Status.NOT_APPLICABLE and sol.x is None
    along = solve_along(stream, "dual-newton", tier="python-api", sel=slice(0, 5))
    assert np.all(along.status == Status.NOT_APPLICABLE) and not along.passed.any()


def test_reference_of_a_qp_without_rows_has_an_empty_dual():
    """A hand-made m = 0 QP: the reference (KKT-verified) is the clipped unconstrained
    minimiser of a diagonal H, computed by hand."""
    H = np.diag([2.0, 1.0, 4.0])
    c = np.array([-4.0, 1.0, 2.0])
    qp = QP(H, c, np.zeros((0, 3)), np.zeros(0), -np.ones(3), np.ones(3))
    ref = reference_qp(qp)
    np.testing.assert_allclose(ref.x, [1.0, -1.0, -0.5], atol=1e-12)
    assert ref.dual.shape == (0,)


class _Results:
    """The tables of a made-up run for :func:`rmpbench.verdict.verdict`."""

    def __init__(self, tables: dict, scenarios: list[str]) -> None:
        self.tables, self.scenarios = tables, scenarios
        self.config = {"preset": "high", "verdict_success": 0.99}

    def __getitem__(self, name: str):
        return self.tables.get(name, pd.DataFrame())


def test_the_verdict_is_given_per_qp_class():
    """Two equality scenarios and one cost scenario: dual-newton (structured) is the
    fastest of the equality form and n/a on the cost form, where daqp-compiled is the
    fastest; each class's sentence counts its own scenarios."""
    forms = {"e0": "equality", "e1": "equality", "c0": "cost"}
    timing, tracking, xval = [], [], []
    for sc in forms:
        for solver, us in (("dual-newton", 0.2), ("daqp-compiled", 1.0 if sc != "c0" else 3.0)):
            n_a = solver == "dual-newton" and sc == "c0"
            if not n_a:
                timing.append(
                    {"scenario": sc, "solver": solver, "tier": "compiled", "us_per_step": us}
                )
                xval.append({"scenario": sc, "solver": solver, "success_rate": 1.0})
            tracking.append(
                {
                    "scenario": sc,
                    "solver": solver,
                    "tier": "compiled",
                    "status": "n/a" if n_a else "ok",
                    "failed_steps": 0,
                }
            )
    cases = pd.DataFrame(
        {"solver": ["dual-newton", "daqp-compiled"], "family": ["structured", "c-library"]}
    )
    streams = pd.DataFrame({"scenario": list(forms), "form": list(forms.values())})
    tables = {
        "timing": pd.DataFrame(timing),
        "tracking": pd.DataFrame(tracking),
        "xval": pd.DataFrame(xval),
        "cases": cases,
        "streams": streams,
    }
    v = verdict(_Results(tables, list(forms)))
    assert v.class_scenarios == {"equality": ("e0", "e1"), "cost": ("c0",)}
    assert v.classes["equality"]["compiled"].fastest == ("dual-newton", pytest.approx(0.2))
    assert v.classes["cost"]["compiled"].fastest == ("daqp-compiled", pytest.approx(3.0))
    (line,) = sentences(v)
    equality, cost = line.split("; cost form (1 scenario): ")
    assert equality.startswith("**compiled** (no Python per step): equality form (2 scenarios)")
    assert "of each of the 2 scenarios" in equality and "the fastest is `dual-newton`" in equality
    assert "the fastest is `daqp-compiled` at 3 µs per step" in cost
    assert "Not ranked: `dual-newton` (1 of 1 scenarios miss it; c0: n/a)" in cost
    cost_table = ranking_table(v, "compiled", "cost").set_index("solver")
    assert "e0" not in cost_table and cost_table.loc["daqp-compiled", "ranked"] == "yes"
    assert cost_table.loc["dual-newtonˢ", "ranked"].startswith("no: 1 of 1 scenarios miss it")
    # one class only: one sentence over every scenario, as before the cost form
    tables["streams"] = streams.assign(form="equality")
    assert not verdict(_Results(tables, list(forms))).classes


def test_the_fingerprint_names_the_task_form():
    """The run's settings fingerprint covers [task]: form, weight and damping."""
    from rmpbench.fingerprint import fingerprint_inputs
    from rmpbench.run_config import run_config

    cfg = run_config(
        ["four_petals_cost", "four_petals_fast"],
        ["daqp-compiled"],
        out="unused",
        preset="paper",
        quick=True,
        repeats=None,
        paper=False,
        front=False,
    )
    inputs = fingerprint_inputs(cfg, cfg.sources())
    head = "scenario four_petals_cost"
    assert inputs[f"{head}: task form"] == "cost"
    assert inputs[f"{head}: task weight"] == 1.0 and inputs[f"{head}: task damping"] == 1e-3
    assert inputs["scenario four_petals_fast: task form"] == "equality"
    assert "scenario four_petals_fast: task damping" not in inputs
