"""The spanning forest and fundamental-cycle matrix ``C`` of :mod:`onnverify.cochains`.

``C`` is the basis stored scenes and claims rely on (``closing_edges`` in scene files), so the
vectorized construction must give exactly the cycles of the BFS forest defined in the module
docstring: checked against a plain per-node / per-cycle Python reference on random multigraphs
(isolated nodes, several components, parallel edges, self-loops), plus the invariants that hold
for any fundamental-cycle basis: ``C B1 = 0``, rank ``m - n + c``, entries in ``{-1, 0, 1}``,
the identity on the closing edges.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from onnverify import cochains


@st.composite
def multigraphs(draw, max_nodes: int = 14, max_edges: int = 30):
    n = draw(st.integers(1, max_nodes))
    pairs = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=max_edges))
    loops = draw(st.booleans())
    edges = [p for p in pairs if loops or p[0] != p[1]]
    return n, np.array(edges, dtype=np.int64).reshape(-1, 2)


def _reference_forest(edges: np.ndarray, n: int):
    """BFS from the smallest node of each component (components by smallest node), scanning
    neighbours in ascending order; the parent is the first node that reaches a node."""
    nbrs = [set() for _ in range(n)]
    for s, t in edges.tolist():
        nbrs[s].add(t)
        nbrs[t].add(s)
    parent = [-1] * n
    depth = [0] * n
    seen = [False] * n
    roots = []
    for r in range(n):
        if seen[r]:
            continue
        roots.append(r)
        seen[r] = True
        queue = deque([r])
        while queue:
            x = queue.popleft()
            for y in sorted(nbrs[x]):
                if not seen[y]:
                    seen[y] = True
                    parent[y] = x
                    depth[y] = depth[x] + 1
                    queue.append(y)
    return np.array(parent), np.array(depth), np.array(roots)


def _reference_cycles(edges: np.ndarray, n: int, forest) -> np.ndarray:
    """Dense ``C``, one cycle at a time: +1 on (u, v), then v up to the LCA, down to u."""
    m = edges.shape[0]
    rows = []
    for e in forest.nontree_edges:
        u, v = (int(x) for x in edges[e])
        row = np.zeros(m)
        row[e] = 1.0
        path_v, path_u = [v], [u]
        while path_v[-1] != -1:
            path_v.append(int(forest.parent[path_v[-1]]))
        while path_u[-1] != -1:
            path_u.append(int(forest.parent[path_u[-1]]))
        lca = next(x for x in path_v if x in set(path_u))
        for x in path_v[: path_v.index(lca)]:  # walked child -> parent
            pe = forest.parent_edge[x]
            row[pe] += 1.0 if edges[pe, 0] == x else -1.0
        for x in path_u[: path_u.index(lca)]:  # walked parent -> child
            pe = forest.parent_edge[x]
            row[pe] += -1.0 if edges[pe, 0] == x else 1.0
        rows.append(row)
    return np.array(rows) if rows else np.zeros((0, m))


@given(multigraphs())
def test_forest_is_the_documented_bfs_forest(graph):
    n, edges = graph
    f = cochains.spanning_forest(edges, n)
    parent, depth, roots = _reference_forest(edges, n)
    assert np.array_equal(f.parent, parent)
    assert np.array_equal(f.depth, depth)
    assert np.array_equal(f.roots, roots)
    has = f.parent >= 0
    # each parent edge joins the node and its parent; the tree has n - c edges
    pe = f.parent_edge[has]
    ends = np.sort(edges[pe], axis=1)
    assert np.array_equal(ends, np.sort(np.column_stack([np.flatnonzero(has), f.parent[has]]), axis=1))
    assert f.is_tree_edge.sum() == n - roots.size
    assert np.array_equal(f.labels[roots], np.arange(roots.size))


@given(multigraphs())
def test_cycles_equal_the_reference_and_form_a_cycle_basis(graph):
    n, edges = graph
    m = edges.shape[0]
    f = cochains.spanning_forest(edges, n)
    C, nontree = cochains.fundamental_cycles(edges, n, f)
    assert C.shape == (m - n + f.n_components, m)
    assert C.has_canonical_format
    dense = C.toarray()
    assert np.array_equal(dense, _reference_cycles(edges, n, f))
    assert set(np.unique(dense)) <= {-1.0, 0.0, 1.0}
    B1 = cochains.incidence(edges, n).toarray()
    assert np.array_equal(dense @ B1, np.zeros((C.shape[0], n)))  # every row is a cycle
    assert np.array_equal(dense[:, nontree], np.eye(nontree.size))  # hence independent
    if C.shape[0]:
        assert np.linalg.matrix_rank(dense) == m - n + f.n_components


def test_a_deep_tree_and_a_long_cycle():
    """A path of 2000 nodes closed into a ring: one cycle through every edge, the BFS tree two
    branches of depth ~1000 meeting at the root."""
    k = 2000
    edges = np.column_stack([np.arange(k), (np.arange(k) + 1) % k])
    f = cochains.spanning_forest(edges, k)
    C, nontree = cochains.fundamental_cycles(edges, k, f)
    assert f.depth.max() == k // 2
    assert C.shape == (1, k) and C.nnz == k
    assert np.all(np.abs(C.data) == 1.0)
    B1 = cochains.incidence(edges, k)
    assert (C @ B1).count_nonzero() == 0
