"""Sphinx configuration of the uhs-gym docs (furo, MyST markdown, sphinx-gallery).

Build offline with ``python -m sphinx -W -b html docs docs/_build/html`` (warnings are
errors). Pages generated at build time (the env's spaces and scenarios, the CLI's help,
the verdict rule) are written by ``_ext/generate.py`` into ``docs/generated/``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from uhs_gym import __version__  # noqa: E402

project = "uhs-gym"
author = "the uhs-gym developers"
copyright = "2026, the uhs-gym developers"
release = version = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
    "generate",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "README.md", "generated", "benchmarks", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.json",
                    "**.codeobj.json"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = f"uhs-gym {release}"
html_static_path = ["_static"]

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"show-inheritance": True}
autodoc_inherit_docstrings = False
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
# the filters' docstrings list their constructor options under "Options:"
napoleon_custom_sections = [("Options", "params_style")]

# the examples are long runs (training, Monte Carlo, real data): the gallery shows their
# code and the figures they committed, it does not run them
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"^$",
    "plot_gallery": "False",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "default_thumb_file": str(DOCS / "_static" / "thumb.png"),
    "copyfile_regex": r"",
}

suppress_warnings = ["config.cache"]
nitpicky = False
