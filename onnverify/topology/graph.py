"""A plain weighted graph with node states: the scene-like input of the topology functions.

It has the attribute names of :class:`onnverify.scene.Scene` (``edges``, ``states``,
``edge_weights``, ``node_weights``, ``n_nodes``, ``C``, ``tau``), so every function of
:mod:`onnverify.topology` accepts it where it accepts a scene.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from onnverify.topology._internal.graph_input import as_float_array, resolve_graph

__all__ = ["WeightedGraph"]


@dataclass(frozen=True)
class WeightedGraph:
    """A validated simple undirected graph ``G = (V, E)`` with the weights of eq:forman_ricci.

    Construction validates and normalises every array (a self-loop, a duplicate edge, an
    out-of-range index, a NaN or a non-positive weight raises an error from
    :mod:`onnverify.errors` naming the field); the stored arrays are the validated copies.

    Attributes:
        edges: ``(m, 2)`` int64 node indices, row ``e = (i, j)`` is the edge ``e_ij``. The
            orientation ``i -> j`` only matters for edge signals (``C``); the curvature and the
            filtration treat the graph as undirected. Reversed duplicates are refused.
        n_nodes: ``n = |V|``, the number of vertices ``0 .. n - 1``; it may exceed
            ``edges.max() + 1`` (isolated vertices).
        edge_weights: ``(m,)`` edge weights ``w(e_ij) > 0`` of eq:forman_ricci (dimensionless,
            or any unit shared by all edges); ``None`` means all ones.
        node_weights: ``(n,)`` vertex weights ``w(v_i) > 0`` of eq:forman_ricci; ``None`` means
            all ones.
        states: ``(n, d)`` node states ``S_i(t)`` used by ``f_t`` (eq:filtration_function), in
            the units of the state space; a ``(n,)`` array is read as ``d = 1``. ``None`` when the
            graph carries no states (the filtration functions then ask for them).
        C: ``(q, m)`` cycle-constraint matrix of ``C x = tau`` (eq:contextual_constraint), dense
            or scipy.sparse, one column per edge in ``edges`` order. Not validated here; only
            :func:`~onnverify.topology.context.context_distance` reads it (and refuses
            ``None``, the default).
        tau: ``(q,)`` right-hand side ``tau`` of eq:contextual_constraint, in the units of the
            edge signal ``x``. Not validated here; ``None`` by default.
    """

    edges: np.ndarray
    n_nodes: int
    edge_weights: np.ndarray = field(default=None)  # type: ignore[assignment]
    node_weights: np.ndarray = field(default=None)  # type: ignore[assignment]
    states: np.ndarray | None = None
    C: Any = None
    tau: Any = None

    def __post_init__(self) -> None:
        g = resolve_graph(self.edges, self.edge_weights, self.node_weights, n_nodes=self.n_nodes)
        object.__setattr__(self, "edges", g.edges)
        object.__setattr__(self, "n_nodes", g.n_nodes)
        object.__setattr__(self, "edge_weights", g.edge_weight)
        object.__setattr__(self, "node_weights", g.node_weight)
        if self.states is not None:
            s = np.asarray(self.states, dtype=np.float64)
            s = s[:, None] if s.ndim == 1 else s
            object.__setattr__(self, "states", as_float_array(s, field="states", shape=(g.n_nodes, None)))

    @property
    def n_edges(self) -> int:
        """``m = |E|``, the number of edges."""
        return int(self.edges.shape[0])
