"""Spectral quantities of the weighted graph Laplacian (thm:spectral_stability, def:effective_resistance).

``L = B1^T W B1`` (``W`` the edge weights, ``B1`` the m x n signed incidence), eigenvalues
``0 = lambda_1 <= lambda_2 <= ... <= lambda_n``; ``lambda_2`` is the algebraic connectivity
(0 exactly when the graph is disconnected). Effective resistances
``R_ij = (e_i - e_j)^T L^+ (e_i - e_j)`` are computed by sparse solves with the grounded
Laplacian (one vertex removed), never with a dense pseudo-inverse.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from onnverify.errors import ConnectivityError, InvalidValueError, SingularSystemError
from onnverify.topology._internal.graph_input import resolve_graph

__all__ = ["algebraic_connectivity", "effective_resistance", "laplacian", "laplacian_eigenvalues"]

_DENSE_LIMIT = 2000  # below this many vertices a dense symmetric eigensolver is exact and fast


def laplacian(edges: Any, edge_weight: Any = None, *, n_nodes: int | None = None) -> sp.csr_matrix:
    """The weighted graph Laplacian ``L = B1^T diag(w) B1`` as a sparse CSR matrix (n x n).

    Args:
        edges: ``(m, 2)`` integer edges, or a scene-like object.
        edge_weight: ``(m,)`` positive edge weights (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    g = resolve_graph(edges, edge_weight, n_nodes=n_nodes)
    m = g.n_edges
    rows = np.concatenate([np.arange(m), np.arange(m)])
    cols = np.concatenate([g.edges[:, 0], g.edges[:, 1]])
    b1 = sp.csr_matrix((np.concatenate([np.ones(m), -np.ones(m)]), (rows, cols)), shape=(m, g.n_nodes))
    return (b1.T @ sp.diags(g.edge_weight) @ b1).tocsr()


def laplacian_eigenvalues(edges: Any, edge_weight: Any = None, *, n_nodes: int | None = None) -> np.ndarray:
    """All eigenvalues of ``L``, ascending (dense symmetric solver: for graphs of moderate size).

    Args:
        edges: ``(m, 2)`` integer edges, or a scene-like object.
        edge_weight: ``(m,)`` positive edge weights (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    lap = laplacian(edges, edge_weight, n_nodes=n_nodes)
    if lap.shape[0] > 20_000:
        raise InvalidValueError(f"n_nodes={lap.shape[0]}: all eigenvalues need a dense matrix; use "
                                f"algebraic_connectivity for large graphs", field="n_nodes")
    return np.linalg.eigvalsh(lap.toarray())


def algebraic_connectivity(edges: Any, edge_weight: Any = None, *, n_nodes: int | None = None,
                           tolerance: float = 1e-10) -> float:
    """``lambda_2(L)``, the algebraic connectivity; 0 for a disconnected graph or n < 2.

    Dense ``eigvalsh`` up to 2000 vertices; above, LOBPCG deflated by the constant vector, and
    shift-invert Lanczos where LOBPCG does not reach the tolerance; checked by its own residual ``||L v - lambda v||`` (an inaccurate answer raises).

    Args:
        edges: ``(m, 2)`` integer edges, or a scene-like object.
        edge_weight: ``(m,)`` positive edge weights (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
        tolerance: eigensolver tolerance (sparse path), also the residual check's scale.
    """
    lap = laplacian(edges, edge_weight, n_nodes=n_nodes)
    n = lap.shape[0]
    if n < 2:
        return 0.0
    n_comp, _ = connected_components(lap, directed=False)
    if n_comp > 1:
        return 0.0
    if n <= _DENSE_LIMIT:
        return float(np.linalg.eigvalsh(lap.toarray())[1])
    scale = float(np.abs(lap.diagonal()).max())

    def residual(lam: float, v: np.ndarray) -> float:
        return float(np.linalg.norm(lap @ v - lam * v) / max(np.linalg.norm(v), 1e-300))

    # LOBPCG deflated by the constant vector is fast on well-connected graphs ...
    x = np.random.default_rng(0).standard_normal((n, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        vals, vecs = spla.lobpcg(lap, x, Y=np.ones((n, 1)), largest=False, tol=tolerance, maxiter=500)
    lam, v = float(vals[0]), vecs[:, 0]
    accurate = 1e3 * tolerance * max(scale, 1.0)
    if np.isfinite(lam) and residual(lam, v) <= accurate and lam > 1e3 * accurate:
        return lam
    # ... and shift-invert Lanczos about a negative shift (L - sigma I is positive definite, the two
    # eigenvalues nearest sigma are 0 and lambda_2) handles path-like graphs with tiny lambda_2.
    vals, vecs = spla.eigsh(lap, k=2, sigma=-1e-3 * scale, which="LM", tol=tolerance)
    k = int(np.argmax(vals))
    lam, v = float(vals[k]), vecs[:, k]
    res = residual(lam, v)
    if not np.isfinite(lam) or res > accurate:
        raise SingularSystemError(f"algebraic_connectivity: the sparse eigensolver did not converge "
                                  f"(residual {res:.3g})", field="edges", residual=res)
    return lam


def effective_resistance(edges: Any, pairs: Any = None, edge_weight: Any = None, *,
                         n_nodes: int | None = None) -> np.ndarray:
    """``R_ij = (e_i - e_j)^T L^+ (e_i - e_j)`` (def:effective_resistance) for each row of ``pairs``.

    ``pairs`` defaults to the edges. The graph must be connected. One sparse LU factorization of
    the grounded Laplacian (vertex 0 removed), then one solve per distinct vertex of ``pairs``:
    ``R_ij = x_i(i) - x_i(j) - x_j(i) + x_j(j)`` with ``x_v = L_g^{-1} e_v`` (``x_0 = 0``).

    Args:
        edges: ``(m, 2)`` integer edges, or a scene-like object.
        pairs: ``(k, 2)`` vertex pairs (default: the edges).
        edge_weight: ``(m,)`` positive edge weights (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    g = resolve_graph(edges, edge_weight, n_nodes=n_nodes)
    lap = laplacian(g.edges, g.edge_weight, n_nodes=g.n_nodes)
    n = g.n_nodes
    n_comp, _ = connected_components(lap, directed=False)
    if n_comp > 1 or n == 0:
        raise ConnectivityError(f"edges: effective resistance needs a connected graph; this one has {n_comp} "
                                f"components", field="edges", n_components=n_comp)
    p = g.edges if pairs is None else np.asarray(pairs)
    if p.ndim != 2 or p.shape[1] != 2 or p.dtype.kind not in "iu" or (p.size and (p.min() < 0 or p.max() >= n)):
        raise InvalidValueError(f"pairs: expected a (k, 2) integer array of vertices in [0, {n}), got "
                                f"shape {p.shape}", field="pairs")
    if n == 1:
        return np.zeros(p.shape[0])
    lu = spla.splu(lap[1:, 1:].tocsc())
    verts = np.unique(p)
    verts = verts[verts != 0]
    rhs = np.zeros((n - 1, verts.size))
    rhs[verts - 1, np.arange(verts.size)] = 1.0
    sol = np.zeros((n, verts.size))
    if verts.size:
        sol[1:] = lu.solve(rhs)
    col = np.full(n, -1)
    col[verts] = np.arange(verts.size)

    def x(v: np.ndarray, at: np.ndarray) -> np.ndarray:
        out = np.zeros(v.size)
        ok = col[v] >= 0
        out[ok] = sol[at[ok], col[v[ok]]]
        return out

    i, j = p[:, 0].astype(np.int64), p[:, 1].astype(np.int64)
    r = x(i, i) - x(i, j) - x(j, i) + x(j, j)
    if not np.isfinite(r).all():
        raise SingularSystemError("effective_resistance: the grounded Laplacian solve failed", field="edges")
    return r
