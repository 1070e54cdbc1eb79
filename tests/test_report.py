"""``dcoc report`` and ``dcoc run all``: the page names every study and key found, marks what differs from the
dissertation, embeds the figures, and is written atomically."""

import json
import re

import pytest

from dcoc.cli import main
from dcoc.studies import REGISTRY
from dcoc.studies._base import Study, register
from dcoc.studies.report import write_report

PNG = bytes.fromhex("89504e470d0a1a0a0000000d4948445200000001000000010806000000" "1f15c4890000000d49444154789c63"
                    "f8cfc0f01f0005000201a5f7a9b00000000049454e44ae426082")


def _fake_run(folder, study, metrics, reference, figure=True):
    folder.mkdir(parents=True)
    res = {"study": study, "mode": "quick", "dcoc_version": "0", "metrics": metrics, "reference": reference,
           "settings": {"grid": [3, 3]}, "notes": ["a <note> & more"], "figures": ["f.png"] if figure else [],
           "figure_data": {}, "wall_time_s": 1.5}
    (folder / "results.json").write_text(json.dumps(res))
    if figure:
        (folder / "f.png").write_bytes(PNG)


def test_report_names_every_study_and_key_and_marks_differences(tmp_path):
    _fake_run(tmp_path / "a", "alpha", {"k_same": 17, "k_off": 20.0, "extra": [1, 2]}, {"k_same": 17, "k_off": 10})
    _fake_run(tmp_path / "nested" / "b", "beta", {"flag": True}, {"flag": False, "absent": 3}, figure=False)
    page = write_report(tmp_path).read_text()
    for word in ("alpha", "beta", "k_same", "k_off", "extra", "flag", "absent"):
        assert f">{word}<" in page or f'"{word}"' in page, word
    rows = dict(re.findall(r'<tr class="(\w+)"><td>(\w+)</td>', page)[i][::-1] for i in range(4))
    assert rows == {"k_same": "matches", "k_off": "differs", "flag": "differs", "absent": "differs"}
    assert "+100.0 %" in page and "data:image/png;base64," in page
    assert "a &lt;note&gt; &amp; more" in page  # escaped
    assert not list(tmp_path.glob(".report.html.tmp-*"))


def test_report_cli_and_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no results.json" in capsys.readouterr().err
    _fake_run(tmp_path / "a", "alpha", {"x": 1}, {"x": 1})
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.html")]) == 0
    assert (tmp_path / "r.html").exists()
    (tmp_path / "a" / "results.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot be read"):
        write_report(tmp_path)


def test_run_all_writes_every_study_and_the_report(tmp_path, monkeypatch):
    saved = dict(REGISTRY)
    REGISTRY.clear()
    try:
        for sid, value in (("_one", 1), ("_two", 2)):
            register(Study(sid, "0", "test", {"x": value}, lambda ctx, v=value: ctx.metric("x", v)))
        assert main(["run", "all", "--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    finally:
        REGISTRY.clear()
        REGISTRY.update(saved)
    assert (tmp_path / "_one" / "results.json").exists() and (tmp_path / "_two" / "results.json").exists()
    page = (tmp_path / "report.html").read_text()
    assert "_one" in page and "_two" in page
