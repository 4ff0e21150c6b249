"""The C ABI: how a solver written in C (or anything that exports C functions) enters
rmpbench's compiled tier, like for like with the built-in solvers.

The contract is the header ``rmpbench_solver.h`` shipped in this package
(:func:`header_path`; ``rmpbench list abi`` prints it): three functions with a prefix of
the author's choice, ``PREFIX_setup``, ``PREFIX_solve`` and ``PREFIX_free``, and the ABI
version ``PREFIX_abi_version``. A library is registered

- from Python: ``rmpbench.register_c_solver(name, library_path, prefix, settings_spec=…)``;
- from the command line: ``--solvers c:PATH[:PREFIX]``;
- from a plug-in package: an entry point of the group ``rmpbench.solvers`` returning
  :func:`c_solver` (…).

Modules: :mod:`.library` (loading and checking a library), :mod:`.kernel` (the compiled
call and the checks of its answer), :mod:`.solver` (the registry entry). Importing this
package loads none of them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from rmpbench.c_abi.abi import ABI_VERSION, HEADER

if TYPE_CHECKING:
    from rmpbench.c_abi.solver import CSolver

__all__ = ["ABI_VERSION", "HEADER", "c_solver", "header_path"]


def header_path() -> Path:
    """The path of ``rmpbench_solver.h``, the C ABI's header (add its folder to the
    compiler's include path)."""
    return HEADER


def c_solver(
    name: str | None,
    library_path: str | Path,
    prefix: str | None = None,
    settings_spec: dict[str, Any] | None = None,
    *,
    bound_tol: float | None = None,
) -> CSolver:
    """A C-ABI solver of the library ``library_path``, loaded and checked now.

    Args:
        name: registry name; None for the library's own (PREFIX_name, else the prefix).
        library_path: the shared library.
        prefix: its functions' prefix; None for the library's file name without "lib" and
            extension (libmysolver.so → mysolver).
        settings_spec: name → default (or (default, SettingSpec)), in the order
            PREFIX_setup takes them.
        bound_tol: see :class:`rmpbench.c_abi.solver.CSolver` (None: its default).

    Raises:
        Unavailable: the library is missing (on this host), refused by the dynamic loader,
            lacks a symbol or has another ABI version.
        ValueError: a bad name, prefix, settings spec or bound_tol.
    """
    from rmpbench.c_abi.library import check_prefix, default_prefix, open_library
    from rmpbench.c_abi.solver import BOUND_TOL, CSolver

    prefix = check_prefix(default_prefix(library_path) if prefix is None else prefix)
    lib = open_library(library_path, prefix)
    tol = BOUND_TOL if bound_tol is None else bound_tol
    return CSolver(
        name or lib.name, library_path, prefix, settings_spec, bound_tol=tol, library=lib
    )
