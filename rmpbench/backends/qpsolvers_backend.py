"""Every installed qpsolvers backend as a registry entry (qpsolvers' own names).

Each answer keeps the solver's own words and clock where qpsolvers hands them on (its
``Solution.extras``): the status the solver gave (:func:`solver_status`) and the time it
measured itself (:func:`own_time`, clock "solver"); where a solver reports no time of its
own, ``solve_time`` is qpsolvers' timer around the binding's call (clock "wrapper").
"""

from __future__ import annotations

import os
import re
import tempfile
import time
import warnings
from typing import Any

import numpy as np
import qpsolvers

from rmpbench.backends._common import answer, paper_dual, primal_start, raised
from rmpbench.backends.settings_specs import qpsolvers_spec
from rmpbench.problem import QP, Solution
from rmpbench.words import Clock


def _iterations(extras: dict) -> int | None:
    for key in ("iterations", "iter"):
        if key in extras:
            value = extras[key]
            if np.ndim(value) == 0:
                return int(value)
            return int(np.asarray(value).ravel()[0])
    info = extras.get("info")
    for attr in ("iter", "iterations"):
        if info is not None and hasattr(info, attr):
            return int(getattr(info, attr))
    return None


def _info_time(attr: str, unit: float):
    def read(extras: dict) -> float | None:
        return float(getattr(extras.get("info"), attr, 0.0) or 0.0) * unit or None

    return read


#: How each backend's own time for the call [s] is read from qpsolvers' extras: Clarabel's
#: solve_time (its setup included); OSQP's and PIQP's info.run_time (setup, solve and
#: polish) [s]; ProxQP's info.run_time [µs]; SCS's setup_time + solve_time [ms]. PIQP and
#: ProxQP time themselves only with compute_timings (else 0: no time of their own).
_OWN_TIME = {
    "clarabel": lambda extras: extras.get("solve_time"),
    "osqp": _info_time("run_time", 1.0),
    "piqp": _info_time("run_time", 1.0),
    "proxqp": _info_time("run_time", 1e-6),
    "scs": lambda extras: (
        1e-3 * (extras["setup_time"] + extras["solve_time"]) if "solve_time" in extras else None
    ),
}


def own_time(name: str, extras: dict) -> float | None:
    """The time [s] backend ``name`` measured itself for the call, from qpsolvers' extras;
    None where it reports none (DAQP, quadprog and HiGHS through qpsolvers)."""
    read = _OWN_TIME.get(name)
    value = read(extras) if read is not None else None
    return float(value) if value is not None and np.isfinite(value) and value > 0 else None


def solver_status(extras: dict) -> str | None:
    """The status word the solver gave (Clarabel's ``Solved``, OSQP's ``solved``, PIQP's
    ``PIQP_SOLVED``, ProxQP's ``PROXQP_SOLVED``, SCS's ``solved``), None where qpsolvers
    keeps none."""
    info = extras.get("info")
    status = extras.get("status", getattr(info, "status", None))
    if status is None:
        return None
    return str(getattr(status, "name", status))


#: What marks a qpsolvers warning as the solver's verdict on a failed solve.
_VERDICT = re.compile(r"status|returned|raised a")


def _highs_log(problem: qpsolvers.Problem, settings: dict[str, Any]) -> str:
    """HiGHS's own words on ``problem``: its model status and ERROR lines, from an untimed
    second solve with its log written to a file ("" when none can be read)."""
    fd, path = tempfile.mkstemp(suffix=".log", prefix="rmpbench-highs-")
    os.close(fd)
    try:
        logged = {**settings, "output_flag": True, "log_to_console": False, "log_file": path}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            qpsolvers.solve_problem(problem, solver="highs", **logged)
        with open(path, encoding="utf-8", errors="replace") as fh:
            log = fh.read()
    except Exception:  # the first solve's failure stands; its explanation is a bonus
        return ""
    finally:
        os.unlink(path)
    status = re.search(r"^Model status\s*:\s*(.+?)\s*$", log, re.MULTILINE)
    errors = [" ".join(line.split()[1:]) for line in log.splitlines() if line.startswith("ERROR")]
    words = f"highs model status {status.group(1)!r}" if status else "highs"
    return f"{words}: {'; '.join(errors)}" if errors else words


class QpsolversBackend:
    """A qpsolvers backend called through ``qpsolvers.solve_problem``."""

    family = "qpsolvers"

    def __init__(self, name: str) -> None:
        self.name = name

    @property
    def spec(self):
        """The settings this backend takes (None: unknown, not checked)."""
        return qpsolvers_spec(self.name)

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        """Solve ``qp``; ``warm_start`` (a Solution or an (n,) x) becomes qpsolvers' initvals."""
        initvals = primal_start(qp, warm_start)
        # no equality rows (the cost form): A = b = None, as qpsolvers has it
        A, b = (qp.J, qp.rdot) if qp.m else (None, None)
        problem = qpsolvers.Problem(qp.H, qp.c, None, None, A, b, qp.lb, qp.ub)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                sol = qpsolvers.solve_problem(
                    problem, solver=self.name, initvals=initvals, **settings
                )
        except Exception as exc:
            return raised(self.name, exc, start)
        elapsed = time.perf_counter() - start
        extras = sol.extras if isinstance(sol.extras, dict) else {}
        own = own_time(self.name, extras)
        return answer(
            self.name,
            qp,
            sol.x,
            found=bool(sol.found),
            message=self._message(bool(sol.found), extras, caught, problem, settings),
            start=start,
            wall=elapsed,
            dual=paper_dual(sol.y, qp.m),
            iterations=_iterations(extras),
            build_time=getattr(sol, "build_time", None),
            solve_time=own if own is not None else getattr(sol, "solve_time", None),
            clock=Clock.SOLVER if own is not None else Clock.WRAPPER,
        )

    def _message(self, found: bool, extras: dict, caught, problem, settings) -> str:
        """The solver's status and, on a failure, its own explanation: what qpsolvers warned
        (the solver's words) and, for HiGHS, which qpsolvers hands on no status, its log."""
        status = solver_status(extras)
        words = f"{self.name} status {status}" if status else ""
        if found and self.name == "highs":  # qpsolvers' found: HiGHS's model status kOptimal
            return "highs model status 'Optimal'"
        if found:
            return words or f"{self.name} reports success"
        # qpsolvers warns with the solver's verdict ("OSQP exited with status …", "quadprog
        # raised a ValueError: …"); its notes on matrix formats and warm starts are no verdict
        said = [str(w.message) for w in caught if _VERDICT.search(str(w.message))]
        said = [s for s in said if not status or status not in s]
        if self.name == "highs":
            said.insert(0, _highs_log(problem, settings))
        said = [s for s in dict.fromkeys([words, *said]) if s]
        return "; ".join(said) or f"{self.name} found no solution (no status reported)"


def installed_backends() -> list[str]:
    """Names of the qpsolvers backends that import on this machine."""
    return sorted(qpsolvers.available_solvers)
