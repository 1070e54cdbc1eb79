"""Checkpoints of closed loops in progress: a run stopped at any step and resumed from its checkpoint gives the
uninterrupted run, for a batch on a stochastic plant, for controllers with per-run state that declare it or not,
and for the LP-MPC; checkpoints of other runs and damaged files are refused."""

import numpy as np
import pytest

import dcoc
from dcoc.closed_loop import StatefulController, run_closed_loop
from dcoc.io import SolutionFileError


class Stop(Exception):
    pass


def _walk():
    chain = dcoc.MarkovChain([-1.0, 0.0, 1.0], [[0.6, 0.3, 0.1], [0.2, 0.6, 0.2], [0.1, 0.3, 0.6]])
    return dcoc.StochasticProblem(lambda x, u, w: x + w + u, dcoc.Box([-6.0], [6.0]),
                                  dcoc.FiniteControls([[-1.0], [0.0], [1.0]]), chain)


class Lean:
    """u = -sign(x) at half the time, a stateless batch controller that stops the run at call ``stop_at``."""

    def __init__(self, stop_at=None):
        self.calls, self.stop_at = 0, stop_at

    def __call__(self, X, t, w):
        self.calls += 1
        if self.calls == self.stop_at:
            raise Stop
        return np.where((t[:, None] % 2 == 0), -np.sign(X), 0.0)


class Counting(StatefulController):
    """Per-run state (the control follows a counter kept between steps) that it does not declare."""

    def __init__(self, stop_at=None):
        self.stop_at, self.calls, self.k = stop_at, 0, 0

    def reset(self, x0=None, w0=None, t0=0):
        self.k = 0

    def control(self, x, t):
        self.calls += 1
        if self.calls == self.stop_at:
            raise Stop
        self.k += 1
        return np.array([-np.sign(x[0]) if self.k % 3 else 0.0])


class DeclaredCounting(Counting):
    """The same, with its state declared for checkpoints."""

    def checkpoint_state(self):
        return {"k": self.k}

    def restore_state(self, state):
        self.k = int(state["k"])


def _run(controller, path=None, resume=False, every=0.0, X0=None, **kw):
    X0 = np.array([[0.0], [1.0], [-2.0], [3.0], [0.5]]) if X0 is None else X0
    return run_closed_loop(_walk(), controller, X0, np.ones(len(X0), dtype=int), max_steps=200, seed=7,
                           time_steps=True, checkpoint=path, checkpoint_every=every, resume=resume, **kw)


def _same(a, b):
    for x, y in zip(a[:3], b[:3]):
        np.testing.assert_array_equal(x, y)
    assert a[3].keys() == b[3].keys()
    for i in a[3]:
        for name in ("t", "states", "controls", "disturbances", "modes"):
            np.testing.assert_array_equal(getattr(a[3][i], name), getattr(b[3][i], name))
        assert len(a[3][i].step_times) == len(b[3][i].step_times)


@pytest.mark.parametrize("stop_at", [1, 2, 7, 40])
def test_a_stochastic_batch_stopped_at_any_step_resumes_to_the_uninterrupted_runs(tmp_path, stop_at):
    whole = _run(Lean())
    assert whole[0].max() > 40  # the runs last past the stops
    path = tmp_path / "loop.npz"
    with pytest.raises(Stop):
        _run(Lean(stop_at), path)
    _same(_run(Lean(), path, resume=True), whole)


@pytest.mark.parametrize("cls", [DeclaredCounting, Counting])
@pytest.mark.parametrize("stop_at", [3, 25, 60])
def test_per_run_state_resumes_within_a_run_where_declared_and_between_runs_otherwise(tmp_path, cls, stop_at):
    whole = _run(cls())
    path = tmp_path / "loop.npz"
    with pytest.raises(Stop):
        _run(cls(stop_at), path)
    again = cls()
    _same(_run(again, path, resume=True), whole)
    done = sum(len(tr.step_times) for tr in whole[3].values())
    # the undeclared controller repeats the steps of the run it was stopped in; the declared one none
    repeated = again.calls - (done - (stop_at - 1))
    assert repeated == 0 if cls is DeclaredCounting else repeated >= 0


def test_a_finished_run_resumes_as_it_is_and_other_runs_are_refused(tmp_path):
    path = tmp_path / "loop.npz"
    whole = _run(Lean(), path)
    again = Lean()
    _same(_run(again, path, resume=True), whole)
    assert again.calls == 0
    with pytest.raises(SolutionFileError, match="x0"):
        _run(Lean(), path, resume=True, X0=np.array([[0.0], [1.0], [-2.0], [3.0], [0.25]]))
    with pytest.raises(SolutionFileError, match="seed"):
        run_closed_loop(_walk(), Lean(), np.zeros((5, 1)) + [[0.0], [1.0], [-2.0], [3.0], [0.5]], np.ones(5, int),
                        max_steps=200, seed=8, time_steps=True, checkpoint=path, resume=True)
    with pytest.raises(SolutionFileError, match="controller"):
        _run(DeclaredCounting(), path, resume=True)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(SolutionFileError, match="cannot be read"):
        _run(Lean(), path, resume=True)


def test_bad_checkpoint_arguments():
    with pytest.raises(ValueError, match="resume=True needs a checkpoint"):
        _run(Lean(), resume=True)
    with pytest.raises(ValueError, match="checkpoint_every"):
        _run(Lean(), "x.npz", every=-1.0)
    with pytest.raises(ValueError, match="does not exist"):
        _run(Lean(), "/no/such/folder/x.npz")


def test_lp_mpc_stopped_and_resumed_repeats_the_uninterrupted_run(tmp_path):
    from dcoc.models.vdp_linear import X0, vdp_linear_model
    from dcoc.mpc import lp_mpc

    m = vdp_linear_model()
    whole = lp_mpc(m, X0, 15)
    assert whole.exit_time > 30
    path, calls = tmp_path / "mpc.npz", [0]

    def plant(x, u, t):
        calls[0] += 1
        if calls[0] == 20:
            raise Stop
        return m.step(x, u, t)

    with pytest.raises(Stop):
        lp_mpc(m, X0, 15, plant=plant, checkpoint=path, checkpoint_every=0.0)
    again = lp_mpc(m, X0, 15, checkpoint=path, resume=True)
    assert again.exit_time == whole.exit_time
    np.testing.assert_allclose(again.states, whole.states, atol=1e-9)
    np.testing.assert_array_equal(again.lps_per_step, whole.lps_per_step)
    assert len(again.step_times) == len(whole.step_times)
    assert again.recovery_steps == whole.recovery_steps


def test_an_smpc_monte_carlo_resumed_times_every_step_once(tmp_path):
    from dcoc.models import smpc_example as S
    from dcoc.montecarlo import monte_carlo
    from dcoc.smpc import SMPCController

    def ctl():
        return SMPCController(S.linear_model(), S.chain(), 8, t_max=10.0, E=S.E, state_map=lambda x: (x[:2], x[2]))

    x0 = np.r_[S.X0, 0.0]  # the plant's state carries the time

    whole_ctl = ctl()
    whole = monte_carlo(S.plant(), whole_ctl, x0, S.W0, runs=6, seed=5, max_steps=40, record=6)
    path = tmp_path / "mc.npz"
    stopped = ctl()
    real = stopped.plant_control

    def stop_late(x, w, t):
        if len(stopped.records) == whole_ctl.timing()["steps"] // 2:
            raise Stop
        return real(x, w, t)

    stopped.plant_control = stop_late
    with pytest.raises(Stop):
        monte_carlo(S.plant(), stopped, x0, S.W0, runs=6, seed=5, max_steps=40, record=6, checkpoint=path,
                    checkpoint_every=0.0)
    again_ctl = ctl()
    again = monte_carlo(S.plant(), again_ctl, x0, S.W0, runs=6, seed=5, max_steps=40, record=6, checkpoint=path,
                        resume=True)
    np.testing.assert_array_equal(again.exit_times, whole.exit_times)
    for a, b in zip(again.trajectories, whole.trajectories):
        np.testing.assert_allclose(a.states, b.states, atol=1e-9)
    assert again_ctl.timing()["steps"] == whole_ctl.timing()["steps"]
    assert [r.program for r in again_ctl.records] == [r.program for r in whole_ctl.records]
