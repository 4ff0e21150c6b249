"""The C ABI's version and header (a leaf: the loader and the package read them here)."""

from __future__ import annotations

from pathlib import Path

#: The ABI version this rmpbench speaks (RMPBENCH_ABI_VERSION of the header).
ABI_VERSION = 1

#: The header, shipped in the package.
HEADER = Path(__file__).with_name("rmpbench_solver.h")
