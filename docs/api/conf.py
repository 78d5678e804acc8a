"""Sphinx configuration of the API reference: one page per package face, built from the
docstrings (README.md in this folder says why Sphinx and how to build it)."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# The package from this checkout, whether or not it is installed, and the local extension.
sys.path[:0] = [str(HERE.parents[1]), str(HERE / "_ext")]

from drake_manifold import __version__  # noqa: E402

project = "drake-manifold"
author = "drake-manifold authors"
copyright = "drake-manifold authors, BSD-3-Clause"
version = release = __version__

extensions = [
    "sphinx.ext.autodoc",  # the pages are the docstrings
    "sphinx.ext.napoleon",  # their "Args:" / "Returns:" (and NumPy "Parameters") sections
    "faces",  # _ext/faces.py: `.. face::` (a face's __all__) and Drake's `.. pydrake_system::`
]
autodoc_default_options = {"member-order": "alphabetical"}
autodoc_class_signature = "mixed"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True  # signatures show `DEFAULT_STEPS`, not its value
# "Args:" and "Attributes:" entries as lists, so that an entry naming several arguments
# ("weight_shift_duration, swing_duration: ...") reads as written; as `:param:` fields
# Sphinx would take the first name for a type.
napoleon_use_param = False
napoleon_use_keyword = False
napoleon_use_ivar = False
strip_signature_backslash = True  # napoleon escapes a trailing "_" (``centres_``) with it

html_theme = "alabaster"  # built into Sphinx: no extra dependency
html_theme_options = {"description": "learn skill manifolds, plan geodesics on them"}
exclude_patterns = ["_build", "README.md"]
