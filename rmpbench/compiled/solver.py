"""The Python face of a compiled kernel: a registry solver that can also hand its state to
the compiled loop.

:class:`CompiledSolver` serves the six PLPE methods and the compiled-tier adapters of
off-the-shelf solvers. ``solve(qp, settings, warm_start)`` runs the kernel once through
:func:`rmpbench.compiled.loop.solve_one` (a call from Python: the python-api tier);
``state(n, m, settings)`` builds the state that :func:`rmpbench.compiled.loop.closed_loop`
and the stream passes run with no Python per solve (the compiled tier).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from rmpbench.backends._common import initial_vector
from rmpbench.compiled.bundles import StepQP
from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SOLVE_TIME
from rmpbench.compiled.loop import solve_one
from rmpbench.errors import RmpbenchError
from rmpbench.problem import QP, Solution
from rmpbench.settings import SettingSpec, check_settings
from rmpbench.status import Status
from rmpbench.words import Clock, Family

#: make_state(n, m, settings, H, warm) -> a registered state; H None means H = I, an H
#: the first QP's (each QP's H is read by the kernel; see rmpbench.compiled.kernels).
StateFactory = Callable[..., Any]


class Unavailable(RmpbenchError, RuntimeError):
    """A compiled adapter cannot be registered here (library missing, version or symbols
    not those its struct layouts are pinned to); the message says why."""


class CompiledSolver:
    """A solver whose solve is a compiled kernel (see :mod:`rmpbench.compiled.kernels`).

    Attributes:
        name: registry name; family: a :class:`rmpbench.words.Family`.
        spec: the settings it takes (name → SettingSpec).
        make_state: ``make_state(n, m, settings, H=None, warm=True)``.
        describe: ``describe(status, iterations, info) -> str``, the message of an answer.
        needs_private_inputs: the kernel hands the QP's own arrays to code rmpbench does
            not control (a C-ABI library reads them where they lie, no copy; a numba
            plug-in's kernel may write them, and numba does not stop it): whoever runs it
            gives it arrays of its own, never ones another solver or the caller reads
            afterwards (:func:`rmpbench.stream.private_arrays`; :meth:`solve` copies the
            caller's QP). False for the package's own kernels, which never write their QP.
        compile_group: solvers of one group share their state classes, and so everything
            numba compiles for them (the six PLPE methods); by default, the solver's name.
    """

    has_kernel = True

    @property
    def needs_private_inputs(self) -> bool:
        """True for a numba plug-in (:attr:`rmpbench.words.Family.NUMBA_PLUGIN`)."""
        return self.family == Family.NUMBA_PLUGIN

    def __init__(
        self,
        name: str,
        family: str,
        spec: dict[str, SettingSpec],
        make_state: StateFactory,
        describe: Callable[[Status, int, np.ndarray], str] | None = None,
        compile_group: str | None = None,
    ) -> None:
        self.name = name
        self.compile_group = compile_group or name
        self.family = family
        self.spec = spec
        self.make_state = make_state
        self.describe = describe or (lambda status, iterations, info: f"{status.label}")
        self._states: dict[tuple, Any] = {}

    def state(self, n: int, m: int, settings: dict[str, Any], *, H=None, warm: bool = True):
        """A state for problems with n variables and m equality rows (m may be 0); H None:
        H = I in every QP, else the first QP's H (the kernel reads each QP's H)."""
        check_settings(self.name, self.spec, settings)
        return self.make_state(n, m, settings, H=H, warm=warm)

    def _state_for(self, qp: QP, settings: dict[str, Any], warm: bool):
        # one state for H = I and one for any other H (a state made with an H reads each
        # QP's: the cost form's H changes at every step)
        identity = bool(np.array_equal(qp.H, np.eye(qp.n)))
        key = (qp.n, qp.m, repr(sorted(settings.items())), identity, warm)
        if key not in self._states:
            if len(self._states) >= 4:  # a few sizes and modes at a time, not a leak
                self._states.pop(next(iter(self._states)))
            self._states[key] = self.state(
                qp.n, qp.m, settings, H=None if identity else qp.H, warm=warm
            )
        return self._states[key]

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        """Solve ``qp`` once from ``warm_start`` (a Solution, U (n+m,) or x (n,)).

        Without a warm start the solve is cold (a state in cold mode: nothing carried over
        from an earlier call); with one, the state is in warm mode and keeps what the
        solver keeps between calls (DAQP its working set, OSQP its iterates). A solver that
        ``needs_private_inputs`` solves a copy of ``qp``'s arrays: the caller's are never
        handed to it.
        """
        U = initial_vector(qp, warm_start)
        state = self._state_for(qp, settings, warm=warm_start is not None)
        if self.needs_private_inputs:
            step = StepQP(*(np.array(a, dtype=np.float64, order="C") for a in qp))
        else:
            step = StepQP(*qp)
        start = time.perf_counter()
        code, iterations = solve_one(state, step, U)
        elapsed = time.perf_counter() - start
        status = Status(code)
        # an answer (x, ς) only where the kernel produced one (a kernel leaves U as it was
        # when it has none, so anything else would hand back the warm start)
        usable = status == Status.SOLVED and bool(np.all(np.isfinite(U)))
        info = state.info
        internal = float(info[INFO_SOLVE_TIME])
        return Solution(
            solver=self.name,
            status=status,
            x=U[: qp.n].copy() if usable else None,
            dual=U[qp.n :].copy() if usable else None,
            message=self.describe(status, int(iterations), info),
            iterations=int(iterations) if iterations >= 0 else None,
            wall_time=elapsed,
            solve_time=internal if np.isfinite(internal) else None,
            clock=Clock.SOLVER if np.isfinite(internal) else None,  # the library's own clock
            U=U if usable else None,
            residual=float(info[INFO_RESIDUAL]) if np.isfinite(info[INFO_RESIDUAL]) else None,
        )
