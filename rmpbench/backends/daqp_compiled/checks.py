"""The checks of the pinned layouts against the loaded daqp library (Python, ctypes, no
numba): the default settings and a tiny solve. Each returns None when it passes, else why
not."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from rmpbench.backends.c_library import check_defaults, read_field
from rmpbench.backends.daqp_compiled.layout import (
    EXIT_OPTIMAL,
    PROBLEM_SENSE_SLOT,
    RESULT,
    SETTINGS,
    SETTINGS_SIZE,
    UPDATE_DATA,
    WORKSPACE,
    read_setting,
)
from rmpbench.backends.daqp_compiled.library import cdll
from rmpbench.backends.daqp_compiled.state import DaqpState, make_state


def check_default_settings(defaults: Mapping[str, float]) -> str | None:
    """None when daqp_default_settings fills ``defaults`` (the documented ones,
    DEFAULT_SETTINGS) at the pinned offsets (and nothing past SETTINGS_SIZE), else what
    differs."""
    return check_defaults(
        cdll().daqp_default_settings,
        SETTINGS_SIZE,
        read_setting,
        defaults,
        past="daqp_default_settings wrote past the pinned size of DAQPSettings",
        differs=lambda name, got: (
            f"DAQPSettings.{name} at offset {SETTINGS[name][0]} is {got!r}, "
            f"expected {defaults[name]!r}"
        ),
    )


def check_solve() -> str | None:
    """None when a tiny QP set up, updated and solved through the pinned layouts (ctypes,
    no numba) gives its known answer, else what went wrong.

    min ½‖x‖² + 3x₁ − x₂ s.t. x₁ + x₂ = 1, −1 ≤ x ≤ 1 has x* = (0, 1), the upper bound of x₂
    active with multiplier 3 and the equality's ς = 3 (DAQP's λ = −3).
    """
    state = make_state(2, 1, {}, warm=True)
    J = np.array([[1.0, 1.0]])
    state.f[:] = [3.0, -1.0]
    state.A[:] = J
    state.bupper[:] = [1.0, 1.0, 1.0]
    state.blower[:] = [-1.0, -1.0, 1.0]
    return _check_workspace(state) or _check_answer(state, J)


def _int32(buf: np.ndarray, field: str) -> int:
    return read_field(buf, WORKSPACE[field], np.int32)


def _int64(buf: np.ndarray, field: str) -> int:
    return read_field(buf, WORKSPACE[field], np.int64)


def _check_workspace(state: DaqpState) -> str | None:
    """The fields setup_daqp_main wrote into the DAQPWorkspace read back."""
    ws = state.work_buf
    if (
        _int32(ws, "n") != 2
        or _int32(ws, "m") != 3
        or _int32(ws, "ms") != 2
        or _int64(ws, "settings") != state.settings_buf.ctypes.data
        or _int64(ws, "qp") != state.problem_buf.ctypes.data
        or _int64(ws, "sense") == 0
    ):
        return "DAQPWorkspace fields (n, m, ms, settings, qp, sense) not at the pinned offsets"
    return None


def _check_answer(state: DaqpState, J: np.ndarray) -> str | None:
    """daqp_update_ldp and daqp_solve on the tiny QP, the result read back."""
    lib = cdll()
    ws = state.work_buf
    state.problem_buf[PROBLEM_SENSE_SLOT] = _int64(ws, "sense")
    flag = lib.daqp_update_ldp(UPDATE_DATA, state.work, state.problem)
    if flag < 0:
        return f"daqp_update_ldp returned {flag} on a well-posed problem"
    lib.daqp_solve(state.result, state.work)
    exitflag = read_field(state.result_buf, RESULT["exitflag"], np.int32)
    iterations = read_field(state.result_buf, RESULT["iter"], np.int32)
    if exitflag != EXIT_OPTIMAL:
        return f"daqp_solve gave exit flag {exitflag} (expected {EXIT_OPTIMAL}) on a tiny QP"
    if iterations != _int32(ws, "iterations") or iterations < 1:
        return "DAQPResult.iter or DAQPWorkspace.iterations not at the pinned offsets"
    if not (
        np.allclose(state.x, [0.0, 1.0], atol=1e-12)
        and np.allclose(state.lam, [0.0, 3.0, -3.0], atol=1e-12)
        and np.allclose(np.eye(2) @ state.x + state.f + J.T @ state.lam[2:] + state.lam[:2], 0.0)
    ):
        return f"daqp_solve gave x = {state.x}, λ = {state.lam} on a tiny QP"
    return None
