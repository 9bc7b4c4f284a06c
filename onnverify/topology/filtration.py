"""The edge filtration ``f_t`` (eq:filtration_function) and the vertex convention (eq:filtration).

``f_t(e_ij) = alpha ||S_i(t) - S_j(t)||_2 + beta |Ric_F(e_ij)|``. Its sublevel sets
``G^a = {e : f_t(e) <= a}`` (eq:filtration) are graphs only once vertices get values too; the
paper starts the filtration at ``G_t^0``, so the **vertex convention** of this package is:

* ``"zero"`` (the default, the paper's ``G_t^0``): every vertex enters at value 0. Valid only
  for ``f >= 0`` (always true of eq:filtration_function); negative edge values are refused.
* ``"min_incident"``: a vertex enters with its first edge, ``f(v) = min_{e ~ v} f(e)``
  (isolated vertices at 0), the smallest filtration of the clique complex that extends ``f``.

Both are 1-Lipschitz in ``f`` for the sup norm, so the stability theorem
``d_B(D_k(f), D_k(g)) <= ||f - g||_inf`` (Patch-A, step 1) holds over edges alone under either.
Every diagram records its convention and diagrams under different conventions are never compared.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from onnverify.errors import InvalidValueError
from onnverify.topology._internal.graph_input import as_float_array, is_scene_like, resolve_graph

__all__ = ["CONVENTIONS", "Convention", "EdgeFiltration", "check_convention", "edge_filtration", "from_values", "vertex_values"]

Convention = Literal["zero", "min_incident"]
CONVENTIONS: tuple[str, ...] = ("zero", "min_incident")


def check_convention(convention: Any) -> str:
    """Return ``convention`` if it is one of :data:`CONVENTIONS`, else raise ``InvalidValueError``.

    Args:
        convention: the vertex convention to check (``"zero"`` or ``"min_incident"``).
    """
    if convention not in CONVENTIONS:
        raise InvalidValueError(f"convention={convention!r}: expected one of {list(CONVENTIONS)}",
                                field="convention")
    return str(convention)


def vertex_values(edges: np.ndarray, values: np.ndarray, n_nodes: int, convention: str) -> np.ndarray:
    """Vertex filtration values under ``convention`` (see the module docstring).

    Args:
        edges: ``(m, 2)`` int64 edges.
        values: ``(m,)`` edge values.
        n_nodes: number of vertices.
        convention: ``"zero"`` or ``"min_incident"``.
    """
    convention = check_convention(convention)
    if convention == "zero":
        if values.size and values.min() < 0:
            k = int(np.argmin(values))
            raise InvalidValueError(
                f"values[{k}] = {values[k]!r} < 0: the 'zero' vertex convention puts every vertex at 0, "
                f"which must not come after an edge; use convention='min_incident'", field="values", index=k)
        return np.zeros(n_nodes)
    out = np.full(n_nodes, np.inf)
    if values.size:
        np.minimum.at(out, edges[:, 0], values)
        np.minimum.at(out, edges[:, 1], values)
    out[~np.isfinite(out)] = 0.0  # isolated vertices
    return out


@dataclass(frozen=True)
class EdgeFiltration:
    """A filtration of a graph: one value per edge and per vertex, with its vertex convention.

    Built by :func:`edge_filtration` (``f_t`` of eq:filtration_function) or :func:`from_values`
    (any finite edge values); the sublevel sets ``G^a = {simplices with value <= a}`` are the
    filtration of eq:filtration that :func:`~onnverify.topology.persistence.diagrams` reads.

    Attributes:
        edges: ``(m, 2)`` int64 edges of the validated simple graph, in input order.
        values: ``(m,)`` edge values ``f(e_ij)``; for ``f_t`` they are
            ``alpha ||S_i - S_j||_2 + beta |Ric_F(e_ij)|`` (units: ``alpha`` times state units
            plus ``beta`` times curvature units).
        n_nodes: ``n``, the number of vertices (isolated vertices included).
        vertex_values: ``(n,)`` the vertex values ``f(v)`` fixed by ``convention`` (all 0 under
            ``"zero"``, the smallest incident edge value under ``"min_incident"``).
        convention: the vertex convention, ``"zero"`` (the paper's ``G_t^0``) or
            ``"min_incident"`` (module docstring); filtrations of different conventions are
            never compared.
        curvature: ``(m,)`` the ``Ric_F(e_ij)`` of eq:forman_ricci used in ``values``, or
            ``None`` when the values were given directly.
        alpha: the coefficient of the state-difference term of eq:filtration_function, or
            ``None`` when the values were given directly.
        beta: the coefficient of the ``|Ric_F|`` term of eq:filtration_function, or ``None``.
        source: the scene-like object the graph was read from, or ``None`` for plain arrays.
    """

    edges: np.ndarray
    values: np.ndarray
    n_nodes: int
    vertex_values: np.ndarray
    convention: str
    curvature: np.ndarray | None = None
    alpha: float | None = None
    beta: float | None = None
    source: Any = None

    def sup_distance(self, other: EdgeFiltration) -> float:
        """``||f - g||_inf`` over all simplices (edges and vertices) of the same graph."""
        if self.edges.shape != other.edges.shape or not np.array_equal(self.edges, other.edges):
            raise InvalidValueError("other.edges: ||f - g||_inf needs both filtrations on the same graph "
                                    "(same edges, same order)", field="edges")
        if self.convention != other.convention:
            raise InvalidValueError(f"other.convention={other.convention!r}: differs from "
                                    f"{self.convention!r}", field="convention")
        parts = [np.abs(self.values - other.values), np.abs(self.vertex_values - other.vertex_values)]
        return float(max((p.max() for p in parts if p.size), default=0.0))


def from_values(edges: Any, values: Any, n_nodes: int | None = None, *, convention: Convention = "zero") -> EdgeFiltration:
    """An :class:`EdgeFiltration` from given per-edge values (any real numbers, finite).

    Args:
        edges: ``(m, 2)`` integer edges, or a scene-like object.
        values: ``(m,)`` finite edge values.
        n_nodes: number of vertices (default ``edges.max() + 1``).
        convention: the vertex convention (module docstring).
    """
    g = resolve_graph(edges, n_nodes=n_nodes)
    vals = as_float_array(values, field="values", shape=(g.n_edges,))
    return EdgeFiltration(edges=g.edges, values=vals, n_nodes=g.n_nodes,
                          vertex_values=vertex_values(g.edges, vals, g.n_nodes, convention),
                          convention=check_convention(convention), source=g.source)


def edge_filtration(edges: Any, states: Any = None, *, alpha: float = 1.0, beta: float = 1.0,
                    edge_weight: Any = None, node_weight: Any = None, curvature: Any = None,
                    n_nodes: int | None = None, convention: Convention = "zero") -> EdgeFiltration:
    """``f_t(e_ij) = alpha ||S_i - S_j||_2 + beta |Ric_F(e_ij)|`` (eq:filtration_function).

    Args:
        edges: ``(m, 2)`` integer edges, or a scene-like object (its ``states`` and weights are used).
        states: ``(n, d)`` node states ``S_i`` (required unless ``edges`` is a scene).
        alpha, beta: the two non-negative coefficients of eq:filtration_function.
        edge_weight, node_weight: weights for ``Ric_F`` (eq:forman_ricci), default 1.
        curvature: precomputed ``(m,)`` ``Ric_F`` (skips eq:forman_ricci).
        convention: the vertex convention (module docstring).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    from onnverify.topology.curvature import forman_ricci

    for name, c in (("alpha", alpha), ("beta", beta)):
        if not (isinstance(c, (int, float, np.floating)) and np.isfinite(c) and c >= 0):
            raise InvalidValueError(f"{name}={c!r}: expected a finite number >= 0", field=name)
    g = resolve_graph(edges, edge_weight, node_weight, n_nodes=n_nodes)
    if states is None and is_scene_like(edges):
        states = getattr(edges, "states", None)
    if states is None:
        raise InvalidValueError("states: eq:filtration_function needs the node states S_i, got None",
                                field="states")
    s = as_float_array(states, field="states", shape=(g.n_nodes, None) if np.ndim(states) == 2 else (g.n_nodes,))
    if s.ndim == 1:
        s = s[:, None]
    if curvature is None:
        ric = forman_ricci(g.edges, g.edge_weight, g.node_weight, n_nodes=g.n_nodes)
    else:
        ric = as_float_array(curvature, field="curvature", shape=(g.n_edges,))
    diff = s[g.edges[:, 0]] - s[g.edges[:, 1]]
    values = float(alpha) * np.linalg.norm(diff, axis=1) + float(beta) * np.abs(ric)
    return EdgeFiltration(edges=g.edges, values=values, n_nodes=g.n_nodes,
                          vertex_values=vertex_values(g.edges, values, g.n_nodes, convention),
                          convention=check_convention(convention), curvature=ric, alpha=float(alpha),
                          beta=float(beta), source=g.source)
