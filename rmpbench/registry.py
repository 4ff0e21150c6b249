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
import math
import time
import warnings
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rmpbench.backends._common import initial_vector
from rmpbench.checks import checked_status
from rmpbench.compiled.solver import Unavailable
from rmpbench.errors import SolverNotFound
from rmpbench.naming import NameRefused, check_name
from rmpbench.presets import load_preset
from rmpbench.problem import QP, Solution, SolverContractError, make_qp
from rmpbench.settings import check_settings
from rmpbench.status import Status

#: Words ``--solvers`` takes for groups of solvers, its separator, and the prefix of a C-ABI
#: library on the command line (``c:PATH[:PREFIX]``): no solver may be named so.
SELECTORS = ("all", "plpe", "qp")
LIST_SEPARATOR = ","
C_LIBRARY = "c:"


def check_solver_name(name: str) -> str:
    """``name`` when a solver may be registered under it: a name for files and case keys
    (:func:`rmpbench.naming.check_name`) that ``--solvers`` can also select.

    Raises:
        NameRefused: (a ValueError) naming the name and why it cannot be selected.
    """
    check_name("solver", name)
    why = None
    if name in SELECTORS:
        why = f"--solvers takes {name!r} for a group of solvers ({', '.join(SELECTORS)})"
    elif LIST_SEPARATOR in name:
        why = f"it holds {LIST_SEPARATOR!r}, the separator of --solvers' list"
    elif name.startswith(C_LIBRARY):
        why = f"--solvers reads {C_LIBRARY}PATH as a C-ABI library"
    if why is not None:
        raise NameRefused(f"solver: the name {name!r} cannot be used: {why}")
    return name


class Solver(Protocol):
    """What the registry holds."""

    name: str
    family: str

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution: ...


_REGISTRY: dict[str, Solver] = {}
_FILLED = False
#: Names registered with :func:`register` from outside the fill (a script, a command line's
#: ``c:PATH``): the solvers a run sends to its workers, which do not have them.
ADDED: set[str] = set()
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
#: solver (see register): a Python object, a compiled solver with its own numba kernel
#: (rmpbench.compiled.kernels), or a C-ABI solver (rmpbench.c_abi.c_solver); they are
#: registered when the registry fills (a plug-in may import rmpbench itself). One that raises
#: Unavailable (a C library missing here) is listed with its reason.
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
        except Unavailable as exc:  # e.g. a C solver's library missing here: said, no warning
            UNAVAILABLE[ep.name] = f"{exc} (plug-in from {package})"
            continue
        except Exception as exc:  # a broken plug-in stops nothing; it says so
            warnings.warn(
                f"rmpbench: solver plug-in {ep.name!r} ({ep.value}, package {package}) was not "
                f"loaded: {type(exc).__name__}: {exc}",
                RuntimeWarning,
                stacklevel=2,
            )
            UNAVAILABLE[ep.name] = f"plug-in from {package} failed to load: {exc}"
            continue
        ADDED.discard(solver.name)  # a worker loads its plug-ins itself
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

    The name becomes part of file names and case keys, so it must pass
    :func:`rmpbench.naming.check_name`: no ``__`` (the key separator), ``/``, ``\\``,
    ``..``, leading ``.``, control characters or surrounding whitespace; and ``--solvers``
    must be able to select it (:func:`check_solver_name`): not ``all``, ``plpe`` or ``qp``,
    no ``,``, no leading ``c:``.

    Raises:
        TypeError: ``solver`` lacks a string ``name`` or ``family`` or a callable ``solve``.
        ValueError: the name is taken (pass ``replace=True``) or cannot be used
            (:class:`rmpbench.naming.NameRefused`, saying why).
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
    check_solver_name(solver.name)
    _ensure()
    if solver.name in _REGISTRY and not replace:
        raise NameRefused(
            f"solver: {solver.name!r} is already registered (pass replace=True to replace it)"
        )
    _REGISTRY[solver.name] = solver
    ADDED.add(solver.name)


def register_c_solver(
    name: str | None,
    library_path: str | Path,
    prefix: str | None = None,
    settings_spec: dict[str, Any] | None = None,
    *,
    bound_tol: float | None = None,
    replace: bool = False,
    settings: dict[str, float] | None = None,
) -> Solver:
    """Register the solver of a shared library of the C ABI (``rmpbench list abi``).

    Args:
        name: registry name; None for the library's own (PREFIX_name, else the prefix).
        library_path: the shared library (on a cluster: at this path on every worker).
        prefix: its functions' prefix (PREFIX_setup, PREFIX_solve, PREFIX_free,
            PREFIX_abi_version); None for the file name without "lib" and extension.
        settings_spec: name → default (or (default, SettingSpec)), in the order
            PREFIX_setup takes them; a preset's ``[backends.NAME]`` sets their values.
            None: the names and defaults the library exports (PREFIX_settings), if any.
        bound_tol: how far a solved x may lie outside [lb, ub] before rmpbench calls the
            answer failed [units of x]; None: 1e-6.
        replace: replace a solver registered under the name.
        settings: name → value replacing a setting's default.

    Returns:
        The registered solver (family "c-abi").

    Raises:
        rmpbench.c_abi.library.LibraryRefused: the library is refused (missing, refused by
            the dynamic loader, a missing symbol, another ABI version, malformed
            PREFIX_settings), with the reason; it is not registered, and
            :data:`UNAVAILABLE` holds the reason too (``rmpbench list solvers`` shows it).
            An RmpbenchError (and an Unavailable).
        ValueError: a bad name, prefix, settings spec, setting or bound_tol, or a name taken.
    """
    from rmpbench.c_abi import c_solver
    from rmpbench.c_abi.library import default_prefix

    try:
        solver = c_solver(
            name, library_path, prefix, settings_spec, bound_tol=bound_tol, settings=settings
        )
    except Unavailable as exc:
        UNAVAILABLE[name or prefix or default_prefix(library_path)] = str(exc)
        raise
    register(solver, replace=replace)
    UNAVAILABLE.pop(solver.name, None)
    return solver


def unregister(name: str) -> None:
    """Remove a solver added with :func:`register`."""
    _ensure()
    _REGISTRY.pop(name, None)
    ADDED.discard(name)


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
    """The registered solver ``name``; a :class:`SolverNotFound` (a ValueError) lists the
    valid names otherwise."""
    _ensure()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise SolverNotFound(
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
    the solver's own verdict, as the compiled loop does, and every step is checked the same
    way after the loop (rmpbench.verify).

    Always (``verify`` or not): an x of the wrong shape, or with NaN or infinite entries,
    is dropped with a message naming the solver and what is wrong, and an answer labelled
    solved with such an x becomes FAILED; a Solution without its wall time gets the call's.

    Settings given here override those of the preset. An answer the solver labels "solved"
    that violates Jx = rdot or the bounds by more than the preset's feasibility_tol is
    relabelled "failed": a point that is not feasible is never reported as solved.
    """
    solver = get_solver(name)
    spec = load_preset(preset)
    merged = _merged_settings(name, solver, spec, settings)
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
    if not sol.wall_time >= 0.0:  # a solver that does not time itself: the call's time
        sol.wall_time = time.perf_counter() - start
    _check_answer(name, qp, sol)
    if not verify:
        return sol
    status, note, residuals = checked_status(qp, sol.x, sol.status, spec, sol.dual)
    if residuals:
        sol.extras["kkt"] = residuals
    if note:
        sol.status, sol.message = status, f"{note}; {sol.message}"
    return sol


def _merged_settings(name: str, solver: Solver, spec: Any, settings: dict) -> dict:
    """The preset's settings of ``name`` with ``settings`` over them, checked against the
    solver's spec where it has one."""
    merged = spec.settings_for(name)
    merged.update(settings)
    spec_of = getattr(solver, "spec", None)
    return merged if spec_of is None else check_settings(name, spec_of, merged)


def _answer_problem(qp: QP, sol: Solution) -> str | None:
    """What is wrong with the x of ``sol`` for ``qp`` (its shape or entries), or None; an x
    given as another sequence of numbers is converted to a float64 array in place."""
    x = sol.x
    if type(x) is not np.ndarray or x.dtype.char != "d":
        try:
            sol.x = x = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            return f"an x that is not an array of numbers ({type(exc).__name__}: {exc})"
    if x.shape != (qp.n,):
        return f"an x of shape {x.shape} for a QP of n = {qp.n} variables"
    if not all(map(math.isfinite, x.tolist())):  # a few times faster than np.isfinite here
        bad = qp.n - int(np.isfinite(x).sum())
        return f"an x with {bad} of its {qp.n} entries NaN or infinite"
    return None


def _check_answer(name: str, qp: QP, sol: Solution) -> None:
    """Drop an x of the wrong shape or with NaN or infinite entries from ``sol`` (a solver's
    answer to ``qp``), saying so: such an answer labelled solved becomes FAILED, so that no
    loop acts on it and no warm start is taken from it."""
    if sol.x is None:
        return
    problem = _answer_problem(qp, sol)
    if problem is None:
        return
    note = f"solver {name!r} returned {problem} (m = {qp.m} equalities)"
    sol.x, sol.U = None, None
    if sol.status == Status.SOLVED:
        sol.status = Status.FAILED
        note += ", labelled solved: counted as failed"
    sol.message = f"{note}; {sol.message}" if sol.message else note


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
