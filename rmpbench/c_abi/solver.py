"""A C-ABI solver as a registry entry: :class:`CSolver`, a compiled-tier solver whose
kernel calls a shared library through the ABI of ``rmpbench_solver.h``.

It runs wherever a compiled solver runs (the closed loop, the stream, cross-validation, the
bench, sweeps) and through ``solve_qp`` in the python-api tier. It pickles as what
identifies it (name, library path, prefix, settings spec, bound_tol): a cluster's workers
load the library at that path themselves, once per process, and say so, naming their host,
when it is not there.
"""

from __future__ import annotations

import ctypes
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.backends.c_library import Workspaces
from rmpbench.c_abi import kernel as k
from rmpbench.c_abi.library import CODES, CLibrary, check_prefix, open_library
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.errors import ConfigError, InvalidProblem
from rmpbench.problem import qp_zeros
from rmpbench.settings import SettingSpec
from rmpbench.status import Status
from rmpbench.words import Family

#: A settings spec as given: name → default, or name → (default, SettingSpec).
SettingsSpec = Mapping[str, Any]

#: How far a SOLVED x may lie outside [lb, ub] by default [units of x, rad/s in the scheme].
BOUND_TOL = 1e-6

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*\Z")
_CODE_NAMES = {value: name for name, value in CODES.items()}
_WORKSPACES = Workspaces()


def live_workspaces() -> int:
    """How many C-ABI workspaces are set up and not yet freed."""
    return len(_WORKSPACES)


def check_name(name: str) -> str:
    """``name`` when it can name a solver (it names files of a run); ValueError otherwise."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(
            f"name: {name!r} cannot name a solver (a letter or digit, then letters, digits, "
            "'.', '_', '+' or '-')"
        )
    return name


def _settings(spec: SettingsSpec | None) -> tuple[dict[str, float], dict[str, SettingSpec]]:
    """(name → default, name → SettingSpec) of a settings spec, in its order.

    Raises:
        ValueError: a name that is not a string, a kind other than float, int or bool, or a
            default its SettingSpec refuses.
    """
    defaults: dict[str, float] = {}
    specs: dict[str, SettingSpec] = {}
    for name, value in (spec or {}).items():
        if not isinstance(name, str) or not name:
            raise ConfigError(f"settings_spec: {name!r} is not a setting name")
        default, setting = value if isinstance(value, tuple) else (value, None)
        setting = setting or SettingSpec(float, doc="a setting of the C solver")
        if not isinstance(setting, SettingSpec) or setting.kind not in (float, int, bool):
            raise ConfigError(
                f"settings_spec: {name!r} must be a default number or (default, SettingSpec "
                "of kind float, int or bool)"
            )
        defaults[name] = float(setting.check("settings_spec", name, default))
        specs[name] = setting
    return defaults, specs


def with_values(spec: SettingsSpec, values: Mapping[str, float], library: str) -> dict:
    """``spec`` with the defaults of the settings named in ``values`` replaced by theirs.

    Raises:
        ValueError: a name that is not a setting of ``spec`` (the message lists them), or
            a value that is not a number.
    """
    out = dict(spec)
    for key, value in values.items():
        if key not in out:
            known = ", ".join(out) or "none (it exports no PREFIX_settings)"
            raise ConfigError(f"setting {key!r}: not a setting of {library}; its settings: {known}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"setting {key!r} of {library}: {value!r} is not a number")
        default = out[key]
        out[key] = (float(value), default[1]) if isinstance(default, tuple) else float(value)
    return out


class CSolver(CompiledSolver):
    """A solver in a shared library of the C ABI (family "c-abi").

    Args:
        name: registry name.
        library_path: the shared library (made absolute).
        prefix: the C prefix of its functions (PREFIX_setup, PREFIX_solve, …).
        settings_spec: its settings in the order PREFIX_setup takes them: name → default,
            or name → (default, SettingSpec); a preset's ``[backends.NAME]`` sets them.
        bound_tol: how far a SOLVED x may lie outside [lb, ub] before the harness calls the
            answer FAILED [units of x].
        library: the library already loaded from ``library_path`` (None: loaded when first
            needed).

    The library is loaded when it is first needed (:meth:`library`), once per process. It
    reads each QP's own arrays (no copy per call), so it ``needs_private_inputs``.
    """

    needs_private_inputs = True

    def __init__(
        self,
        name: str,
        library_path: str | Path,
        prefix: str,
        settings_spec: SettingsSpec | None = None,
        *,
        bound_tol: float = BOUND_TOL,
        library: CLibrary | None = None,
    ) -> None:
        if not (isinstance(bound_tol, int | float) and np.isfinite(bound_tol) and bound_tol >= 0):
            raise ConfigError(f"bound_tol: must be a finite number ≥ 0, got {bound_tol!r}")
        self.library_path = Path(library_path).expanduser().absolute()
        self.prefix = check_prefix(prefix)
        self.bound_tol = float(bound_tol)
        self.defaults, spec = _settings(settings_spec)
        self._settings_spec = dict(settings_spec or {})
        self._library = library
        super().__init__(check_name(name), Family.C_ABI, spec, self._make_state, self._describe)

    def __reduce__(self):
        args = (self.name, str(self.library_path), self.prefix, self._settings_spec)
        return (_rebuild, (*args, self.bound_tol))

    def library(self) -> CLibrary:
        """The loaded library (Unavailable: not on this host, refused by the loader, a
        missing symbol or another ABI version)."""
        if self._library is None:
            self._library = open_library(self.library_path, self.prefix)
        return self._library

    def _make_state(
        self, n: int, m: int, settings: dict[str, Any], H=None, warm: bool = True
    ) -> k.CAbiState:
        """A workspace from PREFIX_setup for n variables and m rows (``settings`` checked
        by the caller against the spec; the others take their defaults); H None: H = I in
        every QP (the state's H stays the identity), else each solve copies its QP's H.

        Raises:
            Unavailable: the library cannot be loaded here.
            ValueError: bad sizes, or PREFIX_setup returned NULL.
        """
        n, m = int(n), int(m)
        if n < 1 or m < 0:
            raise InvalidProblem(f"{self.name}: need n ≥ 1 and m ≥ 0, got n = {n}, m = {m}")
        lib = self.library()
        values = [float(settings.get(key, default)) for key, default in self.defaults.items()]
        array = (ctypes.c_double * max(1, len(values)))(*values)
        ws = lib.setup(n, m, array, len(values))
        if ws == 0:
            raise ValueError(
                f"{self.name}: {self.prefix}_setup(n = {n}, m = {m}, {len(values)} settings) "
                "returned NULL"
            )
        state = _state(lib, ws, n, m, bool(warm), self.bound_tol, copy_H=H is not None)
        free = ctypes.CFUNCTYPE(None, ctypes.c_void_p)(lib.free_address())
        _WORKSPACES.own(state.cinfo, ws, free, ctypes.c_void_p(ws))
        return state

    def failure_note(self, state: k.CAbiState) -> tuple[int, str] | None:
        """(index among the state's calls, the message) of the first solve of ``state``
        that was not SOLVED (the compiled loop and stream pass keep only status codes per
        step), None when every solve was."""
        first = state.first
        if first[k.FIRST_CALL] < 0:
            return None
        info = np.full(k.INFO_LENGTH, np.nan)
        pairs = (
            (k.INFO_CODE, k.FIRST_CODE),
            (k.INFO_CHECK, k.FIRST_CHECK),
            (k.INFO_OWN_CODE, k.FIRST_OWN_CODE),
            (k.INFO_WHERE, k.FIRST_WHERE),
        )
        for slot, kept in pairs:
            info[slot] = first[kept]
        status = Status(int(first[k.FIRST_STATUS]))
        return int(first[k.FIRST_CALL]), self._describe(
            status, int(first[k.FIRST_ITERATIONS]), info
        )

    def _describe(self, status: Status, iterations: int, info: np.ndarray) -> str:
        """The message of an answer: the code returned, the solver's own, the check."""
        if info[k.INFO_CHECK] == k.CHECK_SIZE:
            return f"{status.label}: the problem is not of the state's size (no call made)"
        code = int(info[k.INFO_CODE])
        said = _CODE_NAMES.get(code, "not a status code of rmpbench_solver.h")
        parts = [f"{status.label}: {self.prefix}_solve returned {code} ({said})"]
        own = info[k.INFO_OWN_CODE]
        if np.isfinite(own) and own != 0:
            parts.append(f"solver code {int(own)}")
        if iterations >= 0:
            parts.append(f"{iterations} iterations")
        check = _check_message(int(info[k.INFO_CHECK]), info[k.INFO_WHERE], self.bound_tol)
        if check:
            parts.append(f"refused by rmpbench's check: {check}")
        return "; ".join(parts)


def _check_message(check: int, where: float, bound_tol: float) -> str:
    """What a failed check (info[INFO_CHECK], info[INFO_WHERE]) found, "" for none."""
    w = int(where) if np.isfinite(where) else 0
    entry = f"x[{w}]" if w >= 0 else f"y[{-w - 1}]"
    return {
        k.CHECK_UNKNOWN_CODE: "the code is none of rmpbench_solver.h's",
        k.CHECK_NOT_FINITE: f"{entry} is not finite",
        k.CHECK_BOUNDS: f"{entry} lies outside [lb, ub] by more than bound_tol = {bound_tol:g}",
        k.CHECK_OVERRUN: f"it wrote past the end of {'x' if w >= 0 else 'y'}",
        k.CHECK_UNDERRUN: f"it wrote before the start of {'x' if w >= 0 else 'y'}",
    }.get(check, "")


def _state(lib: CLibrary, ws: int, n: int, m: int, warm: bool, bound_tol: float, copy_H: bool):
    """A CAbiState around the workspace ``ws``: fresh buffers (H the identity, what a state
    for H = I keeps), the canaries armed; ``copy_H``: copy each QP's H into it."""
    cinfo = np.zeros(3, dtype=np.int64)
    state = k.CAbiState(
        n=n,
        m=m,
        warm=warm,
        copy_H=copy_H,
        solve_fn=lib.solve,
        ws=ws,
        bound_tol=bound_tol,
        **qp_zeros(n, m),
        x=np.zeros(k.GUARD + n + k.GUARD),
        y=np.zeros(k.GUARD + m + k.GUARD),
        cinfo=cinfo,
        cinfo_f=cinfo.view(np.float64),
        info=np.full(k.INFO_LENGTH, np.nan),
        first=np.full(k.FIRST_LENGTH, -1.0),
        calls=np.zeros(1, dtype=np.int64),
    )
    _arm(state.x, n)
    _arm(state.y, m)
    return state


def _arm(buffer: np.ndarray, size: int) -> None:
    """The canaries on both sides of an answer buffer of ``size`` entries (as the kernel's
    :func:`rmpbench.c_abi.kernel.arm_guards` writes them)."""
    buffer[: k.GUARD] = k.CANARY
    buffer[k.GUARD + size :] = k.CANARY


def _rebuild(name, library_path, prefix, settings_spec, bound_tol) -> CSolver:
    """A CSolver from what it pickles as (its library loads when it is first needed)."""
    return CSolver(name, library_path, prefix, settings_spec, bound_tol=bound_tol)
