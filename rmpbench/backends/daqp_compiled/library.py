"""The daqp shared object as a pinned library: the version gate, the symbols, the ctypes
prototypes of the functions called from Python (setup, checks, teardown), loaded once."""

from __future__ import annotations

import ctypes

import numpy as np

from rmpbench.backends.c_library import Library, PinnedLibrary
from rmpbench.backends.daqp_compiled.layout import NAME, SUPPORTED_VERSIONS, SYMBOLS, WORKSPACE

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

#: The daqp wheel's C library (its Cython extension module exports the C API).
LIBRARY = PinnedLibrary(NAME, "daqp", "daqp", SUPPORTED_VERSIONS, SYMBOLS, PROTOTYPES)


def free_workspace(lib: Library, work_buf: np.ndarray, keep: tuple) -> None:
    """Free DAQP's allocations of a workspace (its settings are the state's, not freed);
    ``keep``: the buffers the workspace points to, alive until now."""
    work_buf.view(np.int64)[WORKSPACE.offsets["settings"] // 8] = 0
    lib.cdll.free_daqp_workspace(work_buf.ctypes.data)
    lib.cdll.free_daqp_ldp(work_buf.ctypes.data)
    del keep
