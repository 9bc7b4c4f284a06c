"""Sparse LU factorizations with the options that suit each matrix class.

SuperLU's defaults (partial pivoting with threshold 1, no symmetric mode) let pivoting undo the
fill-reducing ordering of a symmetric matrix: on a grounded graph Laplacian with 2e4 nodes that
costs 30x (7.3 s against 0.23 s for the same ordering with ``SymmetricMode``), measured by
``benchmarks/bench_programs.py``. Symmetric matrices are therefore factorized with the minimum
degree ordering of ``A' + A`` and ``SymmetricMode``, diagonal pivots preferred.

Symmetric positive definite matrices (grounded graph Laplacians, reduced Hessians, ``C W^-1 C'``)
go to QDLDL first (the LDL' factorization with AMD ordering that OSQP uses, already a dependency
through ``solvers.direct``): on grounded Laplacians of random geometric graphs it is 1.4-1.75x
faster than SuperLU in symmetric mode (1.6 ms vs 2.2 ms at 5e3 edges, 43 ms vs 75 ms at 1.1e5
edges, single-threaded). SuperLU remains the fallback when QDLDL meets a zero pivot.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class _LDLFactor:
    """``M = L D L'`` by QDLDL, with the ``solve(b)`` of a SuperLU object (1-D or 2-D ``b``)."""

    def __init__(self, solver) -> None:
        self._solver = solver

    def solve(self, b: np.ndarray, trans: str = "N") -> np.ndarray:
        # M is symmetric, so the transposed solve is the same solve.
        b = np.asarray(b, dtype=float)
        if b.ndim == 1:
            return self._solver.solve(b)
        return np.column_stack([self._solver.solve(b[:, j]) for j in range(b.shape[1])])


def spd_factor(M: sp.sparray, *, upper: bool = False):
    """Factor a symmetric positive definite matrix: QDLDL, else SuperLU with diagonal pivots.

    Args:
        M: the matrix, or (``upper=True``) only its upper triangle in CSC form with summed
            duplicates (what :func:`grounded_laplacian_upper` builds); QDLDL then skips its
            own ``triu`` copy (0.5 ms of a 2.8 ms factorization at 3e3 nodes).
        upper: whether ``M`` holds just the upper triangle.

    Raises ``RuntimeError`` when the matrix is singular to both (callers turn it into a
    :class:`onnverify.errors.SingularSystemError` naming the matrix).
    """
    import qdldl

    M = sp.csc_array(M)
    try:
        return _LDLFactor(qdldl.Solver(M, upper=upper))
    except RuntimeError:  # a zero pivot: let SuperLU decide (and raise if it is singular too)
        pass
    if upper:
        M = sp.csc_array(M + sp.triu(M, k=1).T)
    return spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def grounded_laplacian_upper(edges: np.ndarray, keep_index: np.ndarray,
                             weights: np.ndarray) -> sp.csc_array:
    """Return the upper triangle (CSC) of the grounded weighted Laplacian ``B1r' W B1r``.

    ``B1r`` is the oriented incidence without the grounded nodes' columns, ``W = diag(weights)``,
    so entry ``(a, b)`` is ``-sum of w_e`` over the edges joining kept nodes ``a != b`` and the
    diagonal holds each kept node's weighted degree. Built from the edge list in ``O(m)``
    (no sparse matrix product, no ``triu``): 0.5 ms against 1.4 ms for ``triu(B1r' W B1r)`` at
    1e4 edges.

    Args:
        edges: ``(m, 2)`` node indices ``(s, t)`` of each edge (a self-loop contributes nothing).
        keep_index: ``(n,)`` position of each node among the kept ones, ``-1`` where the
            node is grounded (a forest root).
        weights: ``(m,)`` the diagonal of ``W``.
    """
    s = keep_index[edges[:, 0]]
    t = keep_index[edges[:, 1]]
    nk = int(keep_index.max()) + 1 if keep_index.size else 0
    proper = edges[:, 0] != edges[:, 1]
    off = proper & (s >= 0) & (t >= 0)
    ds = proper & (s >= 0)
    dt = proper & (t >= 0)
    diag = (np.bincount(s[ds], weights=weights[ds], minlength=nk)
            + np.bincount(t[dt], weights=weights[dt], minlength=nk))
    so, to = s[off], t[off]
    diag_idx = np.arange(nk)
    rows = np.concatenate([np.minimum(so, to), diag_idx])
    cols = np.concatenate([np.maximum(so, to), diag_idx])
    data = np.concatenate([-weights[off], diag])
    # the COO -> CSC conversion sums the entries of parallel edges (QDLDL needs them summed)
    return sp.csc_array((data, (rows, cols)), shape=(nk, nk))


def symmetric_factor(M: sp.sparray):
    """LU of a symmetric indefinite matrix (a KKT matrix): threshold pivoting kept at 0.1."""
    return spla.splu(sp.csc_array(M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                     options={"SymmetricMode": True})
