"""Cochains on a scene graph: incidence ``B1``, edge Laplacian ``L1``, cycle matrix ``C``.

Conventions (def:graph_cochain): edge ``e = (s, t)`` is oriented from its source ``s`` to its
target ``t`` and ``B1[e, s] = -1``, ``B1[e, t] = +1``, so ``(B1 phi)_e = phi_t - phi_s`` is the
gradient of a node potential. ``L1 = B1 B1^T`` (eq:edge_laplacian) is ``m x m``; the harmonic
(loop) part of an edge signal is its component in ``Im(B1)^perp = ker B1^T``.

The fundamental cycles of a BFS spanning forest (def:contextual_topology) give the rows of the
default ``C``: the cycle of non-tree edge ``e = (u, v)`` runs ``u -> v`` along ``e`` (coefficient
``+1``) and back from ``v`` to ``u`` through the tree, so every row satisfies ``C B1 = 0`` and
``C`` restricted to the non-tree columns is the identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from onnverify.errors import ConnectivityError, InvalidValueError, ShapeError

__all__ = [
    "HodgeSplit",
    "NormEstimate",
    "SpanningForest",
    "components",
    "cycle_space_dim",
    "edge_laplacian",
    "edge_laplacian_operator",
    "fundamental_cycles",
    "hodge_split",
    "incidence",
    "node_laplacian",
    "norm_L1",
    "spanning_forest",
]

# Dense eigensolvers are exact to rounding and fast below this many nodes.
_DENSE_EIG_MAX_N = 1500


def _check_edges(edges: np.ndarray, n_nodes: int) -> np.ndarray:
    edges = np.asarray(edges)
    if edges.ndim != 2 or edges.shape[1] != 2:
        raise ShapeError(f"edges: expected an (m, 2) array, got shape {edges.shape}", field="edges")
    if edges.size and (edges.min() < 0 or edges.max() >= n_nodes):
        raise ShapeError(
            f"edges: node indices must lie in [0, {n_nodes}), got range "
            f"[{edges.min()}, {edges.max()}]",
            field="edges",
        )
    return edges.astype(np.int64, copy=False)


def incidence(edges: np.ndarray, n_nodes: int) -> sp.csr_array:
    """Return the oriented incidence ``B1`` (``m x n``, def:graph_cochain), sparse CSR, of the
    ``(m, 2)`` node-index array ``edges`` on ``n_nodes`` nodes.

    Row ``e = (s, t)`` holds ``-1`` at column ``s`` and ``+1`` at column ``t``.
    """
    edges = _check_edges(edges, n_nodes)
    m = edges.shape[0]
    rows = np.repeat(np.arange(m), 2)
    cols = edges.reshape(-1)
    data = np.tile(np.array([-1.0, 1.0]), m)
    return sp.csr_array((data, (rows, cols)), shape=(m, n_nodes))


def edge_laplacian(B1: sp.sparray) -> sp.csr_array:
    """Return ``L1 = B1 B1^T`` (eq:edge_laplacian) as a sparse matrix.

    ``L1`` fills in around hubs (a node of degree ``k`` contributes ``k^2`` entries); prefer
    :func:`edge_laplacian_operator` for matrix-vector products on large graphs.
    """
    return sp.csr_array(B1 @ B1.T)


def edge_laplacian_operator(B1: sp.sparray) -> spla.LinearOperator:
    """Return ``x -> B1 (B1^T x)``: ``L1`` as a linear operator, without forming it."""
    B1 = sp.csr_array(B1)
    B1T = sp.csr_array(B1.T)
    m = B1.shape[0]

    def matvec(x: np.ndarray) -> np.ndarray:
        return B1 @ (B1T @ x)

    return spla.LinearOperator((m, m), matvec=matvec, rmatvec=matvec, dtype=float)


def node_laplacian(B1: sp.sparray, weights: np.ndarray | None = None) -> sp.csc_array:
    """Return the node Laplacian ``L0 = B1^T W B1`` (``n x n``), ``W = diag(weights)``.

    Args:
        B1: the ``(m, n)`` oriented incidence of :func:`incidence`.
        weights: ``(m,)`` edge weights ``w_ij`` (the diagonal of ``W``); ``None`` (default)
            means ``W = I``. Not validated here (the scene validates its weights).
    """
    if weights is None:
        return sp.csc_array(B1.T @ B1)
    return sp.csc_array(B1.T @ (sp.diags_array(np.asarray(weights, dtype=float)) @ B1))


def components(edges: np.ndarray, n_nodes: int) -> np.ndarray:
    """Return the connected-component label of every node (labels ``0..k-1``) of the graph
    with ``n_nodes`` nodes and the ``(m, 2)`` node-index array ``edges``."""
    edges = _check_edges(edges, n_nodes)
    adj = sp.coo_array(
        (np.ones(edges.shape[0]), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes)
    )
    _, labels = csgraph.connected_components(adj, directed=False)
    return labels


def cycle_space_dim(n_edges: int, n_nodes: int, n_components: int) -> int:
    """Return ``dim ker B1^T = m - n + c`` (the number of fundamental cycles) for ``n_edges``
    edges, ``n_nodes`` nodes and ``n_components`` connected components."""
    return n_edges - n_nodes + n_components


@dataclass(frozen=True, eq=False)
class SpanningForest:
    """A BFS spanning forest ``T`` of the graph, one tree per connected component.

    Its non-tree edges close the fundamental cycles ``ell_1 .. ell_q`` whose signed indicators
    are the rows of ``C`` (def:contextual_topology). Made by :func:`spanning_forest`.

    Attributes:
        parent: ``(n,)`` int64, ``parent[v]`` is the node index of ``v``'s parent in ``T``,
            ``-1`` at a root.
        parent_edge: ``(n,)`` int64, ``parent_edge[v]`` is the index (row of ``edges``) of the
            edge joining ``v`` to its parent, ``-1`` at a root. The edge may be oriented either
            way (``v -> parent`` or ``parent -> v``).
        depth: ``(n,)`` int64 number of tree edges from ``v`` to its root (0 at roots).
        roots: ``(c,)`` int64 root of each component, the smallest node index in it, in
            component-label order.
        is_tree_edge: ``(m,)`` bool mask over ``edges``: True for the ``n - c`` edges of ``T``.
        labels: ``(n,)`` integer connected-component label ``0 .. c - 1`` of every node.
    """

    parent: np.ndarray
    parent_edge: np.ndarray
    depth: np.ndarray
    roots: np.ndarray
    is_tree_edge: np.ndarray
    labels: np.ndarray

    @property
    def nontree_edges(self) -> np.ndarray:
        """Indices of the ``q = m - n + c`` edges not in ``T``, ascending (one per fundamental cycle)."""
        return np.flatnonzero(~self.is_tree_edge)

    @property
    def n_components(self) -> int:
        """``c``, the number of connected components (= number of roots)."""
        return int(self.roots.size)


def _edge_lookup(edges: np.ndarray, n_nodes: int):
    """Return ``find(u, v) -> edge index`` for unordered pairs (vectorized)."""
    lo = np.minimum(edges[:, 0], edges[:, 1])
    hi = np.maximum(edges[:, 0], edges[:, 1])
    keys = lo * n_nodes + hi
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]

    def find(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        k = np.minimum(u, v) * n_nodes + np.maximum(u, v)
        pos = np.searchsorted(sorted_keys, k)
        return order[pos]

    return find


def spanning_forest(edges: np.ndarray, n_nodes: int) -> SpanningForest:
    """Return a BFS spanning forest of the graph (``n_nodes`` nodes, ``(m, 2)`` ``edges``),
    rooted at the smallest node index of each component.

    BFS keeps the tree shallow, which keeps fundamental cycles short (fewer nonzeros in ``C``)
    and holonomy products along tree paths well conditioned.
    """
    edges = _check_edges(edges, n_nodes)
    adj = sp.csr_array(
        (np.ones(edges.shape[0]), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes)
    )
    adj = adj + adj.T
    labels = components(edges, n_nodes)
    parent = np.full(n_nodes, -1, dtype=np.int64)
    depth = np.zeros(n_nodes, dtype=np.int64)
    roots = []
    for c in range(int(labels.max()) + 1 if n_nodes else 0):
        root = int(np.flatnonzero(labels == c)[0])
        roots.append(root)
        order, pred = csgraph.breadth_first_order(
            adj, root, directed=False, return_predecessors=True
        )
        members = order[1:]
        parent[members] = pred[members]
        # order is BFS order, so a parent's depth is final before its children's.
        for v in members:
            depth[v] = depth[parent[v]] + 1
    parent_edge = np.full(n_nodes, -1, dtype=np.int64)
    has_parent = parent >= 0
    if edges.shape[0]:
        find = _edge_lookup(edges, n_nodes)
        idx = np.flatnonzero(has_parent)
        parent_edge[idx] = find(idx, parent[idx])
    is_tree = np.zeros(edges.shape[0], dtype=bool)
    is_tree[parent_edge[has_parent]] = True
    return SpanningForest(
        parent=parent,
        parent_edge=parent_edge,
        depth=depth,
        roots=np.asarray(roots, dtype=np.int64),
        is_tree_edge=is_tree,
        labels=labels,
    )


def fundamental_cycles(
    edges: np.ndarray, n_nodes: int, forest: SpanningForest | None = None
) -> tuple[sp.csr_array, np.ndarray]:
    """Return ``(C, nontree)``: the fundamental-cycle matrix (``q x m``, def:contextual_topology)
    of a BFS spanning forest (``forest``, computed when ``None``) of the graph with ``n_nodes``
    nodes and ``(m, 2)`` ``edges``, and the non-tree edge of each row.

    Row ``l`` is the signed indicator of the cycle closed by non-tree edge ``nontree[l]``; the
    walk to the lowest common ancestor is vectorized over all cycles at once.
    """
    edges = _check_edges(edges, n_nodes)
    if forest is None:
        forest = spanning_forest(edges, n_nodes)
    nontree = forest.nontree_edges
    q, m = nontree.size, edges.shape[0]
    rows: list[np.ndarray] = [np.arange(q)]
    cols: list[np.ndarray] = [nontree]
    vals: list[np.ndarray] = [np.ones(q)]
    u = edges[nontree, 0].copy()
    v = edges[nontree, 1].copy()
    line = np.arange(q)
    parent, pedge, depth = forest.parent, forest.parent_edge, forest.depth
    # The cycle is u -(e)-> v, then v up to the LCA (along the walk), then down to u.
    while True:
        active = u != v
        if not active.any():
            break
        up_v = active & (depth[v] >= depth[u])
        up_u = active & ~up_v
        for mask, node, going_up in ((up_v, v, True), (up_u, u, False)):
            if not mask.any():
                continue
            x = node[mask]
            te = pedge[x]
            along = edges[te, 0] == x  # tree edge oriented child -> parent
            sign = np.where(along, 1.0, -1.0)
            if not going_up:
                sign = -sign  # this part of the cycle is walked parent -> child
            rows.append(line[mask])
            cols.append(te)
            vals.append(sign)
            node[mask] = parent[x]
    C = sp.csr_array(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(q, m)
    )
    return C, nontree


@dataclass(frozen=True, eq=False)
class HodgeSplit:
    """The orthogonal split ``signal = gradient + harmonic`` of ``X = Im(B1) (+) Im(B1)^perp``
    (def:edge_laplacian). Made by :func:`hodge_split`; all edge arrays are in edge order and in
    the units of the input signal.

    Attributes:
        signal: ``(m,)`` the edge signal ``x`` that was split (float copy of the input).
        gradient: ``(m,)`` ``B1 phi``, the orthogonal (unweighted) projection of ``x`` onto
            ``Im(B1)``: the part explained by node potentials.
        harmonic: ``(m,)`` ``x - gradient``, in ``ker B1^T = ker L1`` up to the rounding of the
            grounded solve: the loop part that the cycle constraints ``C x`` see.
        potential: ``(n,)`` node potential ``phi`` with ``gradient = B1 phi``, grounded to 0 at
            each component's root (``phi`` is otherwise defined up to a constant per component).
    """

    signal: np.ndarray
    gradient: np.ndarray
    harmonic: np.ndarray
    potential: np.ndarray


def grounded_laplacian_factor(B1: sp.sparray, roots: np.ndarray, weights=None):
    """Return ``(solve, keep)``: a sparse factorization of ``B1^T W B1`` with the forest roots
    grounded (rows/columns removed), so that it is nonsingular; ``keep`` are the kept nodes."""
    n = B1.shape[1]
    keep = np.setdiff1d(np.arange(n), roots)
    L0 = node_laplacian(B1, weights)
    Lr = sp.csc_array(L0[keep][:, keep])
    if Lr.shape[0] == 0:
        return (lambda rhs: np.zeros((0,) + np.shape(rhs)[1:])), keep
    from onnverify._internal.program_factor import spd_factor

    return spd_factor(Lr).solve, keep


def hodge_split(x: np.ndarray, B1: sp.sparray, *, roots: np.ndarray | None = None) -> HodgeSplit:
    """Split an edge signal into its ``Im(B1)`` part and its harmonic part (def:edge_laplacian).

    Solves the grounded Laplacian system ``B1^T B1 phi = B1^T x``; ``gradient = B1 phi`` is the
    orthogonal projection of ``x`` onto ``Im(B1)``.

    Args:
        x: ``(m,)`` edge signal (a 1-cochain), any unit; the parts keep that unit.
        B1: the ``(m, n)`` oriented incidence of :func:`incidence`.
        roots: one grounded node per connected component (``phi = 0`` there), e.g.
            :attr:`SpanningForest.roots`; ``None`` (default) takes the smallest node index of
            each component of ``B1``'s graph.
    """
    x = np.asarray(x, dtype=float)
    m, n = B1.shape
    if x.shape != (m,):
        raise ShapeError(f"x: expected shape ({m},), got {x.shape}", field="x")
    if roots is None:
        absB = abs(sp.csr_array(B1))
        _, labels = csgraph.connected_components(absB.T @ absB, directed=False)
        roots = np.array([np.flatnonzero(labels == c)[0] for c in range(labels.max() + 1)])
    solve, keep = grounded_laplacian_factor(B1, roots)
    phi = np.zeros(n)
    phi[keep] = solve((B1.T @ x)[keep])
    grad = B1 @ phi
    return HodgeSplit(signal=x, gradient=grad, harmonic=x - grad, potential=phi)


@dataclass(frozen=True, eq=False)
class NormEstimate:
    """The spectral norm ``||L1||_2 = lambda_max(B1 B1^T)`` (eq:edge_laplacian) and how it was obtained.

    Made by :func:`norm_L1`.

    Attributes:
        value: ``||L1||_2`` (for an unweighted incidence, dimensionless; at most ``2 max deg``).
        method: ``"dense"`` (``numpy.linalg.eigvalsh`` on ``B1^T B1``), ``"lanczos"``
            (``scipy.sparse.linalg.eigsh``) or ``"empty"`` (no edges: ``value = 0``).
        exact: True when ``value`` is correct to rounding (``"dense"`` and ``"empty"``); False
            for Lanczos, whose answer is only as accurate as ``tolerance``.
        tolerance: the relative tolerance passed to ``eigsh`` (``0.0`` when ``exact``).
    """

    value: float
    method: str
    exact: bool
    tolerance: float


def norm_L1(B1: sp.sparray, *, method: str = "auto", tolerance: float = 1e-10) -> NormEstimate:
    """Compute ``||L1||_2 = lambda_max(B1 B1^T) = lambda_max(B1^T B1)`` (computed, not bounded).

    The node Laplacian ``B1^T B1`` (``n x n``) has the same nonzero spectrum as ``L1`` and is
    smaller, so the eigenvalue is taken from it: dense ``eigvalsh`` for ``n <= 1500``
    (``method="dense"``), Lanczos ``eigsh`` otherwise (``method="lanczos"``) with relative
    ``tolerance``.

    Args:
        B1: the ``(m, n)`` oriented incidence of :func:`incidence`.
        method: ``"auto"`` (default: dense for ``n <= 1500``, Lanczos above), ``"dense"`` or
            ``"lanczos"``.
        tolerance: relative tolerance of Lanczos (default ``1e-10``); unused by the dense path.
    """
    n = B1.shape[1]
    if B1.shape[0] == 0:
        return NormEstimate(0.0, "empty", True, 0.0)
    if method not in ("auto", "dense", "lanczos"):
        raise InvalidValueError(f"method={method!r}: expected 'auto', 'dense' or 'lanczos'", field="method")
    L0 = node_laplacian(B1)
    if method == "dense" or (method == "auto" and n <= _DENSE_EIG_MAX_N):
        value = float(np.linalg.eigvalsh(L0.toarray())[-1])
        return NormEstimate(value, "dense", True, 0.0)
    vals = spla.eigsh(L0, k=1, which="LA", tol=tolerance, return_eigenvectors=False)
    return NormEstimate(float(vals[-1]), "lanczos", False, tolerance)


def require_connected(labels: np.ndarray, node_ids, *, program: str) -> None:
    """Raise :class:`ConnectivityError` naming the components when there is more than one."""
    k = int(labels.max()) + 1 if labels.size else 0
    if k <= 1:
        return
    parts = []
    for c in range(min(k, 5)):
        members = [str(node_ids[i]) for i in np.flatnonzero(labels == c)[:4]]
        more = "" if (labels == c).sum() <= 4 else ", ..."
        parts.append("{" + ", ".join(members) + more + "}")
    raise ConnectivityError(
        f"{program} needs a connected graph; the scene has {k} components: "
        + ", ".join(parts)
        + (" ..." if k > 5 else "")
        + ". Add edges joining them or solve each component as its own scene.",
        field="edges",
        n_components=k,
    )
