"""The one status type of rmpbench, shared by compiled (numba) and Python code.

A :class:`Status` is an ``IntEnum``: compiled kernels return its integer value, Python code
compares with its members (never with bare integers or strings), and tables store its
``label`` ("solved", "max_iter", …).
"""

from __future__ import annotations

from enum import IntEnum

from rmpbench.errors import ConfigError


class Status(IntEnum):
    """What became of one solve.

    - SOLVED: the solver's stopping rule was met, and the answer passed rmpbench's checks
      (feasible, and optimal by scaled KKT residuals at the preset's accuracy);
    - MAX_ITER: the iteration or time budget ran out first;
    - INFEASIBLE: no point satisfies Jx = rdot and the bounds (where it can be told);
    - SINGULAR: the method needs M⁻¹ and S = J H⁻¹ Jᵀ is singular (J rank-deficient);
    - FAILED: a breakdown, an error, or a point that violates the constraints;
    - INACCURATE: the solver said solved, but the scaled KKT residuals exceed the preset's
      tolerance (the residuals are kept with the answer);
    - NOT_RUN: the step was never attempted (a closed loop stopped at its time limit);
    - NOT_APPLICABLE: the solver does not apply to the problem (a structured method on a
      dense H), refused before solving; its label is "n/a" (as
      :attr:`rmpbench.words.CaseStatus.NOT_APPLICABLE`), never a failure.
    """

    SOLVED = 0
    MAX_ITER = 1
    INFEASIBLE = 2
    SINGULAR = 3
    FAILED = 4
    INACCURATE = 5
    NOT_RUN = 6
    NOT_APPLICABLE = 7

    @property
    def label(self) -> str:
        """The lower-case name used in tables and messages ("solved", "max_iter", …; "n/a"
        for NOT_APPLICABLE)."""
        return "n/a" if self is Status.NOT_APPLICABLE else self.name.lower()

    def __str__(self) -> str:
        return self.label

    @classmethod
    def parse(cls, value: Status | int | str) -> Status:
        """A Status from a member, its integer value or its label; ValueError otherwise."""
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            if value == Status.NOT_APPLICABLE.label:
                return Status.NOT_APPLICABLE
            try:
                return cls[value.upper()]
            except KeyError:
                pass
        elif isinstance(value, int) and not isinstance(value, bool):
            try:
                return cls(value)
            except ValueError:
                pass
        raise ConfigError(
            f"status: {value!r} is not a status; valid: {', '.join(s.label for s in cls)}"
        )


#: The statuses as the plain ints compiled code returns (numba freezes module globals as
#: constants): the one place the compiled modules take them from.
SOLVED_CODE = int(Status.SOLVED)
MAX_ITER_CODE = int(Status.MAX_ITER)
INFEASIBLE_CODE = int(Status.INFEASIBLE)
SINGULAR_CODE = int(Status.SINGULAR)
FAILED_CODE = int(Status.FAILED)
INACCURATE_CODE = int(Status.INACCURATE)
NOT_RUN_CODE = int(Status.NOT_RUN)
NOT_APPLICABLE_CODE = int(Status.NOT_APPLICABLE)


#: Every label, in value order.
LABELS: tuple[str, ...] = tuple(s.label for s in Status)
