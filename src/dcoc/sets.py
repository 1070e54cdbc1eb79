"""Constraint sets G and control sets U.

G is the set the state must stay in (Section 2.1); outside G the value is 0, (2.25).
U is the set of admissible controls; dynamic programming works on a finite U (Theorem 2.5, case 1),
so a box of controls is discretized before it is used.
"""

from __future__ import annotations

import itertools
from typing import Callable, Sequence

import numpy as np

__all__ = [
    "Box",
    "Polytope",
    "Predicate",
    "FiniteControls",
    "BoxControls",
    "control_product",
    "as_constraint_set",
    "polytope_form",
]


def _float_vector(value, name: str, allow_inf: bool = False) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a 1-D array of numbers, got {type(value).__name__}") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got an array of shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN")
    if not allow_inf and not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def _check_points(x: np.ndarray, n: int, what: str = "x") -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != n:
        raise ValueError(f"{what} must have shape (..., {n}), got {x.shape}")
    return x


class ConstraintSet:
    """Base class of state constraint sets G. Subclasses implement ``contains``."""

    ndim: int

    def contains(self, x) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __contains__(self, x) -> bool:
        return bool(np.all(self.contains(x)))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """An axis-aligned box that contains the set (entries may be infinite)."""
        return np.full(self.ndim, -np.inf), np.full(self.ndim, np.inf)

    def describe(self) -> dict:
        return {"type": type(self).__name__, "ndim": self.ndim}


class Box(ConstraintSet):
    """Axis-aligned box {x : lower <= x <= upper}; infinite bounds leave an axis unconstrained.

    ``atol`` widens the box by a feasibility tolerance (default 0: exact comparison).
    """

    def __init__(self, lower, upper, atol: float = 0.0):
        lo = _float_vector(lower, "lower", allow_inf=True)
        hi = _float_vector(upper, "upper", allow_inf=True)
        if lo.shape != hi.shape:
            raise ValueError(f"lower and upper must have the same shape, got {lo.shape} and {hi.shape}")
        bad = np.nonzero(lo > hi)[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"lower bound above upper bound on axis {i}: lower[{i}]={lo[i]} > upper[{i}]={hi[i]}")
        if np.any(lo == np.inf) or np.any(hi == -np.inf):
            raise ValueError("the box is empty: a lower bound of +inf or an upper bound of -inf")
        if not (np.isfinite(atol) and atol >= 0):
            raise ValueError(f"atol must be a finite number >= 0, got {atol}")
        self.lower, self.upper, self.atol = lo, hi, float(atol)
        self.ndim = lo.size

    def contains(self, x) -> np.ndarray:
        x = _check_points(x, self.ndim)
        return np.all((x >= self.lower - self.atol) & (x <= self.upper + self.atol), axis=-1)

    def bounds(self):
        return self.lower.copy(), self.upper.copy()

    def describe(self) -> dict:
        return {"type": "Box", "lower": self.lower.tolist(), "upper": self.upper.tolist(), "atol": self.atol}

    def __repr__(self) -> str:
        return f"Box(lower={self.lower.tolist()}, upper={self.upper.tolist()})"


class Polytope(ConstraintSet):
    """Polytope {x : C x <= b + atol}."""

    def __init__(self, C, b, atol: float = 0.0):
        C = np.asarray(C, dtype=float)
        if C.ndim != 2 or C.shape[0] == 0 or C.shape[1] == 0:
            raise ValueError(f"C must be a non-empty 2-D array (m, n), got shape {C.shape}")
        b = _float_vector(b, "b", allow_inf=True)
        if b.shape != (C.shape[0],):
            raise ValueError(f"b must have shape ({C.shape[0]},) to match C {C.shape}, got {b.shape}")
        if not np.isfinite(C).all():
            raise ValueError("C must be finite")
        if not (np.isfinite(atol) and atol >= 0):
            raise ValueError(f"atol must be a finite number >= 0, got {atol}")
        self.C, self.b, self.atol = C, b, float(atol)
        self.ndim = C.shape[1]
        self._check_nonempty()

    def _check_nonempty(self) -> None:
        from scipy.optimize import linprog

        res = linprog(np.zeros(self.ndim), A_ub=self.C, b_ub=np.minimum(self.b, 1e300) + self.atol,
                      bounds=[(None, None)] * self.ndim, method="highs")
        if res.status == 2:
            raise ValueError("the polytope {x : C x <= b} is empty")

    def contains(self, x) -> np.ndarray:
        x = _check_points(x, self.ndim)
        return np.all(x @ self.C.T <= self.b + self.atol, axis=-1)

    def bounds(self):
        """Bounding box read off rows of C that bound a single coordinate (others give +-inf)."""
        lo, hi = np.full(self.ndim, -np.inf), np.full(self.ndim, np.inf)
        for row, bi in zip(self.C, self.b):
            nz = np.nonzero(row)[0]
            if nz.size == 1:
                i = nz[0]
                if row[i] > 0:
                    hi[i] = min(hi[i], bi / row[i])
                else:
                    lo[i] = max(lo[i], bi / row[i])
        return lo, hi

    def describe(self) -> dict:
        return {"type": "Polytope", "C": self.C.tolist(), "b": self.b.tolist(), "atol": self.atol}


class Predicate(ConstraintSet):
    """G given by a vectorized predicate ``fn(x) -> bool array of shape x.shape[:-1]``.

    ``jit_fn``, optional: the same test compiled with numba for one state (1-D array -> bool); it lets compiled
    kernels use this set, and it is checked against ``fn`` on probe points."""

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], ndim: int, bounds=None, name: str | None = None,
                 jit_fn=None):
        if not callable(fn):
            raise TypeError(f"fn must be callable, got {type(fn).__name__}")
        if not (isinstance(ndim, (int, np.integer)) and ndim >= 1):
            raise ValueError(f"ndim must be a positive integer, got {ndim!r}")
        self.fn, self.ndim, self.name = fn, int(ndim), name or getattr(fn, "__name__", "predicate")
        self._bounds = None
        if bounds is not None:
            self._bounds = Box(*bounds)
            if self._bounds.ndim != self.ndim:
                raise ValueError(f"bounds must have {self.ndim} entries per side")
        probe = np.zeros((2, self.ndim))
        out = np.asarray(fn(probe))
        if out.shape != (2,):
            raise ValueError(f"fn must return one boolean per point: for x of shape (2, {self.ndim}) "
                             f"it returned shape {out.shape}")
        self.jit_fn = jit_fn
        if jit_fn is not None:
            pts = np.random.default_rng(0).normal(size=(16, self.ndim))
            if self._bounds is not None:
                lo, hi = np.nan_to_num(self._bounds.lower, neginf=-1.0), np.nan_to_num(self._bounds.upper, posinf=1.0)
                pts = lo + (hi - lo) * np.random.default_rng(0).random((16, self.ndim))
            ref = np.asarray(fn(pts), dtype=bool)
            got = np.array([bool(jit_fn(np.ascontiguousarray(p))) for p in pts])
            if not np.array_equal(ref, got):
                raise ValueError("jit_fn disagrees with fn on probe points")

    def contains(self, x) -> np.ndarray:
        x = _check_points(x, self.ndim)
        raw = np.asarray(self.fn(x))
        if raw.dtype.kind == "f" and np.isnan(raw).any():
            raise ValueError("the predicate of G returned NaN: it must return True or False for every state")
        out = raw.astype(bool)
        if out.shape != x.shape[:-1]:
            raise ValueError(f"the predicate returned shape {out.shape}, expected {x.shape[:-1]}")
        return out

    def bounds(self):
        return self._bounds.bounds() if self._bounds is not None else super().bounds()

    def describe(self) -> dict:
        return {"type": "Predicate", "name": self.name, "ndim": self.ndim}


def as_constraint_set(G) -> ConstraintSet:
    if isinstance(G, ConstraintSet):
        return G
    raise TypeError(f"G must be a Box, Polytope or Predicate, got {type(G).__name__}")


class FiniteControls:
    """A finite control set U = {u_1, ..., u_m}, an array of shape (m, p).

    The order is kept; greedy policies break ties by the smallest 2-norm (Remark 2.2), then by this order.
    """

    def __init__(self, points):
        try:
            pts = np.asarray(points, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError("U must be an array of control vectors, shape (m, p)") from exc
        if pts.ndim == 1:
            pts = pts.reshape(-1, 1)
        if pts.ndim != 2:
            raise ValueError(f"U must have shape (m, p), got {pts.shape}")
        if pts.shape[0] == 0 or pts.shape[1] == 0:
            raise ValueError("U must contain at least one control of dimension at least 1")
        if not np.isfinite(pts).all():
            raise ValueError("U must contain finite controls only")
        self.points = pts
        self.ndim = pts.shape[1]

    def __len__(self) -> int:
        return self.points.shape[0]

    @property
    def norms(self) -> np.ndarray:
        return np.linalg.norm(self.points, axis=1)

    def describe(self) -> dict:
        return {"type": "FiniteControls", "points": self.points.tolist()}

    def __repr__(self) -> str:
        return f"FiniteControls({len(self)} controls of dimension {self.ndim})"


def control_product(*axes: Sequence[float]) -> FiniteControls:
    """Cartesian product of 1-D control grids, first axis slowest."""
    if not axes:
        raise ValueError("control_product needs at least one axis")
    arrays = [_float_vector(a, f"axis {i}") for i, a in enumerate(axes)]
    return FiniteControls(np.array(list(itertools.product(*arrays)), dtype=float))


class BoxControls(FiniteControls):
    """A box of controls {lower <= u <= upper}, discretized for DP by ``num`` points per axis (gd of (2.69))."""

    def __init__(self, lower, upper, num):
        box = Box(lower, upper)
        if not (np.isfinite(box.lower).all() and np.isfinite(box.upper).all()):
            raise ValueError("BoxControls needs finite bounds")
        num = np.broadcast_to(np.asarray(num), box.lower.shape)
        if num.dtype.kind not in "iuf" or not np.all(np.isfinite(num)) or not np.all(num >= 1) \
                or not np.all(num == np.floor(num)):
            raise ValueError(f"num must be positive integers, got {num}")
        self.box = box
        axes = [np.linspace(lo, hi, int(q)) if q > 1 else np.array([lo]) for lo, hi, q in
                zip(box.lower, box.upper, num)]
        super().__init__(np.array(list(itertools.product(*axes)), dtype=float))

    def describe(self) -> dict:
        d = super().describe()
        d.update(type="BoxControls", lower=self.box.lower.tolist(), upper=self.box.upper.tolist())
        return d


def as_controls(U) -> FiniteControls:
    if isinstance(U, FiniteControls):
        return U
    if isinstance(U, Box):
        raise TypeError("a Box of controls must be discretized for DP: use BoxControls(lower, upper, num)")
    return FiniteControls(U)


def polytope_form(G) -> tuple[np.ndarray, np.ndarray]:
    """(C, b) with G = {x : C x <= b}; a Box keeps only its finite bounds."""
    if isinstance(G, Polytope):
        return G.C, G.b + G.atol
    if isinstance(G, Box):
        n = G.ndim
        rows, rhs = [], []
        for i in range(n):
            if np.isfinite(G.upper[i]):
                r = np.zeros(n)
                r[i] = 1.0
                rows.append(r)
                rhs.append(G.upper[i] + G.atol)
            if np.isfinite(G.lower[i]):
                r = np.zeros(n)
                r[i] = -1.0
                rows.append(r)
                rhs.append(-G.lower[i] + G.atol)
        if not rows:
            return np.zeros((1, n)), np.ones(1)
        return np.array(rows), np.array(rhs)
    raise TypeError(f"no polytope form for {type(G).__name__}")


def is_time_varying(S) -> bool:
    """A callable of t (not a Box or Polytope)."""
    return callable(S) and not isinstance(S, (Box, Polytope))


def halfspaces(S, n: int, name: str):
    """(C, b) from a Box, Polytope or (C, b) pair, as a callable of t; a callable of t is kept as such."""
    if is_time_varying(S):
        return S
    if isinstance(S, (Box, Polytope)):
        if S.ndim != n:
            raise ValueError(f"{name} has dimension {S.ndim}, expected {n}")
        C, b = polytope_form(S)
    else:
        try:
            C, b = S
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a Box, a Polytope, a pair (C, b) or a callable t -> (C, b), "
                            f"got {type(S).__name__}") from None
    C, b = np.atleast_2d(np.asarray(C, dtype=float)), np.asarray(b, dtype=float).reshape(-1)
    if C.shape[1] != n:
        raise ValueError(f"{name}: C must have {n} columns, got shape {C.shape}")
    if b.shape[0] != C.shape[0]:
        raise ValueError(f"{name}: b must have one entry per row of C ({C.shape[0]}), got {b.shape[0]}")
    if not (np.isfinite(C).all() and np.isfinite(b).all()):
        raise ValueError(f"{name}: C and b must be finite")
    return (lambda t, C=C, b=b: (C, b))
