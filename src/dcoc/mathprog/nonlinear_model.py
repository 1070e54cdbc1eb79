"""Nonlinear DCOC models for mathematical programming, Section 3.2.2: x_{t+1} = f(x_t, u_t, theta_t) with
polyhedral G_t and U_t (3.1)-(3.2), and their linearization into the :class:`LinearDCOC` of the LP-based MPC.

The model function is written once against :mod:`dcoc.symbolic`, ``f(x, u, theta, ops)``: with ``ops = NUMPY`` it
simulates, with ``ops = CASADI`` it is the symbolic expression of the programs (3.16)-(3.17) and of the Jacobians.
theta_t = ``parameters(t)`` carries what varies in time (e.g. Sun and Moon positions); empty by default.

Linearization (Section 3.4.2): A_t = df/dx, B_t = df/du at a reference (x_ref,t, u_ref,t) by CasADi's automatic
differentiation, d_t = f(x_ref,t, u_ref,t) - A_t x_ref,t - B_t u_ref,t, so that the linear model is exact at the
reference.
"""

from __future__ import annotations

import numpy as np

from ..symbolic import CASADI, NUMPY, _casadi
from .linear_model import LinearDCOC
from .model_base import ConstrainedModel

__all__ = ["NonlinearDCOC", "linearize"]


class NonlinearDCOC(ConstrainedModel):
    """The open-loop nonlinear DCOC problem (3.5).

    f : f(x, u, theta, ops) -> x_{t+1}, written against :mod:`dcoc.symbolic` (x, u indexable; returns
        ``ops.vector``).
    n, p : state and control dimensions.
    G, U : Box, Polytope, (C, b) or callables t -> (C, b), as for :class:`LinearDCOC`.
    parameters : optional callable t -> 1-D array theta_t (the same length at every t).
    B_abs : optional (n, p) array: x_{t+1} = f(x_t, u_t, theta_t) + B_abs |u_t| (elementwise |u|, e.g. the
        accumulated Delta v (3.26)). The programs carry it as zeta_t >= |u_t| (3.32)-(3.34), which keeps them
        smooth; f is then the smooth rest of the dynamics.
    scale, feasibility_tol, integer_controls : as for :class:`LinearDCOC`.
    """

    def __init__(self, f, n: int, p: int, G, U, *, parameters=None, B_abs=None, scale=None,
                 feasibility_tol: float = 1e-6, integer_controls=False, name: str = "nonlinear DCOC"):
        from ..validation import check_int

        if not callable(f):
            raise TypeError("f must be a callable f(x, u, theta, ops) -> x_{t+1}")
        n, p = check_int(n, "n", 1), check_int(p, "p", 1)
        if parameters is not None and not callable(parameters):
            raise TypeError("parameters must be a callable t -> 1-D array theta_t, or None")
        self._f = f
        self._parameters = parameters
        self.B_abs = None
        if B_abs is not None:
            self.B_abs = np.asarray(B_abs, dtype=float)
            if self.B_abs.shape != (n, p) or not np.isfinite(self.B_abs).all():
                raise ValueError(f"B_abs must be a finite ({n}, {p}) array, got shape {self.B_abs.shape}")
        theta0 = self.parameters(0)
        self.n_theta = theta0.size
        self._init_sets(n, p, G, U, scale, feasibility_tol, integer_controls, name)
        y = np.asarray(f(np.zeros(n) + self.normalized_center(), np.zeros(p), theta0, NUMPY), dtype=float)
        if y.shape != (n,):
            raise ValueError(f"f must return x_{{t+1}} of shape ({n},), got shape {y.shape}")
        self._casadi_fn = None

    def normalized_center(self) -> np.ndarray:
        """The state that maps onto the centre of the normalized box (a test point inside the ranges)."""
        return self.denormalize(np.full(self.n, 0.5))

    def parameters(self, t: int) -> np.ndarray:
        if self._parameters is None:
            return np.zeros(0)
        theta = np.asarray(self._parameters(t), dtype=float).reshape(-1)
        if not np.isfinite(theta).all():
            raise ValueError(f"{self.name}: parameters({t}) is not finite")
        return theta

    def step(self, x, u, t: int) -> np.ndarray:
        """x_{t+1} in the caller's units (NumPy)."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float).reshape(self.p)
        y = np.asarray(self._f(x, u, self.parameters(t), NUMPY), dtype=float)
        if self.B_abs is not None:
            y = y + self.B_abs @ np.abs(u)
        if not np.isfinite(y).all():
            raise FloatingPointError(f"{self.name}: f returned a non-finite state at t = {t} from x = {x.tolist()}")
        return y

    def casadi_function(self):
        """The CasADi Function F(x, u, theta) -> f(x, u, theta) of the same model code (SX, built once; without
        the B_abs |u| term)."""
        if self._casadi_fn is None:
            ca = _casadi()
            x, u, th = ca.SX.sym("x", self.n), ca.SX.sym("u", self.p), ca.SX.sym("theta", self.n_theta)
            y = self._f(x, u, th, CASADI)
            self._casadi_fn = ca.Function("f", [x, u, th], [y], ["x", "u", "theta"], ["x_next"])
            jac = ca.Function("f_jacobians", [x, u, th], [ca.jacobian(y, x), ca.jacobian(y, u)])
            self._jacobian_fn = jac
        return self._casadi_fn

    def jacobians(self, x, u, t: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(df/dx, df/du) at (x, u, theta_t) by automatic differentiation (f without the B_abs |u| term)."""
        self.casadi_function()
        A, B = self._jacobian_fn(np.asarray(x, float), np.asarray(u, float).reshape(self.p), self.parameters(t))
        return np.array(A, dtype=float), np.array(B, dtype=float).reshape(self.n, self.p)

    def __repr__(self) -> str:
        return f"NonlinearDCOC({self.name!r}, n={self.n}, p={self.p})"


def linearize(model: NonlinearDCOC, x_ref, u_ref=None, *, G=None, U=None, scale=None,
              constant_jacobians: bool = False, name: str | None = None) -> LinearDCOC:
    """The linear model x_{t+1} = A_t x_t + B_t u_t + d_t of ``model`` about the reference (x_ref, u_ref), exact
    there. x_ref, u_ref : arrays (constant reference: A, B, d constant) or callables t -> array (a reference
    trajectory such as the GEO orbit: A_t, B_t, d_t computed per t and cached). G, U, scale default to the model's;
    the model's B_abs |u| term stays the linear model's B_abs (zeta_t >= |u_t|, (3.33)).
    constant_jacobians : A and B from t = 0 at every t, d_t = f(x_ref,t, u_ref,t, theta_t) - A x_ref,t - B u_ref,t
    still per t (a time-varying disturbance on constant dynamics: what a kept LP model needs)."""
    p = model.p
    u_ref = np.zeros(p) if u_ref is None else u_ref
    time_varying = callable(x_ref) or callable(u_ref) or model.n_theta > 0
    xr = x_ref if callable(x_ref) else (lambda t, v=np.asarray(x_ref, float): v)
    ur = u_ref if callable(u_ref) else (lambda t, v=np.asarray(u_ref, float): v)
    cache: dict[int, tuple] = {}

    def data(t):
        key = int(t) if time_varying else 0
        out = cache.get(key)
        if out is None:
            x, u = np.asarray(xr(key), float).reshape(model.n), np.asarray(ur(key), float).reshape(p)
            A, B = data(0)[:2] if constant_jacobians and key != 0 else model.jacobians(x, u, key)
            d = model.step(x, u, key) - A @ x - B @ u
            if model.B_abs is not None:
                d = d - model.B_abs @ np.abs(u)
            out = (A, B, d)
            if len(cache) < 200_000:
                cache[key] = out
        return out

    if time_varying and constant_jacobians:
        A, B = data(0)[:2]
        d = (lambda t: data(t)[2])
    elif time_varying:
        A, B, d = (lambda t: data(t)[0]), (lambda t: data(t)[1]), (lambda t: data(t)[2])
    else:
        A, B, d = data(0)
    Gs = G if G is not None else (model._G(0) if model._G_constant else model._G)
    Us = U if U is not None else (model._U(0) if model._U_constant else model._U)
    sc = scale if scale is not None else (model.denormalize(np.zeros(model.n)), model.denormalize(np.ones(model.n)))
    return LinearDCOC(A, B, Gs, Us, d, B_abs=model.B_abs, scale=sc, feasibility_tol=model.feasibility_tol,
                      integer_controls=model.integer_mask, name=name or f"{model.name} (linearized)")

