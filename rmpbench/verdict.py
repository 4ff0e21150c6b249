"""The verdict of a run, as data: which solver, at which accuracy, on which host.

**A time is worth only as much as its answer** (qpbenchmark's rule, applied per scenario).
Every scenario of the run counts for every solver of a tier: a solver's µs per closed-loop
step on a scenario counts only when

- its closed loop has a record and a time, no step failed, and the steps it applied
  although the check found them inaccurate stay within the same share as the stream's
  (at most 1 − ``share`` of the steps);
- at least ``share`` (e.g. 99 %) of the scenario's stream QPs were answered within the
  preset's ``success_tol`` of the verified optimum (cross-validation);
- in the solver-internal tier, the time is the solver's own clock (not a wrapper's).

Otherwise the scenario is marked ✗, with its reason, and charged :data:`FAIL_US`: a missing
record, an error, a failed loop or a missing time is never dropped. Solvers with every
scenario accepted are ranked by the shifted geometric mean of their per-step time over the
scenarios; the others follow, each with its reason. A ranking never crosses tiers or hosts:
its timing, closed-loop and cross-validation rows all come from the one host it names.

:func:`verdict` computes all of it from a run's tables; :mod:`rmpbench.report` renders it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from rmpbench.front import front_candidates
from rmpbench.metrics import profile_sgm_fail_time, profile_sgm_shift, shifted_geometric_mean
from rmpbench.task import EQUALITY
from rmpbench.words import TIERS, CaseStatus, Clock, Family, Tier

#: µs per step charged to a scenario that does not count (the run profile's sgm_fail_time).
FAIL_US = profile_sgm_fail_time() * 1e6
#: Shift of the shifted geometric mean of the rankings [µs] (the run profile's sgm_shift).
SHIFT_US = profile_sgm_shift() * 1e6
#: Why a solver-internal time by a wrapper's clock is not ranked.
_WRAPPER = "times by a wrapper's clock, not the solver's own"


def main_set_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of the main set: the run's solvers at its own preset (no front or paper
    point, an empty ``point``); all rows of older runs, which have no ``point`` column."""
    if table.empty or "point" not in table:
        return table
    return table[table["point"].fillna("") == ""]


def loop_tier(tier: str) -> str:
    """The tier of the closed loop a tier's times come from (solver-internal: python-api)."""
    return Tier.PYTHON_API if tier == Tier.SOLVER_INTERNAL else tier


def share_words(rate: float) -> str:
    """A share as a percentage rounded down to 0.1 %, so that it never reads as meeting a
    threshold it misses: 0.989 → "98.9%", 0.95 → "95%", 0.99999 → "99.9%"."""
    tenths = math.floor(rate * 1000 + 1e-9) / 10
    return f"{tenths:.1f}".removesuffix(".0") + "%"


@dataclass(frozen=True)
class Accuracy:
    """What a ranking demands of an answer: ‖x − x*‖∞ ≤ ``tol`` on at least ``share`` of a
    scenario's QPs, and a closed loop with no failed step."""

    tol: float
    share: float

    def words(self, scenarios: int) -> str:
        """ "‖x − x*‖∞ ≤ 1e-06 on ≥ 99% of the QPs of each of the 7 scenarios"."""
        share = "every QP" if self.share >= 1 else f"≥ {share_words(self.share)} of the QPs"
        where = "of the scenario" if scenarios == 1 else f"of each of the {scenarios} scenarios"
        return f"‖x − x*‖∞ ≤ {self.tol:.0e} on {share} {where}"

    def loop_words(self) -> str:
        """The closed-loop rule: "no step failed and ≤ 1% of the steps inaccurate"."""
        return f"no step failed and ≤ {share_words(1 - self.share)} of the steps inaccurate"


def _count(row, name: str) -> int:
    value = getattr(row, name, 0)
    return int(value) if value is not None and np.isfinite(value) else 0


def loop_reason(loop, acc: Accuracy) -> str:
    """Why a closed loop's scenario does not count ("" when it does); ``loop``: its row of
    the tracking table (None: no record)."""
    if loop is None:
        return "no closed-loop record"
    status = str(loop.status)
    if status == CaseStatus.NOT_APPLICABLE:
        return "n/a"
    if status in (CaseStatus.ERROR, CaseStatus.TIME_LIMIT):
        message = str(getattr(loop, "message", "") or "")
        return f"closed loop {status}" + (f": {message[:120]}" if message else "")
    unsolved, inaccurate = _count(loop, "failed_steps"), _count(loop, "inaccurate_steps")
    steps = max(1, _count(loop, "steps"))
    if unsolved > inaccurate:
        return f"closed loop failed ({unsolved - inaccurate} steps unsolved)"
    if inaccurate / steps > 1 - acc.share + 1e-12:
        return f"closed loop: {inaccurate} of {steps} steps inaccurate"
    if status not in (CaseStatus.OK, CaseStatus.FAILED):
        return f"closed loop {status}"
    return ""


def _by_cell(table: pd.DataFrame) -> dict:
    """(scenario, solver) → the table's (first) row of that cell."""
    out: dict = {}
    for r in table.itertuples() if not table.empty else ():
        out.setdefault((r.scenario, r.solver), r)
    return out


def _success(xval: pd.DataFrame) -> dict:
    """(scenario, solver) → the least success rate of its cross-validation rows."""
    if xval.empty:
        return {}
    return xval.groupby(["scenario", "solver"])["success_rate"].min().to_dict()


def _clocks(timing: pd.DataFrame) -> dict[str, str]:
    """solver → its clock in ``timing`` ("wrapper" if any of its rows is a wrapper's)."""
    if timing.empty or "clock" not in timing:
        return {}
    wrapper = timing[timing["clock"] == Clock.WRAPPER]["solver"]
    return dict.fromkeys(wrapper, str(Clock.WRAPPER))


def ranking(
    timing: pd.DataFrame,
    tracking: pd.DataFrame,
    xval: pd.DataFrame,
    tier: str,
    acc: Accuracy,
    scenarios: list[str] | None = None,
    solvers: list[str] | None = None,
) -> pd.DataFrame:
    """One tier's ranking at accuracy ``acc``: one row per solver with its µs per step on
    each scenario (``us``, NaN where it has none), what each scenario counts (``reasons``,
    "" where it counts), the charged shifted geometric mean ``sgm_us``, ``ranked`` (every
    scenario counts), ``x_best`` (relative to the fastest ranked solver) and ``reason``.

    ``scenarios``: every scenario of the run (default: those in the tables); ``solvers``:
    solvers of the tier beyond those with a row in it (e.g. from the run's case matrix).
    Ranked solvers first, by ``sgm_us``; then the others, fewest failing scenarios first.
    """
    t = timing[timing["tier"] == tier] if not timing.empty else timing
    loops = tracking[tracking["tier"] == loop_tier(tier)] if not tracking.empty else tracking
    names = list(t["solver"]) if not t.empty else []
    if tier != Tier.SOLVER_INTERNAL:  # a loop without the solver's clock has no such time
        names += list(loops["solver"]) if not loops.empty else []
    names = list(dict.fromkeys(names + list(solvers or [])))
    if not names:
        return pd.DataFrame()
    if scenarios is None:
        scenarios = list(dict.fromkeys([*t.get("scenario", []), *loops.get("scenario", [])]))
    times = {k: r.us_per_step for k, r in _by_cell(t).items()}
    loop_rows, success = _by_cell(loops), _success(xval)
    clocks = _clocks(t)
    rows = []
    for solver in names:
        us = {sc: float(times.get((sc, solver), math.nan)) for sc in scenarios}
        reasons = {
            sc: _cell(loop_rows.get((sc, solver)), us[sc], success.get((sc, solver)), acc)
            for sc in scenarios
        }
        clock = clocks.get(solver, str(Clock.SOLVER))
        if clock == Clock.WRAPPER:
            reasons = dict.fromkeys(scenarios, _WRAPPER)
        rows.append(_row(solver, us, reasons, clock))
    out = pd.DataFrame(rows).sort_values(
        ["ranked", "failing", "sgm_us"], ascending=[False, True, True]
    )
    best = out.loc[out["ranked"], "sgm_us"].min() if out["ranked"].any() else np.nan
    out["x_best"] = out["sgm_us"] / best
    return out.reset_index(drop=True)


def _cell(loop, us: float, success: float | None, acc: Accuracy) -> str:
    """Why one (scenario, solver) does not count, "" when it does."""
    why = loop_reason(loop, acc)
    if why:
        return why
    if not np.isfinite(us):
        return "no time"
    if success is None or not np.isfinite(success):
        return "no cross-validation"
    if success < acc.share:
        return f"{share_words(success)} of answers within {acc.tol:.0e}"
    return ""


def _row(solver: str, us: dict, reasons: dict, clock: str) -> dict:
    charged = [us[sc] if not reasons[sc] else FAIL_US for sc in us]
    failing = [sc for sc in us if reasons[sc]]
    return {
        "solver": solver,
        "us": us,
        "reasons": reasons,
        "sgm_us": shifted_geometric_mean(np.array(charged) * 1e-6, SHIFT_US * 1e-6) * 1e6,
        "ranked": not failing,
        "failing": len(failing),
        "reason": _reason(reasons, failing),
        "clock": clock,
    }


def _reason(reasons: dict[str, str], failing: list[str]) -> str:
    """ "2 of 7 scenarios miss it; five_star: 76% of answers within 1e-06" ("" if none)."""
    if not failing:
        return ""
    if set(reasons.values()) == {_WRAPPER}:
        return _WRAPPER
    return (
        f"{len(failing)} of {len(reasons)} scenarios miss it; {failing[0]}: {reasons[failing[0]]}"
    )


def structured_floor(ranked: pd.DataFrame, families: dict[str, str]) -> float:
    """The shifted geometric mean [µs per step] of the fastest ranked structured method of
    a tier (the floor the others are read against), NaN if none is ranked."""
    floor = ranked[[families.get(s) == Family.STRUCTURED for s in ranked["solver"]]]
    return float(floor["sgm_us"].min()) if not floor.empty else math.nan


@dataclass(frozen=True)
class TierVerdict:
    """One tier's verdict: the fastest ranked solver and its time, the next two with their
    ratios, how the fastest general solver reads against the structured floor, and the
    solvers not ranked with their first reason."""

    tier: str
    ranking: pd.DataFrame
    fastest: tuple[str, float] | None  # (solver, µs per step)
    runners_up: tuple[tuple[str, float], ...]  # (solver, × the fastest)
    floor: tuple[str, float, float] | None  # (general solver, µs per step, × the floor)
    unranked: tuple[tuple[str, str], ...]  # (solver, reason)


def tier_verdict(tier: str, r: pd.DataFrame, families: dict[str, str]) -> TierVerdict:
    """The verdict of one tier's ranking ``r``."""
    ranked, rest = r[r["ranked"]], r[~r["ranked"]]
    fastest = (ranked.iloc[0].solver, float(ranked.iloc[0].sgm_us)) if len(ranked) else None
    runners = tuple((x.solver, float(x.x_best)) for x in ranked.iloc[1:3].itertuples())
    floor_us = structured_floor(ranked, families)
    general = ranked[[families.get(s) != Family.STRUCTURED for s in ranked["solver"]]]
    floor = None
    if math.isfinite(floor_us) and not general.empty:
        g = general.iloc[0]
        floor = (g.solver, float(g.sgm_us), float(g.sgm_us / floor_us))
    unranked = tuple((x.solver, x.reason) for x in rest.itertuples())
    return TierVerdict(tier, r, fastest, runners, floor, unranked)


@dataclass(frozen=True)
class Verdict:
    """What a run says, computed once from its tables (:func:`verdict`)."""

    accuracy: Accuracy
    host: str | None  # the host whose rows every ranking uses (None: no host recorded)
    hosts: tuple[str, ...]  # every host of the run's times
    scenarios: tuple[str, ...]  # the run's scenarios: each counts for every solver
    tiers: dict[str, TierVerdict]
    front: pd.DataFrame
    front_scenarios: tuple[str, ...]
    families: dict[str, str] = field(default_factory=dict)
    sampled: dict[tuple[str, str, str], str] = field(default_factory=dict)
    # a run with scenarios of both QP classes (rmpbench.task): form → tier → its verdict
    # over that class's scenarios, and form → those scenarios; empty with one class
    classes: dict[str, dict[str, TierVerdict]] = field(default_factory=dict)
    class_scenarios: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def rankings(self) -> dict[str, pd.DataFrame]:
        """tier → its ranking table (see :func:`ranking`)."""
        return {tier: tv.ranking for tier, tv in self.tiers.items()}


def families_of(cases: pd.DataFrame) -> dict[str, str]:
    """solver → family, as the case records name it."""
    if cases.empty or "family" not in cases:
        return {}
    return cases.dropna(subset=["family"]).groupby("solver")["family"].first().to_dict()


def _host(timing: pd.DataFrame) -> tuple[str | None, tuple[str, ...]]:
    """The host with the most timing rows (a merged run ranks one host's rows), and all."""
    if timing.empty or "host" not in timing or timing["host"].isna().all():
        return None, ()
    counts = timing["host"].value_counts()
    return str(counts.index[0]), tuple(str(h) for h in counts.index)


def on_host(table: pd.DataFrame, host: str | None) -> pd.DataFrame:
    """The rows of ``table`` computed on ``host`` (all rows without a host column)."""
    if host is None or table.empty or "host" not in table:
        return table
    return table[table["host"] == host]


def _run_set(config: dict) -> dict:
    sets = [s for s in config.get("case_sets", []) if s.get("name") == "run"]
    return sets[0] if sets else {}


def verdict(results) -> Verdict:
    """The verdict of a run (a :class:`rmpbench.results.Results`): the accuracy, the host,
    the ranking of every tier over every scenario of the run, the front."""
    acc = Accuracy(_success_tol(results), float(results.config.get("verdict_success", 0.99)))
    timing_all = main_set_rows(results["timing"])
    host, hosts = _host(timing_all)
    timing = on_host(timing_all, host)
    tracking = on_host(main_set_rows(results["tracking"]), host)
    xval = on_host(main_set_rows(results["xval"]), host)
    run_set = _run_set(results.config)
    scenarios = list(run_set.get("scenarios") or results.scenarios)
    if not scenarios and not timing.empty:
        scenarios = list(dict.fromkeys(timing["scenario"]))
    loop_solvers = {Tier.PYTHON_API: list(run_set.get("loop_solvers", []))}
    families = families_of(results["cases"])
    tables = (timing, tracking, xval)
    tiers = _tier_verdicts(tables, acc, scenarios, loop_solvers, families)
    try:
        streams = results["streams"]
    except KeyError:  # tables made without one (a run always has it)
        streams = pd.DataFrame()
    by_form = classes_of(streams, scenarios)
    classes = {}
    if len(by_form) > 1:  # the verdict of each QP class over its own scenarios
        classes = {
            form: _tier_verdicts(tables, acc, list(names), loop_solvers, families)
            for form, names in by_form.items()
        }
    where = _front_scenarios(results)
    front = front_candidates(
        on_host(results["timing"], host),
        on_host(results["tracking"], host),
        on_host(results["xval"], host),
        where,
    )
    return Verdict(
        acc,
        host,
        hosts,
        tuple(scenarios),
        tiers,
        front,
        tuple(where),
        families,
        _sampled(timing),
        classes,
        by_form if classes else {},
    )


def _tier_verdicts(tables, acc, scenarios, loop_solvers, families) -> dict[str, TierVerdict]:
    """tier → its verdict over ``scenarios`` (``tables``: timing, tracking, xval)."""
    out = {}
    for tier in TIERS:
        r = ranking(*tables, tier, acc, scenarios, loop_solvers.get(tier))
        if not r.empty:
            out[tier] = tier_verdict(tier, r, families)
    return out


def classes_of(streams: pd.DataFrame, scenarios: list[str]) -> dict[str, tuple[str, ...]]:
    """QP class ("equality", "cost": rmpbench.task) → the run's scenarios of that class, in
    the run's order, from the stream table's ``form`` (equality where it has none: a run
    from before the cost form)."""
    form = {}
    if not streams.empty and "form" in streams:
        form = {r.scenario: r.form for r in streams.itertuples() if isinstance(r.form, str)}
    out: dict[str, list[str]] = {}
    for sc in scenarios:
        out.setdefault(form.get(sc, EQUALITY), []).append(sc)
    return {k: tuple(v) for k, v in sorted(out.items(), key=lambda kv: kv[0] != EQUALITY)}


def _front_scenarios(results) -> list[str]:
    front_sets = [s for s in results.config.get("case_sets", []) if s.get("name") == "front"]
    return list(front_sets[0]["scenarios"]) if front_sets else results.scenarios[:1]


def _sampled(timing: pd.DataFrame) -> dict[tuple[str, str, str], str]:
    """(tier, solver, scenario) → "steps of steps_total" for loops that ran their first
    steps only."""
    if timing.empty or "sampled" not in timing:
        return {}
    rows = timing[timing["sampled"].fillna(False).astype(bool)]
    return {
        (r.tier, r.solver, r.scenario): f"{int(r.steps)} of {int(r.steps_total)}"
        for r in rows.itertuples()
    }


def _success_tol(results) -> float:
    xval = main_set_rows(results["xval"])
    if not xval.empty and "success_tol" in xval and xval["success_tol"].notna().any():
        return float(xval["success_tol"].dropna().iloc[0])
    from rmpbench.presets import load_preset

    return load_preset(results.config.get("preset", "paper")).success_tol
