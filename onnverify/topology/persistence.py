"""Persistence diagrams of an edge filtration (eq:filtration), with gudhi and a union-find fast path.

Two complexes:

* ``complex="graph"``: the graph itself (vertices and edges). ``H0`` and ``H1`` only. ``H1`` bars
  are born at the edges that close a cycle and never die (a graph has no 2-simplices).
* ``complex="clique"``: its clique (flag) complex up to dimension ``max_dim + 1``, a simplex
  entering at the largest value of its edges; ``H0 .. H_max_dim``. Its size is bounded before
  gudhi expands it (:class:`onnverify.errors.OverBudgetError` when over ``max_simplices``).

For the bare graph the union-find sweep (Kruskal) gives the same diagrams as gudhi: under the
``"zero"`` convention the ``H0`` deaths are the minimum-spanning-forest edge values, the ``H1``
births the values of the other edges; under ``"min_incident"`` the elder rule is applied along
the forest edges in filtration order. Zero-length bars are dropped in both paths (gudhi drops
them too), so both return the same multisets exactly.

gudhi 3.13 traps handled here: ``insert_batch`` takes a ``(2, m)`` array (an ``(m, 2)`` array
silently inserts other simplices), isolated vertices are inserted separately, ``H1`` of a bare
graph needs ``persistence_dim_max=True``, and NaN values crash it (refused first).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

from onnverify.errors import InvalidValueError, OverBudgetError
from onnverify.topology._internal.graph_input import is_scene_like
from onnverify.topology.filtration import EdgeFiltration, check_convention, from_values

__all__ = ["DEFAULT_MAX_SIMPLICES", "Diagrams", "clique_complex_size_bound", "diagrams", "simplex_tree"]

DEFAULT_MAX_SIMPLICES = 2_000_000


class Diagrams(tuple):
    """Persistence diagrams by dimension: ``D[k]`` is a ``(p, 2)`` array of ``(birth, death)``.

    A tuple (``D[0]`` is ``H0``, ``D[1]`` is ``H1``, ...; ``max_dim = len(D) - 1``) carrying how
    it was computed. Births and deaths are filtration values (units of ``f``,
    eq:filtration_function); ``inf`` marks an infinite death; zero-length bars are dropped and
    rows are sorted by ``(birth, death)``. Usually made by :func:`diagrams`.

    Args:
        dims: one ``(p_k, 2)`` float array of ``(birth, death)`` rows per dimension
            ``k = 0 .. max_dim``, stored as given.
        convention: the vertex convention of the filtration (``"zero"`` or ``"min_incident"``);
            diagrams of different conventions are never compared.
        complex: ``"graph"`` (vertices and edges; ``H1`` bars never die) or ``"clique"`` (the
            clique complex, where triangles can kill ``H1`` bars).
        method: ``"union_find"`` (the Kruskal sweep) or ``"gudhi"``; both give the same
            multisets, the tag is for provenance.
    """

    convention: str
    complex: str
    method: str

    def __new__(cls, dims: list[np.ndarray], *, convention: str, complex: str, method: str) -> Diagrams:
        obj = super().__new__(cls, tuple(dims))
        obj.convention = convention
        obj.complex = complex
        obj.method = method
        return obj

    def __reduce__(self):  # keep the attributes through pickling (process pools)
        return (_rebuild, (list(self), self.convention, self.complex, self.method))

    @property
    def max_dim(self) -> int:
        return len(self) - 1

    def to_lists(self) -> dict[str, list[list[float | str]]]:
        """JSON-compatible form ``{"0": [[b, d], ...], ...}`` with ``"inf"`` for infinite deaths."""
        return {str(k): [[float(b), "inf" if np.isinf(d) else float(d)] for b, d in dk] for k, dk in enumerate(self)}


def _rebuild(dims, convention, complex, method):
    return Diagrams(dims, convention=convention, complex=complex, method=method)


def _clean(points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    pts = pts[pts[:, 1] != pts[:, 0]]  # zero-length bars (hera refuses diagonal points)
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    return pts[order]


def clique_complex_size_bound(edges: np.ndarray, n_nodes: int, top_dim: int) -> int:
    """An upper bound on the number of simplices of the clique complex up to ``top_dim``.

    Exact up to dimension 2 (triangles counted by ``trace(A^3) / 6`` on the sparse adjacency);
    for ``k >= 3`` each ``k``-clique is counted from each of its vertices:
    ``#k-simplices <= sum_v C(deg v, k) / (k + 1)``.

    Args:
        edges: ``(m, 2)`` int64 edges of a simple graph.
        n_nodes: number of vertices.
        top_dim: the highest simplex dimension counted.
    """
    m = edges.shape[0]
    total = n_nodes + (m if top_dim >= 1 else 0)
    if top_dim >= 2 and m:
        a = sp.coo_matrix((np.ones(m), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes)).tocsr()
        a = a + a.T
        total += int(round((a @ a).multiply(a).sum() / 6.0))
    if top_dim >= 3:
        from scipy.special import comb

        deg = np.bincount(edges.ravel(), minlength=n_nodes)
        for k in range(3, top_dim + 1):
            total += int(np.ceil(comb(deg, k).sum() / (k + 1)))
    return total


def _union_find(f: EdgeFiltration, max_dim: int) -> list[np.ndarray]:
    n, m = f.n_nodes, f.edges.shape[0]
    order = np.argsort(f.values, kind="stable")  # filtration order, ties by index
    rank = np.empty(m, dtype=np.int64)
    rank[order] = np.arange(m)
    in_tree = np.zeros(m, dtype=bool)
    if m:
        # Distinct positive weights (rank + 1) make the forest unique and avoid csgraph's
        # reading of explicit zeros as missing edges.
        g = sp.csr_matrix((rank + 1.0, (f.edges[:, 0], f.edges[:, 1])), shape=(n, n))
        tree = minimum_spanning_tree(g).tocoo()
        in_tree[order[tree.data.astype(np.int64) - 1]] = True  # data holds rank + 1
    sorted_vals = f.values[order]
    tree_sorted = in_tree[order]
    if f.convention == "zero":
        # Already in (birth, death) order: births 0, deaths ascending, then the c infinite bars.
        deaths = sorted_vals[tree_sorted]
        deaths = deaths[deaths != 0.0]
        n_comp = n - int(tree_sorted.sum())
        h0 = np.zeros((deaths.size + n_comp, 2))
        h0[: deaths.size, 1] = deaths
        h0[deaths.size:, 1] = np.inf
        dims = [h0]
    else:
        n_comp, labels = connected_components(
            sp.csr_matrix((np.ones(m), (f.edges[:, 0], f.edges[:, 1])), shape=(n, n)), directed=False)
        comp_birth = np.full(n_comp, np.inf)
        np.minimum.at(comp_birth, labels, f.vertex_values)
        h0_inf = np.column_stack([comp_birth, np.full(n_comp, np.inf)])
        tree_edges = order[tree_sorted]
        parent = list(range(n))
        birth = f.vertex_values.tolist()
        bars: list[tuple[float, float]] = []
        for (u, v), t in zip(f.edges[tree_edges].tolist(), f.values[tree_edges].tolist()):
            while parent[u] != u:
                parent[u] = parent[parent[u]]
                u = parent[u]
            while parent[v] != v:
                parent[v] = parent[parent[v]]
                v = parent[v]
            if birth[u] > birth[v]:
                u, v = v, u
            bars.append((birth[v], t))  # elder rule: the younger root dies
            parent[v] = u
        dims = [_clean(np.vstack([np.array(bars, dtype=np.float64).reshape(-1, 2), h0_inf]))]
    if max_dim >= 1:
        births = sorted_vals[~tree_sorted]  # ascending already; cycles never die in a graph
        dims.append(np.column_stack([births, np.full(births.size, np.inf)]))
    return dims


def simplex_tree(f: EdgeFiltration, top_dim: int = 1) -> Any:
    """A ``gudhi.SimplexTree`` of the filtration: vertices, edges, and the clique expansion up to
    ``top_dim`` (a simplex enters at the largest value of its faces)."""
    import gudhi

    st = gudhi.SimplexTree()
    if f.n_nodes:
        # Isolated vertices exist only if inserted on their own.
        st.insert_batch(np.arange(f.n_nodes, dtype=np.int64)[None, :], f.vertex_values)
    if f.edges.shape[0]:
        st.insert_batch(np.ascontiguousarray(f.edges.T), f.values)  # (2, m), not (m, 2)
    if top_dim >= 2:
        st.expansion(top_dim)
    return st


def _gudhi(f: EdgeFiltration, max_dim: int, complex: str, max_simplices: int) -> list[np.ndarray]:
    top = 1 if complex == "graph" else max_dim + 1
    if complex == "clique":
        bound = clique_complex_size_bound(f.edges, f.n_nodes, top)
        if bound > max_simplices:
            raise OverBudgetError(
                f"max_dim={max_dim}: the clique complex up to dimension {top} may have up to {bound} simplices, "
                f"over max_simplices={max_simplices}; lower max_dim or raise max_simplices",
                field="max_dim", bound=bound, budget=max_simplices)
    st = simplex_tree(f, top)
    st.compute_persistence(persistence_dim_max=True)
    return [_clean(st.persistence_intervals_in_dimension(k)) for k in range(max_dim + 1)]


def diagrams(edges: Any, values: Any = None, n_nodes: int | None = None, max_dim: int = 1, *,
             convention: str = "zero", complex: Literal["graph", "clique"] = "graph",
             method: Literal["auto", "union_find", "gudhi"] = "auto",
             max_simplices: int = DEFAULT_MAX_SIMPLICES) -> Diagrams:
    """Persistence diagrams ``D_0 .. D_max_dim`` of the sublevel filtration (eq:filtration).

    Args:
        edges: ``(m, 2)`` integer edges, an :class:`EdgeFiltration` (then ``values``,
            ``n_nodes`` and ``convention`` come from it), or a scene-like object with states (then
            its filtration ``f_t`` with ``alpha = beta = 1`` is used unless ``values`` are given).
        values: ``(m,)`` finite edge values ``f(e)``.
        n_nodes: number of vertices (isolated vertices count as components).
        max_dim: highest homology dimension (at most 1 for ``complex="graph"``).
        convention: the vertex convention (:mod:`onnverify.topology.filtration`).
        complex: ``"graph"`` (the graph itself) or ``"clique"`` (its flag complex).
        method: ``"union_find"`` (bare graph only), ``"gudhi"``, or ``"auto"`` (union-find for the
            bare graph under the ``"zero"`` convention, gudhi otherwise).
        max_simplices: size budget of the clique expansion.

    Returns:
        :class:`Diagrams`: one ``(p, 2)`` array per dimension, ``inf`` for infinite deaths.
    """
    if isinstance(edges, EdgeFiltration):
        f = edges
        if values is not None:
            raise InvalidValueError("values: given twice (the EdgeFiltration already has them)", field="values")
    elif values is None and is_scene_like(edges) and getattr(edges, "states", None) is not None:
        # a scene: its own filtration f_t (eq:filtration_function, alpha = beta = 1)
        from onnverify.topology.filtration import edge_filtration

        f = edge_filtration(edges, convention=check_convention(convention))  # type: ignore[arg-type]
    else:
        if values is None:
            raise InvalidValueError("values: expected (m,) edge filtration values, got None", field="values")
        f = from_values(edges, values, n_nodes, convention=check_convention(convention))
    if complex not in ("graph", "clique"):
        raise InvalidValueError(f"complex={complex!r}: expected 'graph' or 'clique'", field="complex")
    if isinstance(max_dim, bool) or not isinstance(max_dim, (int, np.integer)) or max_dim < 0:
        raise InvalidValueError(f"max_dim={max_dim!r}: expected an integer >= 0", field="max_dim")
    if complex == "graph" and max_dim > 1:
        raise InvalidValueError(f"max_dim={max_dim}: a bare graph has only H0 and H1; use complex='clique' "
                                f"for higher dimensions", field="max_dim")
    if method not in ("auto", "union_find", "gudhi"):
        raise InvalidValueError(f"method={method!r}: expected 'auto', 'union_find' or 'gudhi'", field="method")
    if method == "union_find" and complex != "graph":
        raise InvalidValueError("method='union_find': only for complex='graph' (the clique complex needs gudhi)",
                                field="method")
    if method == "auto":
        method = "union_find" if complex == "graph" and f.convention == "zero" else "gudhi"
    dims = _union_find(f, int(max_dim)) if method == "union_find" else _gudhi(f, int(max_dim), complex, max_simplices)
    return Diagrams(dims, convention=f.convention, complex=complex, method=method)
