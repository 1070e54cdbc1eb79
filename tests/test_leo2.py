"""leo2's lifetime and how it ends, against a plain loop of the NumPy model (2.65) with Delta t = 2 s."""

import numpy as np
import pytest

from dcoc.models.leo import ALT2_MAX, ALT2_MIN, DT2, F_T, M2_0, M_DRY, R_E, circular_orbit, leo2_problem
from dcoc.studies.leo2 import DAY, _lifetime


def _plain_run(thrust: float, max_steps: int = 100_000):
    """Constant thrust from the 300 km circular orbit, stepped by the NumPy form until G (2.73) is left."""
    f = leo2_problem().dynamics
    x, u = circular_orbit(300e3, M2_0), np.array([thrust])
    for k in range(1, max_steps + 1):
        x = f(x, u)
        if not (R_E + ALT2_MIN <= x[0] <= R_E + ALT2_MAX and x[3] >= M_DRY):
            return k, x
    raise AssertionError("still in G")


@pytest.mark.parametrize("thrust, end", [(0.0, "floor"), (F_T, "fuel")])
def test_lifetime_and_its_end_agree_with_a_plain_loop(thrust, end):
    """Coasting, the J2 term pulls the orbit below 280 km within two revolutions with all 40 g left; thrusting
    without pause empties the tank (45 burns of 0.88 g) before the orbit reaches 320 km."""
    steps, x = _plain_run(thrust)
    days, how, fuel_g = _lifetime(leo2_problem(), lambda X, t: np.full((len(X), 1), thrust), 1.0)
    assert days == pytest.approx(steps * DT2 / DAY, abs=1e-12)
    assert how == end
    assert fuel_g == pytest.approx(max(x[3] - M_DRY, 0.0) * 1e3, abs=1e-9)
    if thrust == 0.0:
        assert fuel_g == pytest.approx(40.0) and 2 * 2 * np.pi / np.sqrt(3.986e14 / (R_E + 3e5) ** 3) > steps * DT2


def test_a_subset_of_the_published_settings_keeps_their_keys_and_stand_ins_take_the_places():
    from dcoc.studies.leo2 import NLHS, Q0, _labels

    assert _labels([50], Q0) == [50]
    assert _labels([6, 7, 60], Q0) == [30, 40, 60]
    assert _labels([20, 22], NLHS) == [250, 275]


@pytest.mark.parametrize("n, bins", [(10, 3), (7, 7), (5, 20), (2161, 1000)])
def test_figure_2_9_trace_bands_hold_every_altitude_of_their_span(n, bins):
    """The trace's band per span is the min and max of the altitudes in it, the mass that at its last step, and the
    spans cover the flight once (checked by a per-step loop)."""
    from types import SimpleNamespace

    from dcoc.studies.leo2 import _trace

    rng = np.random.default_rng(n)
    states = np.column_stack([R_E + rng.uniform(280e3, 320e3, n), np.zeros((n, 2)), rng.uniform(4.0, 4.04, n)])
    tr = _trace(SimpleNamespace(states=states), bins=bins)
    assert len(tr["t_days"]) == min(n, bins)
    seen, start = 0, 0
    for t, lo, hi, m in zip(tr["t_days"], tr["alt_min_km"], tr["alt_max_km"], tr["mass_kg"]):
        end = int(round(t * DAY / DT2))  # the span's last step
        alt = [(states[i, 0] - R_E) / 1e3 for i in range(start, end + 1)]
        assert lo == min(alt) and hi == max(alt) and m == states[end, 3]
        seen += len(alt)
        start = end + 1
    assert seen == n


def test_figure_2_9_shows_the_printed_run_else_the_largest():
    from dcoc.studies.leo2 import _figure_label

    assert _figure_label([30, 70, 50], 70) == 70
    assert _figure_label([30, 50], 70) == 50
    assert _figure_label([], 325) is None
