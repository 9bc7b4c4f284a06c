"""Weighted Forman-Ricci curvature of every edge (eq:forman_ricci, alg:forman_ricci) and its losses.

For an edge ``e = (i, j)`` with edge weights ``w(e)`` and vertex weights ``w(v)``,

.. math::

    Ric_F(e) = w(e) [ (w(v_i) + w(v_j)) / w(e)
                      - sum_{e_k ~ v_i, e_k != e} w(v_i) / sqrt(w(e) w(e_k))
                      - sum_{e_l ~ v_j, e_l != e} w(v_j) / sqrt(w(e) w(e_l)) ].

With ``s_v = sum_{e_k ~ v} w(e_k)^{-1/2}`` (one product of the unsigned incidence matrix with the
vector ``w(e)^{-1/2}``) the two sums are ``s_v - w(e)^{-1/2}``, so

.. math::

    Ric_F(e) = 2 (w(v_i) + w(v_j)) - sqrt(w(e)) (w(v_i) s_i + w(v_j) s_j),

which is ``4 - deg(i) - deg(j)`` at unit weights. No Python loop over edges.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from onnverify.topology._internal.graph_input import resolve_graph

__all__ = ["forman_ricci", "ricci_internal_loss", "ricci_loss"]


def forman_ricci(edges: Any, edge_weight: Any = None, node_weight: Any = None, *,
                 n_nodes: int | None = None) -> np.ndarray:
    """Forman-Ricci curvature ``Ric_F(e)`` of every edge, eq:forman_ricci, as an ``(m,)`` array.

    Args:
        edges: an ``(m, 2)`` integer array of undirected edges, or a scene-like object (its
            ``edges``, ``edge_weights``, ``node_weights`` and ``n_nodes`` are used).
        edge_weight: ``(m,)`` positive edge weights ``w(e)`` (default 1).
        node_weight: ``(n,)`` positive vertex weights ``w(v)`` (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    g = resolve_graph(edges, edge_weight, node_weight, n_nodes=n_nodes)
    if g.n_edges == 0:
        return np.zeros(0)
    i, j = g.edges[:, 0], g.edges[:, 1]
    inv_sqrt = 1.0 / np.sqrt(g.edge_weight)
    # s_v = |B1|^T w^{-1/2}: the incidence product, done by bincount (same result, no matrix).
    s = np.bincount(i, inv_sqrt, minlength=g.n_nodes) + np.bincount(j, inv_sqrt, minlength=g.n_nodes)
    wi, wj = g.node_weight[i], g.node_weight[j]
    return 2.0 * (wi + wj) - np.sqrt(g.edge_weight) * (wi * s[i] + wj * s[j])


def _curvature_of(curvature_or_edges: Any, edge_weight: Any, node_weight: Any, n_nodes: int | None) -> np.ndarray:
    arr = None if hasattr(curvature_or_edges, "edges") else np.asarray(curvature_or_edges)
    if arr is not None and arr.ndim == 1:
        from onnverify.topology._internal.graph_input import as_float_array

        return as_float_array(arr, field="curvature", shape=(None,))
    return forman_ricci(curvature_or_edges, edge_weight, node_weight, n_nodes=n_nodes)


def ricci_loss(curvature_or_edges: Any, edge_weight: Any = None, node_weight: Any = None, *,
               n_nodes: int | None = None) -> float:
    """``L_ricci = sum_e Ric_F(e)^2`` (alg:forman_ricci, step 4).

    Takes an ``(m,)`` curvature array, or the graph (edges / scene) to compute it from.

    Args:
        curvature_or_edges: an ``(m,)`` array of ``Ric_F``, or the graph (edges / scene).
        edge_weight: ``(m,)`` positive edge weights (default 1).
        node_weight: ``(n,)`` positive vertex weights (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    ric = _curvature_of(curvature_or_edges, edge_weight, node_weight, n_nodes)
    return float(np.dot(ric, ric))


def ricci_internal_loss(curvature_or_edges: Any, edge_weight: Any = None, node_weight: Any = None, *,
                        n_nodes: int | None = None) -> float:
    """The curvature-variance loss ``L_ricci-internal = sum_e (Ric_F(e) - mean Ric_F)^2`` (Patch-A, step 4).

    Takes an ``(m,)`` curvature array, or the graph (edges / scene) to compute it from.

    Args:
        curvature_or_edges: an ``(m,)`` array of ``Ric_F``, or the graph (edges / scene).
        edge_weight: ``(m,)`` positive edge weights (default 1).
        node_weight: ``(n,)`` positive vertex weights (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    ric = _curvature_of(curvature_or_edges, edge_weight, node_weight, n_nodes)
    if ric.size == 0:
        return 0.0
    d = ric - ric.mean()
    return float(np.dot(d, d))
