"""quadprog's C routine ``qpgen2_``: the pinned library that exports it (the installed
wheel's extension module), its call from compiled code (arguments by their data pointers,
at an address read at run time) and solves through that call from Python (checks, and the
factor R⁻¹ of a fixed H).

    int qpgen2_(double *G, double *av, int n, double *xv, double *lagr, double *obj,
                double *C, double *bv, int q, int meq, int *iact, int *nact, int *iter,
                double *work, int factorized)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.backends.c_library import PinnedLibrary
from rmpbench.compiled.ffi import c_function

#: Registry name of the adapter.
NAME = "quadprog-compiled"

#: The exported C routine.
SYMBOL = "qpgen2_"

#: quadprog versions whose qpgen2_ (signature and meaning of every argument) was checked.
SUPPORTED_VERSIONS: tuple[str, ...] = ("0.1.11", "0.1.12", "0.1.13", "0.1.14")

#: The quadprog wheel's extension module, which exports qpgen2_.
LIBRARY = PinnedLibrary(
    NAME,
    "quadprog",
    "quadprog",
    SUPPORTED_VERSIONS,
    (SYMBOL,),
    pinned=f"its {SYMBOL} was checked for",
    hint=" (it is in the optional 'gpl' extra: rmpbench[gpl])",
)

#: int qpgen2_(G, av, n, xv, lagr, obj, C, bv, q, meq, iact, nact, iter, work, factorized).
_qpgen2 = c_function("i(ppipppppiippppi)")


def qpgen2_address() -> int:
    """The address of qpgen2_ in the installed quadprog extension module.

    Raises:
        Unavailable: quadprog is not installed, of another version, or exports no qpgen2_.
    """
    return int(LIBRARY.open().address[SYMBOL])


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


def workspace(n: int, q: int) -> dict[str, np.ndarray]:
    """qpgen2_'s arrays for n variables and q constraints, zeroed, under the names of the
    state's fields: G, a (av), x (xv), lagr, obj, iact, nact, iters (iter) and work."""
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
    ws = workspace(n, q)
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
    ws = workspace(n, 0)
    ws["G"][:] = np.asarray(H, dtype=np.float64).ravel(order="F")
    code = _call(address, ws, n, np.zeros((0, n)), np.zeros(0), 0, 0, 0)
    if code != 0:
        raise ValueError(
            f"H: qpgen2_ could not factorise it (returned {code}: not positive definite)"
        )
    return ws["G"].reshape((n, n), order="F").copy()
