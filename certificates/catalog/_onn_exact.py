"""Exact least squares on Fraction arrays, shared by Theorem 5 (the least-violation point of
T5.infeasible, :mod:`certificates.catalog.onn_penalty`) and Theorem 6 (the lexicographic solution,
:mod:`certificates.catalog.onn_hierarchy`)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from certificates.catalog import _onn_common as common

__all__ = ["_exact_lstsq", "_pivot_rows"]


def _pivot_rows(M: np.ndarray) -> list[int]:
    """Indices of a maximal set of linearly independent rows of ``M``, decided exactly."""
    from certificates.exact import rank

    rows: list[int] = []
    for i in range(M.shape[0]):
        if rank(M[rows + [i]]) > len(rows):
            rows.append(i)
    return rows


def _exact_lstsq(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """An exact least-squares solution of ``R u ~ v`` (Fraction arrays): on a basis of
    independent columns, the normal equations are nonsingular."""
    from certificates.exact import solve

    n = R.shape[1]
    cols = _pivot_rows(np.asarray(R.T))
    u = np.empty(n, dtype=object)
    u[:] = Fraction(0)
    if cols:
        Rp = R[:, cols]
        u[cols] = solve(common.fmat_mul(Rp.T, Rp), common.fmat_mul(Rp.T, v))
    return u
