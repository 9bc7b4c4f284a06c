"""Sparse LU factorizations with the options that suit each matrix class.

SuperLU's defaults (partial pivoting with threshold 1, no symmetric mode) let pivoting undo the
fill-reducing ordering of a symmetric matrix: on a grounded graph Laplacian with 2e4 nodes that
costs 30x (7.3 s against 0.23 s for the same ordering with ``SymmetricMode``), measured by
``benchmarks/bench_programs.py``. Symmetric matrices are therefore factorized with the minimum
degree ordering of ``A' + A`` and ``SymmetricMode``, diagonal pivots preferred.
"""

from __future__ import annotations

import scipy.sparse as sp
import scipy.sparse.linalg as spla


def spd_factor(M: sp.sparray):
    """LU of a symmetric positive definite matrix, pivoting on the diagonal (which is safe)."""
    return spla.splu(sp.csc_array(M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def symmetric_factor(M: sp.sparray):
    """LU of a symmetric indefinite matrix (a KKT matrix): threshold pivoting kept at 0.1."""
    return spla.splu(sp.csc_array(M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                     options={"SymmetricMode": True})
