"""name → solver: the six PLPE methods, the compiled-tier adapters, every installed
qpsolvers backend, the native adapters, cvxpy and the plug-ins.

A solver is any object with ``name``, ``family`` and
``solve(qp: QP, settings: dict, warm_start) -> Solution``; one with ``has_kernel`` also
gives ``state(n, m, settings)`` for the compiled loop. :func:`register` adds one.

The registry fills on first use (the first :func:`get_solver`, :func:`available_solvers`
or :func:`register`), not when rmpbench is imported: importing rmpbench imports no solver
backend, checks no C library and loads no plug-in, so a process that never asks for a
solver (a worker's start-up, ``rmpbench list scenarios``) pays nothing for them.
"""

from __future__ import annotations

import importlib
import time
import warnings
from typing import Any, Protocol

from rmpbench.backends._common import initial_vector
from rmpbench.checks import checked_status
from rmpbench.compiled.solver import Unavailable
from rmpbench.presets import load_preset
from rmpbench.problem import QP, Solution, SolverContractError, make_qp
from rmpbench.settings import check_settings
from rmpbench.status import Status


class Solver(Protocol):
    """What the registry holds."""

    name: str
    family: str

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution: ...


_REGISTRY: dict[str, Solver] = {}
_FILLED = False
#: name → why a known solver is not registered here (`rmpbench list solvers` shows it).
UNAVAILABLE: dict[str, str] = {}

#: Modules of the compiled-tier adapters; each has make_solver() (or raises Unavailable).
COMPILED_ADAPTERS = {
    "daqp-compiled": "rmpbench.backends.daqp_compiled",
    "osqp-compiled": "rmpbench.backends.osqp_compiled",
    "quadprog-compiled": "rmpbench.backends.quadprog_compiled",
}


def _compiled_adapters() -> None:
    for name, module in COMPILED_ADAPTERS.items():
        try:
            solver = importlib.import_module(module).make_solver()
        except ModuleNotFoundError as exc:
            UNAVAILABLE[name] = f"{exc}"
        except Unavailable as exc:
            UNAVAILABLE[name] = str(exc)
        else:
            _REGISTRY[name] = solver


#: Entry-point group of solver plug-ins: each entry is a zero-argument callable returning a
#: solver (see register); they are registered when the registry fills (a plug-in may import
#: rmpbench itself).
PLUGIN_GROUP = "rmpbench.solvers"
#: plug-in solver name → the distribution (package) that provides it.
PLUGINS: dict[str, str] = {}


def load_plugins() -> None:
    from importlib.metadata import entry_points

    for ep in entry_points(group=PLUGIN_GROUP):
        package = getattr(ep.dist, "name", None) or ep.module
        try:
            solver = ep.load()()
            register(solver)
        except Exception as exc:  # a broken plug-in stops nothing; it says so
            warnings.warn(
                f"rmpbench: solver plug-in {ep.name!r} ({ep.value}, package {package}) was not "
                f"loaded: {type(exc).__name__}: {exc}",
                RuntimeWarning,
                stacklevel=2,
            )
            UNAVAILABLE[ep.name] = f"plug-in from {package} failed to load: {exc}"
            continue
        PLUGINS[solver.name] = package


def _ensure() -> None:
    """Fill the registry once: the built-in solvers, then the plug-ins."""
    global _FILLED
    if _FILLED:
        return
    _FILLED = True
    _populate()
    load_plugins()


def _populate() -> None:
    from rmpbench.backends.cvxpy_backend import CvxpyBackend, installed_cvxpy_solvers
    from rmpbench.backends.native import NATIVE
    from rmpbench.backends.qpsolvers_backend import QpsolversBackend, installed_backends
    from rmpbench.plpe.methods import METHODS
    from rmpbench.plpe.solver import plpe_solver
    from rmpbench.structured import make_solver as structured_solver

    for method in METHODS:
        _REGISTRY[method] = plpe_solver(method)
    structured = structured_solver()  # the exact structured method, beside the six
    _REGISTRY[structured.name] = structured
    _compiled_adapters()
    for name in installed_backends():
        _REGISTRY[name] = QpsolversBackend(name)
    for adapter in NATIVE:
        base = adapter.name.removesuffix("-native")
        if base in _REGISTRY:
            _REGISTRY[adapter.name] = adapter()
    for solver in installed_cvxpy_solvers():
        backend = CvxpyBackend(solver)
        _REGISTRY[backend.name] = backend


def register(solver: Solver, *, replace: bool = False) -> None:
    """Add ``solver`` under ``solver.name``.

    Raises:
        TypeError: ``solver`` lacks a string ``name`` or ``family`` or a callable ``solve``.
        ValueError: the name is taken (pass ``replace=True``).
    """
    missing = [
        what
        for what, ok in (
            ("a string 'name'", isinstance(getattr(solver, "name", None), str)),
            ("a string 'family'", isinstance(getattr(solver, "family", None), str)),
            (
                "a method 'solve(qp, settings, warm_start)'",
                callable(getattr(solver, "solve", None)),
            ),
        )
        if not ok
    ]
    if missing:
        raise TypeError(f"solver: {solver!r} is not a solver: it needs {', '.join(missing)}")
    _ensure()
    if not solver.name:
        raise ValueError("solver: the name must not be empty")
    if solver.name in _REGISTRY and not replace:
        raise ValueError(f"solver: {solver.name!r} is already registered")
    _REGISTRY[solver.name] = solver


def unregister(name: str) -> None:
    """Remove a solver added with :func:`register`."""
    _ensure()
    _REGISTRY.pop(name, None)


def available_solvers(family: str | None = None) -> list[str]:
    """Registered solver names (the six methods first), optionally of one family.

    Families: "plpe" (the paper's methods), "compiled" (off-the-shelf solvers called from
    compiled code), "qpsolvers", "native" (Python-API adapters that keep a workspace between
    calls), "cvxpy"; "qp" means every off-the-shelf one (all but "plpe").
    """
    _ensure()
    names = list(_REGISTRY)
    if family is None:
        return names
    if family == "qp":
        return [n for n in names if _REGISTRY[n].family != "plpe"]
    return [n for n in names if _REGISTRY[n].family == family]


def get_solver(name: str) -> Solver:
    """The registered solver ``name``; a ValueError lists the valid names otherwise."""
    _ensure()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"solver: unknown solver {name!r}; valid solvers: {', '.join(_REGISTRY)}"
        ) from None


def solve_qp(
    name: str,
    qp: QP,
    *,
    preset: str = "paper",
    warm_start: Any = None,
    verify: bool = True,
    **settings: Any,
) -> Solution:
    """Solve a validated QP with solver ``name``; never raises on a solver's failure.

    With ``verify`` (the default) the answer goes through rmpbench.checks: an answer
    labelled solved that is infeasible becomes FAILED, one that is not optimal by scaled KKT
    residuals becomes INACCURATE (the residuals are in ``extras["kkt"]``), an "infeasible"
    that an LP disproves becomes FAILED. A closed loop passes ``verify=False``: it acts on
    the solver's own verdict, as the compiled loop does.

    Settings given here override those of the preset. An answer the solver labels "solved"
    that violates Jx = rdot or the bounds by more than the preset's feasibility_tol is
    relabelled "failed": a point that is not feasible is never reported as solved.
    """
    solver = get_solver(name)
    spec = load_preset(preset)
    merged = spec.settings_for(name)
    merged.update(settings)
    spec_of = getattr(solver, "spec", None)
    if spec_of is not None:
        merged = check_settings(name, spec_of, merged)
    if warm_start is not None:
        initial_vector(qp, warm_start)  # a ValueError for a warm start of the wrong shape
    start = time.perf_counter()
    try:
        sol = solver.solve(qp, merged, warm_start)
    except SolverContractError:
        raise
    except Exception as exc:
        return Solution(
            solver=name,
            status=Status.FAILED,
            message=f"{type(exc).__name__}: {exc}",
            wall_time=time.perf_counter() - start,
        )
    if not isinstance(sol, Solution):
        raise SolverContractError(
            f"solver {name!r} returned {type(sol).__name__}, not a rmpbench Solution"
        )
    if not verify:
        return sol
    status, note, residuals = checked_status(qp, sol.x, sol.status, spec, sol.dual)
    if residuals:
        sol.extras["kkt"] = residuals
    if note:
        sol.status, sol.message = status, f"{note}; {sol.message}"
    return sol


def solve(
    solver: str,
    H,
    c,
    J,
    rdot,
    lb,
    ub,
    *,
    preset: str = "paper",
    warm_start: Any = None,
    **settings: Any,
) -> Solution:
    """Minimise ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub with the registered ``solver``.

    Args:
        solver: a name from :func:`available_solvers` ("E47", "daqp", "cvxpy-clarabel", …).
        H: Hessian (n×n), symmetric positive definite; I in the RMP scheme (eq. (11)).
        c: linear cost (n,); λ(θ − θ(0)) [rad/s] in the RMP scheme.
        J: equality matrix (m×n), m ≤ n; the Jacobian 𝒥(θ) [m/rad] (eq. (12)).
        rdot: equality right-hand side (m,); the end-effector velocity [m/s] (eq. (12)).
        lb: lower bound ζ⁻ on x [rad/s] (eq. (10)).
        ub: upper bound ζ⁺ on x [rad/s] (eq. (10)).
        preset: accuracy preset (solvers/<preset>.toml), "paper" or "high".
        warm_start: a previous Solution, a PLPE vector U (n+m,) or a primal x (n,).
        **settings: overrides of the preset's settings for this solver.

    Returns:
        A Solution; a solver that fails gives a status and a message, it does not raise.

    Raises:
        ValueError: invalid problem data (naming the argument), unknown solver or preset.
    """
    return solve_qp(
        solver, make_qp(H, c, J, rdot, lb, ub), preset=preset, warm_start=warm_start, **settings
    )
