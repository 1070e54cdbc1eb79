"""Each study runs in quick mode and writes every key of shared/studies.md, computed in that run."""

import json
import pathlib
import re

import pytest

from dcoc.cli import main
from dcoc.studies import REGISTRY, run_study
from dcoc.studies._base import TIMING_KEYS, Study, _resolve_draw, register
from dcoc.studies._plot import plt
from figure_lint import figure_problems

SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared" / "studies.md"


def _contract() -> dict:
    """The keys of each study in shared/studies.md (the table's backticked keys), where that file is beside us."""
    rows = {}
    for line in SHARED.read_text().splitlines():
        cells = line.split("|")
        if len(cells) > 3 and cells[1].strip().startswith("`"):
            sid = cells[1].strip().strip("`")
            rows[sid] = set(re.findall(r"`([A-Za-z0-9_.]+)`", cells[3]))
    return rows


@pytest.mark.skipif(not SHARED.exists(), reason="shared/studies.md is not beside the checkout")
def test_each_reference_holds_the_contract_keys():
    contract = _contract()
    for sid, study in REGISTRY.items():
        if sid in contract:
            keys = {k for k in contract[sid] if not k.startswith("_") and "*" not in k and k != "exit_time_q"}
            missing = {k for k in keys if k not in study.reference}
            assert not missing, (sid, sorted(missing))


@pytest.mark.parametrize("study", sorted(REGISTRY))
def test_quick_run_writes_every_key(study, tmp_path):
    res = run_study(study, quick=True, out=tmp_path, progress=False, log=lambda s: None)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(res))
    assert on_disk["mode"] == "quick" and on_disk["study"] == study
    assert REGISTRY[study].reference, study
    assert on_disk["settings"]["config"] == json.loads(json.dumps(dict(REGISTRY[study].config(True))))
    for key in REGISTRY[study].reference:
        assert key in on_disk["metrics"], key
        assert key in on_disk["reference"], key
    for fig in on_disk["figures"]:
        assert (tmp_path / fig).stat().st_size > 1000
    for name, rec in on_disk["figure_data"].items():  # what a reader needs (issue 17, item 5)
        fig = _resolve_draw(rec["draw"])(rec["data"])
        assert figure_problems(fig) == [], name
        plt.close(fig)


def test_the_figure_check_finds_what_a_reader_misses():
    fig, (a, b) = plt.subplots(1, 2, figsize=(3, 2))
    a.plot([0, 1], [0, 1])
    a.plot([0, 1], [1, 0])
    b.plot([0, 1], [0, 1], label="x")
    b.set_xlabel("t [s]")
    b.set_ylabel("x [m]")
    b.set_xticks([0.0, 0.001, 0.002], ["0.000000", "0.001000", "0.002000"])
    found = figure_problems(fig)
    assert "no title" in found
    assert any("axes 0" in p and "no x label" in p for p in found)
    assert any("axes 0" in p and "2 of its 2 lines in no legend" in p for p in found)
    assert any("axes 1" in p and "tick labels" in p for p in found)
    a.set_title("a")
    a.set_xlabel("t [s]")
    a.set_ylabel("y [m]")
    a.legend(["one", "two"])
    b.set_xticks([0.0, 1.0], ["0", "1"])
    assert figure_problems(fig) == []
    plt.close(fig)


def test_intro_reaches_the_optimum(tmp_path):
    res = run_study("intro", out=tmp_path, progress=False, log=lambda s: None)
    assert res["metrics"]["exit_time_optimal"] == 17 == res["reference"]["exit_time_optimal"]


def test_figures_are_redrawn_from_results_json(tmp_path, capsys):
    res = run_study("intro", out=tmp_path, progress=False, log=lambda s: None)
    png = tmp_path / "figure_1_1.png"
    first = png.read_bytes()
    png.unlink()
    data = res["figure_data"]["figure_1_1"]["data"]
    assert data["exit_time"] == 17 and len(data["dp_states"]) == 18  # what the figure shows is in the file
    assert main(["plot", str(tmp_path)]) == 0
    assert png.read_bytes() == first  # the same drawing, from the file alone
    assert main(["plot", str(tmp_path / "nowhere")]) == 2
    assert "run the study first" in capsys.readouterr().err
    saved = json.loads((tmp_path / "results.json").read_text())
    saved["figure_data"]["figure_1_1"]["data"].pop("exit_time")  # figure data that lack what the drawing needs
    (tmp_path / "results.json").write_text(json.dumps(saved))
    assert main(["plot", str(tmp_path)]) == 2
    assert "figure_1_1 have no 'exit_time'" in capsys.readouterr().err


def test_interrupted_run_leaves_no_results(tmp_path):
    def boom(ctx):
        ctx.metric("x", 1)
        raise KeyboardInterrupt

    register(Study("_boom", "0", "test", {"x": None}, boom))
    try:
        with pytest.raises(KeyboardInterrupt):
            run_study("_boom", out=tmp_path, progress=False, log=lambda s: None)
        assert not (tmp_path / "results.json").exists()
    finally:
        REGISTRY.pop("_boom")


def test_an_interrupted_study_run_resumes_from_its_checkpoints(tmp_path, capsys):
    """Ctrl-C inside a study's solve ends the run (no results from a solve cut short, the checkpoint kept); the
    same command with --resume finishes it as one uninterrupted run would and removes the checkpoints."""
    import numpy as np

    from conftest import drift_problem
    from dcoc import Grid, value_iteration

    cut = {"at": None, "seen": []}

    def solve(ctx):
        def cb(n, e):
            cut["seen"].append(n)
            if n == cut["at"]:
                raise KeyboardInterrupt
        res = value_iteration(drift_problem(), Grid([np.arange(0.0, 11.0)]), sweep="jacobi", initial=0.0, eps=0.5,
                              callback=cb, **ctx.solve_options("values"))
        ctx.metric("iterations", res.nit)
        ctx.metric("status", res.status)

    register(Study("_resumable", "0", "test", {"iterations": None, "status": None}, solve))
    try:
        whole = run_study("_resumable", out=tmp_path / "whole", progress=False, log=lambda s: None)["metrics"]
        assert whole["status"] == "converged" and whole["iterations"] > 5
        out, cut["at"], cut["seen"] = tmp_path / "run", 3, []
        args = ["run", "_resumable", "--no-progress", "--out", str(out)]
        assert main(args + ["--checkpoint"]) == 130
        assert "--resume continues" in capsys.readouterr().err
        assert not (out / "results.json").exists() and len(list((out / "checkpoints").glob("values-*.npz"))) == 1
        cut["at"], cut["seen"] = None, []
        assert main(args + ["--resume"]) == 0
        res = json.loads((out / "results.json").read_text())
        assert res["metrics"] == whole and cut["seen"][0] == 4 and not (out / "checkpoints").exists()
        assert any("resumed from its checkpoint" in n for n in res["notes"])
    finally:
        REGISTRY.pop("_resumable")


def test_checkpoints_of_other_settings_are_other_files(tmp_path):
    """A long computation's checkpoint is named with a digest of the run's settings, so a run with other --set
    values (another policy behind the same controller type) starts afresh instead of resuming another's runs."""
    from dcoc.studies._base import StudyRun

    def path(**config):
        return StudyRun(quick=False, out=tmp_path, config=config, checkpoints=tmp_path / "ck").checkpoint_options(
            "mc")["checkpoint"]

    assert path(runs=10) == path(runs=10) and path(runs=10) != path(runs=20)
    assert path(runs=10, parts=["a"]) == path(runs=10, parts=["b"])  # which parts run does not count
    assert StudyRun(quick=False, out=tmp_path, config={}).checkpoint_options("mc") == {}


def test_an_interrupted_run_keeps_its_finished_parts(tmp_path, capsys):
    """A study of parts interrupted in its second part: with --checkpoint the first part's metrics, settings, notes
    and figure are kept, and --resume runs only the second part, giving the results of one uninterrupted run; a
    part's checkpoint of other settings is refused with a message naming it."""
    from dcoc.studies.intro import draw_figure_1_1

    calls = {"a": 0, "b": 0, "cut": False}

    def part_a(ctx):
        calls["a"] += 1
        ctx.metric("a", 3 * ctx.config["k"])
        ctx.settings["a_grid"] = [1, 2]
        ctx.note("part a ran")
        ctx.figure("fig_a", draw_figure_1_1, bang_states=[[0.0, 0.0], [1.0, 0.5]], dp_states=[[0.0, 0.0]],
                   exit_time=ctx.config["k"])
        return {"row": (ctx.config["k"], 0.5)}  # returned to the study, kept with the part

    def part_b(ctx):
        calls["b"] += 1
        if calls["cut"]:
            raise KeyboardInterrupt
        ctx.metric("b", ctx.metrics["a"] + 1)

    def study(ctx):
        a = ctx.part("a", part_a, ctx)
        ctx.part("b:item 1", part_b, ctx)  # a part of one item: kept per item, selected by "b"
        if a is not None:
            ctx.metric("c", a["row"])

    modes = {"full": {"k": 2}, "quick": {"k": 1}}
    register(Study("_parts", "0", "test", {"a": None, "b": None}, study, modes))
    try:
        whole = run_study("_parts", out=tmp_path / "whole", progress=False, log=lambda s: None)
        out = tmp_path / "run"
        args = ["run", "_parts", "--no-progress", "--out", str(out)]
        calls.update(a=0, b=0, cut=True)
        assert main(args + ["--checkpoint"]) == 130
        assert not (out / "results.json").exists() and (out / "checkpoints" / "part-a.json").exists()
        assert not (out / "checkpoints" / "part-b--item_1.json").exists()
        calls.update(a=0, b=0, cut=False)
        assert main(args + ["--resume"]) == 0
        res = json.loads((out / "results.json").read_text())
        assert calls == {"a": 0, "b": 1, "cut": False}  # only the unfinished part ran again
        assert res["metrics"] == whole["metrics"] == {"a": 6, "b": 7, "c": [2, 0.5]}
        assert res["settings"]["a_grid"] == [1, 2] and res["figure_data"] == whole["figure_data"]
        assert "part a ran" in res["notes"] and any("taken from its checkpoint" in n for n in res["notes"])
        assert (out / "fig_a.png").exists() and not (out / "checkpoints").exists()
        calls["cut"] = True  # a part kept under other settings is not taken for this run's
        assert main(args + ["--checkpoint"]) == 130
        capsys.readouterr()
        assert main(args + ["--resume", "--set", "k=5"]) == 2
        assert "part-a.json was written by another revision or other settings" in capsys.readouterr().err
    finally:
        REGISTRY.pop("_parts")
    # declared parts: --set parts=[...] runs those alone; an unknown one is refused before any work
    register(Study("_parts", "0", "test", {"a": None, "b": None}, study, modes, parts=("a", "b")))
    try:
        calls.update(a=0, b=0, cut=False)
        only = run_study("_parts", out=tmp_path / "only", progress=False, log=lambda s: None,
                         overrides={"parts": ["a"]})
        assert calls["a"] == 1 and calls["b"] == 0 and only["metrics"] == {"a": 6, "b": None, "c": [2, 0.5]}
        # a part run alone keeps its checkpoint for a later --resume of the whole, which takes it from there
        calls.update(a=0, b=0)
        alone = run_study("_parts", out=tmp_path / "split", progress=False, log=lambda s: None,
                          overrides={"parts": ["a"]}, checkpoints=True)
        assert (tmp_path / "split" / "checkpoints" / "part-a.json").exists()
        assert any("checkpoints" in n and "kept" in n for n in alone["notes"]) and calls["a"] == 1
        calls.update(a=0, b=0)
        rest = run_study("_parts", out=tmp_path / "split", progress=False, log=lambda s: None, resume=True)
        assert calls == {"a": 0, "b": 1, "cut": False} and rest["metrics"] == {"a": 6, "b": 7, "c": [2, 0.5]}
        assert not (tmp_path / "split" / "checkpoints").exists()
        assert run_study("_parts", quick=True, out=tmp_path / "all", progress=False,
                         log=lambda s: None)["settings"]["config"]["parts"] == ["a", "b"]
        with pytest.raises(ValueError, match=r"unknown part\(s\) \['c'\]"):
            run_study("_parts", out=tmp_path / "bad", progress=False, log=lambda s: None, overrides={"parts": ["c"]})
    finally:
        REGISTRY.pop("_parts")
    register(Study("_parts", "0", "test", {"a": None, "b": None}, study, modes, parts=("a",)))
    try:  # a part the code runs but the study does not declare is an error, not a part silently left out
        with pytest.raises(ValueError, match="does not declare"):
            run_study("_parts", out=tmp_path / "undeclared", progress=False, log=lambda s: None)
    finally:
        REGISTRY.pop("_parts")


def test_cli_lists_and_rejects(capsys):
    assert main(["studies"]) == 0
    out = capsys.readouterr().out
    for sid in REGISTRY:
        assert sid in out
    assert "[parts: continuous, onoff_x0_zero, one_year, window_0.05deg, quadratic]" in out  # geo-mpc's
    assert main(["run", "no-such-study"]) == 2
    assert "unknown study" in capsys.readouterr().err


def test_compare_finds_changed_metrics(tmp_path, capsys):
    import shutil

    a, b = tmp_path / "a", tmp_path / "b"
    run_study("intro", out=a, progress=False, log=lambda s: None)
    shutil.copytree(a, b)
    res = json.loads((b / "results.json").read_text())
    res["wall_time_s"] += 1.0
    res["metrics"]["tcomp_s"] = 99.0  # timings may differ
    (b / "results.json").write_text(json.dumps(res))
    assert main(["compare", str(a), str(b)]) == 0
    res = json.loads((b / "results.json").read_text())
    res["metrics"]["exit_time_optimal"] = 16
    (b / "results.json").write_text(json.dumps(res))
    assert main(["compare", str(a), str(b)]) == 1
    assert "exit_time_optimal: 17 -> 16" in capsys.readouterr().out
    assert main(["compare", str(a / "results.json"), str(b / "results.json")]) == 1   # the files themselves
    assert "exit_time_optimal: 17 -> 16" in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    assert main(["compare", str(tmp_path / "empty"), str(b)]) == 2                    # no run there: said so
    assert "neither a results.json nor a folder with runs" in capsys.readouterr().err
    for folder, step_ms, exit_s in ((a, 1.0, 5.0), (b, 2.0, 5.0)):                  # a table: entry by entry
        res = json.loads((folder / "results.json").read_text())
        res["metrics"]["exit_time_optimal"] = 17
        res["metrics"]["table"] = {"DP": {"step_mean_ms": step_ms, "mean_exit_s": exit_s}}
        (folder / "results.json").write_text(json.dumps(res))
    assert main(["compare", str(a), str(b)]) == 0                                   # only a timing in it differs
    res["metrics"]["table"]["DP"]["mean_exit_s"] = 6.0
    (b / "results.json").write_text(json.dumps(res))
    assert main(["compare", str(a), str(b)]) == 1
    assert "table.DP.mean_exit_s: 5.0 -> 6.0" in capsys.readouterr().out


@pytest.mark.parametrize("key, timing", [
    ("tcomp_s_q25", True), ("nlp_solve_s_p1", True), ("mpc_step_worst_s", True), ("smpc_mean_step_ms_N100", True),
    ("acc_ppo_train_s", True), ("sweep_seconds_k1", True), ("smpc_lp_fallbacks_N100", True),
    ("mean_exit_time_s", False), ("mpc_ct_exit_s_p1", False), ("lane_change_period_s", False),
    ("survival_s_dense", False), ("one_year_dv_ms", False), ("vx_T_m_per_s_pwlin_case1", False),
    ("dt_mpc_s_case1", False), ("dp_value_at_x0_s", False), ("exit_time_q25", False)])
def test_timing_keys_are_told_from_results_in_seconds(key, timing):
    """dcoc compare counts wall times apart; an exit time, a period or a Delta v in (milli)seconds or m/s is a
    result and is compared (an earlier pattern took every key ending in _s for a timing)."""
    assert bool(re.search(TIMING_KEYS, key)) is timing


def test_set_overrides_settings_checked_recorded_and_kept_apart(tmp_path, capsys, monkeypatch):
    def echo(ctx):
        ctx.metric("x", sum(ctx.config["xs"]) * ctx.config["scale"])

    modes = {"full": {"xs": [1, 2], "scale": 1.0, "name": "a"}, "quick": {"xs": [1], "scale": 1.0, "name": "a"}}
    register(Study("_echo", "0", "test", {"x": None}, echo, modes))
    try:
        res = run_study("_echo", out=tmp_path / "o", progress=False, log=lambda s: None,
                        overrides={"xs": [1, 2, 3], "scale": 2})
        assert res["metrics"]["x"] == 12.0 and res["settings"]["overrides"] == {"xs": [1, 2, 3], "scale": 2}
        assert res["settings"]["config"] == {"xs": [1, 2, 3], "scale": 2.0, "name": "a"}
        assert REGISTRY["_echo"].config(False)["xs"] == [1, 2]  # the study's own settings are untouched
        for bad, word in (({"nope": 1}, "no setting 'nope'"), ({"xs": 3}, "expects a list"),
                          ({"scale": "big"}, "expects a number"), ({"name": True}, "expects a string")):
            with pytest.raises(ValueError, match=word):
                run_study("_echo", out=tmp_path / "bad", progress=False, log=lambda s: None, overrides=bad)
        assert not (tmp_path / "bad").exists()  # refused before anything was written
        monkeypatch.chdir(tmp_path)
        assert main(["run", "_echo", "--set", "xs=[5]", "--set", "name=b", "--no-progress"]) == 0
        on_disk = json.loads((tmp_path / "results" / "_echo-set" / "results.json").read_text())
        assert on_disk["metrics"]["x"] == 5.0 and on_disk["settings"]["config"]["name"] == "b"
        assert not (tmp_path / "results" / "_echo").exists()  # never in the folder of the study's own settings
        capsys.readouterr()
        assert main(["run", "_echo", "--set", "xs"]) == 2 and "KEY=VALUE" in capsys.readouterr().err
        assert main(["run", "_echo", "--set", "runs=3"]) == 2 and "no setting 'runs'" in capsys.readouterr().err
        assert main(["run", "all", "--set", "xs=[1]"]) == 2 and "one study" in capsys.readouterr().err
    finally:
        REGISTRY.pop("_echo")


def test_a_key_not_computed_is_written_as_null_and_nothing_is_lost(tmp_path):
    """rocket-attitude's dense run with the sparse grid left out of ``grids`` computed for 100 minutes and wrote
    nothing, because the sparse keys were missing at the end: now such keys are null and named, and only a run of
    the study's own settings is an error (after results.json is written)."""
    def partial(ctx):
        for name in ctx.config["grids"]:
            ctx.metric(f"value_{name}", len(name))

    modes = {"full": {"grids": ["a", "bb"]}, "quick": {"grids": ["a", "bb"]}}
    register(Study("_partial", "0", "test", {"value_a": None, "value_bb": None}, partial, modes))
    try:
        res = run_study("_partial", out=tmp_path / "o", progress=False, log=lambda s: None,
                        overrides={"grids": ["bb"]})
        on_disk = json.loads((tmp_path / "o" / "results.json").read_text())
        assert on_disk == json.loads(json.dumps(res))
        assert on_disk["metrics"] == {"value_bb": 2, "value_a": None} and on_disk["missing_keys"] == ["value_a"]
        assert any("value_a" in n and "overridden" in n for n in on_disk["notes"])
        REGISTRY["_partial"].modes["full"]["grids"] = ["bb"]  # now the study's own settings leave a key out
        with pytest.raises(RuntimeError, match="did not compute \\['value_a'\\]"):
            run_study("_partial", out=tmp_path / "own", progress=False, log=lambda s: None)
        assert json.loads((tmp_path / "own" / "results.json").read_text())["metrics"]["value_bb"] == 2
    finally:
        REGISTRY.pop("_partial")


def test_a_study_whose_extra_is_missing_is_refused_by_name(tmp_path, capsys):
    register(Study("_needs", "0", "test", {"x": None}, lambda ctx: ctx.metric("x", 1), requires=(
        "nowhere", "dcoc_no_such_module")))
    try:
        why = REGISTRY["_needs"].missing()
        assert why == "study _needs needs dcoc_no_such_module: pip install 'dcoc[nowhere]'"
        with pytest.raises(ModuleNotFoundError, match="pip install 'dcoc\\[nowhere\\]'"):
            run_study("_needs", out=tmp_path / "o", progress=False, log=lambda s: None)
        assert not (tmp_path / "o").exists()
        assert main(["run", "_needs"]) == 2 and "dcoc[nowhere]" in capsys.readouterr().err
        assert REGISTRY["rl-baseline"].missing() is None  # the test extra installs what it needs
    finally:
        REGISTRY.pop("_needs")


def test_table_marks_matches_reasons_and_quick_mode():
    from dcoc.studies._base import format_table

    st = Study("_t", "0", "test", {"a": 17, "b": 100, "solve_ms": 5.0, "c": None, "d": 3}, lambda ctx: None)
    rows = {line.split()[0]: line.split()[1:] for line in format_table(
        st, {"a": 17, "b": 150, "solve_ms": 9.0, "c": 2}).splitlines()[3:]}
    assert rows["a"] == ["17", "17", "yes"]
    assert rows["b"][:3] == ["150", "100", "no"] and "notes" in " ".join(rows["b"])
    assert rows["solve_ms"][2] == "no" and "wall-clock" in " ".join(rows["solve_ms"])
    assert rows["c"] == ["2", "-", "-"] and rows["d"][:2] == ["missing", "3"]
    quick = format_table(st, {"a": 17, "b": 150}, quick=True)
    assert "quick mode" in quick.splitlines()[0] and "quick settings" in quick
    assert "quick" not in format_table(st, {"a": 17}).splitlines()[0]


def test_figure_formats(tmp_path, capsys):
    from dcoc.studies.report import write_report

    res = run_study("intro", out=tmp_path, progress=False, log=lambda s: None, figure_format="svg")
    assert res["figures"] == ["figure_1_1.svg"] and (tmp_path / "figure_1_1.svg").read_text().lstrip().startswith("<")
    assert main(["plot", str(tmp_path), "--format", "pdf"]) == 0
    assert (tmp_path / "figure_1_1.pdf").read_bytes()[:4] == b"%PDF"
    assert "data:image/svg+xml;base64," in write_report(tmp_path).read_text()
    with pytest.raises(ValueError, match="figure format"):
        run_study("intro", out=tmp_path / "x", progress=False, log=lambda s: None, figure_format="jpg")
    assert not (tmp_path / "x").exists()
    with pytest.raises(SystemExit):
        main(["run", "intro", "--format", "jpg"])
    assert "invalid choice" in capsys.readouterr().err
