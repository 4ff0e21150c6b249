"""Native adapters that keep a solver's workspace between calls (beside the qpsolvers path).

qpsolvers builds each solver's problem from scratch on every call. In a control loop the
problem's structure does not change from step to step, so a solver can keep its workspace
and be updated and warm-started instead; these adapters measure what each solver can do
then. Registered as "daqp-native", "osqp-native" and "proxqp-native". A call with a warm
start updates the kept workspace; a call without one sets up a new workspace (a cold solve
is cold: nothing is carried over from an unrelated earlier problem).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rmpbench.backends._common import answer, paper_dual, primal_start, raised
from rmpbench.backends.settings_specs import library_spec
from rmpbench.problem import QP, Solution
from rmpbench.words import Clock


class DaqpNative:
    """DAQP's own Python call: simple bounds and equality rows, warm-started active set."""

    family = "native"
    name = "daqp-native"

    @property
    def spec(self):
        """daqp.solve's settings."""
        return library_spec("daqp")

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        import daqp

        n, m = qp.n, qp.m
        upper = np.concatenate([qp.ub, qp.rdot])
        lower = np.concatenate([qp.lb, qp.rdot])
        sense = np.zeros(n + m, dtype=np.int32)
        sense[n:] = 5  # equality
        x0 = primal_start(qp, warm_start)
        extra = {} if x0 is None else {"primal_start": x0}
        start = time.perf_counter()
        x, _, flag, info = daqp.solve(qp.H, qp.c, qp.J, upper, lower, sense, **settings, **extra)
        return answer(
            self.name,
            qp,
            x,
            found=flag == 1,
            message=f"daqp exit flag {flag}",
            start=start,
            wall=time.perf_counter() - start,
            dual=paper_dual(np.asarray(info["lam"])[n:], m),
            iterations=int(info["iterations"]),
            build_time=float(info["setup_time"]),
            # DAQP's own clock: its setup (factorisations of this call) and its solve
            solve_time=float(info["setup_time"]) + float(info["solve_time"]),
            clock=Clock.SOLVER,
        )


class OsqpNative:
    """OSQP with one workspace: set up once per problem size, then ``update`` and warm start.

    Constraints are stacked as l ≤ [J; I] x ≤ u, the equality rows with l = u = rdot. The
    sparsity pattern is dense (every entry of J and of the upper triangle of H is stored),
    so the values can be updated in place. A change of settings or size sets up again.
    """

    family = "native"
    name = "osqp-native"

    @property
    def spec(self):
        """OSQP's settings."""
        return library_spec("osqp")

    def __init__(self) -> None:
        self._solver = None
        self._key: tuple | None = None
        self._H: np.ndarray | None = None

    def _setup(self, qp: QP, settings: dict[str, Any]) -> None:
        import osqp
        import scipy.sparse as sp

        n, m = qp.n, qp.m
        P = sp.csc_matrix((self._upper_data(qp.H), *self._upper_pattern(n)), shape=(n, n))
        A = sp.csc_matrix(np.vstack([np.ones((m, n)), np.eye(n)]))
        A.data[:] = self._a_data(qp)
        solver = osqp.OSQP()
        solver.setup(
            P,
            qp.c,
            A,
            np.concatenate([qp.rdot, qp.lb]),
            np.concatenate([qp.rdot, qp.ub]),
            verbose=False,
            warm_starting=True,
            **settings,
        )
        self._solver = solver
        self._H = qp.H.copy()

    @staticmethod
    def _upper_pattern(n: int):
        rows, cols = [], []
        for j in range(n):
            for i in range(j + 1):
                rows.append(i)
                cols.append(j)
        indices = np.array(rows, dtype=np.int64)
        indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int64)
        return indices, indptr

    @staticmethod
    def _upper_data(H: np.ndarray) -> np.ndarray:
        n = H.shape[0]
        return np.concatenate([H[: j + 1, j] for j in range(n)])

    @staticmethod
    def _a_data(qp: QP) -> np.ndarray:
        # csc of [J; I] with J dense: column j holds J[:, j] then the 1 of row m + j
        n, m = qp.n, qp.m
        data = np.empty((n, m + 1))
        data[:, :m] = qp.J.T
        data[:, m] = 1.0
        return data.ravel()

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        key = (qp.n, qp.m, tuple(sorted(settings.items())))
        start = time.perf_counter()
        try:
            # a cold call (no warm start) sets up afresh: nothing carries over from an
            # unrelated earlier problem; a warm one updates the kept workspace
            if self._key != key or warm_start is None:
                self._setup(qp, settings)
                self._key = key
            else:
                upd = {
                    "q": qp.c,
                    "l": np.concatenate([qp.rdot, qp.lb]),
                    "u": np.concatenate([qp.rdot, qp.ub]),
                    "Ax": self._a_data(qp),
                }
                if not np.array_equal(qp.H, self._H):
                    upd["Px"] = self._upper_data(qp.H)
                    self._H = qp.H.copy()
                self._solver.update(**upd)
            x0 = primal_start(qp, warm_start)
            if x0 is not None:
                self._solver.warm_start(x=x0)
            res = self._solver.solve()
        except Exception as exc:
            self._key = None
            return raised(self.name, exc, start)
        wall = time.perf_counter() - start
        info = res.info
        status = str(getattr(info, "status", "")).lower()
        return answer(
            self.name,
            qp,
            res.x,
            found=status == "solved",
            message=f"osqp status {status!r}",
            start=start,
            wall=wall,
            dual=paper_dual(res.y, qp.m),
            iterations=int(info.iter),
            build_time=float(getattr(info, "update_time", 0.0) or getattr(info, "setup_time", 0.0)),
            # OSQP's own clock for the call: setup or update, solve and polish
            solve_time=float(info.run_time),
            clock=Clock.SOLVER,
        )


class ProxqpNative:
    """ProxQP's dense backend with box constraints: init once per size, then update and
    warm start from the previous result."""

    family = "native"
    name = "proxqp-native"

    @property
    def spec(self):
        """ProxQP's settings."""
        return library_spec("proxqp")

    def __init__(self) -> None:
        self._qp = None
        self._key: tuple | None = None
        self._has_result = False

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        from proxsuite import proxqp

        key = (qp.n, qp.m, tuple(sorted(settings.items())))
        start = time.perf_counter()
        try:
            # a cold call (no warm start) sets up afresh: nothing carries over from an
            # unrelated earlier problem; a warm one updates the kept workspace
            if self._key != key or warm_start is None:
                solver = proxqp.dense.QP(qp.n, qp.m, 0, True)
                for name, value in settings.items():
                    setattr(solver.settings, name, value)
                solver.init(qp.H, qp.c, qp.J, qp.rdot, None, None, None, qp.lb, qp.ub)
                self._qp, self._key, self._has_result = solver, key, False
            else:
                self._qp.update(H=qp.H, g=qp.c, A=qp.J, b=qp.rdot, l_box=qp.lb, u_box=qp.ub)
            # warm start from the workspace's previous result only when the caller passes a
            # warm start (the previous step of a loop) and the workspace holds a result of a
            # problem of this size: on a fresh workspace ProxQP 0.8 dereferences the empty
            # previous result and the process dies (SIGSEGV); from an unrelated problem it
            # may report the next one primal infeasible.
            self._qp.settings.initial_guess = (
                proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                if warm_start is not None and self._has_result
                else proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            )
            self._qp.solve()
            self._has_result = True
        except Exception as exc:
            self._key = None
            return raised(self.name, exc, start)
        wall = time.perf_counter() - start
        res = self._qp.results
        return answer(
            self.name,
            qp,
            res.x,
            found=res.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED,
            message=f"proxqp status {res.info.status}",
            start=start,
            wall=wall,
            dual=paper_dual(res.y, qp.m),
            iterations=int(res.info.iter),
            # ProxQP times itself [µs] only with settings.compute_timings (the presets set it);
            # without it it reports 0, and the time is the wrapper's around init/update and solve
            build_time=float(res.info.setup_time) * 1e-6 or None,
            solve_time=float(res.info.run_time) * 1e-6 or wall,
            clock=Clock.SOLVER if res.info.run_time > 0 else Clock.WRAPPER,
        )


NATIVE = (DaqpNative, OsqpNative, ProxqpNative)
