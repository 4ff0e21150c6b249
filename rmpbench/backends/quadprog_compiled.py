"""quadprog's Goldfarb–Idnani routine as a compiled-tier kernel ("quadprog-compiled").

The ``quadprog`` wheel exports the C routine ``qpgen2_`` (quadprog/solve.QP.c) from its
extension module. This adapter calls it from numba nopython code at an address read at run
time (see :mod:`rmpbench.compiled.ffi`): no compiler, no Python per solve. quadprog is
GPL-licensed; it is only in rmpbench's optional ``gpl`` extra and never required: without
it (or with a version whose routine was not checked) :func:`make_solver` raises
:class:`rmpbench.compiled.solver.Unavailable`.

The C routine (quadprog 0.1.11-0.1.14; identical source in all four)::

    int qpgen2_(double *G, double *av, int n, double *xv, double *lagr, double *obj,
                double *C, double *bv, int q, int meq, int *iact, int *nact, int *iter,
                double *work, int factorized)

solves min ½xᵀGx − avᵀx s.t. Cᵀx ≥ bv with the first meq rows equalities. G and C are
column-major (Fortran) n×n and n×q arrays; the scalars n, q, meq and factorized are passed
by value, the outputs (obj, nact, iter) by pointer. It returns 0 (solved), 1 (constraints
inconsistent: the dual is unbounded) or 2 (G not positive definite). It overwrites G (with
the active-set factor) and av (with the unconstrained minimiser); it only reads C and bv.
With ``factorized`` ≠ 0, G holds R⁻¹ instead of G, where G = RᵀR and R is upper
triangular. (quadprog ≤ 0.1.9 exported the f2c'd Fortran routine of another signature,
every argument by pointer; 0.1.10 has this signature but loops forever on some problems,
fixed in 0.1.11.)

rmpbench's QP, min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub, is passed as G = H, av = −c,
C = [Jᵀ, I, −I], bv = [rdot, lb, −ub], meq = m. quadprog's multipliers λ ≥ 0 (on the
inequalities) satisfy Gx − av = Cλ, i.e. Hx + c = Jᵀλ[:m] + λ[m:m+n] − λ[m+n:], so the
paper's equality multiplier ς of eq. (15) is +λ[:m].

quadprog keeps no working set between calls; "warm" (the default) means the workspace kept:
R⁻¹ of the state's fixed H (I in the RMP scheme) is computed once, when the state is made, by
qpgen2_ itself, and passed with factorized = 1; the arrays are reused. Cold (warm=False)
passes H and lets qpgen2_ factorise it at every solve. The warm start U is not used.
"""

from __future__ import annotations

import math
from importlib import metadata
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from rmpbench.compiled.ffi import c_function, module_library, symbol_address
from rmpbench.compiled.kernels import INFO_SIZE, register_kernel
from rmpbench.compiled.solver import CompiledSolver, Unavailable
from rmpbench.settings import SettingSpec
from rmpbench.status import Status

#: quadprog versions whose qpgen2_ (signature and meaning of every argument) was checked.
SUPPORTED_VERSIONS: tuple[str, ...] = ("0.1.11", "0.1.12", "0.1.13", "0.1.14")

#: The exported C routine.
SYMBOL = "qpgen2_"

#: Registry name and family.
NAME = "quadprog-compiled"
FAMILY = "compiled"

#: quadprog takes no settings.
SPEC: dict[str, SettingSpec] = {}

#: info[INFO_CODE]: qpgen2_'s return value, or one of the codes below.
INFO_CODE = 2
#: info[INFO_DROPS]: iter[1], how often a constraint left the active set.
INFO_DROPS = 3
#: Codes of a solve that never reached (or came back from) qpgen2_ usefully.
CODE_NOT_CALLED = -1
CODE_SIZE_MISMATCH = -2
CODE_NOT_FINITE = -3

_SOLVED = np.int64(Status.SOLVED)
_INFEASIBLE = np.int64(Status.INFEASIBLE)
_FAILED = np.int64(Status.FAILED)

#: int qpgen2_(G, av, n, xv, lagr, obj, C, bv, q, meq, iact, nact, iter, work, factorized).
_qpgen2 = c_function("i(ppipppppiippppi)")


def work_length(n: int, q: int) -> int:
    """Length of qpgen2_'s work array: 2n + 2q + r(r+5)/2 with r = min(n, q)."""
    r = min(n, q)
    return 2 * n + 2 * q + r * (r + 5) // 2


@njit(cache=True, inline="always")
def call_qpgen2(address, G, av, n, xv, lagr, obj, C, bv, q, meq, iact, nact, iters, work, fac):
    """Call qpgen2_ at ``address``; arrays are passed by their data pointers (G (n*n,) and C
    (q, n) C-order, i.e. n×n and n×q column-major), n, q, meq and fac by value. Returns its
    int32 return value."""
    return _qpgen2(
        address,
        (
            G.ctypes.data,
            av.ctypes.data,
            np.int32(n),
            xv.ctypes.data,
            lagr.ctypes.data,
            obj.ctypes.data,
            C.ctypes.data,
            bv.ctypes.data,
            np.int32(q),
            np.int32(meq),
            iact.ctypes.data,
            nact.ctypes.data,
            iters.ctypes.data,
            work.ctypes.data,
            np.int32(fac),
        ),
    )


class QuadprogState(NamedTuple):
    """qpgen2_'s workspace for problems of n variables and m equality rows (q = m + 2n).

    Attributes:
        address: address of qpgen2_ in the loaded quadprog extension module.
        n, m: problem size the state is for.
        warm: pass R⁻¹ (factorized = 1) when the QP's H is ``H0``, else H (factorized = 0).
        H0: the fixed H (n, n) the factor is for (I in the RMP scheme).
        Rinv: R⁻¹ of H0 = RᵀR, column-major, flattened (n*n,).
        G: qpgen2_'s G (n*n,), overwritten by each solve.
        a: av = −c (n,) [rad/s in the RMP scheme]; C: constraint normals (q, n), rows
            [J; I; −I] (the ±I rows are set once: qpgen2_ only reads C); b: bv =
            [rdot; lb; −ub] (q,) [m/s; rad/s; rad/s].
        x: xv, the answer x (n,) [rad/s]; lagr: λ (q,), λ[:m] = ς; obj: (1,) objective;
            iact: (q,) int32, 1-based active constraints; nact: (1,) int32; iters: (2,)
            int32, iter[0] outer passes (constraint additions + 1), iter[1] drops;
            work: (work_length(n, q),).
        info: info[INFO_CODE] = qpgen2_'s return value (or a CODE_*), info[INFO_DROPS] =
            iter[1]; no residual, no internal clock (NaN).
    """

    address: int
    n: int
    m: int
    warm: bool
    H0: np.ndarray
    Rinv: np.ndarray
    G: np.ndarray
    a: np.ndarray
    C: np.ndarray
    b: np.ndarray
    x: np.ndarray
    lagr: np.ndarray
    obj: np.ndarray
    iact: np.ndarray
    nact: np.ndarray
    iters: np.ndarray
    work: np.ndarray
    info: np.ndarray


@njit(inline="always")
def quadprog_kernel(state, qp, U):
    """One solve of ``qp`` by qpgen2_ into U = [x; ς] (see the module docstring).

    Returns (Status value, iter[0]): 0 → SOLVED, 1 → INFEASIBLE, 2 and anything else →
    FAILED; a size other than the state's, or a non-finite answer, is FAILED too. U is
    written only when SOLVED.
    """
    n = state.n
    m = state.m
    q = m + 2 * n
    info = state.info
    info[INFO_CODE] = CODE_NOT_CALLED
    info[INFO_DROPS] = np.nan
    if qp.c.shape[0] != n or qp.rdot.shape[0] != m or U.shape[0] != n + m:
        info[INFO_CODE] = CODE_SIZE_MISMATCH
        return _FAILED, np.int64(-1)
    G = state.G
    use_factor = state.warm
    if use_factor:
        for i in range(n):
            for j in range(n):
                if qp.H[i, j] != state.H0[i, j]:
                    use_factor = False
    if use_factor:
        for k in range(n * n):
            G[k] = state.Rinv[k]
    else:
        for j in range(n):
            for i in range(n):
                G[i + j * n] = qp.H[i, j]
    C = state.C
    b = state.b
    for i in range(n):
        state.a[i] = -qp.c[i]
        b[m + i] = qp.lb[i]
        b[m + n + i] = -qp.ub[i]
    for r in range(m):
        b[r] = qp.rdot[r]
        for i in range(n):
            C[r, i] = qp.J[r, i]
    code = call_qpgen2(
        state.address,
        G,
        state.a,
        n,
        state.x,
        state.lagr,
        state.obj,
        C,
        b,
        q,
        m,
        state.iact,
        state.nact,
        state.iters,
        state.work,
        1 if use_factor else 0,
    )
    info[INFO_CODE] = code
    info[INFO_DROPS] = state.iters[1]
    iterations = np.int64(state.iters[0])
    if code == 1:
        return _INFEASIBLE, iterations
    if code != 0:
        return _FAILED, iterations
    for i in range(n):
        if not np.isfinite(state.x[i]):
            info[INFO_CODE] = CODE_NOT_FINITE
            return _FAILED, iterations
    for r in range(m):
        if not np.isfinite(state.lagr[r]):
            info[INFO_CODE] = CODE_NOT_FINITE
            return _FAILED, iterations
    for i in range(n):
        U[i] = state.x[i]
    for r in range(m):
        U[n + r] = state.lagr[r]
    return _SOLVED, iterations


register_kernel(QuadprogState, quadprog_kernel)


# -- the library --------------------------------------------------------------------------


def installed_version() -> str | None:
    """The installed quadprog's version, None when it is not installed."""
    try:
        return metadata.version("quadprog")
    except metadata.PackageNotFoundError:
        return None


def qpgen2_address() -> int:
    """The address of qpgen2_ in the installed quadprog extension module.

    Raises:
        ImportError: quadprog is not installed; OSError, AttributeError: no such symbol.
    """
    import quadprog

    return int(symbol_address(module_library(quadprog), SYMBOL))


def _workspace(n: int, q: int) -> dict[str, np.ndarray]:
    return {
        "G": np.zeros(n * n),
        "a": np.zeros(n),
        "x": np.zeros(n),
        "lagr": np.zeros(q),
        "obj": np.zeros(1),
        "iact": np.zeros(q, dtype=np.int32),
        "nact": np.zeros(1, dtype=np.int32),
        "iters": np.zeros(2, dtype=np.int32),
        "work": np.zeros(work_length(n, q)),
    }


def raw_solve(
    address: int, G: np.ndarray, a: np.ndarray, C: np.ndarray, b: np.ndarray, meq: int, *, fac=0
) -> tuple[int, np.ndarray, np.ndarray, float, tuple[int, int]]:
    """qpgen2_ on min ½xᵀGx − aᵀx s.t. Cᵀx ≥ b (first meq equalities), from Python through
    the same compiled call as the kernel; G (n, n) is H (fac=0) or R⁻¹ (fac=1), C (n, q).

    Returns (return code, x, λ, objective, iter) from copies: the inputs are not changed.
    """
    n, q = G.shape[0], C.shape[1]
    ws = _workspace(n, q)
    ws["G"][:] = np.asarray(G, dtype=np.float64).ravel(order="F")
    ws["a"][:] = a
    Ct = np.ascontiguousarray(np.asarray(C, dtype=np.float64).T)  # (q, n): column-major C
    bv = np.array(b, dtype=np.float64)
    code = _call(address, ws, n, Ct, bv, q, meq, fac)
    return (int(code), ws["x"].copy(), ws["lagr"].copy(), float(ws["obj"][0]), tuple(ws["iters"]))


@njit(cache=True)
def _call_njit(address, G, a, n, x, lagr, obj, C, b, q, meq, iact, nact, iters, work, fac):
    return call_qpgen2(address, G, a, n, x, lagr, obj, C, b, q, meq, iact, nact, iters, work, fac)


def _call(address, ws, n, C, b, q, meq, fac) -> int:
    return _call_njit(
        address,
        ws["G"],
        ws["a"],
        n,
        ws["x"],
        ws["lagr"],
        ws["obj"],
        C,
        b,
        q,
        meq,
        ws["iact"],
        ws["nact"],
        ws["iters"],
        ws["work"],
        fac,
    )


def inverse_factor(address: int, H: np.ndarray) -> np.ndarray:
    """R⁻¹ (n, n) of H = RᵀR (R upper triangular), computed by qpgen2_ itself: a solve with no
    constraints leaves R⁻¹ in G, the very factor a cold solve starts from.

    Raises:
        ValueError: H is not positive definite (qpgen2_ returned 2).
    """
    n = H.shape[0]
    ws = _workspace(n, 0)
    ws["G"][:] = np.asarray(H, dtype=np.float64).ravel(order="F")
    code = _call(address, ws, n, np.zeros((0, n)), np.zeros(0), 0, 0, 0)
    if code != 0:
        raise ValueError(
            f"H: qpgen2_ could not factorise it (returned {code}: not positive definite)"
        )
    return ws["G"].reshape((n, n), order="F").copy()


#: The sanity QP: min ½(4x₁² + x₂²) − 8x₁ s.t. x₁ + x₂ = 1, −x₁ ≥ −0.75.
_SANITY_G = np.diag([4.0, 1.0])
_SANITY_RINV = np.diag([0.5, 1.0])
_SANITY_A = np.array([8.0, 0.0])
_SANITY_C = np.array([[1.0, -1.0], [1.0, 0.0]])
_SANITY_B = np.array([1.0, -0.75])
_SANITY_X = np.array([0.75, 0.25])
_SANITY_LAGR = np.array([0.25, 5.25])
_SANITY_OBJ = -4.84375


def _sanity(address: int) -> str | None:
    for fac, G in ((0, _SANITY_G), (1, _SANITY_RINV)):
        code, x, lagr, obj, _ = raw_solve(address, G, _SANITY_A, _SANITY_C, _SANITY_B, 1, fac=fac)
        ok = (
            code == 0
            and np.allclose(x, _SANITY_X, rtol=0, atol=1e-12)
            and np.allclose(lagr, _SANITY_LAGR, rtol=0, atol=1e-12)
            and math.isclose(obj, _SANITY_OBJ, rel_tol=0, abs_tol=1e-12)
        )
        if not ok:
            return (
                f"{SYMBOL} (factorized={fac}) gave code {code}, x = {x}, λ = {lagr}, obj = {obj}"
                f" on a QP whose answer is x = {_SANITY_X}, λ = {_SANITY_LAGR}, obj = {_SANITY_OBJ}"
            )
    # x₁ + x₂ = 5 with x ≤ 1: no solution, return value 1
    C = np.array([[1.0, -1.0, 0.0], [1.0, 0.0, -1.0]])
    code, *_ = raw_solve(address, np.eye(2), np.zeros(2), C, np.array([5.0, -1.0, -1.0]), 1)
    if code != 1:
        return f"{SYMBOL} returned {code}, not 1, on an infeasible QP"
    return None


def check_library() -> str | None:
    """None when quadprog's qpgen2_ can serve this adapter, else why it cannot: quadprog not
    installed, a version not in SUPPORTED_VERSIONS, no symbol qpgen2_, or a wrong answer on a
    tiny QP of known solution."""
    version = installed_version()
    if version is None:
        return "quadprog is not installed (it is in the optional 'gpl' extra: rmpbench[gpl])"
    if version not in SUPPORTED_VERSIONS:
        return (
            f"quadprog {version} is not a supported version ({', '.join(SUPPORTED_VERSIONS)}):"
            f" its {SYMBOL} was not checked"
        )
    try:
        address = qpgen2_address()
    except (ImportError, OSError, AttributeError) as exc:
        return f"quadprog {version}: {SYMBOL} not found ({type(exc).__name__}: {exc})"
    if not address:
        return f"quadprog {version}: {SYMBOL} has address 0"
    return _sanity(address)


# -- the registry entry -------------------------------------------------------------------


def quadprog_state(
    address: int, n: int, m: int, *, H: np.ndarray | None = None, warm: bool = True
) -> QuadprogState:
    """A state for problems of n variables, m equality rows and the fixed H (None: I)."""
    if n < 1 or m < 0:
        raise ValueError(f"n, m: need n ≥ 1 and m ≥ 0, got n = {n}, m = {m}")
    q = m + 2 * n
    if H is None:
        H0 = np.eye(n)
        Rinv = np.eye(n)
    else:
        H0 = np.array(H, dtype=np.float64, order="C")
        if H0.shape != (n, n):
            raise ValueError(f"H: shape {H0.shape}, expected ({n}, {n})")
        Rinv = inverse_factor(address, H0) if warm else np.eye(n)
    C = np.zeros((q, n))
    C[m : m + n] = np.eye(n)
    C[m + n :] = -np.eye(n)
    return QuadprogState(
        address=int(address),
        n=int(n),
        m=int(m),
        warm=bool(warm),
        H0=H0,
        Rinv=Rinv.ravel(order="F").copy(),
        C=C,
        b=np.zeros(q),
        info=np.full(INFO_SIZE, np.nan),
        **_workspace(n, q),
    )


_MESSAGES = {
    0: "qpgen2_ returned 0: solution found",
    1: "qpgen2_ returned 1: constraints inconsistent, no solution",
    2: "qpgen2_ returned 2: matrix G not positive definite",
    CODE_NOT_CALLED: "qpgen2_ was not called",
    CODE_SIZE_MISMATCH: "the problem's size differs from the state's",
    CODE_NOT_FINITE: "qpgen2_ returned 0 with a non-finite x or λ",
}


def describe(status: Status, iterations: int, info: np.ndarray) -> str:
    """The message of an answer: qpgen2_'s return value, iterations and active-set drops."""
    code = int(info[INFO_CODE]) if np.isfinite(info[INFO_CODE]) else CODE_NOT_CALLED
    text = _MESSAGES.get(code, f"qpgen2_ returned {code}: unknown code")
    if iterations >= 0:
        drops = int(info[INFO_DROPS]) if np.isfinite(info[INFO_DROPS]) else -1
        text += f" ({iterations} iterations, {drops} drops)"
    return text


def make_solver() -> CompiledSolver:
    """The registry entry "quadprog-compiled" (family "compiled").

    Raises:
        Unavailable: quadprog is missing, of an unchecked version, or its qpgen2_ fails the
            check (the message says which; see :func:`check_library`).
    """
    reason = check_library()
    if reason is not None:
        raise Unavailable(f"{NAME}: {reason}")
    address = qpgen2_address()

    def make_state(
        n: int, m: int, settings: dict[str, Any], H: np.ndarray | None = None, warm: bool = True
    ) -> QuadprogState:
        if settings:
            raise ValueError(f"{NAME}: takes no settings, got {', '.join(map(repr, settings))}")
        return quadprog_state(address, n, m, H=H, warm=warm)

    return CompiledSolver(NAME, FAMILY, SPEC, make_state, describe)
