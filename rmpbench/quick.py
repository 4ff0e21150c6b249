"""One definition of "quick": the coarse control step every command's ``--quick`` uses.

``[quick]`` of solvers/run/quick.toml gives the control step τ [s] and the fewest control
steps a scenario keeps. :func:`quick_scenario` is the scenario as a quick run, export,
analysis, fidelity study or bench runs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from rmpbench.data import data_dir, read_toml
from rmpbench.scenario import Scenario, with_changes


@dataclass(frozen=True)
class Quick:
    """What ``--quick`` changes.

    Attributes:
        tau: the control step [s] replacing each scenario's (never finer than its own).
        min_steps: but never fewer control steps than this (τ ≤ T / min_steps).
    """

    tau: float
    min_steps: int

    def tau_for(self, scenario: Scenario) -> float:
        """The quick control step of ``scenario`` [s]."""
        return max(scenario.tau, min(self.tau, scenario.T / max(1, self.min_steps)))


@cache
def quick() -> Quick:
    """The [quick] table of solvers/run/quick.toml."""
    path = data_dir("solvers") / "run" / "quick.toml"
    raw = read_toml(path).get("quick", {})
    unknown = set(raw) - {"tau", "min_steps"}
    if unknown or {"tau", "min_steps"} - set(raw):
        raise ValueError(f"{path}: [quick] must hold exactly tau and min_steps")
    return Quick(tau=float(raw["tau"]), min_steps=int(raw["min_steps"]))


def quick_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` at the quick control step."""
    return with_changes(scenario, tau=quick().tau_for(scenario))
