"""The checks of the pinned layouts against the loaded OSQP library (Python, ctypes).

:func:`check_sizes` compares the computed struct sizes with the pinned ones;
:func:`check_defaults` that osqp_set_default_settings writes the documented defaults at the
pinned offsets and nothing past the struct; :func:`check_solve` a tiny solve (min ½‖x‖² s.t.
x₁ + x₂ = 1, |x| ≤ 1) whose dimensions, info and solution are read at the pinned offsets.
Each returns None when it passes, else why not.
"""

from __future__ import annotations

import ctypes

import numpy as np

from rmpbench.backends.c_library import Library
from rmpbench.backends.c_library import check_defaults as check_written_defaults
from rmpbench.backends.c_library import check_sizes as check_struct_sizes
from rmpbench.backends.osqp_compiled.layout import (
    INFO,
    LAYOUTS,
    OSQP_STATUS,
    PINNED_SIZES,
    SETTINGS,
    SETTINGS_DEFAULTS,
    SOLVER,
)
from rmpbench.backends.osqp_compiled.state import OsqpState, setup


def check_sizes(lib: Library) -> str | None:
    """None when every struct of :data:`LAYOUTS` has its pinned size [bytes]."""
    return check_struct_sizes(LAYOUTS, PINNED_SIZES)


def check_defaults(lib: Library) -> str | None:
    """None when osqp_set_default_settings writes :data:`SETTINGS_DEFAULTS` at the pinned
    offsets of OSQPSettings and nothing past it."""
    return check_written_defaults(
        lib.cdll.osqp_set_default_settings,
        SETTINGS,
        SETTINGS_DEFAULTS,
        function="osqp_set_default_settings",
        rtol=1e-12,
    )


def check_solve(lib: Library) -> str | None:
    """None when a tiny problem set up, updated and solved through ctypes (the calls the
    kernel makes) reads back at the pinned offsets with its known answer."""
    settings = {"eps_abs": 1e-9, "eps_rel": 0.0, "polishing": True}
    try:
        state = setup(lib, 2, 1, settings, None, True)
    except ValueError as exc:
        return str(exc)
    return _check_setup(lib, state) or _check_answer(lib, state)


def _check_setup(lib: Library, state: OsqpState) -> str | None:
    """osqp_get_dimensions and the solver's copy of the settings read back."""
    dims = np.full(4, -7, dtype=np.int32)
    lib.cdll.osqp_get_dimensions(
        ctypes.c_void_p(state.solver),
        ctypes.c_void_p(dims.ctypes.data),
        ctypes.c_void_p(dims[2:].ctypes.data),
    )
    if dims.tolist() != [3, -7, 2, -7]:
        return f"osqp_get_dimensions wrote {dims.tolist()}: OSQPInt is not 32-bit"
    copied = SETTINGS.at(SOLVER.read(SOLVER.at(state.solver), "settings"))
    if SETTINGS.read(copied, "eps_abs") != 1e-9 or SETTINGS.read(copied, "verbose"):
        return "the solver's settings do not read back at the pinned offsets"
    return None


def _check_answer(lib: Library, state: OsqpState) -> str | None:
    """A Python-side solve through the same calls the kernel makes, read back."""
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
    info = INFO.at(SOLVER.read(SOLVER.at(state.solver), "info"))
    x = np.ctypeslib.as_array((ctypes.c_double * 2).from_address(state.sol_x)).copy()
    y = np.ctypeslib.as_array((ctypes.c_double * 3).from_address(state.sol_y)).copy()
    status, value = INFO.read(info, "status"), INFO.read(info, "status_val")
    if rc != 0 or status != "solved" or value != OSQP_STATUS["solved"]:
        return f"test solve: rc {rc}, status {status!r} ({value}): OSQPInfo does not fit"
    if not (INFO.read(info, "iter") > 0 and 0.0 <= INFO.read(info, "prim_res") < 1e-6):
        return "test solve: iter or prim_res do not read back at the pinned offsets"
    if not (np.allclose(x, [0.5, 0.5], atol=1e-8) and np.allclose(y, [-0.5, 0, 0], atol=1e-8)):
        return f"test solve: x = {x}, y = {y}: OSQPSolution does not fit"
    return None
