"""The paper's LVI/PLPE form and its six iterative methods (Sections III-IV)."""

from __future__ import annotations

from rmpbench.plpe.form import PLPEForm, plpe_form
from rmpbench.plpe.methods import METHOD_CODES, METHODS

__all__ = ["METHODS", "METHOD_CODES", "PLPEForm", "plpe_form"]
