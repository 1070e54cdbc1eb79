"""Each study runs in quick mode and writes every key of shared/studies.md, computed in that run."""

import json

import pytest

from dcoc.cli import main
from dcoc.studies import REGISTRY, run_study
from dcoc.studies._base import Study, register

KEYS = {
    "intro": ["exit_time_optimal"],
    "vdp-dp": [f"exit_time_q{q}{s}" for q in (10, 15, 20, 25, 30, 35) for s in ("", "_mu1")]
    + ["iterations_k1.5_q25", "optimum_fine_dp", "optimum_fine_dp_mu1"],
    "leo1": ["iterations_k1", "iterations_k2.75", "iterations_adaptive_k0_2_delta_0.013", "lifetime_300km_days",
             "lifetime_275km_days", "uncontrolled_300km_days", "uncontrolled_275km_minutes"],
    "pendulum": ["iterations_vi", "iterations_delta_0.00375_zeta_0.95", "iterations_vi_jacobi",
                 "iterations_delta_0.00375_zeta_0.95_jacobi"],
    "glider": ["iterations_vi", "iterations_best_zeta_0.95", "iterations_best_zeta_0.93", "iterations_vi_inplace"],
    "acc-dp": ["iterations_vi", "iterations_delta_0.019_zeta_0.95", "mean_exit_time_s"],
    "vdp-linear": ["zero_control_exit", "milp_direct_N45_exit", "milp_iter_exit", "lp_direct_N75_exit", "mpc_exit"],
    "attitude-linear": ["zero_control_exit", "milp_iter_exit", "lp_direct_N225_exit", "mpc_exit"],
    "smpc-tree": ["dp_reference_mean_exit", "smpc_mean_exit_N100", "smpc_mean_exit_N300", "smpc_mean_exit_N500"],
    "acc-smpc": ["smpc_mean_exit_s_N100", "dp_mean_exit_s", "smpc_mean_exit_s_beta_0.01",
                 "smpc_mean_exit_s_beta_0.05", "smpc_mean_exit_s_beta_0.1"],
    "vdp2": ["exit_bt_nominal_1u", "exit_vi_nominal_1u", "exit_bt_dense_1u", "exit_vi_dense_1u",
             "exit_bt_nominal_2u", "exit_vi_nominal_2u"],
    "geo-ns": ["exit_bt_nominal_steps", "exit_vi_nominal_steps", "exit_bt_nominal_days", "exit_vi_nominal_days"],
    "rocket-attitude": ["survival_s", "propellant_left_kg", "delta_v_criterion", "survival_s_zero", "delta_v_plus_25"],
}


@pytest.mark.parametrize("study", sorted(KEYS))
def test_quick_run_writes_every_key(study, tmp_path):
    res = run_study(study, quick=True, out=tmp_path, progress=False, log=lambda s: None)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(res))
    assert on_disk["mode"] == "quick" and on_disk["study"] == study
    for key in KEYS[study]:
        assert key in on_disk["metrics"], key
        assert key in on_disk["reference"], key
    for fig in on_disk["figures"]:
        assert (tmp_path / fig).stat().st_size > 1000


def test_intro_reaches_the_optimum(tmp_path):
    res = run_study("intro", out=tmp_path, progress=False, log=lambda s: None)
    assert res["metrics"]["exit_time_optimal"] == 17 == res["reference"]["exit_time_optimal"]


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


def test_cli_lists_and_rejects(capsys):
    assert main(["studies"]) == 0
    out = capsys.readouterr().out
    for sid in KEYS:
        assert sid in out
    assert main(["run", "no-such-study"]) == 2
    assert "unknown study" in capsys.readouterr().err
