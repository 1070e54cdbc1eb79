"""Every Python block of the README runs on its own (a fresh namespace, in an empty folder), as a reader would
paste it; the blocks that take longer than a few seconds are left to ``-m slow``."""

import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
SLOW = ("adp_value_iteration",)  # Kriging ADP to convergence: about 30 s


def _params():
    for i, code in enumerate(BLOCKS):
        marks = [pytest.mark.slow] if any(s in code for s in SLOW) else []
        yield pytest.param(code, id=f"block{i}", marks=marks)


def test_readme_has_blocks():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize("code", list(_params()))
def test_readme_block_runs_alone(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
