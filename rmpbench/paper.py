"""The paper's Tables II-V (compute times in s, joint drifts in rad), read from
``paper_tables.toml`` beside this module, where they are typed in as printed.

Zhang et al., "Comparisons among Six Numerical Methods for Solving Repetitive Motion Planning
of Redundant Robot Manipulators": Table II (four-petal compute time, 5 runs), Table III
(four-petal joint drift), Table IV (five-star joint drift), Table V (five-star compute time).
"""

from __future__ import annotations

from pathlib import Path

from rmpbench.data import read_toml

_TABLES: dict[str, dict[str, list[float]]] = read_toml(
    Path(__file__).with_name("paper_tables.toml")
)

#: Table II: compute time [s] of 5 runs, four-petal path.
TABLE_II = _TABLES["II"]
#: Table III: joint drift θ(15) − θ(0) [rad], joints 1-6, then the printed 2-norm.
TABLE_III = _TABLES["III"]
#: Table IV: joint drift θ(15) − θ(0) [rad], five-pointed star, joints 1-6, then the 2-norm.
TABLE_IV = _TABLES["IV"]
#: Table V: compute time [s] of 5 runs, five-pointed-star path.
TABLE_V = _TABLES["V"]

#: Per scenario: (compute-time table, drift table, their numbers in the paper).
PAPER = {
    "four_petals": (TABLE_II, TABLE_III, "II", "III"),
    "five_star": (TABLE_V, TABLE_IV, "V", "IV"),
}

#: The paper's stated bounds: end-effector error < 1e-5 m (four petals), < 6e-6 m (star).
PAPER_ERROR_BOUND = {"four_petals": 1e-5, "five_star": 6e-6}
