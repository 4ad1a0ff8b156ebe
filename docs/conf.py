"""Sphinx configuration of the hale-env documentation (``python -m sphinx -W -b html docs docs/_build``).

MyST Markdown pages, the furo theme, autodoc for the API. The pages of the registered
environment ids and the tables of the scenario keys are generated at build time from the code
itself (``_ext/hale_docs.py``), so that they cannot drift from it.
"""

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # the repository: hale_env and agents, as a source checkout has them
sys.path.insert(0, str(DOCS / "_ext"))

project = "hale-env"
author = "hale-env developers"
copyright = "hale-env developers, MIT licence"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "hale_docs",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "examples", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = "hale-env"

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "none"  # the docstrings say the types; pydantic's annotations make unreadable signatures
# agents.rllib and agents.zoo import Ray's RLlib and rl-zoo3, extras the default install does not carry
autodoc_mock_imports = ["ray", "rl_zoo3", "optuna"]
