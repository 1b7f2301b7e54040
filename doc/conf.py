"""Sphinx configuration of the antislip_ros manual (MyST Markdown; rosdoc2 reads it too).

Build: ``make docs`` (warnings are errors). The reference pages are rendered from the code on
every build (``_ext/antislip_docs.py``); the figures the pages quote are files under
``figures/`` that ``make figures`` writes and ``test/test_docs.py`` checks for drift.
"""
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE / "_ext"), str(HERE.parent)]

from antislip_ros import __version__  # noqa: E402

project = "antislip_ros"
author = "antislip_ros contributors"
copyright = "antislip_ros contributors, Apache-2.0"
release = version = __version__

extensions = ["myst_parser", "sphinxarg.ext", "sphinx.ext.mathjax", "antislip_docs"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "figures/*.md", "README.md"]
myst_enable_extensions = ["dollarmath", "substitution", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_substitutions = {name: value for figure in json.loads(
    (HERE / "figures" / "values.json").read_text(encoding="utf-8")).values()
    for name, value in figure.items()}

html_theme = "furo"
html_title = f"antislip_ros {release}"
html_static_path = []
