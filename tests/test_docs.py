"""The documentation cannot rot: the API reference builds without a warning, and the tutorial notebooks run
from top to bottom (their cells assert what they show)."""

import pathlib

import nbformat
import pytest
from nbclient import NotebookClient
from sphinx.cmd.build import build_main

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"


def test_api_reference_builds_without_warnings(tmp_path):
    out = tmp_path / "html"
    assert build_main(["-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(out)]) == 0
    page = (out / "api.html").read_text()
    for name in ("dcoc.dp.value_iteration.value_iteration", "dcoc.montecarlo.monte_carlo",
                 "dcoc.smpc.controller.SMPCController", "dcoc.mathprog.linear_model.LinearDCOC"):
        assert f'id="{name}"' in page, name


@pytest.mark.parametrize("name", ["own_problem", "stochastic_mpc"])
def test_tutorial_notebook_runs(name, tmp_path):
    nb = nbformat.read(DOCS / "tutorials" / f"{name}.ipynb", as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors


def test_version_and_module_entry_point():
    import subprocess
    import sys

    import dcoc

    def run(*args):
        return subprocess.run([sys.executable, "-m", "dcoc", *args], capture_output=True, text=True, timeout=120)

    version = run("--version")
    assert version.returncode == 0 and version.stdout.strip() == f"dcoc {dcoc.__version__}"
    assert run("studies").returncode == 0
    bad = run("run")
    assert bad.returncode == 2 and "study" in bad.stderr
