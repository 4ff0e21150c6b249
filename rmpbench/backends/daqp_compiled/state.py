"""The state of daqp-compiled: one DAQP workspace, set up in Python, and every buffer the C
code reads or writes (numpy arrays of the state).

:func:`make_state` sets the workspace up (``setup_daqp_main``, through ctypes) on
placeholder data that the first solve replaces; DAQP's allocations are freed
(``free_daqp_workspace``, ``free_daqp_ldp``) when the state is collected.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from rmpbench.backends.c_library import Library, Workspaces, settings_buffer
from rmpbench.backends.daqp_compiled import layout
from rmpbench.backends.daqp_compiled.layout import NAME, PROBLEM, RESULT, SETTINGS, WORKSPACE
from rmpbench.backends.daqp_compiled.library import LIBRARY, free_workspace
from rmpbench.compiled.kernels import INFO_SIZE
from rmpbench.errors import InvalidProblem
from rmpbench.settings import POSITIVE, SettingSpec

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


_WORKSPACES = Workspaces()


def live_workspaces() -> int:
    """How many DAQP workspaces are set up and not yet freed (states still alive)."""
    return len(_WORKSPACES)


def make_state(
    n: int,
    m: int,
    settings: dict[str, Any],
    H: np.ndarray | None = None,
    warm: bool = True,
    *,
    lib: Library | None = None,
) -> DaqpState:
    """A DAQP workspace for n variables and m equality rows, set up (DAQP allocates here,
    never in the kernel) on placeholder data that the first solve replaces.

    Args:
        n, m: sizes (n ≥ 1, m ≥ 0).
        settings: DAQP settings (names of :data:`DAQP_SPEC`, checked by the caller:
            :meth:`rmpbench.compiled.solver.CompiledSolver.state`), the others DAQP's
            defaults.
        H: the fixed Hessian (n, n), symmetric positive definite; None for H = I.
        warm: keep the working set between solves (else reset it before every solve).
        lib: the loaded daqp library (None: :data:`LIBRARY`'s, loaded once).

    Raises:
        Unavailable: the daqp library cannot be loaded.
        ValueError: bad sizes, or a setup that DAQP rejects (e.g. H not positive definite).
    """
    n, m = int(n), int(m)
    if n < 1 or m < 0:
        raise InvalidProblem(f"{NAME}: need n ≥ 1 and m ≥ 0, got n = {n}, m = {m}")
    lib = lib or LIBRARY.open()
    data = _problem_data(n, m, H)
    settings_buf = settings_buffer(SETTINGS, lib.cdll.daqp_default_settings, settings)
    problem_buf = _problem_buffer(n, m, data)
    result_buf = _result_buffer(data)
    work_buf = _setup_workspace(lib, problem_buf, settings_buf)
    state = DaqpState(
        n=n,
        m=m,
        h_identity=H is None,
        warm=bool(warm),
        update_fn=lib.address["daqp_update_ldp"],
        solve_fn=lib.address["daqp_solve"],
        work=int(work_buf.ctypes.data),
        problem=int(problem_buf.ctypes.data),
        result=int(result_buf.ctypes.data),
        work_buf=work_buf,
        problem_buf=problem_buf,
        settings_buf=settings_buf,
        result_buf=result_buf,
        info=np.full(INFO_SIZE, np.nan),
        **data,
    )
    # the finalizer keeps the workspace (and what it points to) alive until it has run
    keep = (problem_buf, settings_buf, *(data[k] for k in ("H", "f", "A", "bupper", "blower")))
    _WORKSPACES.own(result_buf, state.work, free_workspace, lib, work_buf, keep)
    return state


def _problem_data(n: int, m: int, H: np.ndarray | None) -> dict[str, np.ndarray]:
    """The arrays DAQP reads and writes, on placeholder data: H (n, n) (a copy; I for None),
    f (n,), A (m, n) (rows of full rank, consistent with rdot = 0), bupper, blower (n+m,)
    (bounds ±1 first, then the equality rows), sense (n+m,) int32 (bounds inactive, the
    equality rows ACTIVE | IMMUTABLE), and the answer x (n,), lam (n+m,)."""
    Hbuf = np.eye(n) if H is None else np.array(H, dtype=np.float64, order="C", copy=True)
    if Hbuf.shape != (n, n):
        raise InvalidProblem(f"{NAME}: H must be ({n}, {n}), got {Hbuf.shape}")
    A = np.zeros((m, n))
    for r in range(m):
        A[r, r % n] = 1.0
    return {
        "H": Hbuf,
        "f": np.zeros(n),
        "A": A,
        "bupper": np.concatenate([np.ones(n), np.zeros(m)]),
        "blower": np.concatenate([-np.ones(n), np.zeros(m)]),
        "sense": np.concatenate(
            [np.zeros(n, np.int32), np.full(m, layout.SENSE_EQUALITY, np.int32)]
        ),
        "x": np.zeros(n),
        "lam": np.zeros(n + m),
    }


def _problem_buffer(n: int, m: int, data: dict[str, np.ndarray]) -> np.ndarray:
    """The DAQPProblem struct: n + m constraints of which the first ms = n are the simple
    bounds, no hierarchy, pointers to ``data`` (A's is NULL when m = 0)."""
    buf = PROBLEM.buffer()
    for field, value in (("n", n), ("m", n + m), ("ms", n), ("nh", 0), ("problem_type", 0)):
        PROBLEM.write(buf, field, value)
    for field in ("H", "f", "A", "bupper", "blower", "sense"):
        PROBLEM.write(buf, field, data[field].ctypes.data if field != "A" or m > 0 else 0)
    PROBLEM.write(buf, "break_points", 0)
    return buf


def _result_buffer(data: dict[str, np.ndarray]) -> np.ndarray:
    """The DAQPResult struct, pointing at the answer arrays x and lam."""
    buf = RESULT.buffer()
    for field in ("x", "lam"):
        RESULT.write(buf, field, data[field].ctypes.data)
    return buf


def _setup_workspace(lib: Library, problem_buf: np.ndarray, settings_buf: np.ndarray):
    """calloc(1, sizeof(DAQPWorkspace)) with the settings given, as daqp.pyx's Model does,
    and setup_daqp_main on it (which uses, and does not own, the settings).

    Raises:
        ValueError: setup_daqp_main failed (it has freed its allocations then).
    """
    work_buf = WORKSPACE.buffer()
    WORKSPACE.write(work_buf, "settings", settings_buf.ctypes.data)
    setup_time = np.zeros(1)
    flag = lib.cdll.setup_daqp_main(
        problem_buf.ctypes.data, work_buf.ctypes.data, setup_time.ctypes.data, 0
    )
    if flag < 0:
        name = layout.EXIT_NAMES.get(flag, "unknown")
        raise ValueError(f"{NAME}: setup_daqp_main failed with exit flag {flag} ({name})")
    return work_buf
