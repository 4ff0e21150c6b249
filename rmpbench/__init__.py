"""rmpbench: the reference benchmark for QP-based repetitive motion planning.

Implements Zhang et al., "Comparisons among Six Numerical Methods for Solving Repetitive
Motion Planning of Redundant Robot Manipulators": the QP of each control step, its LVI/PLPE
form, the six iterative methods (94LVI, E47, M3, M4, M5, M6), and established QP solvers
behind one :func:`solve` interface, with a KKT-verified :func:`reference` to check against.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rmpbench.jit_cache import key_numba_cache

# before any of rmpbench's kernels is made: numba picks a cached function's folder when its
# dispatcher is created, at the import of its module (rmpbench.kkt's, imported just below)
key_numba_cache()

# imported now: ``reference`` (and ``compare``) must be the functions, not the submodules of
# those names that a later import would otherwise put in their place
from rmpbench.presets import available_presets, load_preset  # noqa: E402
from rmpbench.problem import QP, Solution, make_qp  # noqa: E402
from rmpbench.reference import Comparison, Reference, ReferenceFailure, compare, reference  # noqa: E402
from rmpbench.status import Status  # noqa: E402

if TYPE_CHECKING:  # the registry's names are imported on first use (:func:`__getattr__`)
    from rmpbench.registry import (
        available_solvers,
        get_solver,
        register,
        register_c_solver,
        solve,
        solve_qp,
    )

#: The registry's public names: importing the package does not import the registry (its
#: backends import scipy and numba), so a dask worker that imports ``rmpbench.engine``
#: starts without them.
_EXPORTS = {
    name: "registry"
    for name in (
        "available_solvers",
        "get_solver",
        "register",
        "register_c_solver",
        "solve",
        "solve_qp",
    )
}


def __getattr__(name: str) -> Any:
    """A public name from its module, or a submodule (``rmpbench.registry``), on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"rmpbench.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    try:
        return importlib.import_module(f"rmpbench.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"rmpbench.{name}":
            raise
        raise AttributeError(f"module 'rmpbench' has no attribute {name!r}") from None


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


__version__ = "0.1.0"


def c_abi_header() -> Path:
    """The path of ``rmpbench_solver.h``, the header of the C ABI through which a solver
    written in C enters the compiled tier (see :func:`register_c_solver`)."""
    from rmpbench.c_abi import header_path

    return header_path()


__all__ = [
    "QP",
    "Comparison",
    "Reference",
    "ReferenceFailure",
    "Solution",
    "Status",
    "__version__",
    "available_presets",
    "available_solvers",
    "c_abi_header",
    "compare",
    "get_solver",
    "load_preset",
    "make_qp",
    "reference",
    "register",
    "register_c_solver",
    "solve",
    "solve_qp",
]
