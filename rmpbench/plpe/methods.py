"""The six methods of the paper as (Q, ρ) rules for the iteration U ← U − ρ(U) Q e(U) (eq. (21)).

Each rule writes the direction d = Q e into ``d`` and returns the step length ρ. Notation:
‖v‖²_A = vᵀ A v, ee = ‖e‖₂², and eᵀMe = e₁ᵀ H e₁ because the off-diagonal blocks of M cancel.

- 94LVI (22): Q = I,          ρ = ee / eᵀ(I+M)e
- E47   (23): Q = M⁻¹,        ρ = ee / eᵀ(I+M⁻¹)e
- M3    (24): Q = I + M⁻¹,    ρ = ee / ‖v‖²_{I+M⁻¹}, v = (I+M⁻¹)e. The paper writes
  ‖(I+M⁻¹)e‖²_{I+M⁻¹}; this is the literal reading, vᵀ(I+M⁻¹)v with v = (I+M⁻¹)e.
- M4    (25): Q = (I+M)⁻¹,    ρ = 1
- M5    (26): Q = Mᵀ,         ρ = ee / ‖e‖²_{M(I+Mᵀ)} = ee / (eᵀMe + ‖Mᵀe‖²)
- M6    (27): Q = I + M⁻¹,    ρ = ee / ‖e‖²_{M(I+Mᵀ)}

The paper states (22)-(24) for symmetric M; M of eq. (19) is not symmetric (its off-diagonal
blocks are −Jᵀ and J) and is only positive semidefinite. The rules are applied as written.
"""

from __future__ import annotations

from numba import njit

from rmpbench.plpe.blocks import apply_IpM_inv, apply_M, apply_Minv, apply_MT
from rmpbench.plpe.linalg import dot

#: Method names in the paper's order; the index is the method code used by compiled code.
METHODS: tuple[str, ...] = ("94LVI", "E47", "M3", "M4", "M5", "M6")
METHOD_CODES: dict[str, int] = {name: code for code, name in enumerate(METHODS)}

#: Methods whose rule needs M⁻¹ (and so a nonsingular S = J H⁻¹ Jᵀ).
NEEDS_INVERSE: frozenset[str] = frozenset({"E47", "M3", "M6"})
#: Methods whose rule needs (I + M)⁻¹.
NEEDS_IPM_INVERSE: frozenset[str] = frozenset({"M4"})


@njit(cache=True, forceinline=True, _nrt=False)
def rule_94lvi(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(22): Q = I, ρ = ee / eᵀ(I+M)e."""
    N = n + m
    for i in range(N):
        d[i] = e[i]
    apply_M(H, J, n, m, e, t1, h_identity)
    return ee / (ee + dot(e, t1, N))


@njit(cache=True, forceinline=True, _nrt=False)
def rule_e47(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(23): Q = M⁻¹, ρ = ee / eᵀ(I+M⁻¹)e."""
    apply_Minv(J, n, m, F, e, d, t1, h_identity)
    return ee / (ee + dot(e, d, n + m))


@njit(cache=True, forceinline=True, _nrt=False)
def direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity):
    """d = (I + M⁻¹) e, the direction of M3 (24) and M6 (27); t1, t2 are scratch (t1 holds
    M⁻¹e on return)."""
    apply_Minv(J, n, m, F, e, t1, t2, h_identity)
    for i in range(n + m):
        d[i] = e[i] + t1[i]


@njit(cache=True, forceinline=True, _nrt=False)
def rule_m3(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(24): Q = I + M⁻¹, ρ = ee / vᵀ(I+M⁻¹)v with v = (I+M⁻¹)e (the literal reading)."""
    N = n + m
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    apply_Minv(J, n, m, F, d, t1, t2, h_identity)
    return ee / (dot(d, d, N) + dot(d, t1, N))


@njit(cache=True, forceinline=True, _nrt=False)
def rule_m4(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(25): Q = (I+M)⁻¹, ρ = 1."""
    apply_IpM_inv(J, n, m, F, e, d, t1, h_identity)
    return 1.0


@njit(cache=True, forceinline=True, _nrt=False)
def rule_m5(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(26): Q = Mᵀ, ρ = ee / (eᵀMe + ‖Mᵀe‖²)."""
    N = n + m
    apply_M(H, J, n, m, e, t1, h_identity)
    apply_MT(H, J, n, m, e, d, h_identity)
    return ee / (dot(e, t1, N) + dot(d, d, N))


@njit(cache=True, forceinline=True, _nrt=False)
def rule_m6(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(27): Q = I + M⁻¹, ρ = ee / (eᵀMe + ‖Mᵀe‖²)."""
    N = n + m
    apply_M(H, J, n, m, e, t1, h_identity)
    apply_MT(H, J, n, m, e, t2, h_identity)
    rho = ee / (dot(e, t1, N) + dot(t2, t2, N))
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    return rho


#: method name → its rule (the one table the compiled kernel and the tests read).
RULES = {
    "94LVI": rule_94lvi,
    "E47": rule_e47,
    "M3": rule_m3,
    "M4": rule_m4,
    "M5": rule_m5,
    "M6": rule_m6,
}
