"""How a scenario writes its end-effector task into the QP: the ``[task]`` table.

Two QP classes:

- ``form = "equality"`` (the default, the paper's): the task is m equality rows
  J θ̇ = ṙ (eq. (12)) and H = I (eq. (11));
- ``form = "cost"`` (differential IK as mink and pink write it): the task is a weighted
  least-squares cost, min ½‖J θ̇ − ṙ‖²_W + ½·damping·‖θ̇‖² + λ(θ − θ(0))ᵀθ̇, that is

      H = JᵀWJ + damping·I,   c = −JᵀWṙ + λ(θ − θ(0)),   no equality rows (m = 0),

  with the bounds of eq. (10) as in the equality form; ṙ is the rdot of eq. (12).

A scenario file::

    [task]
    form = "cost"
    weight = 1.0        # W: the position weight, a number or one per task axis [1]
    damping = 1e-3      # the Levenberg-Marquardt damping of θ̇ [1]

``damping`` is not ``lambda``: ``lambda`` (of [scenario]) is the drift-free coefficient of
eq. (4), which the cost form keeps in c.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rmpbench.data import check_keys
from rmpbench.errors import ConfigError

EQUALITY = "equality"
COST = "cost"
FORMS = (EQUALITY, COST)
TASK_KEYS = {"form", "weight", "damping"}


@dataclass(frozen=True)
class TaskForm:
    """The QP class of a scenario's task.

    Attributes:
        form: "equality" (m task rows as equalities, H = I) or "cost" (weighted least
            squares, m = 0 equality rows).
        weight: W, the position weight per task axis (m,) (cost form only; ones otherwise).
        damping: the damping added to H = JᵀWJ (cost form only; 0 otherwise).
    """

    form: str = EQUALITY
    weight: tuple[float, ...] = ()
    damping: float = 0.0

    @property
    def cost(self) -> bool:
        """True for the cost form (m = 0 equality rows)."""
        return self.form == COST

    def equality_rows(self, m: int) -> int:
        """The QP's equality rows for a task of m axes: m, or 0 in the cost form."""
        return 0 if self.cost else m

    def weights(self, m: int) -> np.ndarray:
        """W as a float64 vector (m,) (ones in the equality form, where it is unused)."""
        if not self.cost:
            return np.ones(m)
        return np.array(self.weight, dtype=np.float64)

    def settings(self) -> dict[str, Any]:
        """The task's settings as scalars, for reports and the fingerprint (the weight a
        number when every axis has the same, else its entries joined by commas)."""
        if not self.cost:
            return {"form": self.form}
        same = len(set(self.weight)) == 1
        weight = self.weight[0] if same else ",".join(f"{w:g}" for w in self.weight)
        return {"form": self.form, "weight": weight, "damping": self.damping}


def _number(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: [task] {key} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise ConfigError(f"{where}: [task] {key} must be finite and ≥ 0, got {value!r}")
    return value


def _weight(where: str, value: Any, m: int) -> tuple[float, ...]:
    """W per task axis from a number or a list of m numbers."""
    if isinstance(value, list):
        if len(value) != m:
            raise ConfigError(
                f"{where}: [task] weight must be a number or a list of {m} numbers (one per "
                f"task axis), got {len(value)}"
            )
        weight = tuple(_number(where, "weight", v) for v in value)
    else:
        weight = (_number(where, "weight", value),) * m
    if not any(w > 0 for w in weight):
        raise ConfigError(f"{where}: [task] weight must have an entry > 0, got {list(weight)}")
    return weight


def parse_task(where: str, table: Any, m: int) -> TaskForm:
    """The TaskForm of a scenario's [task] table (None: the equality form) for a task of m
    axes; ConfigError naming the key for an unknown key or a bad value."""
    if table is None:
        return TaskForm()
    check_keys(where, "task", table, sorted(TASK_KEYS))
    form = table.get("form", EQUALITY)
    if form not in FORMS:
        raise ConfigError(f"{where}: [task] form must be one of {list(FORMS)}, got {form!r}")
    if form == EQUALITY:
        extra = sorted(set(table) & {"weight", "damping"})
        if extra:
            raise ConfigError(f'{where}: [task] {extra} apply to form = "cost" only')
        return TaskForm()
    weight = _weight(where, table.get("weight", 1.0), m)
    damping = _number(where, "damping", table.get("damping", 1e-3))
    if damping <= 0:
        raise ConfigError(
            f"{where}: [task] damping must be > 0 (H = JᵀWJ + damping·I is singular for a "
            f"redundant arm without it), got {damping!r}"
        )
    return TaskForm(form=COST, weight=weight, damping=damping)
