"""The pinned OSQP build as data: versions, symbols, struct layouts, defaults and statuses.

Pinned: the ``osqp`` 1.1.3 wheel, which builds the C library of OSQP v1.0.0 with OSQPInt a
32-bit int, doubles for OSQPFloat and natural alignment (``OSQP_PACK_SETTINGS`` OFF). The
struct layouts are those of ``include/public/osqp_api_types.h`` at v1.0.0, computed from the
field lists by C's natural alignment on an LP64 target
(:func:`rmpbench.backends.c_library.struct`). The checks of this data against the loaded
library are in :mod:`rmpbench.backends.osqp_compiled.checks`.
"""

from __future__ import annotations

import numpy as np

from rmpbench.backends.c_library import Struct, struct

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

#: OSQPInt as a numpy dtype (int: OSQP_USE_LONG is OFF in the wheel; OSQPFloat is double).
OSQP_INT = np.dtype(np.int32)

#: Field lists (name, kind) of the public structs, in declaration order (v1.0.0): "int" is
#: OSQPInt, "double" OSQPFloat, "enum" a C enum.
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
        ("rho", "double"),
        ("rho_is_vec", "int"),
        ("sigma", "double"),
        ("alpha", "double"),
        ("cg_max_iter", "int"),
        ("cg_tol_reduction", "int"),
        ("cg_tol_fraction", "double"),
        ("cg_precond", "enum"),
        ("adaptive_rho", "int"),
        ("adaptive_rho_interval", "int"),
        ("adaptive_rho_fraction", "double"),
        ("adaptive_rho_tolerance", "double"),
        ("max_iter", "int"),
        ("eps_abs", "double"),
        ("eps_rel", "double"),
        ("eps_prim_inf", "double"),
        ("eps_dual_inf", "double"),
        ("scaled_termination", "int"),
        ("check_termination", "int"),
        ("check_dualgap", "int"),
        ("time_limit", "double"),
        ("delta", "double"),
        ("polish_refine_iter", "int"),
    ),
    "OSQPInfo": (
        ("status", "char32"),
        ("status_val", "int"),
        ("status_polish", "int"),
        ("obj_val", "double"),
        ("dual_obj_val", "double"),
        ("prim_res", "double"),
        ("dual_res", "double"),
        ("duality_gap", "double"),
        ("iter", "int"),
        ("rho_updates", "int"),
        ("rho_estimate", "double"),
        ("setup_time", "double"),
        ("solve_time", "double"),
        ("update_time", "double"),
        ("polish_time", "double"),
        ("run_time", "double"),
        ("primdual_int", "double"),
        ("rel_kkt_error", "double"),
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

#: The layouts of STRUCTS, by C's natural alignment.
LAYOUTS: dict[str, Struct] = {name: struct(name, fields) for name, fields in STRUCTS.items()}
SETTINGS = LAYOUTS["OSQPSettings"]
INFO = LAYOUTS["OSQPInfo"]
CSC = LAYOUTS["OSQPCscMatrix"]
SOLUTION = LAYOUTS["OSQPSolution"]
SOLVER = LAYOUTS["OSQPSolver"]
