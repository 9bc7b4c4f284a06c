"""Hypothesis strategies for topology: connected weighted graphs, filtration pairs, diagrams.

::

    from hypothesis import given
    from onnverify import strategies as ost
    from onnverify import topology as top

    @given(ost.filtration_pairs())
    def test_stability(pair):
        f, g = pair
        d = top.ph_distance(top.diagrams(f), top.diagrams(g))
        assert d <= f.sup_distance(g) + 1e-12
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import strategies as st

__all__ = ["connected_weighted_graphs", "filtration_pairs", "persistence_diagrams"]


@st.composite
def connected_weighted_graphs(draw: Any, min_nodes: int = 2, max_nodes: int = 10, *, max_extra_edges: int = 12,
                              weighted: bool = True, min_weight: float = 0.25, max_weight: float = 4.0,
                              state_dim: int = 2) -> Any:
    """A connected simple graph as a :class:`onnverify.topology.WeightedGraph`.

    A random spanning tree (each vertex ``i >= 1`` attached to one of ``0 .. i-1``) plus up to
    ``max_extra_edges`` other edges; edge and vertex weights in ``[min_weight, max_weight]``
    (all 1 when ``weighted=False``); node states in ``[-1, 1]^state_dim``.

    Args:
        min_nodes, max_nodes: the range of the number of vertices ``n`` (defaults 2 and 10).
        max_extra_edges: at most this many edges beyond the tree (default 12), i.e. at most
            that many independent cycles; fewer when the complete graph is reached.
        weighted: draw the weights ``w(e)``, ``w(v)`` of eq:forman_ricci (default True; else
            all 1).
        min_weight, max_weight: the weight range (defaults 0.25 and 4.0; both must be > 0).
        state_dim: dimension ``d`` of the node states ``S_i`` (default 2).
    """
    from onnverify.topology.graph import WeightedGraph

    n = draw(st.integers(min_nodes, max_nodes))
    edges = [(draw(st.integers(0, i - 1)), i) for i in range(1, n)]
    present = {(min(a, b), max(a, b)) for a, b in edges}
    candidates = [(a, b) for a in range(n) for b in range(a + 1, n) if (a, b) not in present]
    if candidates:
        extra = draw(st.lists(st.sampled_from(candidates), max_size=max_extra_edges, unique=True))
        edges += extra
    m = len(edges)
    weight = st.floats(min_weight, max_weight, allow_nan=False, allow_infinity=False)
    if weighted:
        ew = np.array(draw(st.lists(weight, min_size=m, max_size=m)), dtype=np.float64)
        nw = np.array(draw(st.lists(weight, min_size=n, max_size=n)), dtype=np.float64)
    else:
        ew, nw = np.ones(m), np.ones(n)
    coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
    states = np.array(draw(st.lists(st.lists(coord, min_size=state_dim, max_size=state_dim), min_size=n,
                                    max_size=n)), dtype=np.float64).reshape(n, state_dim)
    return WeightedGraph(np.array(edges, dtype=np.int64).reshape(-1, 2), n, edge_weights=ew, node_weights=nw,
                         states=states)


def _values(m: int, max_value: float) -> st.SearchStrategy:
    grid = st.integers(0, 8).map(lambda k: k * max_value / 8)  # ties and exact values: tight cases
    real = st.floats(0.0, max_value, allow_nan=False, allow_infinity=False)
    return st.lists(st.one_of(grid, real), min_size=m, max_size=m)


@st.composite
def filtration_pairs(draw: Any, graphs: st.SearchStrategy | None = None, *, max_value: float = 4.0,
                     convention: str = "zero") -> Any:
    """A pair ``(f, g)`` of :class:`onnverify.topology.EdgeFiltration` on the same graph, for the
    bottleneck stability bound ``d_B(D_k(f), D_k(g)) <= ||f - g||_inf`` (the ``sigma = 0`` case
    of thm:multiscale_stability).

    Edge values lie in ``[0, max_value]`` and are often tied or on the grid
    ``max_value * {0, 1/8, ..., 1}``, so the bound is often tight. Half the time ``g`` is drawn
    independently of ``f``; otherwise it is ``f`` moved by at most ``max_value / 8`` per edge
    (clipped to the range), the small-perturbation regime.

    Args:
        graphs: a strategy of :class:`~onnverify.topology.WeightedGraph` to draw the graph from;
            only its edges and ``n_nodes`` are used. ``None`` (default):
            :func:`connected_weighted_graphs` with at most 9 vertices, unweighted.
        max_value: the largest edge value (default 4.0, in the units of ``f``).
        convention: the vertex convention of both filtrations, ``"zero"`` (default) or
            ``"min_incident"`` (:mod:`onnverify.topology.filtration`).
    """
    from onnverify.topology.filtration import from_values

    g = draw(graphs if graphs is not None else connected_weighted_graphs(max_nodes=9, weighted=False))
    m = g.n_edges
    f = np.array(draw(_values(m, max_value)), dtype=np.float64)
    if draw(st.booleans()):
        g_vals = np.array(draw(_values(m, max_value)), dtype=np.float64)
    else:  # a small perturbation of f
        eps = st.floats(-max_value / 8, max_value / 8, allow_nan=False)
        g_vals = np.clip(f + np.array(draw(st.lists(eps, min_size=m, max_size=m))), 0.0, max_value)
    return (from_values(g.edges, f, g.n_nodes, convention=convention),
            from_values(g.edges, g_vals, g.n_nodes, convention=convention))


@st.composite
def persistence_diagrams(draw: Any, max_points: int = 6, *, max_value: float = 4.0, infinite: bool = True) -> np.ndarray:
    """A ``(k, 2)`` persistence diagram: points ``birth < death`` in ``[0, max_value]``, and
    (when ``infinite``) some ``(birth, inf)`` points.

    Coordinates are often on the grid ``max_value * {0, 1/8, ..., 1}`` (ties, exact values);
    drawn pairs with ``birth == death`` are dropped, as :func:`onnverify.topology.diagrams` drops
    zero-length bars. Rows are not sorted.

    Args:
        max_points: at most this many finite points (default 6).
        max_value: finite coordinates lie in ``[0, max_value]`` (default 4.0).
        infinite: also draw up to two ``(birth, inf)`` points (default True), as in an ``H0``
            diagram of a graph or an ``H1`` diagram of a bare graph.
    """
    val = st.one_of(st.integers(0, 8).map(lambda k: k * max_value / 8),
                    st.floats(0.0, max_value, allow_nan=False, allow_infinity=False))
    pts = []
    for b, d in draw(st.lists(st.tuples(val, val), max_size=max_points)):
        if b != d:
            pts.append((min(b, d), max(b, d)))
    if infinite:
        pts += [(b, float("inf")) for b in draw(st.lists(val, max_size=2))]
    return np.array(pts, dtype=np.float64).reshape(-1, 2)
