"""One definition of "quick": the coarse control step every command's ``--quick`` uses.

``[quick]`` of solvers/run/quick.toml gives the control step τ [s] and the fewest control
steps a scenario keeps. :func:`quick_scenario` is the scenario as a quick run, export,
analysis, fidelity study or bench runs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

from rmpbench.data import Key, check_table, data_dir, read_toml
from rmpbench.errors import ConfigError

if TYPE_CHECKING:  # the command line's help reads [quick] without loading a robot
    from rmpbench.scenario import Scenario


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


#: [quick]: τ [s] and the fewest control steps.
_KEYS = {"tau": Key(float, 0.0, open_low=True, unit="s"), "min_steps": Key(int, 1)}


@cache
def quick() -> Quick:
    """The [quick] table of solvers/run/quick.toml."""
    return read_quick(data_dir("solvers") / "run" / "quick.toml")


def read_quick(path: Path) -> Quick:
    """The [quick] table of the file ``path``, checked.

    Raises:
        ConfigError: the table missing, a key unknown or missing, or a value out of range
            (τ ≤ 0 s, fewer than 1 step), naming the file, the key and the value.
    """
    raw = read_toml(path)
    if "quick" not in raw:
        raise ConfigError(f"{path}: missing table [quick] (tau, min_steps)")
    table = check_table(str(path), "quick", raw["quick"], _KEYS, required=_KEYS)
    return Quick(tau=table["tau"], min_steps=table["min_steps"])


def quick_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` at the quick control step."""
    from rmpbench.scenario import with_changes

    return with_changes(scenario, tau=quick().tau_for(scenario))
