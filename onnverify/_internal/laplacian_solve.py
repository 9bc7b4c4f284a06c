"""Solving the grounded weighted graph Laplacian ``L0 phi = r`` (``L0 = B1r' W B1r``).

Two methods, chosen by the graph:

* **QDLDL** (LDL' with AMD ordering): exact, and cheap where elimination fills in little, i.e.
  on graphs with small separators, the spatial scene graphs (random geometric graphs, grids).
  At 1e4 edges a geometric scene's factor has 17k entries and costs 2.3 ms, most of it the AMD
  ordering.
* **Jacobi-preconditioned conjugate gradients** (``scipy.sparse.linalg.cg``): on graphs with
  hubs and a small diameter (Barabasi-Albert "scale-free" scenes) elimination fills in badly
  (230k factor entries and 63 ms at 1e4 edges) while ``D^-1/2 L0 D^-1/2`` is well conditioned:
  42 iterations, 3.0 ms, to a relative residual of 1e-12 on the same graph.

The graph is taken for a small-world one when its BFS spanning forest is shallow (depth at most
``log2 n``; geometric scenes at 1e4 edges have depth 70, grids 140, scale-free scenes 4). That
choice only decides speed: CG runs only when the caller gives a target accuracy, and when it
does not reach it within its iteration budget the factorization answers instead.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from onnverify._internal.program_factor import spd_factor

__all__ = ["LaplacianSolver", "is_small_world"]

# CG iterations allowed before the factorization takes over (an expander needs 40-60).
_CG_MAX_ITER = 300


def is_small_world(depth: np.ndarray, n_nodes: int) -> bool:
    """Whether a BFS spanning forest of ``depth`` (per node) is at most ``log2 n`` deep."""
    if n_nodes < 64 or depth.size == 0:
        return False  # small systems: one factorization is microseconds
    return bool(int(np.max(depth)) <= math.log2(n_nodes))


class LaplacianSolver:
    """``solve(r) -> phi`` with ``L0 phi = r`` for the upper triangle ``U`` of ``L0``.

    Args:
        U: upper triangle of the grounded Laplacian (CSC, summed duplicates).
        rtol: relative residual ``||L0 phi - r||_2 <= rtol ||r||_2`` CG must reach; ``None``
            (default) always factorizes.
        small_world: whether CG should be tried first (see :func:`is_small_world`).

    Attributes:
        method: ``"qdldl"``, ``"pcg"``, or ``"pcg, then qdldl"`` (CG missed its target).
        iterations: CG iterations spent (0 when only the factorization ran).
    """

    def __init__(self, U: sp.csc_array, *, rtol: float | None = None, small_world: bool = False) -> None:
        self.U = U
        self.rtol = rtol
        self.iterations = 0
        self._factor = None
        self.iterative = rtol is not None and small_world
        if self.iterative:
            self.method = "pcg"
            self._L = sp.csr_array(U + sp.triu(U, k=1).T)
            d = self._L.diagonal()
            dinv = 1.0 / d
            self._M = spla.LinearOperator(U.shape, matvec=lambda v: dinv * v, dtype=float)
        else:
            self.method = "qdldl"
            self._factor = spd_factor(U, upper=True)

    def _exact(self):
        if self._factor is None:
            self._factor = spd_factor(self.U, upper=True)
        return self._factor

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Return ``phi`` with ``L0 phi = rhs``."""
        rhs = np.asarray(rhs, dtype=float)
        if self.method != "pcg":
            return self._exact().solve(rhs)
        norm = float(np.linalg.norm(rhs))
        if norm == 0.0:
            return np.zeros_like(rhs)
        count = [0]

        def tick(_xk) -> None:
            count[0] += 1

        phi, info = spla.cg(self._L, rhs, rtol=self.rtol, atol=0.0, maxiter=_CG_MAX_ITER,
                            M=self._M, callback=tick)
        self.iterations += count[0]
        if info == 0 and np.linalg.norm(self._L @ phi - rhs) <= 10.0 * self.rtol * norm:
            return phi
        self.method = "pcg, then qdldl"
        return self._exact().solve(rhs)

    def fall_back(self) -> None:
        """Answer every later ``solve`` by the factorization (the caller found CG inaccurate)."""
        if self.method == "pcg":
            self.method = "pcg, then qdldl"
