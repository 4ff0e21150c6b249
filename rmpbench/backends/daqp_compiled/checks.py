"""The checks of the pinned layouts against the loaded daqp library (Python, ctypes, no
numba): the struct sizes, the default settings and a tiny solve. Each takes the loaded
:class:`~rmpbench.backends.c_library.Library` and returns None when it passes, else why not."""

from __future__ import annotations

import numpy as np

from rmpbench.backends.c_library import Library, check_defaults
from rmpbench.backends.c_library import check_sizes as check_struct_sizes
from rmpbench.backends.daqp_compiled.layout import (
    DEFAULT_SETTINGS,
    EXIT_OPTIMAL,
    LAYOUTS,
    PINNED_SIZES,
    PROBLEM_SENSE_SLOT,
    RESULT,
    SETTINGS,
    UPDATE_DATA,
    WORKSPACE,
)
from rmpbench.backends.daqp_compiled.state import DaqpState, make_state


def check_sizes(lib: Library) -> str | None:
    """None when every struct layout has its pinned size."""
    return check_struct_sizes(LAYOUTS, PINNED_SIZES)


def check_default_settings(lib: Library) -> str | None:
    """None when daqp_default_settings fills DEFAULT_SETTINGS (the documented defaults) at
    the offsets of DAQPSettings (and nothing past it), else what differs."""
    return check_defaults(
        lib.cdll.daqp_default_settings,
        SETTINGS,
        DEFAULT_SETTINGS,
        function="daqp_default_settings",
    )


def check_solve(lib: Library) -> str | None:
    """None when a tiny QP set up, updated and solved through the pinned layouts (ctypes,
    no numba) gives its known answer, else what went wrong.

    min ½‖x‖² + 3x₁ − x₂ s.t. x₁ + x₂ = 1, −1 ≤ x ≤ 1 has x* = (0, 1), the upper bound of x₂
    active with multiplier 3 and the equality's ς = 3 (DAQP's λ = −3).
    """
    state = make_state(2, 1, {}, warm=True, lib=lib)
    J = np.array([[1.0, 1.0]])
    state.f[:] = [3.0, -1.0]
    state.A[:] = J
    state.bupper[:] = [1.0, 1.0, 1.0]
    state.blower[:] = [-1.0, -1.0, 1.0]
    return _check_workspace(state) or _check_answer(lib, state, J)


def _check_workspace(state: DaqpState) -> str | None:
    """The fields setup_daqp_main wrote into the DAQPWorkspace read back."""
    ws = state.work_buf
    if (
        WORKSPACE.read(ws, "n") != 2
        or WORKSPACE.read(ws, "m") != 3
        or WORKSPACE.read(ws, "ms") != 2
        or WORKSPACE.read(ws, "settings") != state.settings_buf.ctypes.data
        or WORKSPACE.read(ws, "qp") != state.problem_buf.ctypes.data
        or WORKSPACE.read(ws, "sense") == 0
    ):
        return "DAQPWorkspace fields (n, m, ms, settings, qp, sense) not at the pinned offsets"
    return None


def _check_answer(lib: Library, state: DaqpState, J: np.ndarray) -> str | None:
    """daqp_update_ldp and daqp_solve on the tiny QP, the result read back."""
    ws = state.work_buf
    state.problem_buf[PROBLEM_SENSE_SLOT] = WORKSPACE.read(ws, "sense")
    flag = lib.cdll.daqp_update_ldp(UPDATE_DATA, state.work, state.problem)
    if flag < 0:
        return f"daqp_update_ldp returned {flag} on a well-posed problem"
    lib.cdll.daqp_solve(state.result, state.work)
    exitflag = RESULT.read(state.result_buf, "exitflag")
    iterations = RESULT.read(state.result_buf, "iter")
    if exitflag != EXIT_OPTIMAL:
        return f"daqp_solve gave exit flag {exitflag} (expected {EXIT_OPTIMAL}) on a tiny QP"
    if iterations != WORKSPACE.read(ws, "iterations") or iterations < 1:
        return "DAQPResult.iter or DAQPWorkspace.iterations not at the pinned offsets"
    if not (
        np.allclose(state.x, [0.0, 1.0], atol=1e-12)
        and np.allclose(state.lam, [0.0, 3.0, -3.0], atol=1e-12)
        and np.allclose(np.eye(2) @ state.x + state.f + J.T @ state.lam[2:] + state.lam[:2], 0.0)
    ):
        return f"daqp_solve gave x = {state.x}, λ = {state.lam} on a tiny QP"
    return None
