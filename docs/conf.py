"""Sphinx configuration of the nfair docs (MyST markdown, autodoc with Google docstrings).

Build: ``sphinx-build -W -b html docs docs/_build/html`` (warnings are errors, as in CI).
The results pages are generated at build time from the committed scoreboards
(``docs/_scripts/gen_results.py``), never pasted.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_scripts"))
os.environ.setdefault("MPLBACKEND", "Agg")

import gen_results  # noqa: E402

project = "nfair"
author = "nfair contributors"
copyright = "the nfair contributors (MIT)"
release = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_generated", "_scripts", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports = ["stable_baselines3", "torch", "torchrl", "tensordict", "ray", "agilerl", "openap"]
napoleon_google_docstring = True
napoleon_numpy_docstring = False

html_theme = "furo"
html_title = "nfair"


def _escape_bars(app, what, name, obj, options, lines):
    """The docstrings write |x| for absolute values and norms; reST would read a substitution."""
    lines[:] = [line.replace("|", "\\|") for line in lines]


def setup(app):  # noqa: D103
    gen_results.write_all(ROOT, DOCS / "_generated")
    app.connect("autodoc-process-docstring", _escape_bars, priority=400)  # before napoleon (500)
