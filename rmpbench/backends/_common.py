"""What every adapter shares: failure Solutions, warm-start extraction and the dual's sign."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rmpbench.backends.feasibility import is_feasible
from rmpbench.errors import InvalidProblem
from rmpbench.problem import QP, Solution
from rmpbench.status import Status


def raised(name: str, exc: Exception, start: float) -> Solution:
    """A Solution for a backend that raised: status FAILED, the exception as the message."""
    return Solution(
        solver=name,
        status=Status.FAILED,
        message=f"{type(exc).__name__}: {exc}",
        wall_time=time.perf_counter() - start,
    )


def not_found(name: str, qp: QP, message: str, start: float) -> Solution:
    """A Solution for a backend that gave no point: INFEASIBLE only when an LP proves it.

    The wall time is read before the LP check, so it is the backend's time alone.
    """
    wall = time.perf_counter() - start
    feasible = is_feasible(qp)
    if feasible is False:
        message = f"{message}; no point satisfies Jx = rdot and the bounds (LP check)"
    return Solution(
        solver=name,
        status=Status.INFEASIBLE if feasible is False else Status.FAILED,
        message=message,
        wall_time=wall,
    )


def answer(
    name: str,
    qp: QP,
    x: Any,
    *,
    found: bool,
    message: str,
    start: float,
    wall: float,
    dual: np.ndarray | None = None,
    iterations: int | None = None,
    build_time: float | None = None,
    solve_time: float | None = None,
    clock: str | None = None,
) -> Solution:
    """The Solution of a backend's call: SOLVED with x when the backend ``found`` a finite
    x, else :func:`not_found` (which tells an infeasible problem apart by an LP); ``clock``
    says whose clock ``solve_time`` is (:class:`rmpbench.words.Clock`)."""
    if not found or x is None or not np.all(np.isfinite(x)):
        return not_found(name, qp, message, start)
    return Solution(
        solver=name,
        status=Status.SOLVED,
        x=np.array(x, dtype=np.float64),
        dual=dual,
        message=message,
        iterations=iterations,
        wall_time=wall,
        build_time=build_time,
        solve_time=solve_time,
        clock=clock if solve_time is not None else None,
    )


def initial_vector(qp: QP, warm_start: Any) -> np.ndarray:
    """U⁰ = [x; ς] (n+m,) from a warm start; zero without one (a cold start).

    A warm start is a Solution (its U, else its x and dual), an (n+m,) vector U or an (n,)
    primal x.

    Raises:
        ValueError: a warm start of any other shape, or with non-finite entries.
    """
    n, m = qp.n, qp.m
    U = np.zeros(n + m)
    if warm_start is None:
        return U
    if isinstance(warm_start, Solution):
        if warm_start.U is not None and np.shape(warm_start.U) == (n + m,):
            return _finite(np.array(warm_start.U, dtype=np.float64))
        if warm_start.x is None:
            return U
        U[:n] = _checked(warm_start.x, n, "warm_start.x")
        if warm_start.dual is not None and np.shape(warm_start.dual) == (m,):
            U[n:] = warm_start.dual
        return _finite(U)
    arr = np.asarray(warm_start, dtype=np.float64)
    if arr.shape == (n + m,):
        return _finite(arr.copy())
    if arr.shape == (n,):
        U[:n] = arr
        return _finite(U)
    raise InvalidProblem(f"warm_start: expected shape ({n + m},) or ({n},), got {arr.shape}")


def primal_start(qp: QP, warm_start: Any) -> np.ndarray | None:
    """The primal x (n,) of a warm start (see :func:`initial_vector`), or None without one."""
    if warm_start is None or (isinstance(warm_start, Solution) and warm_start.x is None):
        return None
    return initial_vector(qp, warm_start)[: qp.n].copy()


def _checked(x: Any, n: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (n,):
        raise InvalidProblem(f"{name}: expected shape ({n},), got {arr.shape}")
    return arr


def _finite(U: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(U)):
        raise InvalidProblem("warm_start: contains NaN or infinite entries")
    return U


def paper_dual(y: Any, m: int) -> np.ndarray | None:
    """The equality multiplier in the paper's sign from a solver's y.

    qpsolvers (for every backend), DAQP, OSQP and ProxQP state stationarity as Hx + c + Jᵀy = 0 (for
    the equality rows); the paper writes Hx + c = Jᵀς + ℘⁻ − ℘⁺ (eq. (15)), so ς = −y.
    Returns None when y is missing or not of length m.
    """
    if y is None:
        return None
    arr = np.asarray(y, dtype=np.float64).ravel()
    return -arr[:m].copy() if arr.shape[0] >= m else None
