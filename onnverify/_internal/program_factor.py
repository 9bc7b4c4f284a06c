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


def spd_factor(M: sp.sparray):
    """Factor a symmetric positive definite matrix: QDLDL, else SuperLU with diagonal pivots.

    Raises ``RuntimeError`` when the matrix is singular to both (callers turn it into a
    :class:`onnverify.errors.SingularSystemError` naming the matrix).
    """
    import qdldl

    M = sp.csc_array(M)
    try:
        return _LDLFactor(qdldl.Solver(M))
    except RuntimeError:  # a zero pivot: let SuperLU decide (and raise if it is singular too)
        pass
    return spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def symmetric_factor(M: sp.sparray):
    """LU of a symmetric indefinite matrix (a KKT matrix): threshold pivoting kept at 0.1."""
    return spla.splu(sp.csc_array(M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                     options={"SymmetricMode": True})
