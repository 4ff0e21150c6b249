"""M3's readings of eq. (24) compiled as PLPE methods, for the analysis only: registered as
one set (its two state classes, one per form, in this module) when it is imported, not in
the solver registry and not in the default run; :func:`reading_solver` gives a reading's
CompiledSolver."""

from __future__ import annotations

from numba import njit

from rmpbench.compiled.solver import CompiledSolver
from rmpbench.errors import ConfigError
from rmpbench.plpe.blocks import apply_M
from rmpbench.plpe.kernel import method_group, plpe_state, register_methods
from rmpbench.plpe.linalg import dot
from rmpbench.plpe.methods import direction_i_plus_minv, rule_m3
from rmpbench.plpe.solver import PLPE_SPEC, describe
from rmpbench.words import Family


@njit(cache=True, inline="always")
def rule_m3_e47den(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(24) with E47's denominator (23): Q = I + M⁻¹, ρ = ee / eᵀ(I+M⁻¹)e."""
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    return ee / (ee + dot(e, t1, n + m))


@njit(cache=True, inline="always")
def rule_m3_mnorm(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(24) in the M-"norm": Q = I + M⁻¹, ρ = ee / vᵀMv, v = (I+M⁻¹)e (vᵀMv = v₁ᵀHv₁)."""
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    apply_M(H, J, n, m, d, t1, h_identity)
    return ee / dot(d, t1, n + m)


@njit(cache=True, inline="always")
def rule_m3_2norm(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(24) in the 2-norm: Q = I + M⁻¹, ρ = ee / vᵀv, v = (I+M⁻¹)e."""
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    return ee / dot(d, d, n + m)


#: reading name → its (Q, ρ) rule; "M3-literal" is rmpbench's M3 rule itself.
M3_READINGS = {
    "M3-literal": rule_m3,
    "M3-E47den": rule_m3_e47den,
    "M3-Mnorm": rule_m3_mnorm,
    "M3-2norm": rule_m3_2norm,
}

#: What each reading's denominator is, for the tables.
M3_DENOMINATORS = {
    "M3-literal": "vᵀ(I+M⁻¹)v",
    "M3-E47den": "eᵀ(I+M⁻¹)e",
    "M3-Mnorm": "vᵀMv",
    "M3-2norm": "vᵀv",
}

register_methods("m3_readings", M3_READINGS, module=__name__, need_minv=frozenset(M3_READINGS))


def reading_solver(name: str) -> CompiledSolver:
    """The CompiledSolver of M3 reading ``name`` (not registered: analysis only)."""
    if name not in M3_READINGS:
        raise ConfigError(f"reading: unknown M3 reading {name!r}; valid: {', '.join(M3_READINGS)}")

    def make_state(n, m, settings, H=None, warm=True):
        return plpe_state(
            name, n, m, settings, h_identity=H is None, trace=settings.get("trace"), warm=warm
        )

    return CompiledSolver(name, Family.PLPE, PLPE_SPEC, make_state, describe, method_group(name))
