"""Sphinx configuration of rmpbench's documentation (``tox -e docs``)."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's rmpbench, not an installed one
os.environ.setdefault("MPLBACKEND", "Agg")

import rmpbench  # noqa: E402

project = "rmpbench"
author = "rmpbench developers"
copyright = "rmpbench developers, MIT licence"
release = version = rmpbench.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True

html_theme = "furo"
html_title = f"rmpbench {release}"


def _outside_links(app, docname, source):
    """A link to a Markdown file outside docs/ (the committed reference report) stays a
    relative path in the source, which GitHub follows, and becomes a download in Sphinx
    (MyST's ``path:`` scheme): Sphinx would look for a page of that name."""
    source[0] = re.sub(r"\]\((\.\./[^)#\s]+\.md)\)", r"](path:\1)", source[0])


def setup(app):
    app.connect("source-read", _outside_links)
