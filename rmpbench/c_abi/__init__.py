"""The C ABI: how a solver written in C (or anything that exports C functions) enters
rmpbench's compiled tier, like for like with the built-in solvers.

The contract is the header ``rmpbench_solver.h`` shipped in this package
(:func:`header_path`; ``rmpbench list abi`` prints it): three functions with a prefix of
the author's choice, ``PREFIX_setup``, ``PREFIX_solve`` and ``PREFIX_free``, the ABI
version ``PREFIX_abi_version``, and optionally its settings' names and defaults,
``PREFIX_settings``. A library is registered

- from Python: ``rmpbench.register_c_solver(name, library_path, prefix, settings_spec=…)``;
- from the command line: ``--solvers c:PATH[:PREFIX][?NAME=VALUE&…]``;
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
from rmpbench.errors import ConfigError

if TYPE_CHECKING:
    from rmpbench.c_abi.solver import CSolver

__all__ = ["ABI_VERSION", "HEADER", "c_solver", "header_path", "split_settings"]

#: Between a c: item's library and its settings: c:PATH[:PREFIX]?NAME=VALUE&NAME=VALUE.
SETTINGS_MARK = "?"


def split_settings(item: str) -> tuple[str, dict[str, float]]:
    """(the item before ``?``, name → value of the ``NAME=VALUE`` pairs after it, joined by
    ``&``) of a command-line library item such as ``c:./libmine.so?max_iter=50&tol=1e-9``.

    Raises:
        ValueError: a pair without ``=``, an empty name, a name twice, or a value that is
            not a number.
    """
    head, mark, tail = item.partition(SETTINGS_MARK)
    values: dict[str, float] = {}
    if not mark:
        return head, values
    for pair in tail.split("&"):
        key, eq, raw = (part.strip() for part in pair.partition("="))
        if not eq or not key:
            raise ConfigError(f"{item}: {pair!r} is not NAME=VALUE (settings: ?NAME=VALUE&…)")
        if key in values:
            raise ConfigError(f"{item}: the setting {key!r} is given twice")
        try:
            values[key] = float(raw)
        except ValueError:
            raise ConfigError(f"{item}: setting {key!r}: {raw!r} is not a number") from None
    return head, values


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
    settings: dict[str, float] | None = None,
) -> CSolver:
    """A C-ABI solver of the library ``library_path``, loaded and checked now.

    Args:
        name: registry name; None for the library's own (PREFIX_name, else the prefix).
        library_path: the shared library.
        prefix: its functions' prefix; None for the library's file name without "lib" and
            extension (libmysolver.so → mysolver).
        settings_spec: name → default (or (default, SettingSpec)), in the order
            PREFIX_setup takes them; None for the list the library exports
            (PREFIX_settings), none without one.
        bound_tol: see :class:`rmpbench.c_abi.solver.CSolver` (None: its default).
        settings: name → value replacing the default of a setting of the spec (e.g. from
            a ``c:PATH?max_iter=50`` item of the command line).

    Raises:
        LibraryRefused (an Unavailable, an RmpbenchError): the library is missing (on this
            host), refused by the dynamic loader, lacks a symbol (a wrong prefix: the
            message lists the ``*_setup`` symbols it exports), has another ABI version or
            a malformed PREFIX_settings.
        ValueError: a bad name, prefix, settings spec, setting or bound_tol.
    """
    from rmpbench.c_abi.library import check_prefix, default_prefix, open_library
    from rmpbench.c_abi.solver import BOUND_TOL, CSolver, with_values

    prefix = check_prefix(default_prefix(library_path) if prefix is None else prefix)
    lib = open_library(library_path, prefix)
    spec = dict(lib.settings) if settings_spec is None else dict(settings_spec)
    spec = with_values(spec, settings or {}, f"{lib.path}")
    tol = BOUND_TOL if bound_tol is None else bound_tol
    return CSolver(name or lib.name, library_path, prefix, spec, bound_tol=tol, library=lib)
