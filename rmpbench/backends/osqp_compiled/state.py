"""The state of osqp-compiled: one OSQP workspace, set up in Python, and its buffers.

:func:`setup` sets OSQP up (``osqp_setup``) for n variables and m equality rows with a dense
sparsity pattern for A = [J; I], so that each solve only sends new values; the workspace is
freed (``osqp_cleanup``) when the state's memory is collected.
"""

from __future__ import annotations

import ctypes
from typing import Any, NamedTuple

import numpy as np

from rmpbench.backends.c_library import Library, Workspaces, settings_buffer
from rmpbench.backends.osqp_compiled.layout import (
    CSC,
    INFO,
    NAME,
    OSQP_INT,
    SETTINGS,
    SOLUTION,
    SOLVER,
)
from rmpbench.backends.osqp_compiled.library import error_message
from rmpbench.compiled.kernels import INFO_SIZE
from rmpbench.errors import InvalidProblem
from rmpbench.settings import SettingSpec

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

#: What the adapter always sets: no printing; OSQP warm-starts (the kernel decides how).
FIXED_SETTINGS = {"verbose": 0, "warm_starting": 1, "allocate_solution": 1}


def osqp_settings(lib: Library, settings: dict[str, Any]) -> np.ndarray:
    """The OSQPSettings bytes: OSQP's defaults, :data:`FIXED_SETTINGS`, then ``settings``
    (names of :data:`OSQP_SPEC`, checked by the caller:
    :meth:`rmpbench.compiled.solver.CompiledSolver.state`)."""
    fill = lib.cdll.osqp_set_default_settings
    return settings_buffer(SETTINGS, fill, {**FIXED_SETTINGS, **settings}).view(np.uint8)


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
        CSC.write(buf, field, value)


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


class OsqpState(NamedTuple):
    """One OSQP workspace for problems of n variables and m equality rows, and its buffers.

    Attributes:
        solver: address of the OSQPSolver (owned: osqp_cleanup runs when ``memory`` dies).
        f_update_vec, f_update_mat, f_warm_start, f_cold_start, f_solve: C function addresses.
        a_status_val, a_iter, a_prim_res, a_solve_time, a_polish_time: addresses of those
            OSQPInfo fields; sol_x, sol_y: addresses of the solution arrays (n,), (m+n,).
        warm: start from U (else cold every solve); h_identity: P = I.
        H: the H last sent (n, n) (I when h_identity), for the warm start's bound
            multipliers; Px: its upper triangle as P's values (n(n+1)/2,; empty when
            h_identity), sent by osqp_update_data_mat when a QP's H differs.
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
    Px: np.ndarray
    q: np.ndarray
    lo: np.ndarray
    up: np.ndarray
    Ax: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    dirty: np.ndarray
    memory: np.ndarray
    info: np.ndarray


_WORKSPACES = Workspaces()


def live_workspaces() -> int:
    """How many OSQP workspaces are set up and not yet freed (states still alive)."""
    return len(_WORKSPACES)


def _cleanup(cleanup_address: int, solver: int) -> None:
    """osqp_cleanup(solver): run once by the finalizer of a state's memory (or by a failed
    setup)."""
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


def setup(
    lib: Library, n: int, m: int, settings: dict[str, Any], H: np.ndarray | None, warm: bool
) -> OsqpState:
    """Set OSQP up through ``lib`` for n variables, m equality rows and the fixed H (None:
    I); ``warm``: start each solve from U (else cold).

    Raises:
        ValueError: bad sizes or H, or osqp_setup refused the settings (its message).
    """
    n, m, H = _checked_problem(n, m, H)
    memory, parts = _setup_memory(lib, n, m, settings, H)
    solver = _osqp_setup(lib, n, m, parts)
    _WORKSPACES.own(memory, solver, _cleanup, lib.address["osqp_cleanup"], solver)
    return _state(lib, solver, memory, n, m, H, warm)


def _checked_problem(n: int, m: int, H: np.ndarray | None):
    """(n, m, H) as ints and a C-contiguous float64 H (n, n) or None; ValueError if not."""
    n, m = int(n), int(m)
    if n < 1 or m < 0 or m > n:
        raise InvalidProblem(f"{NAME}: need 0 ≤ m ≤ n and n ≥ 1, got n = {n}, m = {m}")
    if H is not None:
        H = np.ascontiguousarray(H, dtype=np.float64)
        if H.shape != (n, n):
            raise InvalidProblem(f"{NAME}: H has shape {H.shape}, expected ({n}, {n})")
    return n, m, H


def _setup_memory(lib: Library, n: int, m: int, settings: dict[str, Any], H: np.ndarray | None):
    """The setup's memory, one buffer, and its parts: P and A in CSC form (A's values are
    placeholders: the first solve sends J), q, l, u, the settings, the OSQPSolver* slot and
    the two OSQPCscMatrix structs (filled)."""
    memory, parts = _arena(
        [
            *p_pattern(n, H),
            *a_pattern(n, m),
            np.ones(n * (m + 1)),
            np.zeros(n),
            np.concatenate([np.zeros(m), -np.ones(n)]),
            np.concatenate([np.zeros(m), np.ones(n)]),
            osqp_settings(lib, settings),
            np.zeros(1, dtype=np.int64),
            np.zeros(CSC.size, dtype=np.uint8),
            np.zeros(CSC.size, dtype=np.uint8),
        ]
    )
    Pp, Pi, Px, Ap, Ai, Ax, *_, P_struct, A_struct = parts
    _fill_csc(P_struct, n, n, Pp, Pi, Px)
    _fill_csc(A_struct, m + n, n, Ap, Ai, Ax)
    return memory, parts


def _osqp_setup(lib: Library, n: int, m: int, parts: list[np.ndarray]) -> int:
    """osqp_setup on the parts of :func:`_setup_memory`: the OSQPSolver's address.

    Raises:
        ValueError: osqp_setup failed (what it set up is cleaned up).
    """
    *_, q0, l0, u0, sbuf, solverp, P_struct, A_struct = parts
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
        raise ValueError(f"{NAME}: osqp_setup failed: {error_message(lib, rc)}")
    return solver


def _state(
    lib: Library, solver: int, memory: np.ndarray, n: int, m: int, H: np.ndarray | None, warm
) -> OsqpState:
    """The state of the OSQPSolver at ``solver``: the addresses the kernel calls and reads
    (from the solver's OSQPInfo and OSQPSolution) and fresh buffers."""
    head = SOLVER.at(solver)
    info = SOLVER.read(head, "info")
    solution = SOLUTION.at(SOLVER.read(head, "solution"))
    off = INFO.offsets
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
        sol_x=SOLUTION.read(solution, "x"),
        sol_y=SOLUTION.read(solution, "y"),
        warm=bool(warm),
        h_identity=H is None,
        H=np.eye(n) if H is None else H.copy(),
        Px=np.zeros(0) if H is None else p_pattern(n, H)[2].copy(),
        q=np.zeros(n),
        lo=np.zeros(m + n),
        up=np.zeros(m + n),
        Ax=np.ones(n * (m + 1)),
        x0=np.zeros(n),
        y0=np.zeros(m + n),
        dirty=np.ones(1, dtype=np.int64),
        memory=memory,
        info=np.full(INFO_SIZE, np.nan),
    )
