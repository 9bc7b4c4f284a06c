"""CG for the CCL when the anchors pin coordinates: ``L_ff f_f = b_f - L_fp a``.

On small-world scenes (hubs, small diameter) the gauge-anchored KKT matrix fills in under
elimination (2.1M factor entries, 0.75 s in SuperLU at 1e4 edges with ``d = 3``) while the
connection Laplacian restricted to the free coordinates is well conditioned: Jacobi-CG reaches a
relative residual of 1e-12 in 35 iterations (15 ms).

The restricted matrix is positive definite, so CG's answer is *the* minimizer, when

* every anchor row pins one coordinate (one nonzero, at a column no other row pins), and
* some node has all ``d`` coordinates pinned, and every ``T_ij`` is invertible: then
  ``sum w_ij ||T_ij f_j - f_i||^2 = 0`` with that node at 0 forces ``f = 0`` along the
  (connected) graph.

Anything else goes to the KKT factorization, which also decides whether the minimizer is unique.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from onnverify._internal.laplacian_solve import pcg

_CG_MAX_ITER = 500


def pinned_coordinates(A: sp.sparray, a: np.ndarray, n_nodes: int, d: int):
    """``(columns, values, coefficients)`` when ``A f = a`` pins coordinates as above, else ``None``."""
    A = sp.csr_array(A)
    if A.shape[0] == 0 or np.any(np.diff(A.indptr) != 1):
        return None
    cols = A.indices.astype(np.int64)
    coef = A.data.astype(float)
    if np.unique(cols).size != cols.size or np.any(coef == 0) or not np.all(np.isfinite(coef)):
        return None
    per_node = np.bincount(cols // d, minlength=n_nodes)
    if not np.any(per_node == d):
        return None
    return cols, np.asarray(a, dtype=float) / coef, coef


def transforms_invertible(transforms, d: int) -> bool:
    """Whether every ``T_ij`` is safely invertible (``|det| >= 1e-6 ||T||_F^d``); identities
    (``None``) are."""
    if transforms is None:
        return True
    T = np.asarray(transforms, dtype=float)
    if T.size == 0:
        return True
    det = np.abs(np.linalg.det(T))
    size = np.linalg.norm(T.reshape(T.shape[0], -1), axis=1) ** d
    return bool(np.all(det >= 1e-6 * np.maximum(size, 1e-300)))


def solve_pinned(L_conn: sp.sparray, b: np.ndarray, cols: np.ndarray, values: np.ndarray,
                 coef: np.ndarray, rtol: float):
    """Return ``(f, y, iterations)`` minimizing ``1/2 f'L f - b'f`` with ``f[cols] = values``
    (``y``: multipliers of the anchor rows, sign ``L f - b + A'y = 0``), or ``None`` when CG
    misses ``rtol`` within its budget."""
    L = sp.csr_array(L_conn)
    N = L.shape[0]
    free = np.ones(N, dtype=bool)
    free[cols] = False
    rows = L[free]
    Lff = sp.csr_array(rows[:, free])
    rhs = np.asarray(b, dtype=float)[free] - rows[:, cols] @ values
    diag = Lff.diagonal()
    if np.any(diag <= 0):
        return None
    xf, iterations = pcg(Lff, rhs, diag, rtol, max_iter=_CG_MAX_ITER)
    if xf is None:
        return None
    f = np.empty(N)
    f[free] = xf
    f[cols] = values
    g = L @ f - b
    y = -g[cols] / coef
    return f, y, iterations
