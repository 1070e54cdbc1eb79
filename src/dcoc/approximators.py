"""Function approximators for approximate DP (Section 2.4, Algorithm 2.1; Section 4.5.3, Algorithm 4.1), behind one
small interface:

- ``fit(X, y)``: fit to the training values (Algorithm 2.1, line 9);
- ``update(X, y)``: one incremental update on a mini-batch (Algorithm 4.1, line 11; ``fit`` where an
  approximator has no incremental form);
- ``predict(X) -> (N,)``: batched prediction (V = 0 outside G is the caller's rule (2.38), not the approximator's);
- ``prepare(X)``: called once with the whole training set before the first fit (input scaling); optional;
- ``weights(X) -> (M, N)``: the linear map from the training values to the predictions, where the approximator is
  linear in its data (Kriging with theta kept); it gives approximate VI's operator (:mod:`dcoc.dp.analysis`);
- ``record()``: the settings as plain data; ``state()`` / ``restore(state)``: the fitted parameters as arrays, so
  that a saved policy predicts bit-identically after loading.

Implementations, from well-kept libraries:

- :class:`Kriging`: SMT's ``KRG``, universal Kriging with a regression term and a correlation function. The
  dissertation used DACE with ``regpoly1`` (linear regression) and ``corrlin`` (the linear correlation
  prod_j max(0, 1 - theta_j |d_j|)). SMT offers the linear regression term but no linear correlation; the closest is
  ``abs_exp``, prod_j exp(-theta_j |d_j|), which agrees with corrlin to first order in |d| (both are continuous
  and not differentiable at d = 0, hence piecewise-linear-like interpolants). The default is that pair; the study
  measures what ``squar_exp`` changes. Hyperparameters: by default theta is fitted by maximum likelihood (SMT's
  TNC, seeded, ``n_start`` starts) at every fit, starting from the previous theta (``optimize="every"``, as
  DACE's dacefit with bounds does at each call); ``"first"`` fits it once, at the first fit to non-constant data
  (the likelihood of the constant V_0 = 1 does not depend on theta), and keeps it; ``"never"`` keeps theta0.
  On the VDP problem "every" converges where "first" does not (measured by the study ``vdp-adp``).
- :class:`DaceKriging`: the DACE toolbox's own form (dacefit / predictor), for the linear correlation corrlin that
  no library offers; written on SciPy's linear algebra, equal to :class:`Kriging` where both have a correlation
  (abs_exp, checked by a test). leo2 measures what corrlin changes.
- :class:`NeuralNetwork`: scikit-learn's ``MLPRegressor`` with logistic hidden layers and one linear output,
  trained by back-propagation with momentum (solver="sgd", plain momentum, constant learning rate) in mini-batches
  (``partial_fit``), as Algorithm 4.1. Inputs are scaled to [-1, 1] by the bounds of the first training set.
- :class:`GridInterpolant`: multilinear interpolation on a grid whose points are the training set (an exact
  interpolator: with it, Algorithm 2.1 is grid value iteration, which a test checks).
"""

from __future__ import annotations

import copy
import io
import warnings
from contextlib import redirect_stdout

import numpy as np

from .grid import Grid
from .interpolation import ValueFunction
from .sets import Box
from .validation import check_choice, check_int, check_number

__all__ = ["Approximator", "Kriging", "DaceKriging", "NeuralNetwork", "GridInterpolant", "from_record"]


def _xy(X, y=None, n: int | None = None):
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] == 0 or (n is not None and X.shape[1] != n):
        raise ValueError(f"X must be a non-empty array of shape (N, {n if n is not None else 'd'}), got {X.shape}")
    if not np.isfinite(X).all():
        raise ValueError("X must be finite")
    if y is None:
        return X
    y = np.asarray(y, dtype=float).reshape(-1)
    if y.shape != (X.shape[0],) or not np.isfinite(y).all():
        raise ValueError(f"y must be {X.shape[0]} finite values, got shape {y.shape}")
    return X, y


def _matern(D, theta, nu_sqrt, poly):
    L = nu_sqrt * D * theta
    return np.prod(poly(L), axis=-1) * np.exp(-L.sum(axis=-1))


# SMT's correlations r(|d|, theta) at absolute differences D (..., d) of normalized inputs, as its kernels define
# them (smt.kernels): the fast predictor of Kriging evaluates these; pow_exp (one more parameter) goes through SMT.
# Their order is the code of the compiled predictor (dcoc.kernels.point_source.kriging_value)
_SMT_CORRELATIONS = {
    "abs_exp": lambda D, theta: np.exp(-D @ theta),
    "squar_exp": lambda D, theta: np.exp(-(D * D) @ theta),
    "matern32": lambda D, theta: _matern(D, theta, np.sqrt(3.0), lambda L: 1.0 + L),
    "matern52": lambda D, theta: _matern(D, theta, np.sqrt(5.0), lambda L: 1.0 + L + L * L / 3.0),
}


class Approximator:
    """The interface (see the module docstring). Subclasses set ``kind`` and implement fit / predict / record /
    state / restore; ``update`` defaults to ``fit``."""

    kind = "approximator"

    def fit(self, X, y) -> None:
        raise NotImplementedError

    def update(self, X, y) -> None:
        self.fit(X, y)

    def prepare(self, X) -> None:
        """Called once with the whole training set before the first fit (nothing to do by default)."""

    def predict(self, X) -> np.ndarray:
        raise NotImplementedError

    def weights(self, X) -> np.ndarray:
        """(M, N): the linear map from the training values to the predictions at X, ``predict(X) = W @ y``, for an
        approximator that is linear in its data (Kriging with theta kept); others raise."""
        raise NotImplementedError(f"{type(self).__name__} is not linear in its training values")

    def record(self) -> dict:
        return {"kind": self.kind}

    def state(self) -> dict:
        raise NotImplementedError

    def restore(self, state: dict) -> None:
        raise NotImplementedError

    def copy(self) -> "Approximator":
        return copy.deepcopy(self)


class _KrigingBase(Approximator):
    """What both Kriging forms share: the fitted state is the training data and theta."""

    REGRESSIONS: tuple = ()
    CORRELATIONS: tuple = ()
    OPTIMIZE = ("first", "every", "never")

    def _settings(self, regression, correlation, optimize, theta0) -> None:
        check_choice(regression, "regression", self.REGRESSIONS)
        check_choice(correlation, "correlation", self.CORRELATIONS)
        check_choice(optimize, "optimize", self.OPTIMIZE)
        theta = np.atleast_1d(np.asarray(theta0, dtype=float))
        if theta.ndim != 1 or not np.all(np.isfinite(theta) & (theta > 0)):
            raise ValueError(f"theta0 must be a positive number or one per input, got {theta0!r}")
        self.regression, self.correlation, self.optimize, self.theta0 = regression, correlation, optimize, theta
        self.theta: np.ndarray | None = None
        self._searched = False
        self.X = self.y = None

    def state(self) -> dict:
        if self.X is None:
            raise RuntimeError("the Kriging model is not fitted yet")
        return {"X": self.X, "y": self.y, "theta": self.theta}

    def restore(self, state: dict) -> None:
        """Refit with the stored theta kept (no search): the same linear algebra, so the same predictions."""
        self.theta = np.asarray(state["theta"], dtype=float)
        self._searched = True
        keep, self.optimize = self.optimize, "never"
        try:
            self.X = None
            self.fit(state["X"], state["y"])
        finally:
            self.optimize = keep


class Kriging(_KrigingBase):
    """Universal Kriging (SMT ``KRG``): regression 'constant' | 'linear' | 'quadratic', correlation 'abs_exp' |
    'squar_exp' | 'matern32' | 'matern52' | 'pow_exp'; theta0 (one value or one per input), optimize 'first' |
    'every' | 'never', n_start and seed of the hyperparameter search, nugget."""

    kind = "kriging"
    REGRESSIONS = ("constant", "linear", "quadratic")
    CORRELATIONS = ("abs_exp", "squar_exp", "matern32", "matern52", "pow_exp")

    def __init__(self, regression: str = "linear", correlation: str = "abs_exp", theta0=1.0,
                 optimize: str = "every", n_start: int = 1, seed: int = 0, nugget: float = 1e-10):
        try:
            import smt  # noqa: F401
        except ImportError as e:  # pragma: no cover - the extra is installed by the test command
            raise ImportError("Kriging needs SMT: pip install 'dcoc[adp]'") from e
        self._settings(regression, correlation, optimize, theta0)
        self.n_start = check_int(n_start, "n_start", low=1)
        self.seed = check_int(seed, "seed", low=0)
        self.nugget = check_number(nugget, "nugget", low=0.0, low_inclusive=False)
        self._model = None

    def _krg(self, theta, search: bool):
        from smt.surrogate_models import KRG

        return KRG(poly=self.regression, corr=self.correlation, theta0=list(theta), print_global=False,
                   hyper_opt="TNC" if search else "NoOp", n_start=self.n_start, seed=self.seed, nugget=self.nugget)

    def fit(self, X, y) -> None:
        X, y = _xy(X, y, None if self.X is None else self.X.shape[1])
        d = X.shape[1]
        if self.theta0.size not in (1, d):
            raise ValueError(f"theta0 must be one value or {d} (one per input), got {self.theta0.size}")
        start = self.theta if self.theta is not None else np.broadcast_to(self.theta0, (d,))
        informative = np.ptp(y) > 0  # the likelihood of constant data does not depend on theta
        search = informative and (self.optimize == "every" or (self.optimize == "first" and not self._searched))
        model = self._krg(start, search)
        with warnings.catch_warnings(), redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            model.set_training_values(X, y)
            model.train()
        self.theta = np.asarray(model.optimal_theta, dtype=float).copy()
        self._searched = self._searched or search
        self.X, self.y, self._model = X.copy(), y.copy(), model
        self._fast = None
        if self.correlation in _SMT_CORRELATIONS and self.regression in ("constant", "linear"):
            par = model.optimal_par
            self._fast = (np.asarray(model.X_offset, float), np.asarray(model.X_scale, float),
                          (X - model.X_offset) / model.X_scale, float(np.ravel(model.y_mean)[0]),
                          float(np.ravel(model.y_std)[0]), np.ravel(par["beta"]), np.ravel(par["gamma"]))

    def predict(self, X) -> np.ndarray:
        if self._model is None:
            raise RuntimeError("the Kriging model is not fitted yet")
        X = _xy(X, n=self.X.shape[1])
        if self._fast is None:
            with redirect_stdout(io.StringIO()):
                return self._model.predict_values(X).reshape(-1)
        # SMT's predictor y_mean + y_std (f(x)' beta + r(x)' gamma), r the correlation of _SMT_CORRELATIONS in
        # SMT's normalized coordinates, evaluated here in blocks without SMT's per-call overhead (a test checks it
        # against predict_values); the compiled closed loop evaluates the same form per point (compiled_form)
        off, scale, Xn, ym, ys, beta, gamma = self._fast
        corr = _SMT_CORRELATIONS[self.correlation]
        Z = (X - off) / scale
        out = np.empty(Z.shape[0])
        for s in range(0, Z.shape[0], 2048):
            Zb = Z[s:s + 2048]
            r = corr(np.abs(Zb[:, None, :] - Xn[None, :, :]), self.theta)
            trend = beta[0] + (Zb @ beta[1:] if beta.size > 1 else 0.0)
            out[s:s + 2048] = ym + ys * (trend + r @ gamma)
        return out

    def compiled_form(self):
        """(gamma, P): the fitted predictor as the compiled closed loop evaluates it
        (:func:`dcoc.kernels.cpu.simulate_kriging_greedy`), P = (the training inputs in SMT's normalized coordinates,
        theta, offset, scale, beta, y mean, y std, the correlation's code); None where the fast predictor does not
        cover the model (see :meth:`predict`)."""
        if self._model is None or self._fast is None:
            return None
        off, scale, Xn, ym, ys, beta, gamma = self._fast
        return gamma, (Xn, self.theta, off, scale, beta, ym, ys, list(_SMT_CORRELATIONS).index(self.correlation))

    def weights(self, X) -> np.ndarray:
        """The universal-Kriging weights f(x)' B_beta + r(x)' B_gamma, the linear maps of SMT's fit from the data to
        beta and gamma (the predictor is linear in y for a kept theta: SMT's normalization of y cancels, as the
        regression holds the constant). As SMT computes them: R = C C' (its correlation, 1 + nugget on the
        diagonal), C^-1 F = Q G, B_beta = G^-1 Q' C^-1, B_gamma = C'^-1 (I - Q Q') C^-1, in SMT's normalized
        coordinates."""
        from scipy.linalg import cholesky, qr, solve_triangular

        if self._model is None:
            raise RuntimeError("the Kriging model is not fitted yet")
        if self._fast is None:
            raise NotImplementedError(f"weights for regression {self.regression!r} with correlation "
                                      f"{self.correlation!r}; available with {sorted(_SMT_CORRELATIONS)} and a "
                                      "constant or linear regression")
        X = _xy(X, n=self.X.shape[1])
        off, scale, Xn, *_ = self._fast
        corr = _SMT_CORRELATIONS[self.correlation]

        def regressors(Z):
            return np.hstack([np.ones((len(Z), 1)), Z]) if self.regression == "linear" else np.ones((len(Z), 1))

        R = corr(np.abs(Xn[:, None, :] - Xn[None, :, :]), self.theta)
        np.fill_diagonal(R, 1.0 + self.nugget)
        C = cholesky(R, lower=True)
        Cinv = solve_triangular(C, np.eye(len(Xn)), lower=True)
        Q, G = qr(Cinv @ regressors(Xn), mode="economic")
        B_beta = solve_triangular(G, Q.T @ Cinv)
        B_gamma = solve_triangular(C.T, Cinv - Q @ (Q.T @ Cinv), lower=False)
        Z = (X - off) / scale
        return regressors(Z) @ B_beta + corr(np.abs(Z[:, None, :] - Xn[None, :, :]), self.theta) @ B_gamma

    def record(self) -> dict:
        return {"kind": self.kind, "library": "smt.KRG", "regression": self.regression,
                "correlation": self.correlation, "theta0": self.theta0.tolist(), "optimize": self.optimize,
                "n_start": self.n_start, "seed": self.seed, "nugget": self.nugget,
                "theta": None if self.theta is None else self.theta.tolist()}

class DaceKriging(_KrigingBase):
    """Universal Kriging in the form of the DACE toolbox that the dissertation used (Section 2.6.2): ``dacefit`` /
    ``predictor`` with the regression ``"constant"`` | ``"linear"`` (regpoly0 / regpoly1) and the correlation
    ``"linear"`` (corrlin, r = prod_j max(0, 1 - theta_j |d_j|)) or ``"abs_exp"`` (correxp), on inputs and data
    normalized to mean 0 and standard deviation 1, with DACE's nugget (10 + m) eps on R.

    No well-kept Python library offers corrlin (SMT's ``KRG`` and scikit-learn's GPR have no linear correlation,
    scikit-learn no regression term), so this is written here on SciPy's Cholesky, QR and triangular solves; with
    ``"abs_exp"`` it is the same predictor as :class:`Kriging` (SMT), which a test checks. theta maximizes DACE's
    concentrated likelihood, i.e. minimizes sigma^2 det(R)^(1/m), within [``lower``, ``upper``] per input: DACE
    searches that box with its own pattern search (boxmin), this with SciPy's bounded Nelder-Mead on log theta:
    the first search from theta0 and two more starts (0.2 and 5 times it), a later one (``optimize="every"``)
    from the last theta, as dacefit starts from the theta it is given. ``optimize`` as for :class:`Kriging`."""

    kind = "dace_kriging"
    REGRESSIONS = ("constant", "linear")
    CORRELATIONS = ("linear", "abs_exp")

    def __init__(self, regression: str = "linear", correlation: str = "linear", theta0=1.0, lower: float = 1e-2,
                 upper: float = 20.0, optimize: str = "first"):
        self._settings(regression, correlation, optimize, theta0)
        self.lower = check_number(lower, "lower", low=0.0, low_inclusive=False)
        self.upper = check_number(upper, "upper", low=self.lower)
        if np.any(self.theta0 < self.lower) or np.any(self.theta0 > self.upper):
            raise ValueError(f"theta0 must lie in [lower, upper] = [{self.lower}, {self.upper}], got {theta0!r}")
        self._fitted = None

    def _corr(self, theta, A):
        """The correlation at the absolute differences A (..., d) of normalized inputs."""
        if self.correlation == "linear":
            return np.prod(np.maximum(0.0, 1.0 - A * theta), axis=-1)
        return np.exp(-(A @ theta))

    def _regressors(self, Z):
        return np.hstack([np.ones((Z.shape[0], 1)), Z]) if self.regression == "linear" else np.ones((Z.shape[0], 1))

    def _gls(self, Z, Y, theta, A=None, F=None):
        """DACE's fit for one theta: (objective sigma^2 det(R)^(1/m), beta, gamma), or (inf, None, None) where R is
        not positive definite; A, the absolute differences of the rows of Z, and F, their regressors, may be given
        (a theta search computes them once)."""
        from scipy.linalg import cholesky, qr, solve_triangular

        m = Z.shape[0]
        A = np.abs(Z[:, None, :] - Z[None, :, :]) if A is None else A
        R = self._corr(theta, A)
        R[np.diag_indices(m)] += (10 + m) * np.finfo(float).eps
        try:
            C = cholesky(R, lower=True, overwrite_a=True, check_finite=False)
        except np.linalg.LinAlgError:
            return np.inf, None, None
        Ft = solve_triangular(C, self._regressors(Z) if F is None else F, lower=True, check_finite=False)
        Q, G = qr(Ft, mode="economic")
        if np.min(np.abs(np.diag(G))) < 1e-10 * max(1.0, np.max(np.abs(np.diag(G)))):
            raise ValueError("the training inputs do not determine the regression term (too few distinct points)")
        Yt = solve_triangular(C, Y, lower=True)
        beta = solve_triangular(G, Q.T @ Yt)
        rho = Yt - Ft @ beta
        objective = float(rho @ rho) / m * float(np.prod(np.diag(C) ** (2.0 / m)))
        return objective, beta, solve_triangular(C.T, rho)

    def fit(self, X, y) -> None:
        from scipy.optimize import minimize

        X, y = _xy(X, y, None if self.X is None else self.X.shape[1])
        d = X.shape[1]
        if self.theta0.size not in (1, d):
            raise ValueError(f"theta0 must be one value or {d} (one per input), got {self.theta0.size}")
        mS, sS = X.mean(axis=0), X.std(axis=0, ddof=1) if X.shape[0] > 1 else np.ones(d)
        sS = np.where(sS > 0, sS, 1.0)
        mY, sY = float(y.mean()), float(y.std(ddof=1)) if y.size > 1 else 1.0
        sY = sY if sY > 0 else 1.0
        Z, Y = (X - mS) / sS, (y - mY) / sY
        start = self.theta if self.theta is not None else np.broadcast_to(self.theta0, (d,)).copy()
        search = np.ptp(y) > 0 and (self.optimize == "every" or (self.optimize == "first" and not self._searched))
        if search:
            box = [(np.log(self.lower), np.log(self.upper))] * d
            factors = (1.0,) if self._searched else (1.0, 0.2, 5.0)  # later searches: from the last theta
            starts = [np.clip(start * f, self.lower, self.upper) for f in factors]
            A, F = np.abs(Z[:, None, :] - Z[None, :, :]), self._regressors(Z)
            runs = [minimize(lambda lt: self._gls(Z, Y, np.exp(lt), A, F)[0], np.log(t0), method="Nelder-Mead",
                             bounds=box, options={"maxiter": 400 * d, "xatol": 1e-3, "fatol": 1e-12}) for t0 in starts]
            start = np.exp(min(runs, key=lambda r: r.fun).x)
            self._searched = True
        _, beta, gamma = self._gls(Z, Y, start)
        if beta is None:
            raise ValueError(f"the correlation matrix is not positive definite at theta = {start.tolist()}")
        self.theta = np.asarray(start, dtype=float)
        self.X, self.y = X.copy(), y.copy()
        self._fitted = (mS, sS, mY, sY, Z, beta, gamma)

    def predict(self, X) -> np.ndarray:
        if self._fitted is None:
            raise RuntimeError("the Kriging model is not fitted yet")
        X = _xy(X, n=self.X.shape[1])
        mS, sS, mY, sY, Zt, beta, gamma = self._fitted
        Z = (X - mS) / sS
        out = np.empty(Z.shape[0])
        for s in range(0, Z.shape[0], 2048):
            Zb = Z[s:s + 2048]
            r = self._corr(self.theta, np.abs(Zb[:, None, :] - Zt))
            out[s:s + 2048] = mY + sY * (self._regressors(Zb) @ beta + r @ gamma)
        return out

    def record(self) -> dict:
        return {"kind": self.kind, "library": "dcoc (DACE's dacefit / predictor)", "regression": self.regression,
                "correlation": self.correlation, "theta0": self.theta0.tolist(), "lower": self.lower,
                "upper": self.upper, "optimize": self.optimize,
                "theta": None if self.theta is None else self.theta.tolist()}


class NeuralNetwork(Approximator):
    """A feed-forward network (scikit-learn ``MLPRegressor``): ``hidden`` layer sizes with logistic activation, one
    linear output, back-propagation with ``momentum`` and ``learning_rate`` (lambda of Section 4.5.4) on
    mini-batches; ``epochs_per_fit`` passes of mini-batches of ``batch_size`` where :meth:`fit` is called on a
    whole set; ``seed`` fixes the initial weights."""

    kind = "neural_network"

    def __init__(self, hidden=(18, 12, 6), learning_rate: float = 5e-4, momentum: float = 0.85,
                 batch_size: int = 50, epochs_per_fit: int = 1, seed: int = 0):
        try:
            import sklearn  # noqa: F401
        except ImportError as e:  # pragma: no cover - the extra is installed by the test command
            raise ImportError("NeuralNetwork needs scikit-learn: pip install 'dcoc[adp]'") from e
        hidden = tuple(int(check_int(h, "hidden", low=1)) for h in np.atleast_1d(hidden))
        if not hidden:
            raise ValueError("hidden must name at least one hidden layer size")
        self.hidden = hidden
        self.learning_rate = check_number(learning_rate, "learning_rate", low=0.0, low_inclusive=False)
        self.momentum = check_number(momentum, "momentum", low=0.0)
        if self.momentum >= 1.0:
            raise ValueError(f"momentum must be in [0, 1), got {momentum}")
        self.batch_size = check_int(batch_size, "batch_size", low=1)
        self.epochs_per_fit = check_int(epochs_per_fit, "epochs_per_fit", low=1)
        self.seed = check_int(seed, "seed", low=0)
        self.lower = self.upper = None
        self._net = None

    def _network(self):
        from sklearn.neural_network import MLPRegressor

        return MLPRegressor(hidden_layer_sizes=self.hidden, activation="logistic", solver="sgd",
                            learning_rate="constant", learning_rate_init=self.learning_rate, momentum=self.momentum,
                            nesterovs_momentum=False, batch_size=self.batch_size, alpha=0.0, random_state=self.seed,
                            shuffle=False)

    def _scale(self, X):
        return 2.0 * (X - self.lower) / (self.upper - self.lower) - 1.0

    def prepare(self, X) -> None:
        """Scale the inputs by the bounds of the whole training set (else: of the first mini-batch seen)."""
        if self._net is None:
            X = _xy(X)
            self.lower, self.upper = X.min(axis=0), X.max(axis=0)
            self.upper = np.where(self.upper <= self.lower, self.lower + 1.0, self.upper)

    def update(self, X, y) -> None:
        X, y = _xy(X, y, None if self.lower is None else self.lower.size)
        if self._net is None:
            if self.lower is None:
                self.prepare(X)
            self._net = self._network()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._net.partial_fit(self._scale(X), y)

    def fit(self, X, y) -> None:
        X, y = _xy(X, y)
        for _ in range(self.epochs_per_fit):
            for s in range(0, X.shape[0], self.batch_size):
                self.update(X[s:s + self.batch_size], y[s:s + self.batch_size])

    def predict(self, X) -> np.ndarray:
        if self._net is None:
            return np.zeros(_xy(X).shape[0])  # V~_0 = 0 (Algorithm 4.1, line 3)
        X = _xy(X, n=self.lower.size)
        return self._net.predict(self._scale(X)).reshape(-1)

    def record(self) -> dict:
        return {"kind": self.kind, "library": "sklearn.MLPRegressor", "hidden": list(self.hidden),
                "activation": "logistic", "output": "linear", "learning_rate": self.learning_rate,
                "momentum": self.momentum, "batch_size": self.batch_size, "epochs_per_fit": self.epochs_per_fit,
                "seed": self.seed}

    def state(self) -> dict:
        if self._net is None:
            raise RuntimeError("the network is not trained yet")
        out = {"lower": self.lower, "upper": self.upper}
        for i, (W, b) in enumerate(zip(self._net.coefs_, self._net.intercepts_)):
            out[f"W{i}"], out[f"b{i}"] = W, b
        for i, v in enumerate(self._net._optimizer.velocities):  # the momentum terms, for an exact resume
            out[f"v{i}"] = v
        return out

    def restore(self, state: dict) -> None:
        self.lower, self.upper = np.asarray(state["lower"], float), np.asarray(state["upper"], float)
        layers = len([k for k in state if k.startswith("W")])
        net = self._network()
        sizes = [self.lower.size, *self.hidden, 1]
        if layers != len(sizes) - 1:
            raise ValueError(f"the stored network has {layers} layers, these settings {len(sizes) - 1}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            net.partial_fit(np.zeros((1, self.lower.size)), np.zeros(1))  # builds the structure
        for i in range(layers):
            W, b = np.asarray(state[f"W{i}"], float), np.asarray(state[f"b{i}"], float)
            if W.shape != (sizes[i], sizes[i + 1]) or b.shape != (sizes[i + 1],):
                raise ValueError(f"layer {i} has shape {W.shape}, expected {(sizes[i], sizes[i + 1])}")
            net.coefs_[i], net.intercepts_[i] = W.copy(), b.copy()
        vel = net._optimizer.velocities
        for i in range(len(vel)):
            if f"v{i}" in state:
                v = np.asarray(state[f"v{i}"], float)
                if v.shape != vel[i].shape:
                    raise ValueError(f"momentum term {i} has shape {v.shape}, expected {vel[i].shape}")
                vel[i] = v.copy()
            else:
                vel[i] = np.zeros_like(vel[i])
        net._optimizer.params = net.coefs_ + net.intercepts_
        self._net = net


class GridInterpolant(Approximator):
    """Multilinear interpolation of the values at the points of ``grid`` (training set = ``grid.points``, in
    that order), clamped at the grid's box: the interpolation of grid DP as an approximator."""

    kind = "grid_interpolant"

    def __init__(self, grid: Grid):
        if not isinstance(grid, Grid):
            raise TypeError(f"grid must be a dcoc.Grid, got {type(grid).__name__}")
        self.grid = grid
        self._vf = None
        self._box = Box(grid.lower, grid.upper)

    def fit(self, X, y) -> None:
        X, y = _xy(X, y, self.grid.ndim)
        if X.shape[0] != self.grid.size or not np.array_equal(X, self.grid.points()):
            raise ValueError("a GridInterpolant is fitted at exactly the grid's points, in the grid's order")
        self._vf = ValueFunction(self.grid, y, self._box, "linear", "clamp")

    def predict(self, X) -> np.ndarray:
        if self._vf is None:
            raise RuntimeError("the interpolant is not fitted yet")
        X = _xy(X, n=self.grid.ndim)
        return self._vf(np.clip(X, self.grid.lower, self.grid.upper))

    def record(self) -> dict:
        return {"kind": self.kind, "grid": self.grid.describe()}

    def state(self) -> dict:
        return {"values": np.asarray(self._vf.values, float)}

    def restore(self, state: dict) -> None:
        self.fit(self.grid.points(), state["values"])


def from_record(record: dict) -> Approximator:
    """A new, unfitted approximator with the settings of ``record`` (what :meth:`Approximator.record` wrote)."""
    kind = record.get("kind")
    if kind == Kriging.kind:
        return Kriging(record["regression"], record["correlation"], record["theta0"], record["optimize"],
                       record["n_start"], record["seed"], record["nugget"])
    if kind == DaceKriging.kind:
        return DaceKriging(record["regression"], record["correlation"], record["theta0"], record["lower"],
                           record["upper"], record["optimize"])
    if kind == NeuralNetwork.kind:
        return NeuralNetwork(tuple(record["hidden"]), record["learning_rate"], record["momentum"],
                             record["batch_size"], record["epochs_per_fit"], record["seed"])
    if kind == GridInterpolant.kind:
        return GridInterpolant(Grid(record["grid"]["axes"]))
    raise ValueError(f"unknown approximator kind {kind!r}")
