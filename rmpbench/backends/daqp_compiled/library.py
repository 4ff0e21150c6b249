"""The daqp shared object: loaded once through ctypes (setup, checks, teardown in Python),
with the addresses of daqp_update_ldp and daqp_solve (for the compiled kernel)."""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.backends.c_library import extension_library, load_cdll, symbol_addresses
from rmpbench.backends.daqp_compiled.layout import WORKSPACE

_VP = ctypes.c_void_p

#: The prototypes of the functions called through ctypes.
PROTOTYPES = {
    "setup_daqp_main": ([_VP, _VP, _VP, ctypes.c_int], ctypes.c_int),
    "daqp_update_ldp": ([ctypes.c_int, _VP, _VP], ctypes.c_int),
    "daqp_solve": ([_VP, _VP], None),
    "free_daqp_workspace": ([_VP], None),
    "free_daqp_ldp": ([_VP], None),
    "daqp_default_settings": ([_VP], None),
}

_LIB: dict[str, Any] = {}


def library_path() -> Path:
    """The daqp extension module's shared object (ImportError, OSError when none)."""
    return extension_library("daqp")


def cdll() -> ctypes.CDLL:
    """The daqp shared object through ctypes, its prototypes declared (loaded once)."""
    if "cdll" not in _LIB:
        path = library_path()
        address = symbol_addresses(path, ("daqp_update_ldp", "daqp_solve"))
        _LIB["cdll"] = load_cdll(path, PROTOTYPES)
        _LIB["update"] = address["daqp_update_ldp"]
        _LIB["solve"] = address["daqp_solve"]
    return _LIB["cdll"]


def kernel_functions() -> tuple[int, int]:
    """The addresses of daqp_update_ldp and daqp_solve (the library loaded)."""
    cdll()
    return int(_LIB["update"]), int(_LIB["solve"])


def free_workspace(work_buf: np.ndarray, keep: tuple) -> None:
    """Free DAQP's allocations of a workspace (its settings are the state's, not freed);
    ``keep``: the buffers the workspace points to, alive until now."""
    lib = _LIB.get("cdll")
    if lib is None:
        return
    work_buf.view(np.int64)[WORKSPACE["settings"] // 8] = 0
    lib.free_daqp_workspace(work_buf.ctypes.data)
    lib.free_daqp_ldp(work_buf.ctypes.data)
    del keep
