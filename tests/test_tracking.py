"""The scheme, scenarios and closed-loop tracking in both tiers."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench.scenario import available_scenarios, load_scenario, with_changes
from rmpbench.scheme import remark1_nu
from rmpbench.status import Status
from rmpbench.stream import subproblems
from rmpbench.tracking import track

QUICK = {"tau": 0.01}


def test_catalogue_has_the_paper_scenarios_and_stress_scenarios():
    names = set(available_scenarios())
    assert {
        "four_petals",
        "five_star",
        "four_petals_no_drift_criterion",
        "five_star_no_drift_criterion",
        "five_star_joint5_limit",
        "four_petals_joint5_limit",
    } <= names


def _widest_band(robot, nu, joint):
    """max over θ in the joint's range of ζ⁺ − ζ⁻ (eq. (10)), on a fine grid."""
    theta = np.linspace(robot.q_min[joint], robot.q_max[joint], 200001)
    lo = np.maximum(robot.qd_min[joint], nu * (robot.q_min[joint] - theta))
    hi = np.minimum(robot.qd_max[joint], nu * (robot.q_max[joint] - theta))
    return float(np.max(hi - lo))


def test_default_nu_is_remark_1():
    sc = load_scenario("four_petals")
    rb = sc.robot
    # joint 5 of Table I has the narrowest range: [−1.7453, 0.0349] rad, θ̇ within ±1.5 rad/s
    assert sc.nu == pytest.approx(3.0 / (0.0349 + 1.7453))
    assert remark1_nu(rb) == sc.nu
    # what the bound means: at ν = bound the full velocity range [θ̇⁻, θ̇⁺] is reached
    # somewhere in the joint's range, below it never (for the joint that sets the bound)
    assert _widest_band(rb, sc.nu, 4) == pytest.approx(3.0, abs=1e-4)
    assert _widest_band(rb, 0.95 * sc.nu, 4) < 3.0 - 0.05


def test_scenario_file_errors_name_file_key_and_problem(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nT = -1\n[robot]\nname = "puma560"\n[path]\nkind = "circle"\n')
    with pytest.raises(ValueError, match=r"bad.toml: \[scenario\] T must be positive"):
        load_scenario(bad)
    bad.write_text('[scenario]\nTT = 1\n[robot]\nname = "puma560"\n[path]\nkind = "circle"\n')
    with pytest.raises(ValueError, match=r"bad.toml: \[scenario\] has unknown key"):
        load_scenario(bad)
    bad.write_text('[scenario]\n[robot]\nname = "puma560"\n')
    with pytest.raises(ValueError, match=r"bad.toml: missing table \[path\]"):
        load_scenario(bad)
    bad.write_text('[scenario]\n[robot]\nname = "puma560"\nq0 = [0, 0]\n[path]\nkind = "circle"\n')
    with pytest.raises(ValueError, match=r"bad.toml: \[robot\] q0: expected 6 values"):
        load_scenario(bad)
    with pytest.raises(ValueError, match="unknown scenario 'nope'; valid scenarios:"):
        load_scenario("nope")


def test_step_qp_is_eqs_9_to_13():
    sc = load_scenario("four_petals", **QUICK)
    stream = subproblems(sc, stride=50)
    rb = sc.robot
    for k, j in enumerate(range(0, sc.steps, 50)):
        theta = stream.theta[j]
        assert np.allclose(stream.qps.c[k], sc.lam * (theta - rb.q0))
        assert np.allclose(stream.qps.J[k], rb.jacobian(theta))
        _, rdot = sc.path.evaluate([j * sc.tau])
        assert np.allclose(stream.qps.rdot[k], rdot[0])
        assert np.allclose(stream.qps.lb[k], np.maximum(rb.qd_min, sc.nu * (rb.q_min - theta)))
        assert np.allclose(stream.qps.ub[k], np.minimum(rb.qd_max, sc.nu * (rb.q_max - theta)))


def test_compiled_loop_matches_a_python_loop_with_the_same_method():
    sc = load_scenario("five_star", **QUICK)
    compiled = track(sc, "E47", preset="high")
    stream = subproblems(sc)
    # with an exact-enough method the closed loop follows the reference trajectory
    assert np.max(np.abs(compiled.theta - stream.theta)) <= 1e-7
    m = compiled.metrics()
    assert m["failed_steps"] == 0
    assert m["drift_norm"] == pytest.approx(np.linalg.norm(compiled.theta[-1] - compiled.theta[0]))
    err = compiled.r_desired - np.array([sc.robot.fk(q) for q in compiled.theta])
    assert m["max_position_error"] == pytest.approx(np.max(np.linalg.norm(err, axis=1)))


def test_backend_tracking_agrees_with_plpe_tracking():
    sc = load_scenario("four_petals", **QUICK)
    a = track(sc, "daqp", preset="high")
    b = track(sc, "M6", preset="high")
    assert a.tier == "python-api" and b.tier == "compiled"
    assert np.max(np.abs(a.theta - b.theta)) <= 1e-7
    assert np.all(np.isfinite(a.step_time))


def test_a_method_tracks_alike_in_both_tiers():
    sc = load_scenario("five_star", **QUICK)
    compiled = track(sc, "E47", preset="high")
    python = track(sc, "E47", preset="high", tier="python-api")
    assert compiled.tier == "compiled" and python.tier == "python-api"
    # the same iteration from the same warm starts: the same trajectory to rounding
    assert np.max(np.abs(compiled.theta - python.theta)) <= 1e-12
    assert np.array_equal(compiled.iterations, python.iterations)
    timed = track(sc, "E47", preset="high", record_times=True)
    assert np.all(timed.step_time > 0) and np.all(np.isnan(compiled.step_time))


def test_a_spent_budget_stops_a_loop_at_its_first_check_as_if_capped_there():
    """budget=0: the deadline has passed when the loop starts, so the compiled loop stops
    at its first check (step BUDGET_EVERY) and the python-api loop before its second step;
    each trajectory is the one of a loop capped at those steps, nothing failed or NOT_RUN."""
    from rmpbench.compiled.loop import BUDGET_EVERY

    sc = load_scenario("five_star", **QUICK)
    for tier, stop in (("compiled", BUDGET_EVERY), ("python-api", 1)):
        spent = track(sc, "E47", preset="high", tier=tier, budget=0.0)
        capped = track(sc, "E47", preset="high", tier=tier, max_steps=stop)
        assert spent.steps == stop < sc.steps, tier
        assert spent.t.shape == (stop + 1,) and spent.r_actual.shape[0] == stop + 1
        np.testing.assert_array_equal(spent.theta, capped.theta)
        np.testing.assert_array_equal(spent.r_actual, capped.r_actual)
        assert np.all(spent.status == Status.SOLVED) and spent.message == ""
    whole = track(sc, "E47", preset="high", budget=float("inf"))
    assert whole.steps == sc.steps
    with pytest.raises(ValueError, match="budget"):
        track(sc, "E47", preset="high", budget=-1.0)


def test_a_solver_without_a_kernel_has_no_compiled_tier():
    with pytest.raises(ValueError, match="has no compiled kernel"):
        track(load_scenario("four_petals", **QUICK), "osqp", tier="compiled")


def test_drift_free_criterion_leaves_only_the_integrations_first_order_drift():
    """With the drift-free criterion the joint drift is Euler's error: halving τ halves it
    (first order). Without it the scheme's own drift stays: at τ = 2.5 ms it is more than
    twice the drift with the criterion."""
    on, off = "four_petals", "four_petals_no_drift_criterion"
    drift = {
        (name, tau): track(load_scenario(name, tau=tau), "E47", preset="high").metrics()[
            "drift_norm"
        ]
        for name in (on, off)
        for tau in (0.005, 0.0025)
    }
    assert drift[on, 0.005] / drift[on, 0.0025] == pytest.approx(2.0, rel=0.02)
    assert drift[off, 0.0025] > 2.0 * drift[on, 0.0025]


def test_failed_steps_hold_still_and_are_marked():
    sc = load_scenario("four_petals", **QUICK)
    tr = track(sc, "M3", preset="high", max_iter=1)
    assert tr.failed and tr.n_failed_steps > 0
    bad = tr.status != Status.SOLVED
    assert np.all(tr.theta_dot[bad] == 0.0)
    assert "max_iter" in tr.message


@pytest.mark.parametrize("name", ["five_star_joint5_limit", "four_petals_joint5_limit"])
def test_stress_scenarios_keep_a_bound_active_on_ten_percent_of_steps(name):
    sc = with_changes(load_scenario(name), tau=0.005)
    stream = subproblems(sc)
    assert stream.active_fraction >= 0.10
    tr = track(sc, "E47", preset="high")
    assert tr.metrics()["joint_limit_violation"] == 0.0
    assert tr.metrics()["velocity_limit_violation"] <= 1e-9
