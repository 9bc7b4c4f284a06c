"""The correspondence step of eq:fusion_obj for a fixed transform: an optimal partial assignment.

For fixed ``T`` the objective (see :mod:`onnverify.fusion.map_fusion`)

    J(T, M) = sum_{(i,j) in M} [ ||T p_i - q_j||^2 + lam L(c_i, c_j) ] + eps^2 (n_A - |M|)

is minimized over one-to-one partial matchings ``M``. Only pairs with cost ``< eps^2`` can
lower ``J`` (leaving ``i`` unmatched costs ``eps^2``), so every candidate pair lies inside the
eps-gate of eq:correspondence; they are found with a k-d tree. Maximizing the total saving
``eps^2 - cost`` splits over the connected components of the bipartite candidate graph, and
each component is solved exactly with ``scipy.optimize.linear_sum_assignment``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def assign(
    TA: np.ndarray,
    codes_a: np.ndarray,
    tree_b: cKDTree,
    codes_b: np.ndarray,
    *,
    eps: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Optimal matching for transformed points ``TA``; returns (matches (k,2), costs (k,), J)."""
    n_a, n_b = TA.shape[0], tree_b.n
    eps2 = eps * eps
    pairs = cKDTree(TA).sparse_distance_matrix(tree_b, eps, output_type="ndarray")
    i = pairs["i"].astype(np.int64)
    j = pairs["j"].astype(np.int64)
    cost = pairs["v"] ** 2 + lam * (codes_a[i] != codes_b[j])
    keep = cost < eps2
    i, j, cost = i[keep], j[keep], cost[keep]
    if i.size == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0), eps2 * n_a
    graph = coo_matrix((np.ones(i.size), (i, n_a + j)), shape=(n_a + n_b, n_a + n_b))
    _, comp = connected_components(graph, directed=False)
    edge_comp = comp[i]
    order = np.argsort(edge_comp, kind="stable")
    i, j, cost, edge_comp = i[order], j[order], cost[order], edge_comp[order]
    starts = np.flatnonzero(np.r_[True, edge_comp[1:] != edge_comp[:-1]])
    ends = np.r_[starts[1:], i.size]
    single = (ends - starts) == 1
    chosen = [starts[single]]
    for s, e in zip(starts[~single], ends[~single]):
        ii, jj, cc = i[s:e], j[s:e], cost[s:e]
        rows, r_inv = np.unique(ii, return_inverse=True)
        cols, c_inv = np.unique(jj, return_inverse=True)
        saving = np.zeros((rows.size, cols.size))
        idx = np.full((rows.size, cols.size), -1, dtype=np.int64)
        saving[r_inv, c_inv] = eps2 - cc
        idx[r_inv, c_inv] = np.arange(s, e)
        r, c = linear_sum_assignment(saving, maximize=True)
        sel = idx[r, c]
        chosen.append(sel[(sel >= 0) & (saving[r, c] > 0)])
    sel = np.sort(np.concatenate(chosen))
    matches = np.stack([i[sel], j[sel]], axis=1)
    order = np.argsort(matches[:, 0], kind="stable")
    matches, mcost = matches[order], cost[sel][order]
    J = float(mcost.sum() + eps2 * (n_a - matches.shape[0]))
    return matches, mcost, J
