"""Full reproductions (minutes): run with ``python -m pytest -m slow``. The default suite leaves them out."""

import pytest

from dcoc.studies import run_study


@pytest.mark.slow
def test_vdp_dp_full_agrees_with_fine_dp(tmp_path):
    m = run_study("vdp-dp", out=tmp_path, progress=False, log=lambda s: None)["metrics"]
    for suffix in ("", "_mu1"):
        fine = m[f"optimum_fine_dp{suffix}"]
        # the grid-DP policies on the finest Table 2.1 grids come within two steps of the fine time-indexed DP
        for q in (30, 35):
            assert abs(m[f"exit_time_q{q}{suffix}"] - fine) <= 2


@pytest.mark.slow
def test_leo1_conventional_vi_converges(tmp_path):
    m = run_study("leo1", out=tmp_path, progress=False, log=lambda s: None)["metrics"]
    assert m["iterations_k1"] is not None
    # the closed loop cannot outlast the propellant's drag compensation by more than the coasting time
    assert m["lifetime_300km_days"] <= m["drag_compensation_bound_300km_days"] + 30
