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
    """A validated simple graph: ``edges`` (m, 2), ``n_nodes``, weights (default 1), ``states`` (n, d)."""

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
        return int(self.edges.shape[0])
