"""A quadratic-cost MPC baseline with do-mpc on a :class:`NonlinearDCOC` (the comparison of Section 3.4.2.1 with
the quadratic-cost MPC of its reference [80]): at every step do-mpc's MPC (IPOPT through CasADi, the same model
code as the programs) minimizes

    sum_{k < H} (x_k - x_ref)^T Q (x_k - x_ref) + u_k^T R u_k + (x_H - x_ref)^T Q (x_H - x_ref)

over the horizon H of the nonlinear model f (its B_abs |u| channel, a fuel count, is left out: it does not enter
the cost), with U as bounds and the rows of G as soft constraints (penalty ``soft_penalty`` on their violation, so
the MPC stays defined after a disturbance pushes x out). The model's time-varying parameters theta_t are do-mpc's
time-varying parameters. It is a controller of :mod:`dcoc.closed_loop` (one run at a time)."""

from __future__ import annotations

import warnings

import numpy as np

from ..closed_loop import StatefulController
from ..mathprog.nonlinear_model import NonlinearDCOC
from ..mathprog.quiet import c_stdout_silenced
from ..symbolic import _casadi
from ..validation import check_int, check_number

__all__ = ["QuadraticMPCController"]


def _do_mpc():
    """do-mpc, imported without its notes on optional features (ONNX, OPC UA, PyTorch) that this does not use."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        import do_mpc
    return do_mpc


class QuadraticMPCController(StatefulController):
    """do-mpc's MPC with the quadratic cost above. Q (n, n), R (p, p) : weights; horizon : H steps; x_ref : the
    set-point (default 0); soft_penalty : do-mpc's penalty on the violation of each row of G."""


    def __init__(self, model: NonlinearDCOC, Q, R, horizon: int, *, x_ref=None, soft_penalty: float = 1e4,
                 dt: float = 1.0, ipopt_options: dict | None = None):
        try:
            _do_mpc()
        except ImportError as exc:  # pragma: no cover - in the studies and test extras
            raise ImportError("the quadratic-cost MPC baseline needs do-mpc: pip install do-mpc") from exc
        if not isinstance(model, NonlinearDCOC):
            raise TypeError(f"model must be a NonlinearDCOC, got {type(model).__name__}")
        n, p = model.n, model.p
        self.Q, self.R = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
        if self.Q.shape != (n, n) or self.R.shape != (p, p):
            raise ValueError(f"Q must be ({n}, {n}) and R ({p}, {p}), got {self.Q.shape} and {self.R.shape}")
        self.horizon = check_int(horizon, "horizon", 1)
        check_number(soft_penalty, "soft_penalty", low=0.0, low_inclusive=False)
        self.model, self.soft_penalty, self.dt = model, float(soft_penalty), float(dt)
        self.x_ref = np.zeros(n) if x_ref is None else np.asarray(x_ref, dtype=float).reshape(n)
        self.ipopt_options = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, **(ipopt_options or {})}
        self._mpc = None
        self.solve_failures = 0

    def _build(self, t0: int):
        do_mpc = _do_mpc()
        ca = _casadi()
        m = self.model
        dm = do_mpc.model.Model("discrete")
        x = dm.set_variable("_x", "x", shape=(m.n, 1))
        u = dm.set_variable("_u", "u", shape=(m.p, 1))
        theta = dm.set_variable("_tvp", "theta", shape=(max(m.n_theta, 1), 1))
        F = m.casadi_function()
        dm.set_rhs("x", F(x, u, theta[:m.n_theta] if m.n_theta else ca.DM.zeros(0, 1)))
        dm.setup()
        mpc = do_mpc.controller.MPC(dm)
        mpc.settings.n_horizon = self.horizon
        mpc.settings.t_step = self.dt
        mpc.settings.store_full_solution = False
        mpc.settings.store_lagr_multiplier = False
        mpc.settings.nlpsol_opts = self.ipopt_options
        e = x - ca.DM(self.x_ref)
        cost = ca.mtimes([e.T, ca.DM(self.Q), e])
        mpc.set_objective(lterm=cost + ca.mtimes([u.T, ca.DM(self.R), u]), mterm=cost)
        lo, hi = m.control_box(0)
        mpc.bounds["lower", "_u", "u"] = np.where(np.isfinite(lo), lo, -1e20)
        mpc.bounds["upper", "_u", "u"] = np.where(np.isfinite(hi), hi, 1e20)
        C, b = m.membership_rows(0)
        mpc.set_nl_cons("G", ca.mtimes(ca.DM(C), x) - ca.DM(b), ub=0.0, soft_constraint=True,
                        penalty_term_cons=self.soft_penalty)
        template = mpc.get_tvp_template()

        def tvp(t_now):
            k0 = int(round(float(np.ravel(t_now)[0]) / self.dt))
            for k in range(self.horizon + 1):
                template["_tvp", k, "theta"] = m.parameters(k0 + k) if m.n_theta else 0.0
            return template

        mpc.set_tvp_fun(tvp)
        with c_stdout_silenced(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # do-mpc's notes on CasADi's NumPy conversions
            mpc.setup()
        self._mpc = mpc

    def reset(self, x0=None, w0=None, t0: int = 0) -> None:
        self._mpc = None
        self.solve_failures = 0

    def checkpoint_state(self) -> dict:
        """The run's state for a closed-loop checkpoint: the failure count (a resumed run builds do-mpc's model and
        its initial guess afresh, at the state it resumes from)."""
        return {"solve_failures": self.solve_failures}

    def restore_state(self, state: dict) -> None:
        self._mpc = None
        self.solve_failures = int(state["solve_failures"])

    def control(self, x, t: int) -> np.ndarray:
        if self._mpc is None:
            self._build(t)
            self._mpc.x0 = np.asarray(x, dtype=float)
            self._mpc.set_initial_guess()
        self._mpc.t0 = t * self.dt
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            u = np.asarray(self._mpc.make_step(np.asarray(x, dtype=float).reshape(-1, 1)), dtype=float).reshape(-1)
        if not self._mpc.solver_stats.get("success", True):
            self.solve_failures += 1
        # do-mpc's history appends a row per step to whole arrays (np.append: a year of 63,072 steps copies them
        # quadratically often, about 16 TB); the closed loop records the run, so it is emptied after each step
        self._mpc.data.init_storage()
        lo, hi = self.model.control_box(t)
        return np.clip(u, lo, hi)

