"""Sphinx configuration of dcoc's API reference: ``python -m sphinx -W -b html docs docs/_build`` (tested by
tests/test_docs.py, warnings as errors)."""

import os
import sys

sys.path.insert(0, os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "src")))

from dcoc import __version__  # noqa: E402

project = "dcoc"
author = "the dcoc developers"
release = version = __version__
extensions = ["sphinx.ext.autodoc", "sphinx.ext.viewcode"]
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports = ["casadi", "do_mpc", "libsumo", "sumolib", "smt", "sklearn", "gymnasium", "pymsis",
                        "astropy", "matplotlib"]
default_role = "code"
exclude_patterns = ["_build", "tutorials/.ipynb_checkpoints"]
html_theme = "alabaster"
nitpicky = False


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _plain_text(app, what, name, obj, options, lines):
    """The docstrings are plain text in the style of the dissertation: |x| is an absolute value or a norm (shown
    as such, not read as a reST substitution), and a line indented below the previous one continues it ("name :
    description" entries wrapped over several lines), except inside a literal block after "::"."""
    out, literal = [], None
    for line in lines:
        line = line.replace("|", "\\|")
        ind = _indent(line)
        if literal is not None and line.strip() and ind <= literal:
            literal = None
        if literal is None and line.strip() and out and out[-1].strip() and ind > _indent(out[-1]):
            out[-1] = out[-1].rstrip() + " " + line.strip()
        else:
            out.append(line)
        if literal is None and line.rstrip().endswith("::"):
            literal = ind
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", _plain_text)
