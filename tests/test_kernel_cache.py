"""The kernel cache (dcoc.kernels.codecache): specialized kernels written once, loaded compiled by later processes."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from dcoc.kernels import codecache

# one serial sweep of a 2-axis specialization with the damped gain rule (a kernel no other test process shares)
_CHILD = textwrap.dedent("""
    import json, numpy as np
    from dcoc.kernels import codecache
    from dcoc.kernels.cpu import _sweep_kernels
    _, serial, _ = _sweep_kernels(2, 2, ())
    V = np.zeros(4); K = np.full(4, 0.5); ep = np.zeros(4)
    base = np.array([[0], [0], [-1], [0]], dtype=np.int64); frac = np.full((4, 1, 2), 0.25, dtype=np.float32)
    off = np.array([0, 1, 2, 3], dtype=np.int64); active = np.ones(4, dtype=bool)
    e, dv = serial(V, V.copy(), 0, base, frac, np.zeros((1, 1)), False, 1.0, off, active, K, ep, 0.1, 0.5, 0.1, 2.0)
    files = sorted(p.name for p in codecache.cache_folder().glob("dcoc_kernel_sweep_*.py"))
    print(json.dumps({"hits": sum(serial.stats.cache_hits.values()), "misses": sum(serial.stats.cache_misses.values()),
                      "e": float(e), "files": files, "file": serial.py_func.__code__.co_filename}))
""")


def _child(folder, script=_CHILD):
    env = {**os.environ, codecache.ENV: str(folder)}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_second_process_loads_the_compiled_kernel_instead_of_compiling_it(tmp_path):
    first = _child(tmp_path)
    assert first["misses"] == 1 and first["hits"] == 0
    stamp = os.stat(first["file"]).st_mtime_ns
    second = _child(tmp_path)
    assert second["misses"] == 0 and second["hits"] == 1
    assert second["e"] == first["e"] == 1.0  # the same kernel: V = 0 everywhere, so each state's e is g = 1
    assert second["files"] == first["files"] and len(first["files"]) == 1
    assert os.stat(second["file"]).st_mtime_ns == stamp  # never rewritten (numba's cache checks the time stamp)
    assert os.path.dirname(first["file"]) == str(tmp_path)


# the per-level base-trajectory pass in its first-class form: compiled in one process, loaded by the next
_CHILD_FIRST_CLASS = textwrap.dedent("""
    import json
    from dcoc.kernels.base_trajectory import _first_class_pass
    kernel = _first_class_pass("float64")
    print(json.dumps({"hits": sum(kernel.stats.cache_hits.values()),
                      "misses": sum(kernel.stats.cache_misses.values())}))
""")


def test_a_second_process_loads_the_model_bound_pass_compiled_for_first_class_dynamics(tmp_path):
    """The pass that takes a model's dynamics as an argument is cached too: the first process misses, the second
    hits (a pass typed by the dynamics' own dispatcher would miss in every process)."""
    first = _child(tmp_path, _CHILD_FIRST_CLASS)
    second = _child(tmp_path, _CHILD_FIRST_CLASS)
    assert (first["misses"], first["hits"]) == (1, 0)
    assert (second["misses"], second["hits"]) == (0, 1)


def test_one_module_per_text_and_a_new_file_for_a_new_text(tmp_path, monkeypatch):
    monkeypatch.setenv(codecache.ENV, str(tmp_path))
    a = codecache.load("probe", "X = 1\n")
    assert codecache.load("probe", "X = 1\n") is a and a.X == 1
    b = codecache.load("probe", "X = 2\n")
    assert b is not a and b.X == 2
    assert len(list(tmp_path.glob("dcoc_kernel_probe_*.py"))) == 2


def test_a_damaged_cache_file_is_left_alone_and_not_loaded(tmp_path, monkeypatch):
    monkeypatch.setenv(codecache.ENV, str(tmp_path))
    text = "Y = 'whole'\n"
    codecache.load("damaged", text)
    (path,) = tmp_path.glob("dcoc_kernel_damaged_*.py")
    path.write_text("Y = 'half")
    for name in [n for n in codecache._LOADED if n.startswith("dcoc_kernel_damaged_")]:
        del codecache._LOADED[name]
    assert codecache.load("damaged", text).Y == "whole"
    assert path.read_text() == "Y = 'half"


def test_the_folder_falls_back_to_a_temporary_one(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    unusable = codecache._folder(str(blocker / "kernels"))
    off = codecache._folder("off")
    for folder in (unusable, off):
        assert folder.is_dir() and folder.name.startswith("dcoc-kernels-")
    assert codecache._folder(str(tmp_path / "k")) == tmp_path / "k"


def test_a_bad_tag_is_refused():
    with pytest.raises(ValueError, match="tag must be"):
        codecache.load("no/slash", "Z = 0\n")
