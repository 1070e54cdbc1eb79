"""What every backend shares and what the algorithms hand to the kernels: the corner offsets of a grid cell, the
interpolation method codes and the gain-rule state of a value-iteration sweep. Plain NumPy, no compiler."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["METHOD_LINEAR", "METHOD_NEAREST", "METHOD_CUBIC", "GAIN_CONSTANT", "GAIN_ADAPTIVE", "GAIN_DAMPED",
           "GainState", "GridArrays", "corner_offsets"]

METHOD_LINEAR, METHOD_NEAREST, METHOD_CUBIC = 0, 1, 2
GAIN_CONSTANT, GAIN_ADAPTIVE, GAIN_DAMPED = 0, 1, 2


def block_shape(shape, block: int) -> list:
    """The shape of :func:`block_maxima`'s result: ceil(q / block) nodes along every axis but the last."""
    return [-(-int(q) // block) for q in shape[:-1]] + [int(q) for q in shape[-1:]]


def block_maxima(maxima: np.ndarray, shape, block: int) -> np.ndarray:
    """The largest of ``maxima`` (flat over ``shape``: cell maxima along every axis but the last,
    :func:`dcoc.kernels.base_trajectory.cell_maxima`) over blocks of ``block`` cells along every axis but the last,
    flat over :func:`block_shape`; ``block`` = 1 gives ``maxima`` itself."""
    A = np.asarray(maxima).reshape(shape)
    if block > 1:
        for i in range(len(shape) - 1):
            A = np.maximum.reduceat(A, np.arange(0, shape[i], block), axis=i)
    return np.ascontiguousarray(A).reshape(-1)


def line_axis(ndim: int, axis: int) -> int:
    """The axis of a level's bound kept per node (not over blocks): the last state besides the stage ``axis``
    (-1 where there is none)."""
    return ndim - 1 if axis != ndim - 1 else ndim - 2


def block_strides(shape, axis: int, block: int) -> np.ndarray:
    """The strides (in entries) over one level of state ``axis`` of its bound over blocks of ``block`` cells
    (:func:`block_shape`), flat, C order; 0 for ``axis`` itself."""
    full = list(block_shape([q for i, q in enumerate(shape) if i != axis], block))
    full.insert(axis, 1)
    return slice_strides(full, axis)


def slice_strides(shape, axis: int) -> np.ndarray:
    """The strides (in entries) of the other axes over one level of state ``axis`` stored flat, C order; 0 for
    ``axis`` itself."""
    others = [i for i in range(len(shape)) if i != axis]
    out = np.zeros(len(shape), dtype=np.int64)
    out[others] = [int(np.prod([shape[j] for j in others[k + 1:]])) for k in range(len(others))]
    return out


def corner_offsets(strides: np.ndarray, shape) -> np.ndarray:
    """Flat-index offsets of the 2^d cell corners; bit i of the corner number selects the upper node on axis i.

    Axes with a single point get offset 0 (their fraction is always 0)."""
    d = len(strides)
    off = np.zeros(2 ** d, dtype=np.int64)
    for c in range(2 ** d):
        for i in range(d):
            if (c >> i) & 1 and shape[i] > 1:
                off[c] += strides[i]
    return off


@dataclass
class GainState:
    """The per-state gains of a sweep and the rule that updates them (made by :class:`dcoc.dp.GainRule`).

    With e = (T V)(x) - V(x) the error of (2.24) / (4.34) at a state and k its gain:

    - ``GAIN_CONSTANT``: V += k e ((2.25), (4.35));
    - ``GAIN_ADAPTIVE``: V += k e, then k = clip(k + delta e, kmin, kmax) ((2.37), (4.48));
    - ``GAIN_DAMPED``: first k = k + delta e where e_prev e >= 0 and k = zeta k where e_prev e < 0 (clipped), then
      V += k e ((4.49); e_prev is the error of the state's previous sweep, 0 before the first).

    ``K`` holds one gain per state, or, under ``GAIN_CONSTANT`` only, one gain for every state (a uniform gain reads
    no per-state array: 8 bytes a state less per sweep, and no array of the grid's size at all).
    """

    K: np.ndarray
    e_prev: np.ndarray
    mode: int = GAIN_CONSTANT
    delta: float = 0.0
    zeta: float = 1.0
    kmin: float = -np.inf
    kmax: float = np.inf

    def __post_init__(self):  # plain Python scalars: the compiled kernels see one signature
        self.mode, self.delta, self.zeta = int(self.mode), float(self.delta), float(self.zeta)
        self.kmin, self.kmax = float(self.kmin), float(self.kmax)

    @classmethod
    def unit(cls) -> "GainState":
        """k = 1 everywhere: the conventional iteration, and the Bellman backup."""
        return cls(np.ones(1), np.zeros(1))

    def require(self, size: int) -> None:
        """Refuse gains that the kernels would index past their end: the adaptive and damped rules update one gain
        (and one e_prev) per state."""
        if self.K.shape[0] not in (1, size) or (self.mode != GAIN_CONSTANT and self.K.shape[0] != size):
            raise ValueError(f"gain.K has {self.K.shape[0]} entries; expected {size} (one per state)"
                             + (" or 1 (a uniform constant gain)" if self.mode == GAIN_CONSTANT else ""))
        if self.mode == GAIN_DAMPED and self.e_prev.shape[0] != size:
            raise ValueError(f"gain.e_prev has {self.e_prev.shape[0]} entries; the damped rule needs {size}")


@dataclass(frozen=True)
class GridArrays:
    """A grid as flat arrays for the kernels: the axes concatenated (``starts``, ``lens``), strides, which axes are
    uniform and their spacing, and the corner offsets of a cell."""

    ndim: int
    axes: np.ndarray
    starts: np.ndarray
    lens: np.ndarray
    strides: np.ndarray
    uniform: np.ndarray
    spacing: np.ndarray
    offsets: np.ndarray

    @classmethod
    def from_grid(cls, grid) -> "GridArrays":
        lens = np.array(grid.shape, dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
        return cls(grid.ndim, np.concatenate(grid.axes).astype(np.float64), starts, lens,
                   grid.strides.astype(np.int64), grid.uniform.astype(np.bool_), grid.spacing.astype(np.float64),
                   corner_offsets(grid.strides, grid.shape))
