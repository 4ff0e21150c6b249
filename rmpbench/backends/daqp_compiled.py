"""DAQP's C solver called from compiled (numba nopython) code: the adapter "daqp-compiled".

DAQP (a dual active-set QP solver) is called through the shared object that the ``daqp``
wheel ships (its Cython extension module exports the C API): no compiler, no Cython and no
Python per solve. The state owns one DAQP workspace per problem size, set up once in Python
with ``setup_daqp_main`` (through ctypes); each solve is then, from compiled code,

- ``daqp_update_ldp(mask, work, problem)``: the new c, bounds and J (masks v, d and M; H only
  when it changed, mask Rinv) are formed into DAQP's LDP, keeping the working set;
- ``daqp_solve(result, work)``: the solve, warm-started from the working set of the
  previous solve (``warm=True``) or from the equality rows alone (``warm=False``: the
  constraint states are reset to their original sense before every solve);

with ``free_daqp_workspace`` / ``free_daqp_ldp`` when the state is garbage-collected. This
mirrors ``daqp.Model`` of the wheel's ``daqp.pyx`` (setup, update with the sense taken from
the workspace, solve).

The problem is posed as DAQP's ``min ½xᵀHx + fᵀx`` s.t. ``blower ≤ [x; Ax] ≤ bupper``: the
first ms = n constraints are the simple bounds lb ≤ x ≤ ub, the m general rows are J x =
rdot with the equality sense (ACTIVE | IMMUTABLE = 5). DAQP states stationarity as
Hx + f + Aᵀλ = 0, so the paper's dual (Hx + c = Jᵀς + ℘⁻ − ℘⁺, eq. (15)) is ς = −λ of the
equality rows.

The struct layouts (:data:`PROBLEM`, :data:`SETTINGS`, :data:`RESULT`, :data:`WORKSPACE`) are
pinned to daqp 0.11.0 (its ``types.h`` and ``api.h`` on x86-64 / LP64, where a C int is 32
bits and a pointer 64) and checked at registration by :func:`check_library`.
"""

from __future__ import annotations

import ctypes
import importlib
import importlib.metadata
import weakref
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from rmpbench.compiled.ffi import (
    c_function,
    load_float64,
    load_int32,
    load_int64,
    module_library,
    symbol_address,
)
from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SIZE, INFO_SOLVE_TIME, register_kernel
from rmpbench.compiled.solver import CompiledSolver, Unavailable
from rmpbench.settings import POSITIVE, SettingSpec
from rmpbench.status import Status

#: daqp versions whose struct layouts, masks and exit flags this module is pinned to.
SUPPORTED_VERSIONS: tuple[str, ...] = ("0.11.0",)

#: The C functions the adapter calls.
SYMBOLS: tuple[str, ...] = (
    "setup_daqp_main",
    "daqp_update_ldp",
    "daqp_solve",
    "free_daqp_workspace",
    "free_daqp_ldp",
    "daqp_default_settings",
)

# -- struct layouts (byte offsets, daqp 0.11.0 on LP64) -----------------------------------

#: DAQPProblem (types.h): field → byte offset; size in PROBLEM_SIZE.
PROBLEM: dict[str, int] = {
    "n": 0,  # int
    "m": 4,  # int: number of constraints, bounds included
    "ms": 8,  # int: number of simple bounds
    "H": 16,  # double*
    "f": 24,  # double*
    "A": 32,  # double*: (m − ms) × n, row major
    "bupper": 40,  # double*
    "blower": 48,  # double*
    "sense": 56,  # int*
    "break_points": 64,  # int*
    "nh": 72,  # int
    "problem_type": 76,  # int
}
PROBLEM_SIZE = 80

#: DAQPSettings (types.h): field → (byte offset, "d" double or "i" int).
SETTINGS: dict[str, tuple[int, str]] = {
    "primal_tol": (0, "d"),
    "dual_tol": (8, "d"),
    "zero_tol": (16, "d"),
    "pivot_tol": (24, "d"),
    "progress_tol": (32, "d"),
    "cycle_tol": (40, "i"),
    "iter_limit": (44, "i"),
    "fval_bound": (48, "d"),
    "eps_prox": (56, "d"),
    "eta_prox": (64, "d"),
    "rho_soft": (72, "d"),
    "rel_subopt": (80, "d"),
    "abs_subopt": (88, "d"),
    "sing_tol": (96, "d"),
    "refactor_tol": (104, "d"),
    "time_limit": (112, "d"),
    "w_soft": (120, "d"),
    "eq_reduction": (128, "i"),
    "presolve": (132, "i"),
}
SETTINGS_SIZE = 136

#: What daqp_default_settings writes (constants.h), the check of the layout above.
DEFAULT_SETTINGS: dict[str, float] = {
    "primal_tol": 1e-6,
    "dual_tol": 1e-12,
    "zero_tol": 1e-11,
    "pivot_tol": 1e-8,
    "progress_tol": 1e-14,
    "cycle_tol": 10,
    "iter_limit": 10000,
    "fval_bound": 1e30,
    "eps_prox": -1e-6,
    "eta_prox": -1.0,
    "rho_soft": 1e-6,
    "rel_subopt": 0.0,
    "abs_subopt": 0.0,
    "sing_tol": 3.7e-11,
    "refactor_tol": 1e-9,
    "time_limit": 0.0,
    "w_soft": 0.0,
    "eq_reduction": 0,
    "presolve": 1,
}

#: DAQPResult (api.h): field → byte offset.
RESULT: dict[str, int] = {
    "x": 0,  # double*
    "lam": 8,  # double*
    "fval": 16,  # double
    "soft_slack": 24,  # double
    "exitflag": 32,  # int
    "iter": 36,  # int
    "nodes": 40,  # int
    "solve_time": 48,  # double [s] (measured in a PROFILING build, as the wheel is)
    "setup_time": 56,  # double [s]
}
RESULT_SIZE = 64

#: DAQPWorkspace (types.h): the fields the adapter reads or writes → byte offset.
WORKSPACE: dict[str, int] = {
    "qp": 0,  # DAQPProblem*
    "n": 8,  # int
    "m": 12,  # int
    "ms": 16,  # int
    "sense": 64,  # int*: constraint states, the working set between solves
    "x": 88,  # double*
    "n_active": 184,  # int
    "iterations": 188,  # int
    "settings": 224,  # DAQPSettings*
    "state": 320,  # int
}
WORKSPACE_SIZE = 328

# -- constants.h ---------------------------------------------------------------------------

UPDATE_RINV = 1
UPDATE_M = 2
UPDATE_V = 4
UPDATE_D = 8
UPDATE_SENSE = 16
#: The update of every solve: A (= J) changes every step, so M; f (v) and the bounds (d)
#: too; the sense is passed as in daqp.pyx's Model.update (the workspace's own in warm mode,
#: which keeps the working set; the original one in cold mode, which resets it).
UPDATE_DATA = UPDATE_M | UPDATE_V | UPDATE_D | UPDATE_SENSE

#: Constraint sense (constants.h): an equality is ACTIVE (1) | IMMUTABLE (4).
SENSE_EQUALITY = 5

EXIT_FEASIBLE = 5
EXIT_OPTIMAL_INEXACT = 4
EXIT_CONSTRAINED_POINT = 3
EXIT_SOFT_OPTIMAL = 2
EXIT_OPTIMAL = 1
EXIT_INFEASIBLE = -1
EXIT_CYCLE = -2
EXIT_UNBOUNDED = -3
EXIT_ITERLIMIT = -4
EXIT_NONCONVEX = -5
EXIT_OVERDETERMINED_INITIAL = -6
EXIT_TIMELIMIT = -7
EXIT_UNSUPPORTED = -8

#: DAQP exit flag → its name (for messages).
EXIT_NAMES: dict[int, str] = {
    EXIT_FEASIBLE: "feasible (branch and bound stopped early)",
    EXIT_OPTIMAL_INEXACT: "optimal inexact (a constraint violated by more than primal_tol)",
    EXIT_CONSTRAINED_POINT: "constrained point (hierarchical QP stopped early)",
    EXIT_SOFT_OPTIMAL: "soft optimal (a soft constraint violated)",
    EXIT_OPTIMAL: "optimal",
    EXIT_INFEASIBLE: "infeasible",
    EXIT_CYCLE: "cycling",
    EXIT_UNBOUNDED: "unbounded",
    EXIT_ITERLIMIT: "iteration limit",
    EXIT_NONCONVEX: "nonconvex (H not positive definite)",
    EXIT_OVERDETERMINED_INITIAL: "overdetermined initial working set (dependent equalities)",
    EXIT_TIMELIMIT: "time limit",
    EXIT_UNSUPPORTED: "unsupported problem",
}

#: info[INFO_EXITFLAG]: DAQP's exit flag of the last solve (or of the update that failed).
INFO_EXITFLAG = 2

_SOLVED = int(Status.SOLVED)
_MAX_ITER = int(Status.MAX_ITER)
_INFEASIBLE = int(Status.INFEASIBLE)
_FAILED = int(Status.FAILED)
_INACCURATE = int(Status.INACCURATE)

_PROBLEM_SENSE_SLOT = PROBLEM["sense"] // 8
_WS_SENSE = WORKSPACE["sense"]
_RES_EXITFLAG = RESULT["exitflag"]  # (an 8-byte slot shared with iter)
_RES_ITER = RESULT["iter"]
_RES_SOLVE_TIME = RESULT["solve_time"]

#: The DAQP settings the adapter takes (a preset section [backends.daqp-compiled]); the
#: others keep DAQP's defaults (eq_reduction AUTO, which never eliminates the equality rows
#: of a workspace that is updated and warm-started, and presolve, for binaries only).
DAQP_SPEC: dict[str, SettingSpec] = {
    "primal_tol": SettingSpec(float, 0.0, strict=True, doc="primal feasibility tolerance"),
    "dual_tol": SettingSpec(float, 0.0, strict=True, doc="dual feasibility tolerance"),
    "zero_tol": SettingSpec(float, 0.0, strict=True, doc="values below this count as zero"),
    "pivot_tol": SettingSpec(float, 0.0, strict=True, doc="LDLᵀ pivot tolerance"),
    "progress_tol": SettingSpec(float, 0.0, doc="least objective progress of an iteration"),
    "cycle_tol": SettingSpec(int, 1, doc="iterations without progress counted as cycling"),
    "iter_limit": SettingSpec(int, 1, doc="iteration cap, then status max_iter"),
    "eps_prox": SettingSpec(float, doc="proximal weight: < 0 automatic, 0 off, > 0 forced"),
    "eta_prox": SettingSpec(float, doc="proximal-point tolerance (< 0: automatic)"),
    "sing_tol": POSITIVE,
    "refactor_tol": POSITIVE,
    "time_limit": SettingSpec(float, 0.0, doc="[s] time limit of a solve, 0 for none"),
}

# -- the library ---------------------------------------------------------------------------


def _installed_version() -> str | None:
    """The installed daqp distribution's version, None when it is not installed."""
    try:
        return importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:
        return None


def _library_path() -> Path:
    """The daqp extension module's shared object (ImportError, OSError when none)."""
    return module_library(importlib.import_module("daqp"))


_LIB: dict[str, Any] = {}


def _lib() -> ctypes.CDLL:
    """The daqp shared object through ctypes, its prototypes declared (loaded once)."""
    if "cdll" not in _LIB:
        lib = ctypes.CDLL(str(_library_path()))
        vp = ctypes.c_void_p
        lib.setup_daqp_main.argtypes = [vp, vp, vp, ctypes.c_int]
        lib.setup_daqp_main.restype = ctypes.c_int
        lib.daqp_update_ldp.argtypes = [ctypes.c_int, vp, vp]
        lib.daqp_update_ldp.restype = ctypes.c_int
        lib.daqp_solve.argtypes = [vp, vp]
        lib.daqp_solve.restype = None
        lib.free_daqp_workspace.argtypes = [vp]
        lib.free_daqp_workspace.restype = None
        lib.free_daqp_ldp.argtypes = [vp]
        lib.free_daqp_ldp.restype = None
        lib.daqp_default_settings.argtypes = [vp]
        lib.daqp_default_settings.restype = None
        _LIB["cdll"] = lib
        path = _library_path()
        _LIB["update"] = symbol_address(path, "daqp_update_ldp")
        _LIB["solve"] = symbol_address(path, "daqp_solve")
    return _LIB["cdll"]


def _read_setting(buf: np.ndarray, name: str) -> float:
    offset, kind = SETTINGS[name]
    dtype = np.float64 if kind == "d" else np.int32
    return buf[offset : offset + dtype().itemsize].view(dtype)[0].item()


def _write_setting(buf: np.ndarray, name: str, value: float) -> None:
    offset, kind = SETTINGS[name]
    dtype = np.float64 if kind == "d" else np.int32
    buf[offset : offset + dtype().itemsize].view(dtype)[0] = value


def _check_default_settings() -> str | None:
    """None when daqp_default_settings fills the documented defaults at the pinned offsets
    (and nothing past SETTINGS_SIZE), else what differs."""
    guard = 16
    buf = np.full(SETTINGS_SIZE + guard, 0xA5, dtype=np.uint8)
    _lib().daqp_default_settings(buf.ctypes.data)
    if not np.all(buf[SETTINGS_SIZE:] == 0xA5):
        return "daqp_default_settings wrote past the pinned size of DAQPSettings"
    for name, expected in DEFAULT_SETTINGS.items():
        got = _read_setting(buf, name)
        if got != expected:
            offset = SETTINGS[name][0]
            return f"DAQPSettings.{name} at offset {offset} is {got!r}, expected {expected!r}"
    return None


def _check_solve() -> str | None:
    """None when a tiny QP set up, updated and solved through the pinned layouts (ctypes,
    no numba) gives its known answer, else what went wrong.

    min ½‖x‖² + 3x₁ − x₂ s.t. x₁ + x₂ = 1, −1 ≤ x ≤ 1 has x* = (0, 1), the upper bound of x₂
    active with multiplier 3 and the equality's ς = 3 (DAQP's λ = −3).
    """
    state = make_state(2, 1, {}, warm=True)
    lib = _lib()
    H = np.eye(2)
    J = np.array([[1.0, 1.0]])
    state.f[:] = [3.0, -1.0]
    state.A[:] = J
    state.bupper[:] = [1.0, 1.0, 1.0]
    state.blower[:] = [-1.0, -1.0, 1.0]
    work = state.work
    ws = state.work_buf
    if (
        _int32_at(ws, WORKSPACE["n"]) != 2
        or _int32_at(ws, WORKSPACE["m"]) != 3
        or _int32_at(ws, WORKSPACE["ms"]) != 2
        or _int64_at(ws, WORKSPACE["settings"]) != state.settings_buf.ctypes.data
        or _int64_at(ws, WORKSPACE["qp"]) != state.problem_buf.ctypes.data
        or _int64_at(ws, WORKSPACE["sense"]) == 0
    ):
        return "DAQPWorkspace fields (n, m, ms, settings, qp, sense) not at the pinned offsets"
    state.problem_buf[_PROBLEM_SENSE_SLOT] = _int64_at(ws, WORKSPACE["sense"])
    flag = lib.daqp_update_ldp(UPDATE_DATA, work, state.problem)
    if flag < 0:
        return f"daqp_update_ldp returned {flag} on a well-posed problem"
    lib.daqp_solve(state.result, work)
    res = state.result_buf
    exitflag = _int32_at(res, RESULT["exitflag"])
    iterations = _int32_at(res, RESULT["iter"])
    if exitflag != EXIT_OPTIMAL:
        return f"daqp_solve gave exit flag {exitflag} (expected {EXIT_OPTIMAL}) on a tiny QP"
    if iterations != _int32_at(ws, WORKSPACE["iterations"]) or iterations < 1:
        return "DAQPResult.iter or DAQPWorkspace.iterations not at the pinned offsets"
    if not (
        np.allclose(state.x, [0.0, 1.0], atol=1e-12)
        and np.allclose(state.lam, [0.0, 3.0, -3.0], atol=1e-12)
        and np.allclose(H @ state.x + state.f + J.T @ state.lam[2:] + state.lam[:2], 0.0)
    ):
        return f"daqp_solve gave x = {state.x}, λ = {state.lam} on a tiny QP"
    return None


def _int32_at(buf: np.ndarray, offset: int) -> int:
    return int(buf.view(np.uint8)[offset : offset + 4].view(np.int32)[0])


def _int64_at(buf: np.ndarray, offset: int) -> int:
    return int(buf.view(np.uint8)[offset : offset + 8].view(np.int64)[0])


def check_library() -> str | None:
    """None when the installed daqp can be called through the pinned layouts, else why not:
    daqp missing, a version not in SUPPORTED_VERSIONS, no shared object or a missing symbol,
    or a layout check failing (the default settings, a tiny solve)."""
    version = _installed_version()
    if version is None:
        return "daqp is not installed"
    if version not in SUPPORTED_VERSIONS:
        return (
            f"daqp {version} is installed; the struct layouts are pinned to "
            f"{', '.join(SUPPORTED_VERSIONS)}"
        )
    try:
        path = _library_path()
    except (ImportError, OSError) as exc:
        return f"daqp's shared object cannot be found: {exc}"
    for name in SYMBOLS:
        try:
            symbol_address(path, name)
        except OSError as exc:
            return f"{path.name} cannot be loaded: {exc}"
        except AttributeError:
            return f"{path.name} does not export {name}"
    return _check_default_settings() or _check_solve()


# -- the state -----------------------------------------------------------------------------


class DaqpState(NamedTuple):
    """One DAQP workspace for problems of n variables and m equality rows.

    Every buffer the C code reads or writes is a numpy array of the state: the struct
    buffers (workspace, problem, settings, result) and the data and answer arrays their
    pointers point to. DAQP's own allocations are freed when ``result_buf`` is collected.

    Attributes:
        n, m: sizes; h_identity: H = I (the RMP scheme), H is never updated.
        warm: keep the working set between solves (else reset it before every solve).
        update_fn, solve_fn: addresses of daqp_update_ldp and daqp_solve.
        work, problem, result: addresses of the DAQPWorkspace, DAQPProblem and DAQPResult.
        work_buf, problem_buf, settings_buf, result_buf: the struct buffers.
        H (n, n), f (n,), A (m, n), bupper, blower (n+m,), sense (n+m,) int32: the problem
            data DAQP reads (bounds first, then the equality rows).
        x (n,), lam (n+m,): DAQP's answer (λ in DAQP's sign).
        info: [residual (NaN), DAQP's solve time [s], DAQP's exit flag, unused].
    """

    n: int
    m: int
    h_identity: bool
    warm: bool
    update_fn: int
    solve_fn: int
    work: int
    problem: int
    result: int
    work_buf: np.ndarray
    problem_buf: np.ndarray
    settings_buf: np.ndarray
    result_buf: np.ndarray
    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    bupper: np.ndarray
    blower: np.ndarray
    sense: np.ndarray
    x: np.ndarray
    lam: np.ndarray
    info: np.ndarray


def _free(work_buf: np.ndarray, keep: tuple) -> None:
    """Free DAQP's allocations of a workspace (its settings are the state's, not freed);
    ``keep``: the buffers the workspace points to, alive until now."""
    lib = _LIB.get("cdll")
    if lib is None:
        return
    work_buf.view(np.int64)[WORKSPACE["settings"] // 8] = 0
    lib.free_daqp_workspace(work_buf.ctypes.data)
    lib.free_daqp_ldp(work_buf.ctypes.data)
    del keep


def make_state(
    n: int,
    m: int,
    settings: dict[str, Any],
    H: np.ndarray | None = None,
    warm: bool = True,
) -> DaqpState:
    """A DAQP workspace for n variables and m equality rows, set up (DAQP allocates here,
    never in the kernel) on placeholder data that the first solve replaces.

    Args:
        n, m: sizes (n ≥ 1, m ≥ 0).
        settings: DAQP settings (names of :data:`DAQP_SPEC`), the others DAQP's defaults.
        H: the fixed Hessian (n, n), symmetric positive definite; None for H = I.
        warm: keep the working set between solves (else reset it before every solve).

    Raises:
        ValueError: bad sizes, an unknown setting, or a setup that DAQP rejects (e.g. H not
            positive definite).
    """
    n, m = int(n), int(m)
    if n < 1 or m < 0:
        raise ValueError(f"daqp-compiled: need n ≥ 1 and m ≥ 0, got n = {n}, m = {m}")
    unknown = sorted(set(settings) - set(DAQP_SPEC))
    if unknown:
        raise ValueError(f"daqp-compiled: unknown setting(s) {unknown}")
    lib = _lib()
    total = n + m
    Hbuf = np.eye(n) if H is None else np.array(H, dtype=np.float64, order="C", copy=True)
    if Hbuf.shape != (n, n):
        raise ValueError(f"daqp-compiled: H must be ({n}, {n}), got {Hbuf.shape}")
    f = np.zeros(n)
    A = np.zeros((m, n))
    for r in range(m):  # placeholder rows of full rank (consistent with rdot = 0)
        A[r, r % n] = 1.0
    bupper = np.concatenate([np.ones(n), np.zeros(m)])
    blower = np.concatenate([-np.ones(n), np.zeros(m)])
    sense = np.concatenate([np.zeros(n, np.int32), np.full(m, SENSE_EQUALITY, np.int32)])
    x = np.zeros(n)
    lam = np.zeros(total)

    settings_buf = np.zeros(SETTINGS_SIZE, dtype=np.uint8)
    lib.daqp_default_settings(settings_buf.ctypes.data)
    for name, value in settings.items():
        _write_setting(settings_buf, name, value)

    problem_buf = np.zeros(PROBLEM_SIZE // 8, dtype=np.int64)
    p32 = problem_buf.view(np.int32)
    p32[PROBLEM["n"] // 4] = n
    p32[PROBLEM["m"] // 4] = total
    p32[PROBLEM["ms"] // 4] = n
    problem_buf[PROBLEM["H"] // 8] = Hbuf.ctypes.data
    problem_buf[PROBLEM["f"] // 8] = f.ctypes.data
    problem_buf[PROBLEM["A"] // 8] = A.ctypes.data if m > 0 else 0
    problem_buf[PROBLEM["bupper"] // 8] = bupper.ctypes.data
    problem_buf[PROBLEM["blower"] // 8] = blower.ctypes.data
    problem_buf[PROBLEM["sense"] // 8] = sense.ctypes.data
    problem_buf[PROBLEM["break_points"] // 8] = 0
    p32[PROBLEM["nh"] // 4] = 0
    p32[PROBLEM["problem_type"] // 4] = 0

    result_buf = np.zeros(RESULT_SIZE // 8, dtype=np.int64)
    result_buf[RESULT["x"] // 8] = x.ctypes.data
    result_buf[RESULT["lam"] // 8] = lam.ctypes.data

    # calloc(1, sizeof(DAQPWorkspace)) with the settings given, as daqp.pyx's Model does;
    # setup_daqp_main then uses (and does not own) them
    work_buf = np.zeros(WORKSPACE_SIZE // 8, dtype=np.int64)
    work_buf[WORKSPACE["settings"] // 8] = settings_buf.ctypes.data
    setup_time = np.zeros(1)
    flag = lib.setup_daqp_main(
        problem_buf.ctypes.data, work_buf.ctypes.data, setup_time.ctypes.data, 0
    )
    if flag < 0:
        # setup_daqp_main has freed its allocations (and cleared the settings pointer)
        name = EXIT_NAMES.get(flag, "unknown")
        raise ValueError(f"daqp-compiled: setup_daqp_main failed with exit flag {flag} ({name})")

    state = DaqpState(
        n=n,
        m=m,
        h_identity=H is None,
        warm=bool(warm),
        update_fn=int(_LIB["update"]),
        solve_fn=int(_LIB["solve"]),
        work=int(work_buf.ctypes.data),
        problem=int(problem_buf.ctypes.data),
        result=int(result_buf.ctypes.data),
        work_buf=work_buf,
        problem_buf=problem_buf,
        settings_buf=settings_buf,
        result_buf=result_buf,
        H=Hbuf,
        f=f,
        A=A,
        bupper=bupper,
        blower=blower,
        sense=sense,
        x=x,
        lam=lam,
        info=np.full(INFO_SIZE, np.nan),
    )
    # the finalizer keeps the workspace (and what it points to) alive until it has run
    weakref.finalize(
        result_buf, _free, work_buf, (problem_buf, settings_buf, Hbuf, f, A, bupper, blower)
    )
    return state


# -- the kernel ----------------------------------------------------------------------------

_update_ldp = c_function("i(ipp)")
_solve = c_function("v(pp)")


@njit(inline="always")
def exit_status(flag: int) -> int:
    """The Status value of a DAQP exit flag (of daqp_solve, or of a failed update).

    - OPTIMAL (1) → SOLVED, the only one;
    - INFEASIBLE (−1) → INFEASIBLE: DAQP proved it (an inconsistent dual, a blocking
      constraint that cannot be removed, or bounds with lb > ub at the update);
    - ITERLIMIT (−4) and TIMELIMIT (−7) → MAX_ITER: the budget ran out;
    - OPTIMAL_INEXACT (4) → INACCURATE: DAQP stopped at an optimum found with the rounding
      level as its tolerance, and that point violates a constraint by more than primal_tol;
    - SOFT_OPTIMAL (2), CONSTRAINED_POINT (3), FEASIBLE (5) → FAILED: they belong to soft
      constraints, hierarchies and binaries, none of which the problem has, so seeing one
      means something went wrong (and a soft-optimal point violates a constraint);
    - CYCLE (−2), UNBOUNDED (−3), NONCONVEX (−5), OVERDETERMINED_INITIAL (−6: equality rows
      found dependent and not implied, numerically, which is no proof of infeasibility),
      UNSUPPORTED (−8) and any other value → FAILED.
    """
    if flag == EXIT_OPTIMAL:
        return _SOLVED
    if flag == EXIT_INFEASIBLE:
        return _INFEASIBLE
    if flag == EXIT_ITERLIMIT or flag == EXIT_TIMELIMIT:
        return _MAX_ITER
    if flag == EXIT_OPTIMAL_INEXACT:
        return _INACCURATE
    return _FAILED


@njit(inline="always")
def daqp_kernel(state, qp, U):
    """Copy the StepQP into the state's problem data, update DAQP's LDP and solve.

    Writes U = [x; −λ_eq] on SOLVED only (U is left as it was otherwise). Returns
    (Status value, DAQP's iterations), iterations 0 when the update failed.
    """
    n = state.n
    m = state.m
    f = state.f
    bu = state.bupper
    bl = state.blower
    A = state.A
    for i in range(n):
        f[i] = qp.c[i]
        bu[i] = qp.ub[i]
        bl[i] = qp.lb[i]
    for r in range(m):
        bu[n + r] = qp.rdot[r]
        bl[n + r] = qp.rdot[r]
        for j in range(n):
            A[r, j] = qp.J[r, j]
    mask = UPDATE_DATA
    if not state.h_identity:
        H = state.H
        changed = False
        for i in range(n):
            for j in range(n):
                if H[i, j] != qp.H[i, j]:
                    H[i, j] = qp.H[i, j]
                    changed = True
        if changed:
            mask |= UPDATE_RINV
    if state.warm:
        # the workspace's own constraint states, which hold the working set of the last
        # solve (daqp.pyx's Model.update with sense omitted)
        state.problem_buf[_PROBLEM_SENSE_SLOT] = load_int64(state.work + _WS_SENSE)
    # else the problem's sense stays state.sense, the original one (bounds inactive,
    # equality rows 5), which DAQP only reads: copied into the workspace, it resets the
    # working set to the equality rows
    state.info[INFO_RESIDUAL] = np.nan
    state.info[INFO_SOLVE_TIME] = np.nan
    flag = _update_ldp(state.update_fn, (np.int32(mask), state.work, state.problem))
    if flag < 0:
        state.info[INFO_EXITFLAG] = flag
        return np.int64(exit_status(flag)), np.int64(0)
    # exit flag and iterations 0 (FAILED) unless daqp_solve writes them: an early return
    # inside it can never leave the previous solve's OPTIMAL in the result
    state.result_buf[_RES_EXITFLAG // 8] = 0
    _solve(state.solve_fn, (state.result, state.work))
    exitflag = load_int32(state.result + _RES_EXITFLAG)
    iterations = load_int32(state.result + _RES_ITER)
    seconds = load_float64(state.result + _RES_SOLVE_TIME)
    state.info[INFO_EXITFLAG] = exitflag
    if seconds > 0.0:
        state.info[INFO_SOLVE_TIME] = seconds
    status = exit_status(exitflag)
    if status == _SOLVED:
        x = state.x
        lam = state.lam
        for i in range(n):
            U[i] = x[i]
        for r in range(m):
            U[n + r] = -lam[n + r]
    return np.int64(status), np.int64(iterations)


register_kernel(DaqpState, daqp_kernel)


def _describe(status: Status, iterations: int, info: np.ndarray) -> str:
    flag = info[INFO_EXITFLAG]
    if not np.isfinite(flag):
        return f"{status.label} (no DAQP exit flag)"
    flag = int(flag)
    name = EXIT_NAMES.get(flag, "unknown")
    return f"daqp exit flag {flag} ({name}), {iterations} iterations"


def make_solver() -> CompiledSolver:
    """The registry entry "daqp-compiled" (family "compiled").

    Raises:
        Unavailable: :func:`check_library` gives a reason.
    """
    reason = check_library()
    if reason is not None:
        raise Unavailable(f"daqp-compiled: {reason}")
    return CompiledSolver("daqp-compiled", "compiled", DAQP_SPEC, make_state, _describe)
