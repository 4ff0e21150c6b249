"""OSQP called from compiled code: the compiled-tier adapter "osqp-compiled".

OSQP's C API is called from numba nopython code through the shared object that the
installed ``osqp`` wheel ships (``osqp/ext_builtin*.so``): no compiler, and no Python per
solve. The problem is the one of :class:`rmpbench.backends.native.OsqpNative`,

    min ½xᵀPx + qᵀx  s.t.  l ≤ A x ≤ u,   P = H (upper triangle), q = c,
    A = [J; I],  l = [ṙ; ζ⁻],  u = [ṙ; ζ⁺]       (the equality rows with l = u = ṙ),

set up once per state with a dense sparsity pattern for A (every entry of J is stored), so
that each solve only sends new values.

C functions used (OSQP 1.0 API, ``osqp_api_functions.h``):

- setup and teardown (Python, once per state): ``osqp_set_default_settings``,
  ``osqp_setup``, ``osqp_cleanup`` (run by ``weakref.finalize`` when the state's memory is
  collected), ``osqp_version`` and ``osqp_get_dimensions`` (checks);
- per solve (compiled): ``osqp_update_data_vec`` (q, l, u), ``osqp_update_data_mat`` (the
  values of A, only when J changed; P is never updated: the state is for one H),
  ``osqp_warm_start`` or ``osqp_cold_start``, ``osqp_solve``; the answer and the info are
  read from the solver's own ``OSQPSolution`` and ``OSQPInfo`` at pinned offsets.

Pinned version: the ``osqp`` 1.1.3 wheel, which builds the C library of OSQP v1.0.0
(``FetchContent`` of tag v1.0.0 in its CMakeLists.txt) with ``OSQP_USE_LONG`` OFF (OSQPInt is
a 32-bit int), doubles for OSQPFloat, ``OSQP_PACK_SETTINGS`` OFF (natural alignment),
profiling on (OSQP times itself) and Ctrl-C interrupts on (``osqp_solve`` installs and
restores a SIGINT handler on every call). The struct layouts below are those of
``include/public/osqp_api_types.h`` at v1.0.0; :func:`check_library` verifies them against
the loaded library before the adapter is registered.

Warm start: U = [x; ς] gives x, the equality multipliers y_eq = −ς (OSQP writes
stationarity as Px + q + Aᵀy = 0, the paper as Hx + c = Jᵀς + ℘⁻ − ℘⁺) and the bound
multipliers from stationarity of the current problem, y_b = Jᵀς − Hx − c (= ℘⁺ − ℘⁻ at the
optimum; warm from a neighbouring optimum this needs a quarter to a third fewer iterations
than y_b = 0 on the rmp and random families). U = 0, or a state made with ``warm=False``,
is a cold start (osqp_cold_start: x = z = y = 0; ρ as adapted by the previous solves stays,
as in OSQP's own interface).

Status: OSQP's status_val is mapped explicitly (:func:`status_of`), and a failing return
code of any call is FAILED. U is written only for solved, solved inaccurate and maximum
iterations, and only when the solution is finite: for the infeasible statuses OSQP's
solution is its OSQP_NAN, which in v1.0.0 is the finite 2143289344.0
(``(OSQPFloat)0x7fc00000UL``), so it is never read.

``state.info``: [0] OSQP's primal residual, [1] its solve time [s] (info->solve_time, the
ADMM iterations; what osqp-native reports), [2] its polish time [s], [3] its status_val, or
−(error code) when a call returned an error.

Caveats of the wheel's build: osqp_solve saves and restores the process's SIGINT handler in
one global, so solves on several threads at once may leave OSQP's handler installed; OSQP
prints errors (and, with polishing on and m = 0, "Polishing not needed") through Python's
stdout with PyGILState_Ensure, which from a worker thread of a parallel region waits for the
GIL the main thread holds. Polishing allocates (PyMem_RawMalloc) on every solve.
"""

from __future__ import annotations

import ctypes
import importlib
import importlib.metadata
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from rmpbench.compiled.ffi import (
    c_function,
    load_float64,
    load_int32,
    module_library,
    symbol_address,
)
from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SIZE, INFO_SOLVE_TIME, register_kernel
from rmpbench.compiled.solver import CompiledSolver, Unavailable
from rmpbench.settings import SettingSpec
from rmpbench.status import Status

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
    """Offsets [bytes] of a struct's fields and its size, by C's natural alignment."""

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
_SETTINGS = LAYOUTS["OSQPSettings"]
_INFO = LAYOUTS["OSQPInfo"]
_CSC = LAYOUTS["OSQPCscMatrix"]
_SOLUTION = LAYOUTS["OSQPSolution"]
_SOLVER = LAYOUTS["OSQPSolver"]

# -- the settings the adapter takes --------------------------------------------------------

#: Settings of osqp-compiled (OSQPSettings fields; verbose is always off, warm starting is
#: the state's ``warm``). Bounds follow OSQP's validate_settings.
OSQP_SPEC: dict[str, SettingSpec] = {
    "eps_abs": SettingSpec(float, 0.0, doc="absolute tolerance (≥ 0; eps_abs + eps_rel > 0)"),
    "eps_rel": SettingSpec(float, 0.0, doc="relative tolerance (≥ 0)"),
    "eps_prim_inf": SettingSpec(float, 0.0, strict=True, doc="primal infeasibility tolerance"),
    "eps_dual_inf": SettingSpec(float, 0.0, strict=True, doc="dual infeasibility tolerance"),
    "max_iter": SettingSpec(int, 1, doc="ADMM iteration cap, then status max_iter"),
    "polishing": SettingSpec(bool, doc="polish the ADMM answer on its active set"),
    "polish_refine_iter": SettingSpec(int, 0, doc="iterative refinement steps in polishing"),
    "delta": SettingSpec(float, 0.0, strict=True, doc="regularisation of polishing"),
    "rho": SettingSpec(float, 0.0, strict=True, doc="ADMM penalty ρ"),
    "sigma": SettingSpec(float, 0.0, strict=True, doc="ADMM penalty σ"),
    "alpha": SettingSpec(float, 0.0, strict=True, doc="relaxation α, in (0, 2)"),
    "scaling": SettingSpec(int, 0, doc="Ruiz scaling iterations (0: off)"),
    "adaptive_rho": SettingSpec(int, 0, doc="0 off, 1 iterations, 2 time, 3 KKT error"),
    "adaptive_rho_interval": SettingSpec(int, 0, doc="iterations between ρ updates"),
    "adaptive_rho_tolerance": SettingSpec(float, 1.0, doc="ratio for adopting a new ρ (≥ 1)"),
    "check_termination": SettingSpec(int, 0, doc="check termination every k iterations"),
    "check_dualgap": SettingSpec(bool, doc="also require a small duality gap"),
    "scaled_termination": SettingSpec(bool, doc="termination on the scaled problem"),
    "time_limit": SettingSpec(float, 0.0, strict=True, doc="time limit [s]"),
}

# -- the library ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Library:
    """The loaded C library: its path, symbol addresses and a ctypes handle (Python only)."""

    path: Path
    package_version: str
    c_version: str
    address: dict[str, int]
    cdll: ctypes.CDLL


def _package_version() -> str:
    return importlib.metadata.version("osqp")


def _load() -> Library:
    """Load the library and resolve the symbols (no layout checks); Unavailable otherwise."""
    try:
        version = _package_version()
    except importlib.metadata.PackageNotFoundError:
        raise Unavailable(f"{NAME}: the osqp package is not installed") from None
    if version not in SUPPORTED_VERSIONS:
        raise Unavailable(
            f"{NAME}: osqp {version} is installed; the struct layouts are pinned to osqp "
            f"{', '.join(SUPPORTED_VERSIONS)}"
        )
    try:
        path = module_library(importlib.import_module(EXTENSION))
    except (ImportError, OSError) as exc:
        raise Unavailable(f"{NAME}: cannot load {EXTENSION}: {exc}") from None
    address = {}
    for name in SYMBOLS:
        try:
            address[name] = symbol_address(path, name)
        except (OSError, AttributeError):
            raise Unavailable(f"{NAME}: {path.name} does not export {name}") from None
    cdll = ctypes.CDLL(str(path))
    cdll.osqp_version.restype = ctypes.c_char_p
    c_version = cdll.osqp_version().decode()
    expected = SUPPORTED_VERSIONS[version]
    if c_version != expected:
        raise Unavailable(
            f"{NAME}: osqp {version} carries OSQP C library {c_version}, expected {expected}"
        )
    cdll.osqp_error_message.restype = ctypes.c_char_p
    cdll.osqp_error_message.argtypes = [ctypes.c_int]
    for fn in ("osqp_setup", "osqp_cleanup", "osqp_solve"):
        getattr(cdll, fn).restype = ctypes.c_int
    return Library(path, version, c_version, address, cdll)


def _error_message(lib: Library, code: int) -> str:
    """OSQP's message for an error code ≥ 1 (osqp_error_message clamps codes past the last)."""
    if code < 1:
        return f"error {code}"
    return f"{lib.cdll.osqp_error_message(int(code)).decode()} (error {code})"


_LIBRARY: Library | None = None


def library() -> Library:
    """The checked library (loaded and verified once); Unavailable when it does not fit."""
    global _LIBRARY
    if _LIBRARY is None:
        reason = check_library()
        if reason is not None:
            raise Unavailable(reason)
        _LIBRARY = _load()
    return _LIBRARY


# -- struct buffers ------------------------------------------------------------------------


def _put(buf: np.ndarray, lay: Layout, field: str, value: Any) -> None:
    off, kind = lay.offsets[field], lay.kinds[field]
    if kind in ("int", "enum"):
        buf[off : off + 4].view(np.int32)[0] = int(value)
    elif kind == "float":
        buf[off : off + 8].view(np.float64)[0] = float(value)
    elif kind == "ptr":
        buf[off : off + 8].view(np.int64)[0] = int(value)
    else:
        raise TypeError(f"{lay.name}.{field}: cannot write a {kind}")


def _get(buf: np.ndarray, lay: Layout, field: str) -> Any:
    off, kind = lay.offsets[field], lay.kinds[field]
    if kind in ("int", "enum"):
        return int(buf[off : off + 4].view(np.int32)[0])
    if kind == "float":
        return float(buf[off : off + 8].view(np.float64)[0])
    if kind == "ptr":
        return int(buf[off : off + 8].view(np.int64)[0])
    return bytes(buf[off : off + KINDS[kind][0]]).split(b"\0", 1)[0].decode(errors="replace")


def _at(address: int, lay: Layout) -> np.ndarray:
    """The bytes of a C struct at ``address`` as a uint8 array (a view, no copy)."""
    return np.ctypeslib.as_array((ctypes.c_uint8 * lay.size).from_address(address))


def _settings_buffer(lib: Library, settings: dict[str, Any]) -> np.ndarray:
    buf = np.zeros(_SETTINGS.size, dtype=np.uint8)
    lib.cdll.osqp_set_default_settings(ctypes.c_void_p(buf.ctypes.data))
    _put(buf, _SETTINGS, "verbose", 0)
    _put(buf, _SETTINGS, "warm_starting", 1)
    _put(buf, _SETTINGS, "allocate_solution", 1)
    for name, value in settings.items():
        if name not in OSQP_SPEC:
            raise ValueError(f"{NAME}: unknown setting {name!r}")
        _put(buf, _SETTINGS, name, value)
    return buf


def _fill_csc(buf: np.ndarray, m: int, n: int, p: np.ndarray, i: np.ndarray, x: np.ndarray):
    """Write an OSQPCscMatrix (m×n, compressed columns) pointing at p, i, x into ``buf``."""
    for field, value in (
        ("m", m),
        ("n", n),
        ("p", p.ctypes.data),
        ("i", i.ctypes.data),
        ("x", x.ctypes.data),
        ("nzmax", x.shape[0]),
        ("nz", -1),  # compressed-column form
        ("owned", 0),  # the arrays belong to the state
    ):
        _put(buf, _CSC, field, value)


def p_pattern(n: int, H: np.ndarray | None):
    """CSC (indptr, indices, values) of P = H's upper triangle: the diagonal of I when H is
    None, else every entry of the upper triangle (a dense pattern)."""
    if H is None:
        return (
            np.arange(n + 1, dtype=OSQP_INT),
            np.arange(n, dtype=OSQP_INT),
            np.ones(n),
        )
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(OSQP_INT)
    indices = np.concatenate([np.arange(j + 1) for j in range(n)]).astype(OSQP_INT)
    values = np.concatenate([H[: j + 1, j] for j in range(n)]).astype(np.float64)
    return indptr, indices, values


def a_pattern(n: int, m: int):
    """CSC (indptr, indices) of A = [J; I] with J dense: column j holds rows 0..m−1 (J[:, j])
    and then row m + j (the 1 of the bound row)."""
    indptr = (np.arange(n + 1) * (m + 1)).astype(OSQP_INT)
    rows = np.empty((n, m + 1), dtype=OSQP_INT)
    rows[:, :m] = np.arange(m)
    rows[:, m] = m + np.arange(n)
    return indptr, rows.ravel()


# -- the state -----------------------------------------------------------------------------


class OsqpState(NamedTuple):
    """One OSQP workspace for problems of n variables and m equality rows, and its buffers.

    Attributes:
        solver: address of the OSQPSolver (owned: osqp_cleanup runs when ``memory`` dies).
        f_update_vec, f_update_mat, f_warm_start, f_cold_start, f_solve: C function addresses.
        a_status_val, a_iter, a_prim_res, a_solve_time, a_polish_time: addresses of those
            OSQPInfo fields; sol_x, sol_y: addresses of the solution arrays (n,), (m+n,).
        warm: start from U (else cold every solve); h_identity: P = I.
        H: the fixed H (n, n) (I when h_identity), for the warm start's bound multipliers.
        q (n,), lo, up (m+n,): q, l and u, the vectors sent by osqp_update_data_vec.
        Ax: the values of A = [J; I] as OSQP holds them (n(m+1),).
        x0 (n,), y0 (m+n,): the warm start sent by osqp_warm_start.
        dirty: dirty[0] = 1 when Ax must be sent whatever J is (after setup or a failure).
        memory: the C structs and index arrays of the setup (settings, P and A).
        info: info[0] = OSQP's primal residual, info[1] = its solve time [s] (ADMM, as
            info->solve_time), info[2] = its polish time [s], info[3] = its status_val, or
            −(error code) when an OSQP call returned an error.
    """

    solver: int
    f_update_vec: int
    f_update_mat: int
    f_warm_start: int
    f_cold_start: int
    f_solve: int
    a_status_val: int
    a_iter: int
    a_prim_res: int
    a_solve_time: int
    a_polish_time: int
    sol_x: int
    sol_y: int
    warm: bool
    h_identity: bool
    H: np.ndarray
    q: np.ndarray
    lo: np.ndarray
    up: np.ndarray
    Ax: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    dirty: np.ndarray
    memory: np.ndarray
    info: np.ndarray


#: Addresses of the OSQP workspaces set up and not yet cleaned up.
_LIVE: set[int] = set()


def live_workspaces() -> int:
    """How many OSQP workspaces are set up and not yet freed (states still alive)."""
    return len(_LIVE)


def _cleanup(cleanup_address: int, solver: int) -> None:
    """osqp_cleanup(solver): run once by the finalizer of a state's memory (or by a failed
    setup)."""
    _LIVE.discard(solver)
    fn = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p)(cleanup_address)
    fn(ctypes.c_void_p(solver))


def _arena(parts: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """One uint8 buffer holding copies of ``parts`` (each 16-byte aligned), and the views."""
    offsets, total = [], 0
    for part in parts:
        offsets.append(total)
        total += -(-part.nbytes // 16) * 16
    memory = np.zeros(total + 16, dtype=np.uint8)
    shift = (-memory.ctypes.data) % 16
    views = []
    for part, off in zip(parts, offsets, strict=True):
        view = memory[shift + off : shift + off + part.nbytes].view(part.dtype)
        view[:] = part.ravel()
        views.append(view)
    return memory, views


def osqp_state(
    n: int,
    m: int,
    settings: dict[str, Any],
    *,
    H: np.ndarray | None = None,
    warm: bool = True,
) -> OsqpState:
    """Set OSQP up for n variables, m equality rows and the fixed H (None: I).

    Raises:
        Unavailable: the library does not fit (see :func:`check_library`).
        ValueError: bad sizes or H, or osqp_setup refused the settings (its message).
    """
    return _setup(library(), n, m, settings, H, warm)


def _setup(
    lib: Library, n: int, m: int, settings: dict[str, Any], H: np.ndarray | None, warm: bool
) -> OsqpState:
    n, m = int(n), int(m)
    if n < 1 or m < 0 or m > n:
        raise ValueError(f"{NAME}: need 0 ≤ m ≤ n and n ≥ 1, got n = {n}, m = {m}")
    if H is not None:
        H = np.ascontiguousarray(H, dtype=np.float64)
        if H.shape != (n, n):
            raise ValueError(f"{NAME}: H has shape {H.shape}, expected ({n}, {n})")
    nnz_a = n * (m + 1)
    # the setup's memory, one buffer: P and A in CSC form (A's values are placeholders: the
    # first solve sends J), q, l, u, the settings, the OSQPSolver* slot and the two structs
    memory, parts = _arena(
        [
            *p_pattern(n, H),
            *a_pattern(n, m),
            np.ones(nnz_a),
            np.zeros(n),
            np.concatenate([np.zeros(m), -np.ones(n)]),
            np.concatenate([np.zeros(m), np.ones(n)]),
            _settings_buffer(lib, settings),
            np.zeros(1, dtype=np.int64),
            np.zeros(_CSC.size, dtype=np.uint8),
            np.zeros(_CSC.size, dtype=np.uint8),
        ]
    )
    Pp, Pi, Px, Ap, Ai, Ax, q0, l0, u0, sbuf, solverp, P_struct, A_struct = parts
    _fill_csc(P_struct, n, n, Pp, Pi, Px)
    _fill_csc(A_struct, m + n, n, Ap, Ai, Ax)
    vp = ctypes.c_void_p
    rc = lib.cdll.osqp_setup(
        vp(solverp.ctypes.data),
        vp(P_struct.ctypes.data),
        vp(q0.ctypes.data),
        vp(A_struct.ctypes.data),
        vp(l0.ctypes.data),
        vp(u0.ctypes.data),
        ctypes.c_int(m + n),
        ctypes.c_int(n),
        vp(sbuf.ctypes.data),
    )
    solver = int(solverp[0])
    if rc != 0 or solver == 0:
        if solver:
            _cleanup(lib.address["osqp_cleanup"], solver)
        raise ValueError(f"{NAME}: osqp_setup failed: {_error_message(lib, rc)}")
    _LIVE.add(solver)
    weakref.finalize(memory, _cleanup, lib.address["osqp_cleanup"], solver)
    head = _at(solver, _SOLVER)
    info = _get(head, _SOLVER, "info")
    solution = _at(_get(head, _SOLVER, "solution"), _SOLUTION)
    off = _INFO.offsets
    return OsqpState(
        solver=solver,
        f_update_vec=lib.address["osqp_update_data_vec"],
        f_update_mat=lib.address["osqp_update_data_mat"],
        f_warm_start=lib.address["osqp_warm_start"],
        f_cold_start=lib.address["osqp_cold_start"],
        f_solve=lib.address["osqp_solve"],
        a_status_val=info + off["status_val"],
        a_iter=info + off["iter"],
        a_prim_res=info + off["prim_res"],
        a_solve_time=info + off["solve_time"],
        a_polish_time=info + off["polish_time"],
        sol_x=_get(solution, _SOLUTION, "x"),
        sol_y=_get(solution, _SOLUTION, "y"),
        warm=bool(warm),
        h_identity=H is None,
        H=np.eye(n) if H is None else H.copy(),
        q=np.zeros(n),
        lo=np.zeros(m + n),
        up=np.zeros(m + n),
        Ax=np.ones(nnz_a),
        x0=np.zeros(n),
        y0=np.zeros(m + n),
        dirty=np.ones(1, dtype=np.int64),
        memory=memory,
        info=np.full(INFO_SIZE, np.nan),
    )


# -- the kernel ----------------------------------------------------------------------------

_update_vec = c_function("i(pppp)")
_update_mat = c_function("i(pppippi)")
_warm_start = c_function("i(ppp)")
_cold_start = c_function("v(p)")
_solve = c_function("i(p)")

_SOLVED = int(Status.SOLVED)
_INACCURATE = int(Status.INACCURATE)
_INFEASIBLE = int(Status.INFEASIBLE)
_MAX_ITER = int(Status.MAX_ITER)
_FAILED = int(Status.FAILED)
_OSQP_SOLVED = OSQP_STATUS["solved"]
_OSQP_SOLVED_INACCURATE = OSQP_STATUS["solved inaccurate"]
_OSQP_PRIMAL_INFEASIBLE = OSQP_STATUS["primal infeasible"]
_OSQP_PRIMAL_INFEASIBLE_INACCURATE = OSQP_STATUS["primal infeasible inaccurate"]
_OSQP_MAX_ITER = OSQP_STATUS["maximum iterations reached"]
_OSQP_TIME_LIMIT = OSQP_STATUS["run time limit reached"]


@njit(inline="always")
def status_of(status_val: int) -> int:
    """rmpbench's Status value for OSQP's status_val: solved → SOLVED, solved inaccurate →
    INACCURATE, primal infeasible (inaccurate) → INFEASIBLE, maximum iterations or time
    limit → MAX_ITER, anything else (dual infeasible, non convex, interrupted, unsolved, an
    unknown value) → FAILED."""
    if status_val == _OSQP_SOLVED:
        return _SOLVED
    if status_val == _OSQP_SOLVED_INACCURATE:
        return _INACCURATE
    if status_val == _OSQP_PRIMAL_INFEASIBLE or status_val == _OSQP_PRIMAL_INFEASIBLE_INACCURATE:
        return _INFEASIBLE
    if status_val == _OSQP_MAX_ITER or status_val == _OSQP_TIME_LIMIT:
        return _MAX_ITER
    return _FAILED


@njit(inline="always")
def _error(state, code):
    state.info[3] = -float(code)
    return np.int64(_FAILED), np.int64(-1)


@njit(inline="always")
def osqp_kernel(state, qp, U):
    """Send the step's q, l, u (and A's values when J changed), warm- or cold-start, solve,
    and write [x; −y_eq] (x [rad/s]) into U when OSQP has an answer (see the module
    docstring). A problem whose size is not the state's is FAILED without any OSQP call."""
    info = state.info
    for k in range(info.shape[0]):
        info[k] = np.nan
    n = qp.c.shape[0]
    m = qp.rdot.shape[0]
    if n != state.q.shape[0] or n + m != state.lo.shape[0] or U.shape[0] != n + m:
        return np.int64(_FAILED), np.int64(-1)
    q, lo, up = state.q, state.lo, state.up
    for i in range(n):
        q[i] = qp.c[i]
        lo[m + i] = max(qp.lb[i], -OSQP_INFTY)
        up[m + i] = min(qp.ub[i], OSQP_INFTY)
    for r in range(m):
        lo[r] = qp.rdot[r]
        up[r] = qp.rdot[r]
    rc = _update_vec(
        state.f_update_vec, (state.solver, q.ctypes.data, lo.ctypes.data, up.ctypes.data)
    )
    if rc != 0:
        return _error(state, rc)
    Ax = state.Ax
    changed = state.dirty[0] != 0
    k = 0
    for j in range(n):
        for r in range(m):
            v = qp.J[r, j]
            if Ax[k] != v:
                Ax[k] = v
                changed = True
            k += 1
        Ax[k] = 1.0
        k += 1
    if changed:
        state.dirty[0] = 1
        rc = _update_mat(
            state.f_update_mat, (state.solver, 0, 0, np.int32(0), Ax.ctypes.data, 0, np.int32(k))
        )
        if rc != 0:
            return _error(state, rc)
        state.dirty[0] = 0
    cold = True
    if state.warm:
        for i in range(n + m):
            if U[i] != 0.0:
                cold = False
                break
    if cold:
        _cold_start(state.f_cold_start, (state.solver,))
    else:
        x0, y0 = state.x0, state.y0
        for i in range(n):
            x0[i] = U[i]
        for r in range(m):
            y0[r] = -U[n + r]
        # bound multipliers from stationarity: y_b = Jᵀς − Hx − c
        for i in range(n):
            s = -qp.c[i]
            if state.h_identity:
                s -= U[i]
            else:
                for j in range(n):
                    s -= state.H[i, j] * U[j]
            for r in range(m):
                s += qp.J[r, i] * U[n + r]
            y0[m + i] = s
        rc = _warm_start(state.f_warm_start, (state.solver, x0.ctypes.data, y0.ctypes.data))
        if rc != 0:
            return _error(state, rc)
    rc = _solve(state.f_solve, (state.solver,))
    iterations = np.int64(load_int32(state.a_iter))
    info[INFO_RESIDUAL] = load_float64(state.a_prim_res)
    info[INFO_SOLVE_TIME] = load_float64(state.a_solve_time)
    info[2] = load_float64(state.a_polish_time)
    if rc != 0:
        state.info[3] = -float(rc)
        return np.int64(_FAILED), iterations
    value = load_int32(state.a_status_val)
    info[3] = float(value)
    status = status_of(value)
    if status == _SOLVED or status == _INACCURATE or status == _MAX_ITER:
        finite = True
        for i in range(n):
            if not np.isfinite(load_float64(state.sol_x + 8 * i)):
                finite = False
        for r in range(m):
            if not np.isfinite(load_float64(state.sol_y + 8 * r)):
                finite = False
        if finite:
            for i in range(n):
                U[i] = load_float64(state.sol_x + 8 * i)
            for r in range(m):
                U[n + r] = -load_float64(state.sol_y + 8 * r)
        else:
            status = _FAILED
    return np.int64(status), iterations


register_kernel(OsqpState, osqp_kernel)

# -- checks --------------------------------------------------------------------------------


def check_library() -> str | None:
    """None when the installed OSQP is the pinned build, else why not.

    Checks, in order: the osqp package and its version (:data:`SUPPORTED_VERSIONS`), the
    extension module and every symbol of :data:`SYMBOLS`, the C library's osqp_version(),
    the pinned struct sizes, that osqp_set_default_settings writes the documented defaults
    at the pinned offsets and nothing past the struct, and a tiny solve (min ½‖x‖² s.t.
    x₁ + x₂ = 1, |x| ≤ 1) whose dimensions, info and solution are read at the pinned offsets.
    """
    try:
        lib = _load()
    except Unavailable as exc:
        return str(exc)
    for name, lay in LAYOUTS.items():
        if lay.size != PINNED_SIZES[name]:
            return f"{NAME}: layout of {name} has {lay.size} bytes, pinned {PINNED_SIZES[name]}"
    return _check_defaults(lib) or _check_solve(lib)


def _check_defaults(lib: Library) -> str | None:
    sentinel = 0xAB
    buf = np.full(_SETTINGS.size + 64, sentinel, dtype=np.uint8)
    lib.cdll.osqp_set_default_settings(ctypes.c_void_p(buf.ctypes.data))
    if np.any(buf[_SETTINGS.size :] != sentinel):
        return f"{NAME}: osqp_set_default_settings writes past {_SETTINGS.size} bytes"
    for field, expected in SETTINGS_DEFAULTS.items():
        got = _get(buf, _SETTINGS, field)
        if not np.isclose(got, expected, rtol=1e-12, atol=0.0):
            return (
                f"{NAME}: OSQPSettings.{field} at offset {_SETTINGS.offsets[field]} reads "
                f"{got!r}, expected the default {expected!r}: the layout does not fit"
            )
    return None


def _check_solve(lib: Library) -> str | None:
    settings = {"eps_abs": 1e-9, "eps_rel": 0.0, "polishing": True}
    try:
        state = _setup(lib, 2, 1, settings, None, True)
    except ValueError as exc:
        return str(exc)
    dims = np.full(4, -7, dtype=np.int32)
    lib.cdll.osqp_get_dimensions(
        ctypes.c_void_p(state.solver),
        ctypes.c_void_p(dims.ctypes.data),
        ctypes.c_void_p(dims[2:].ctypes.data),
    )
    if dims.tolist() != [3, -7, 2, -7]:
        return f"{NAME}: osqp_get_dimensions wrote {dims.tolist()}: OSQPInt is not 32-bit"
    head = _at(state.solver, _SOLVER)
    copied = _at(_get(head, _SOLVER, "settings"), _SETTINGS)
    if _get(copied, _SETTINGS, "eps_abs") != 1e-9 or _get(copied, _SETTINGS, "verbose") != 0:
        return f"{NAME}: the solver's settings do not read back at the pinned offsets"
    # Python-side solve through the same calls the kernel makes
    vp = ctypes.c_void_p
    state.q[:] = 0.0
    state.lo[:] = [1.0, -1.0, -1.0]
    state.up[:] = [1.0, 1.0, 1.0]
    state.Ax[:] = 1.0
    lib.cdll.osqp_update_data_vec(
        vp(state.solver),
        vp(state.q.ctypes.data),
        vp(state.lo.ctypes.data),
        vp(state.up.ctypes.data),
    )
    lib.cdll.osqp_update_data_mat(
        vp(state.solver), None, None, 0, vp(state.Ax.ctypes.data), None, ctypes.c_int(4)
    )
    lib.cdll.osqp_cold_start(vp(state.solver))
    rc = lib.cdll.osqp_solve(vp(state.solver))
    info = _at(_get(head, _SOLVER, "info"), _INFO)
    x = np.ctypeslib.as_array((ctypes.c_double * 2).from_address(state.sol_x)).copy()
    y = np.ctypeslib.as_array((ctypes.c_double * 3).from_address(state.sol_y)).copy()
    status, value = _get(info, _INFO, "status"), _get(info, _INFO, "status_val")
    if rc != 0 or status != "solved" or value != OSQP_STATUS["solved"]:
        return f"{NAME}: test solve: rc {rc}, status {status!r} ({value}): OSQPInfo does not fit"
    if not (_get(info, _INFO, "iter") > 0 and 0.0 <= _get(info, _INFO, "prim_res") < 1e-6):
        return f"{NAME}: test solve: iter or prim_res do not read back at the pinned offsets"
    if not (np.allclose(x, [0.5, 0.5], atol=1e-8) and np.allclose(y, [-0.5, 0, 0], atol=1e-8)):
        return f"{NAME}: test solve: x = {x}, y = {y}: OSQPSolution does not fit"
    return None


# -- the registry entry --------------------------------------------------------------------

_STATUS_NAMES = {v: k for k, v in OSQP_STATUS.items()}


def _describe(status: Status, iterations: int, info: np.ndarray) -> str:
    code = info[3]
    if not np.isfinite(code):
        return f"{status.label}: no OSQP call made (the problem is not of the state's size)"
    if code < 0:
        return f"{status.label}: an OSQP call returned error {int(-code)}"
    said = _STATUS_NAMES.get(int(code), f"status_val {int(code)}")
    return (
        f"{status.label}: osqp status {said!r} ({iterations} iterations, "
        f"prim_res {info[INFO_RESIDUAL]:.3g})"
    )


def make_solver() -> CompiledSolver:
    """The registry entry "osqp-compiled" (family "compiled").

    Raises:
        Unavailable: the installed OSQP is not the pinned build; the message says why.
    """
    library()

    def make_state(n, m, settings, H=None, warm=True):
        return osqp_state(n, m, settings, H=H, warm=warm)

    return CompiledSolver(NAME, "compiled", OSQP_SPEC, make_state, _describe)
