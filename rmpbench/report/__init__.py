"""Tables (CSV, Markdown) and figures (matplotlib) from a run's stored results."""

from __future__ import annotations

from rmpbench.report.markdown import write_report

__all__ = ["write_report"]
