"""What settings each off-the-shelf solver takes, read from the solver libraries themselves.

Some backends accept any keyword and ignore what they do not know (HiGHS, PIQP), so a
misspelt setting would run silently; here every backend's valid names come from its own
settings object (or, for SCS, whose Python module has none, from its documented list),
and their kinds from the defaults. The admitted values follow the names: a tolerance
(``*tol*``) must be > 0, an ``eps_*`` ≥ 0, an iteration or time limit ≥ 1 (≥ 0 for time).
"""

from __future__ import annotations

import inspect
from functools import cache
from typing import Any

from rmpbench.settings import SettingSpec

#: SCS 3.x settings (https://www.cvxgrp.org/scs/api/settings.html) with their defaults.
_SCS_SETTINGS = {
    "normalize": True,
    "scale": 0.1,
    "adaptive_scale": True,
    "rho_x": 1e-6,
    "max_iters": 100000,
    "eps_abs": 1e-4,
    "eps_rel": 1e-4,
    "eps_infeas": 1e-7,
    "alpha": 1.5,
    "time_limit_secs": 0.0,
    "verbose": True,
    "warm_start": False,
    "acceleration_lookback": 10,
    "acceleration_interval": 10,
    "write_data_filename": "",
    "log_csv_filename": "",
}

#: daqp.solve's own arguments that are data, not settings.
_DAQP_DATA = {"H", "f", "A", "bupper", "blower", "sense", "break_points", "is_avi"}
_DAQP_STARTS = {"primal_start", "dual_start"}


def spec_from_defaults(defaults: dict[str, Any]) -> dict[str, SettingSpec]:
    """A spec per setting, its kind from the default value and its bound from its name (no
    bound where the default itself is outside it: a negative default means "automatic")."""
    out = {}
    for name, value in defaults.items():
        low = name.lower()
        if isinstance(value, int | float) and not isinstance(value, bool) and value < 0:
            out[name] = SettingSpec(type(value) if isinstance(value, float) else float)
        elif isinstance(value, bool):
            out[name] = SettingSpec(bool)
        elif isinstance(value, int | float) and ("tol" in low or "threshold" in low):
            out[name] = SettingSpec(float, 0.0, strict=True)
        elif isinstance(value, int | float) and low.startswith("eps"):
            out[name] = SettingSpec(float, 0.0)
        elif isinstance(value, int) and "iter" in low:
            out[name] = SettingSpec(int, 1)
        elif isinstance(value, int | float) and "time" in low:
            out[name] = SettingSpec(float, 0.0)
        elif isinstance(value, int):
            out[name] = SettingSpec(int)
        elif isinstance(value, float):
            out[name] = SettingSpec(float)
        elif isinstance(value, str):
            out[name] = SettingSpec(str)
        else:
            out[name] = SettingSpec(object)
    return out


def _attributes(obj) -> dict[str, Any]:
    return {
        a: getattr(obj, a)
        for a in dir(obj)
        if not a.startswith("_") and not callable(getattr(obj, a, None))
    }


def _osqp() -> dict[str, Any]:
    from osqp import ext_builtin

    settings = ext_builtin.OSQPSettings()
    ext_builtin.osqp_set_default_settings(settings)
    return _attributes(settings)


def _clarabel() -> dict[str, Any]:
    import clarabel

    return _attributes(clarabel.DefaultSettings())


def _proxqp() -> dict[str, Any]:
    from proxsuite import proxqp

    return _attributes(proxqp.Settings())


def _piqp() -> dict[str, Any]:
    import piqp

    return _attributes(piqp.DenseSolver().settings)


def _highs() -> dict[str, Any]:
    import highspy

    return _attributes(highspy.HighsOptions())


def _daqp() -> dict[str, Any]:
    import daqp

    params = inspect.signature(daqp.solve).parameters
    return {k: p.default for k, p in params.items() if k not in _DAQP_DATA | _DAQP_STARTS}


_LIBRARIES = {
    "osqp": _osqp,
    "clarabel": _clarabel,
    "proxqp": _proxqp,
    "piqp": _piqp,
    "highs": _highs,
    "daqp": _daqp,
    "scs": lambda: dict(_SCS_SETTINGS),
    "quadprog": dict,
}


@cache
def library_spec(library: str) -> dict[str, SettingSpec] | None:
    """The settings of ``library`` ("osqp", "daqp", …), or None when it is not known here
    (then settings are not checked) or not installed."""
    read = _LIBRARIES.get(library)
    if read is None:
        return None
    try:
        return spec_from_defaults(read())
    except ImportError:
        return None


def qpsolvers_spec(backend: str) -> dict[str, SettingSpec] | None:
    """Settings of qpsolvers' ``backend``: qpsolvers' own keywords (verbose, and backend
    for ProxQP and PIQP) and the library's settings."""
    spec = library_spec(backend)
    if spec is None:
        return None
    out = {"verbose": SettingSpec(bool), **spec}
    if backend in ("proxqp", "piqp"):
        out["backend"] = SettingSpec(str)
    return out
