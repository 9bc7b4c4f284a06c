"""Topology of the ONN scene graph: curvature, filtrations, persistence, stability.

* :func:`forman_ricci` (eq:forman_ricci), :func:`ricci_loss`, :func:`ricci_internal_loss`;
* :func:`edge_filtration` ``f_t = alpha ||S_i - S_j|| + beta |Ric_F|`` (eq:filtration_function)
  with the vertex convention of :mod:`onnverify.topology.filtration` (default ``"zero"``: every
  vertex at 0, the paper's ``G_t^0``);
* :func:`diagrams` (gudhi, and the union-find fast path for the bare graph), :func:`bottleneck`
  (exact, hera), :func:`ph_distance`;
* :func:`smooth`, :func:`multiscale_diagrams` (alg:multiscale_topology), :func:`neck_surgery`
  (alg:neck_surgery), :func:`algebraic_connectivity`, :func:`effective_resistance`,
  :func:`context_distance` (eq:contextual_distance).

Every function takes plain arrays (an ``(m, 2)`` integer edge array and per-edge / per-node
arrays) or any scene-like object with ``edges``, ``states``, ``edge_weights``, ``node_weights``,
``n_nodes`` (``C`` and ``tau`` for :func:`context_distance`).
"""

from __future__ import annotations

from onnverify.topology.diagram_distance import bottleneck, bottleneck_by_dim, bottleneck_exact, ph_distance
from onnverify.topology.context import ContextDistance, context_distance
from onnverify.topology.curvature import forman_ricci, ricci_internal_loss, ricci_loss
from onnverify.topology.filtration import CONVENTIONS, EdgeFiltration, edge_filtration, from_values, vertex_values
from onnverify.topology.graph import WeightedGraph
from onnverify.topology.multiscale import SMOOTHINGS, MultiscaleDiagrams, multiscale_diagrams, smooth
from onnverify.topology.persistence import Diagrams, clique_complex_size_bound, diagrams
from onnverify.topology.spectral import algebraic_connectivity, effective_resistance, laplacian, laplacian_eigenvalues
from onnverify.topology.surgery import NeckCycle, SurgeryResult, neck_surgery

__all__ = [
    "CONVENTIONS",
    "ContextDistance",
    "Diagrams",
    "EdgeFiltration",
    "MultiscaleDiagrams",
    "NeckCycle",
    "SMOOTHINGS",
    "SurgeryResult",
    "WeightedGraph",
    "algebraic_connectivity",
    "bottleneck",
    "bottleneck_by_dim",
    "bottleneck_exact",
    "clique_complex_size_bound",
    "context_distance",
    "diagrams",
    "edge_filtration",
    "effective_resistance",
    "forman_ricci",
    "from_values",
    "laplacian",
    "laplacian_eigenvalues",
    "multiscale_diagrams",
    "neck_surgery",
    "ph_distance",
    "ricci_internal_loss",
    "ricci_loss",
    "smooth",
    "vertex_values",
]
