"""The pinned OSQP build as data: versions, symbols, struct layouts, defaults and statuses.

Pinned: the ``osqp`` 1.1.3 wheel, which builds the C library of OSQP v1.0.0 with OSQPInt a
32-bit int, doubles for OSQPFloat and natural alignment (``OSQP_PACK_SETTINGS`` OFF). The
struct layouts are those of ``include/public/osqp_api_types.h`` at v1.0.0, computed from the
field lists by C's natural alignment on an LP64 target; :func:`put_field` and
:func:`get_field` read and write their fields in numpy byte buffers. The checks of this data
against the loaded library are in :mod:`rmpbench.backends.osqp_compiled.checks`.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Any

import numpy as np

from rmpbench.backends.c_library import read_field, write_field

NAME = "osqp-compiled"

#: osqp package version → the version string of the C library it carries (osqp_version()),
#: the builds whose struct layouts are pinned here.
SUPPORTED_VERSIONS: dict[str, str] = {"1.1.3": "1.0.0"}

#: The extension module holding the C library.
EXTENSION = "osqp.ext_builtin"

#: Exported symbols the adapter calls.
SYMBOLS = (
    "osqp_version",
    "osqp_capabilities",
    "osqp_set_default_settings",
    "osqp_setup",
    "osqp_get_dimensions",
    "osqp_update_data_vec",
    "osqp_update_data_mat",
    "osqp_warm_start",
    "osqp_cold_start",
    "osqp_solve",
    "osqp_cleanup",
    "osqp_error_message",
)

# -- layouts, as data ----------------------------------------------------------------------

#: C kinds: (size, alignment) in bytes on an LP64 target (x86-64, AArch64). "int" is
#: OSQPInt (int: OSQP_USE_LONG is OFF in the wheel), "float" OSQPFloat (double), "enum" a C
#: enum (int), "ptr" a pointer, "char32" char[32].
KINDS: dict[str, tuple[int, int]] = {
    "int": (4, 4),
    "enum": (4, 4),
    "float": (8, 8),
    "ptr": (8, 8),
    "char32": (32, 1),
}

#: OSQPInt and OSQPFloat as numpy dtypes.
OSQP_INT = np.dtype(np.int32)
OSQP_FLOAT = np.dtype(np.float64)

#: Field lists (name, kind) of the public structs, in declaration order (v1.0.0).
STRUCTS: dict[str, tuple[tuple[str, str], ...]] = {
    "OSQPCscMatrix": (
        ("m", "int"),
        ("n", "int"),
        ("p", "ptr"),
        ("i", "ptr"),
        ("x", "ptr"),
        ("nzmax", "int"),
        ("nz", "int"),
        ("owned", "int"),
    ),
    "OSQPSettings": (
        ("device", "int"),
        ("linsys_solver", "enum"),
        ("allocate_solution", "int"),
        ("verbose", "int"),
        ("profiler_level", "int"),
        ("warm_starting", "int"),
        ("scaling", "int"),
        ("polishing", "int"),
        ("rho", "float"),
        ("rho_is_vec", "int"),
        ("sigma", "float"),
        ("alpha", "float"),
        ("cg_max_iter", "int"),
        ("cg_tol_reduction", "int"),
        ("cg_tol_fraction", "float"),
        ("cg_precond", "enum"),
        ("adaptive_rho", "int"),
        ("adaptive_rho_interval", "int"),
        ("adaptive_rho_fraction", "float"),
        ("adaptive_rho_tolerance", "float"),
        ("max_iter", "int"),
        ("eps_abs", "float"),
        ("eps_rel", "float"),
        ("eps_prim_inf", "float"),
        ("eps_dual_inf", "float"),
        ("scaled_termination", "int"),
        ("check_termination", "int"),
        ("check_dualgap", "int"),
        ("time_limit", "float"),
        ("delta", "float"),
        ("polish_refine_iter", "int"),
    ),
    "OSQPInfo": (
        ("status", "char32"),
        ("status_val", "int"),
        ("status_polish", "int"),
        ("obj_val", "float"),
        ("dual_obj_val", "float"),
        ("prim_res", "float"),
        ("dual_res", "float"),
        ("duality_gap", "float"),
        ("iter", "int"),
        ("rho_updates", "int"),
        ("rho_estimate", "float"),
        ("setup_time", "float"),
        ("solve_time", "float"),
        ("update_time", "float"),
        ("polish_time", "float"),
        ("run_time", "float"),
        ("primdual_int", "float"),
        ("rel_kkt_error", "float"),
    ),
    "OSQPSolution": (
        ("x", "ptr"),
        ("y", "ptr"),
        ("prim_inf_cert", "ptr"),
        ("dual_inf_cert", "ptr"),
    ),
    "OSQPSolver": (
        ("settings", "ptr"),
        ("solution", "ptr"),
        ("info", "ptr"),
        ("work", "ptr"),
    ),
}

#: sizeof of each struct in the pinned build [bytes].
PINNED_SIZES: dict[str, int] = {
    "OSQPCscMatrix": 48,
    "OSQPSettings": 192,
    "OSQPInfo": 152,
    "OSQPSolution": 32,
    "OSQPSolver": 32,
}

#: What osqp_set_default_settings writes (osqp_api_constants.h, v1.0.0, builtin algebra).
SETTINGS_DEFAULTS: dict[str, int | float] = {
    "device": 0,
    "linsys_solver": 1,  # OSQP_DIRECT_SOLVER (QDLDL)
    "allocate_solution": 1,
    "verbose": 1,
    "profiler_level": 0,
    "warm_starting": 1,
    "scaling": 10,
    "polishing": 0,
    "rho": 0.1,
    "rho_is_vec": 1,
    "sigma": 1e-6,
    "alpha": 1.6,
    "cg_max_iter": 20,
    "cg_tol_reduction": 10,
    "cg_tol_fraction": 0.15,
    "cg_precond": 1,
    "adaptive_rho": 1,
    "adaptive_rho_interval": 50,
    "adaptive_rho_fraction": 0.4,
    "adaptive_rho_tolerance": 5.0,
    "max_iter": 4000,
    "eps_abs": 1e-3,
    "eps_rel": 1e-3,
    "eps_prim_inf": 1e-4,
    "eps_dual_inf": 1e-4,
    "scaled_termination": 0,
    "check_termination": 25,
    "check_dualgap": 1,
    "time_limit": 1e10,
    "delta": 1e-6,
    "polish_refine_iter": 3,
}

#: enum osqp_status_type (v1.0.0).
OSQP_STATUS: dict[str, int] = {
    "solved": 1,
    "solved inaccurate": 2,
    "primal infeasible": 3,
    "primal infeasible inaccurate": 4,
    "dual infeasible": 5,
    "dual infeasible inaccurate": 6,
    "maximum iterations reached": 7,
    "run time limit reached": 8,
    "problem non convex": 9,
    "interrupted": 10,
    "unsolved": 11,
}

#: OSQP_INFTY: bounds beyond it are clipped to it (OSQP's "no bound").
OSQP_INFTY = 1e30


@dataclass(frozen=True)
class Layout:
    """Offsets [bytes] of a struct's fields and its size [bytes], by C's natural alignment."""

    name: str
    offsets: dict[str, int]
    kinds: dict[str, str]
    size: int


def layout(name: str) -> Layout:
    """The layout of struct ``name`` of :data:`STRUCTS` (no packing, LP64)."""
    offset, align_max = 0, 1
    offsets, kinds = {}, {}
    for field, kind in STRUCTS[name]:
        size, align = KINDS[kind]
        offset = -(-offset // align) * align
        offsets[field], kinds[field] = offset, kind
        offset += size
        align_max = max(align_max, align)
    return Layout(name, offsets, kinds, -(-offset // align_max) * align_max)


LAYOUTS: dict[str, Layout] = {name: layout(name) for name in STRUCTS}
SETTINGS = LAYOUTS["OSQPSettings"]
INFO = LAYOUTS["OSQPInfo"]
CSC = LAYOUTS["OSQPCscMatrix"]
SOLUTION = LAYOUTS["OSQPSolution"]
SOLVER = LAYOUTS["OSQPSolver"]

# -- struct buffers ------------------------------------------------------------------------

#: numpy types of the C kinds that are numbers.
_DTYPES: dict[str, Any] = {"int": np.int32, "enum": np.int32, "float": np.float64, "ptr": np.int64}


def put_field(buf: np.ndarray, lay: Layout, field: str, value: Any) -> None:
    """Write ``value`` into ``field`` of the struct ``lay`` held in the bytes ``buf``."""
    kind = lay.kinds[field]
    if kind not in _DTYPES:
        raise TypeError(f"{lay.name}.{field}: cannot write a {kind}")
    convert = float if kind == "float" else int
    write_field(buf, lay.offsets[field], _DTYPES[kind], convert(value))


def get_field(buf: np.ndarray, lay: Layout, field: str) -> Any:
    """The value of ``field`` of the struct ``lay`` held in the bytes ``buf`` (a str for a
    char array, up to its first NUL)."""
    off, kind = lay.offsets[field], lay.kinds[field]
    if kind in _DTYPES:
        return read_field(buf, off, _DTYPES[kind])
    return bytes(buf[off : off + KINDS[kind][0]]).split(b"\0", 1)[0].decode(errors="replace")


def struct_at(address: int, lay: Layout) -> np.ndarray:
    """The bytes of a C struct ``lay`` at ``address`` as a uint8 array (a view, no copy)."""
    return np.ctypeslib.as_array((ctypes.c_uint8 * lay.size).from_address(address))
