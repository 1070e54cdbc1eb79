"""Scenario trees of Section 5.2, Algorithm 5.1: the N + 1 most likely nodes of the disturbance tree from
(x0, w0, t0), expanded most-likely-first.

A tree is arrays, not objects: ``parent`` (-1 at the root), ``w`` (disturbance index of the node), ``depth``
(t^eta - t0), ``rho`` (the node probability (5.6)), ``is_leaf`` (the set S_N) and ``leaf_mass`` (for each node xi,
the sum of rho over the leaves whose scenarios contain xi: sum over K^xi_N of (5.12), the objective coefficient of
delta_xi in (5.27a) and (5.41a)). Node i + 1 is the node Algorithm 5.1 added in its iteration i; ties in rho go to
the candidate created first.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ..disturbances import MarkovChain
from ..validation import check_int

__all__ = ["ScenarioTree", "build_tree", "TreeCache"]


@dataclass(frozen=True)
class ScenarioTree:
    parent: np.ndarray
    w: np.ndarray
    depth: np.ndarray
    rho: np.ndarray
    is_leaf: np.ndarray
    leaf_mass: np.ndarray

    @property
    def N(self) -> int:
        return self.parent.size - 1

    @property
    def leaves(self) -> np.ndarray:
        return np.nonzero(self.is_leaf)[0]

    def path(self, leaf: int) -> np.ndarray:
        """H^eta_N of (5.11): the nodes from the root to ``leaf``."""
        out = [leaf]
        while self.parent[out[-1]] >= 0:
            out.append(self.parent[out[-1]])
        return np.array(out[::-1])

    def normalized(self) -> "ScenarioTree":
        """The same tree with leaf probabilities rho / sum over S_N of rho (Section 5.5.2) in ``leaf_mass``."""
        total = float(self.rho[self.is_leaf].sum())
        return ScenarioTree(self.parent, self.w, self.depth, self.rho, self.is_leaf, self.leaf_mass / total)


def build_tree(chain: MarkovChain, w0: int, N: int) -> ScenarioTree:
    """Algorithm 5.1 with N + 1 nodes (the root and N added ones)."""
    if not isinstance(chain, MarkovChain):
        raise TypeError(f"chain must be a dcoc.MarkovChain, got {type(chain).__name__}")
    N = check_int(N, "N", 0)
    nW = len(chain)
    w0 = check_int(w0, "w0 (a disturbance index)", 0, nW - 1)
    P = chain.P
    parent = np.full(N + 1, -1, dtype=np.int64)
    w = np.zeros(N + 1, dtype=np.int64)
    depth = np.zeros(N + 1, dtype=np.int64)
    rho = np.zeros(N + 1)
    w[0], rho[0] = int(w0), 1.0
    heap: list = []
    counter = 0

    def expand(i):
        nonlocal counter
        for j in range(nW):
            pr = rho[i] * P[w[i], j]
            if pr > 0:
                heapq.heappush(heap, (-pr, counter, i, j))
                counter += 1

    expand(0)
    for k in range(1, N + 1):
        if not heap:
            raise ValueError(f"the chain allows only {k} nodes from w0 = {w0}")
        negp, _, i, j = heapq.heappop(heap)
        parent[k], w[k], depth[k], rho[k] = i, j, depth[i] + 1, -negp
        expand(k)
    has_child = np.zeros(N + 1, dtype=bool)
    has_child[parent[1:]] = True
    is_leaf = ~has_child
    mass = np.where(is_leaf, rho, 0.0)
    for k in range(N, 0, -1):  # children come after their parents
        mass[parent[k]] += mass[k]
    return ScenarioTree(parent, w, depth, rho, is_leaf, mass)


class TreeCache:
    """Trees T_N(w) per initial disturbance, built once (Section 5.5)."""

    def __init__(self, chain: MarkovChain, N: int, normalize: bool = False):
        self.chain, self.N, self.normalize = chain, int(N), bool(normalize)
        self._trees: dict[int, ScenarioTree] = {}

    def __call__(self, w0: int) -> ScenarioTree:
        t = self._trees.get(int(w0))
        if t is None:
            t = build_tree(self.chain, int(w0), self.N)
            if self.normalize:
                t = t.normalized()
            self._trees[int(w0)] = t
        return t
