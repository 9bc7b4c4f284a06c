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


def _bfs_levels(pred_pos: np.ndarray, n_visited: int) -> np.ndarray:
    """Return the BFS level of every position of a BFS order, given ``pred_pos[i]``, the
    position of the parent of the node at position ``i + 1`` (nondecreasing: BFS discovers
    children in the order it dequeues parents). Position 0 is level 0."""
    bounds = [0, 1]
    while bounds[-1] < n_visited:
        # The next level ends after the last node whose parent lies in the current level.
        bounds.append(1 + int(np.searchsorted(pred_pos, bounds[-1], side="left")))
    return np.repeat(np.arange(len(bounds) - 1), np.diff(bounds))


def spanning_forest(edges: np.ndarray, n_nodes: int) -> SpanningForest:
    """Return a BFS spanning forest of the graph (``n_nodes`` nodes, ``(m, 2)`` ``edges``),
    rooted at the smallest node index of each component.

    BFS keeps the tree shallow, which keeps fundamental cycles short (fewer nonzeros in ``C``)
    and holonomy products along tree paths well conditioned.

    One BFS (``scipy.sparse.csgraph.breadth_first_order``) from a virtual node joined to every
    root visits all components at once in ``O(n + m)``; within a component the queue order, and
    so every parent, is the one a BFS from that component's root gives. Depths come from the
    level boundaries of the BFS order (one binary search per level), not a per-node loop.
    """
    edges = _check_edges(edges, n_nodes)
    m = edges.shape[0]
    # The symmetric adjacency, its rows sorted (the BFS scans neighbours in ascending order),
    # from both orientations at once: one COO -> CSR conversion and row sort instead of a
    # conversion, a transpose and a sorted merge (A + A^T).
    both = np.empty((2, 2 * m), dtype=np.int32 if n_nodes < np.iinfo(np.int32).max else np.int64)
    both[0, :m], both[0, m:] = edges[:, 0], edges[:, 1]
    both[1, :m], both[1, m:] = edges[:, 1], edges[:, 0]
    adj = sp.csr_array((np.ones(2 * m), (both[0], both[1])), shape=(n_nodes, n_nodes))
    parent = np.full(n_nodes, -1, dtype=np.int64)
    depth = np.zeros(n_nodes, dtype=np.int64)
    if n_nodes:
        # One BFS from node 0 first: when it reaches every node (a connected scene, the usual
        # case) it is the forest, the one the virtual-node BFS below gives, without the
        # components pass (a transpose and a second sweep: 0.23 of 0.6 s at 1e6 edges).
        order, pred = csgraph.breadth_first_order(adj, 0, directed=True, return_predecessors=True)
        if order.size == n_nodes:
            pos = np.empty(n_nodes, dtype=np.int64)
            pos[order] = np.arange(n_nodes)
            depth[order] = _bfs_levels(pos[pred[order[1:]]], n_nodes)
            parent[order[1:]] = pred[order[1:]]
            return _forest_of(edges, parent, depth, np.zeros(1, dtype=np.int64),
                              np.zeros(n_nodes, dtype=np.int32))
    _, labels = csgraph.connected_components(adj, directed=False)
    # connected_components numbers components in order of their smallest node, so the first
    # occurrence of each label is that component's smallest node, in label order: the nodes
    # whose label exceeds every label before them (a running maximum, not a sort)
    new_label = np.ones(n_nodes, dtype=bool)
    new_label[1:] = labels[1:] > np.maximum.accumulate(labels)[:-1]
    roots = np.flatnonzero(new_label).astype(np.int64)
    if n_nodes:
        # Append the virtual node n_nodes at the end of each root's row (after its neighbours,
        # so the scan order of real neighbours is unchanged) and give it the roots as its row.
        counts = np.diff(adj.indptr).astype(np.int64)
        extra = np.zeros(n_nodes + 1, dtype=np.int64)
        extra[roots] = 1
        new_counts = np.concatenate([counts, [0]]) + extra
        new_counts[n_nodes] = roots.size
        indptr = np.concatenate([[0], np.cumsum(new_counts)])
        indices = np.empty(int(indptr[-1]), dtype=np.int64)
        real = np.ones(indices.size, dtype=bool)
        real[indptr[roots + 1] - 1] = False  # last slot of each root's row
        real[indptr[n_nodes]:] = False
        indices[real] = adj.indices
        indices[indptr[roots + 1] - 1] = n_nodes
        indices[indptr[n_nodes]:] = roots
        aug = sp.csr_array((np.ones(indices.size), indices, indptr), shape=(n_nodes + 1,) * 2)
        # aug is symmetric: a directed BFS scans every neighbour once, in the same order as
        # the undirected one (which also scans the transpose, and builds it first).
        order, pred = csgraph.breadth_first_order(
            aug, n_nodes, directed=True, return_predecessors=True
        )
        pos = np.empty(n_nodes + 1, dtype=np.int64)
        pos[order] = np.arange(order.size)
        level = _bfs_levels(pos[pred[order[1:]]], order.size)
        members = order[1:]
        depth[members] = level[1:] - 1
        p = pred[members].astype(np.int64)
        p[p == n_nodes] = -1
        parent[members] = p
    return _forest_of(edges, parent, depth, roots, labels)


def _forest_of(edges: np.ndarray, parent: np.ndarray, depth: np.ndarray, roots: np.ndarray,
               labels: np.ndarray) -> SpanningForest:
    """The :class:`SpanningForest` of the BFS ``parent`` array: each node's parent edge is the
    lowest-indexed edge joining it to its parent, found in one scan of the edge list (an edge
    ``(s, t)`` is a candidate for ``s`` when ``parent[s] == t``, for ``t`` when ``parent[t] == s``;
    a sort of all ``m`` edge keys did the same in 4x the time)."""
    n_nodes, m = parent.size, edges.shape[0]
    parent_edge = np.full(n_nodes, -1, dtype=np.int64)
    has_parent = parent >= 0
    if m:
        s, t = edges[:, 0], edges[:, 1]
        up_s = parent[s] == t
        hit = np.flatnonzero(up_s | (parent[t] == s))
        child = np.where(up_s[hit], s[hit], t[hit])
        # repeated children (parallel edges): numpy assigns in order, so the last write wins;
        # reversed, that is the lowest edge index
        parent_edge[child[::-1]] = hit[::-1]
    is_tree = np.zeros(m, dtype=bool)
    is_tree[parent_edge[has_parent]] = True
    return SpanningForest(
        parent=parent,
        parent_edge=parent_edge,
        depth=depth,
        roots=roots,
        is_tree_edge=is_tree,
        labels=labels,
    )


def _walk_order(lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(order, live)`` for walkers of the given path ``lengths``: ``order`` sorts them
    longest first (stable, so equal lengths keep their order) and ``live[k]`` is the number of
    walkers still walking at step ``k`` (length ``> k``): at every step the walkers still
    walking are a prefix ``order[:live[k]]``, a slice, not a mask."""
    longest = int(lengths.max(initial=0))
    key = -lengths.astype(np.int16) if longest < np.iinfo(np.int16).max else -lengths
    order = np.argsort(key, kind="stable")  # a radix sort for int16 keys
    live = lengths.size - np.cumsum(np.bincount(lengths, minlength=longest)[:longest])
    return order, live


def _climb_to_children_of_lca(up: np.ndarray, depth: np.ndarray, a: np.ndarray,
                              b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Binary lifting: for pairs of distinct nodes ``(a[i], b[i])`` of one tree at the same
    depth, return the two children of their lowest common ancestor on the way up from them
    (the ancestor is their parent ``up[.]``). ``O((n + q) log depth)``; the ancestor table goes
    only as deep as the deepest pair needs."""
    if not a.size:
        return a, b
    levels = max(1, int(depth[a].max()).bit_length())
    table = [up]
    for _ in range(1, levels):
        table.append(table[-1][table[-1]])
    for k in reversed(range(levels)):
        ta, tb = table[k][a], table[k][b]
        differ = ta != tb
        a = np.where(differ, ta, a)
        b = np.where(differ, tb, b)
    return a, b


def fundamental_cycles(
    edges: np.ndarray, n_nodes: int, forest: SpanningForest | None = None
) -> tuple[sp.csr_array, np.ndarray]:
    """Return ``(C, nontree)``: the fundamental-cycle matrix (``q x m``, def:contextual_topology)
    of a BFS spanning forest (``forest``, computed when ``None``) of the graph with ``n_nodes``
    nodes and ``(m, 2)`` ``edges``, and the non-tree edge of each row.

    Row ``l`` is the signed indicator of the cycle closed by non-tree edge ``nontree[l]``:
    ``+1`` on ``e = (u, v)``, then the tree path from ``v`` up to the lowest common ancestor
    ``w`` and down from ``w`` to ``u``, each tree edge signed by whether the walk follows its
    orientation. ``C`` is in canonical CSR form (sorted column indices, no duplicates).

    Cost ``O(nnz(C) + (n + q) log depth)``, in three vectorized passes over the ``q`` cycles:
    the deeper endpoint of each closing edge walks up to the depth of the other (lengths known
    from the depths alone); one step up, then binary lifting for the pairs that step does not
    join, takes the two nodes at equal depth to the children of their common ancestor, which
    gives every row's length and so the CSR row pointers; then both walk up to the ancestor.
    Walkers go longest first, so the ones still walking at a step are a prefix (a slice, not a
    mask), and each step is one gather of parents and one write of the nodes walked. Rows are
    laid out in blocks of one length; one gather turns the nodes walked into sort keys (column
    and sign), numpy sorts each ``(rows x length)`` block along its rows, and one scatter puts
    the sorted rows in their places in ``C``.
    """
    edges = _check_edges(edges, n_nodes)
    if forest is None:
        forest = spanning_forest(edges, n_nodes)
    nontree = forest.nontree_edges
    q, m, n = nontree.size, edges.shape[0], n_nodes
    from onnverify._internal import compiled

    if q and compiled.wanted():
        return _compiled_cycles(compiled.module, edges, forest, nontree), nontree
    parent, pedge, depth = forest.parent, forest.parent_edge, forest.depth
    has_parent = pedge >= 0
    up = np.where(has_parent, parent, np.arange(n))  # a root is its own parent
    # up_sign[x]: coefficient of x's parent edge in a walk from x up to its parent.
    up_sign = np.zeros(n)
    up_sign[has_parent] = np.where(
        edges[pedge[has_parent], 0] == np.flatnonzero(has_parent), 1.0, -1.0
    )
    # Walk nodes: x is node x walked up (the v side, signs as walked), n + x is x walked on the
    # u side (walked down, signs flipped), 2n + l the closing edge of row l (coefficient +1).
    up2 = np.concatenate([up, up + n])
    u = edges[nontree, 0]
    v = edges[nontree, 1]
    depth_u, depth_v = depth[u], depth[v]
    u_deeper = depth_u > depth_v
    deep = np.where(u_deeper, u + n, v)
    shallow = np.where(u_deeper, v, u + n)
    lift = np.abs(depth_u - depth_v)
    del depth_u, depth_v
    # 1. the deeper end walks up `lift` steps to `deep` (still unknown row positions: the nodes
    #    walked go to a buffer, step by step, and are placed once the rows are laid out)
    order1, live1 = _walk_order(lift)
    cur = deep[order1]
    lifted = np.empty(int(lift.sum()), dtype=np.int64)
    at = 0
    for c in live1.tolist():
        block = lifted[at:at + c]
        block[...] = cur[:c]
        cur[:c] = up2[block]
        at += c
    deep[order1] = cur
    # 2. the two ends at equal depth climb to the children of their common ancestor: its
    #    distance `climb` from them gives each row's length 1 + lift + 2 climb
    a, b = deep - n * u_deeper, shallow - n * ~u_deeper
    # most closing edges close a triangle (40% at 1e5 edges): one step up meets for them, and
    # binary lifting runs on the others only, from that step
    up_a, up_b = up[a], up[b]
    climb = (a != b).astype(np.int64)
    far = np.flatnonzero(up_a != up_b)
    ca, _ = _climb_to_children_of_lca(up, depth, up_a[far], up_b[far])
    climb[far] = depth[a[far]] - depth[ca] + 1
    del a, b, up_a, up_b, ca, far, u, v
    length = 1 + lift + 2 * climb
    indptr = np.zeros(q + 1, dtype=np.int64)
    np.cumsum(length, out=indptr[1:])
    nnz = int(indptr[-1])
    # The walks write a layout grouped by row length (rows in the order `by_length`): the rows
    # of one length form one block, stored place-major (entry p of the block's i-th row at
    # p * rows + i), so that at each step the walkers of a block write runs of consecutive
    # entries, not one entry per row (the whole construction 0.88x at 1e6 edges). numpy sorts
    # each block, turned row-major, along its rows in one call (about a quarter of the time
    # of scipy's row-by-row sort_indices at 1e5 edges) before it goes to its rows of C.
    by_length, _ = _walk_order(length)
    grouped_length = length[by_length]
    grouped_start = np.zeros(q + 1, dtype=np.int64)
    np.cumsum(grouped_length, out=grouped_start[1:])
    bounds = (np.flatnonzero(np.diff(grouped_length)) + 1).tolist()
    blocks = list(zip([0, *bounds], [*bounds, q])) if q else []
    block_lo = np.zeros(q, dtype=np.int64)
    block_lo[bounds] = np.diff([0, *bounds])
    np.cumsum(block_lo, out=block_lo)  # the first row (in by_length order) of each row's block
    row_stride = np.empty(q, dtype=np.int64)  # rows in the block: the stride between places
    row_base = np.empty(q, dtype=np.int64)  # place 0 of the row
    rows_in_block = np.diff([0, *bounds, q]).astype(np.int64) if q else np.zeros(0, np.int64)
    row_stride[by_length] = np.repeat(rows_in_block, rows_in_block)
    row_base[by_length] = grouped_start[block_lo] + np.arange(q) - block_lo
    # the walk node of every entry of C, then (below) its position in C; int64, numpy's index
    # type (int32 index arrays cost 1.1x the whole construction in casts at 1e5 edges)
    walked = np.empty(nnz, dtype=np.int64)
    walked[row_base] = 2 * n + np.arange(q)
    # the lift's nodes, block k of the buffer being step k, to places 1 + k of their rows
    at = (row_base + row_stride)[order1]
    stride = row_stride[order1]
    taken = 0
    for c in live1.tolist():
        walked[at[:c]] = lifted[taken:taken + c]
        at[:c] += stride[:c]
        taken += c
    del lifted
    # 3. both ends walk up `climb` steps, written in place: the deeper side after the lift,
    #    the other after it
    # walkers: the deeper sides, then the other sides, each in the rows' block order, so that
    # the walkers of one block and side are consecutive and write one run per step (0.87x
    # the construction at 1e6 edges against walkers in row order, sides interleaved)
    side_start = np.empty(2 * q, dtype=np.int64)
    side_start[:q] = (row_base + (1 + lift) * row_stride)[by_length]
    side_start[q:] = side_start[:q] + (climb * row_stride)[by_length]
    side_node = np.concatenate([deep[by_length], shallow[by_length]])
    order3, live3 = _walk_order(np.tile(climb[by_length], 2))
    at = side_start[order3]
    cur = side_node[order3]
    stride = np.tile(row_stride[by_length], 2)[order3]
    del side_start, side_node, order3, deep, shallow
    for c in live3.tolist():
        walked[at[:c]] = cur[:c]
        cur = up2[cur[:c]]
        at[:c] += stride[:c]
    # what the walks needed goes before the largest temporaries below (peak memory)
    del at, cur, stride, row_base, row_stride, block_lo, lift, climb, length, order1, live1, live3
    # An entry's sort key is its column, doubled, plus 1 where its coefficient is -1: the
    # columns of a row are distinct, so sorting the keys sorts the row, sign and all.
    key_dtype = np.int32 if 2 * m + 1 < np.iinfo(np.int32).max else np.int64
    key = np.concatenate([2 * pedge + (up_sign < 0), 2 * pedge + (up_sign > 0), 2 * nontree])
    grouped = key.astype(key_dtype, copy=False)[walked]
    # each block made row-major and sorted; `walked` (no longer needed) becomes the position
    # in C of each grouped entry: its row's start in C plus its place in the row
    dest = walked
    for lo, hi in blocks:
        width = int(grouped_length[lo])
        span = slice(grouped_start[lo], grouped_start[hi])
        rows = grouped[span].reshape(width, hi - lo).T.copy()
        rows.sort(axis=1)
        grouped[span] = rows.reshape(-1)
        np.add(indptr[by_length[lo:hi], None], np.arange(width),
               out=dest[span].reshape(hi - lo, width))
    keys = np.empty(nnz, dtype=key_dtype)  # in the rows of C
    keys[dest] = grouped
    del dest, walked, grouped
    data = np.empty(nnz)
    np.bitwise_and(keys, 1, out=data, casting="unsafe")  # 0 for +1, 1 for -1
    data *= -2.0
    data += 1.0
    np.right_shift(keys, 1, out=keys)
    # int32 indices whenever they fit (scipy's own choice; an int64 C is copied down to int32
    # by every scipy constructor that later wraps its arrays).
    index_dtype = np.int32 if max(nnz, m) < np.iinfo(np.int32).max else np.int64
    C = sp.csr_array(
        (data, keys.astype(index_dtype, copy=False), indptr.astype(index_dtype, copy=False)),
        shape=(q, m),
    )
    C.sort_indices()  # a check: sorted already, so this only scans the rows once
    return C, nontree


def _compiled_cycles(module, edges: np.ndarray, forest: SpanningForest,
                     nontree: np.ndarray) -> sp.csr_array:
    """:func:`fundamental_cycles`' ``C`` by the optional compiled kernels
    (:mod:`onnverify._internal.compiled`): each row walked from the non-tree edge's ends up to
    their common ancestor, once to count and once to write, its keys (column and sign, as the
    numpy construction makes them) sorted in place; the same CSR, bit for bit, in about a fifth
    of the time at 1e5 edges (``benchmarks/bench_scale_core.py``). The forest is checked by the
    kernel (a parent one level up and joined by its parent edge), so that every walk ends."""
    as64 = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
    arrays = (as64(edges), as64(nontree), as64(forest.parent), as64(forest.parent_edge),
              as64(forest.depth))
    q, m = nontree.size, edges.shape[0]
    lengths = np.empty(q, dtype=np.int64)
    nnz = module.cycle_lengths(*arrays, lengths)
    indptr = np.zeros(q + 1, dtype=np.int64)
    np.cumsum(lengths, out=indptr[1:])
    index_dtype = np.int32 if max(nnz, m) < np.iinfo(np.int32).max else np.int64
    indices = np.empty(nnz, dtype=index_dtype)
    data = np.empty(nnz)
    module.cycle_fill(*arrays, indptr, indices, data)
    C = sp.csr_array((data, indices, indptr.astype(index_dtype, copy=False)), shape=(q, m))
    C.has_sorted_indices = True  # each row sorted by the kernel
    return C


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
    kept = np.ones(n, dtype=bool)
    kept[np.asarray(roots, dtype=np.int64)] = False
    keep = np.flatnonzero(kept)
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


def norm_L1(B1: sp.sparray, *, method: str = "auto", rtol: float = 1e-10,
            tolerance: float | None = None) -> NormEstimate:
    """Compute ``||L1||_2 = lambda_max(B1 B1^T) = lambda_max(B1^T B1)`` (computed, not bounded).

    The node Laplacian ``B1^T B1`` (``n x n``) has the same nonzero spectrum as ``L1`` and is
    smaller, so the eigenvalue is taken from it: dense ``eigvalsh`` for ``n <= 1500``
    (``method="dense"``), Lanczos ``eigsh`` otherwise (``method="lanczos"``) with relative
    ``rtol``.

    Args:
        B1: the ``(m, n)`` oriented incidence of :func:`incidence`.
        method: ``"auto"`` (default: dense for ``n <= 1500``, Lanczos above), ``"dense"`` or
            ``"lanczos"``.
        rtol: relative tolerance of Lanczos (default ``1e-10``); unused by the dense path.
        tolerance: deprecated name of ``rtol`` (0.1.x; warns).
    """
    from onnverify._internal.deprecation import renamed_keyword

    tolerance = renamed_keyword("norm_L1", "tolerance", tolerance, "rtol", rtol, 1e-10)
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
