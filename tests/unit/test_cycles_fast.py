"""The vectorized spanning forest and fundamental cycles give exactly what they gave before.

Stored scenes (``closing_edges``) and every verdict depend on ``C`` bit for bit: the same forest
(parents, parent edges, depths, roots, labels), the same closing edges, the same rows in the
same order with the same signs and the same index dtype. The construction of issue 17 (lift
walk; one step, then binary lifting, for the climb; prefix walks into place-major blocks of
rows of one length, each block sorted by numpy; a symmetric adjacency in one COO conversion)
is checked here against the implementation it replaced, kept below verbatim as
``_reference_*`` (commit be81200), on random multigraphs (parallel edges, self-loops, isolated
nodes), random forests, graphs of several components, the scenes the ``Scene`` accepts, the
benchmark's random geometric graphs at 1e4 edges and a cycle longer than the int16 walk keys.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from hypothesis import given
from hypothesis import strategies as st

from onnverify import cochains
from onnverify.cochains import SpanningForest, _walk_order
from onnverify.scene import Scene

# ---------------------------------------------------------------- the reference (be81200)


def _reference_bfs_levels(pred_pos: np.ndarray, n_visited: int) -> np.ndarray:
    bounds = [0, 1]
    while bounds[-1] < n_visited:
        bounds.append(1 + int(np.searchsorted(pred_pos, bounds[-1], side="left")))
    return np.repeat(np.arange(len(bounds) - 1), np.diff(bounds))


def _reference_forest_of(edges, parent, depth, roots, labels) -> SpanningForest:
    n_nodes, m = parent.size, edges.shape[0]
    parent_edge = np.full(n_nodes, -1, dtype=np.int64)
    has_parent = parent >= 0
    if m:
        s, t = edges[:, 0], edges[:, 1]
        up_s = parent[s] == t
        hit = np.flatnonzero(up_s | (parent[t] == s))
        child = np.where(up_s[hit], s[hit], t[hit])
        parent_edge[child[::-1]] = hit[::-1]
    is_tree = np.zeros(m, dtype=bool)
    is_tree[parent_edge[has_parent]] = True
    return SpanningForest(parent=parent, parent_edge=parent_edge, depth=depth, roots=roots,
                          is_tree_edge=is_tree, labels=labels)


def _reference_spanning_forest(edges: np.ndarray, n_nodes: int) -> SpanningForest:
    edges = np.asarray(edges).astype(np.int64, copy=False)
    m = edges.shape[0]
    adj = sp.csr_array((np.ones(m), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes))
    adj = sp.csr_array(adj + adj.T)
    parent = np.full(n_nodes, -1, dtype=np.int64)
    depth = np.zeros(n_nodes, dtype=np.int64)
    if n_nodes:
        order, pred = csgraph.breadth_first_order(adj, 0, directed=True, return_predecessors=True)
        if order.size == n_nodes:
            pos = np.empty(n_nodes, dtype=np.int64)
            pos[order] = np.arange(n_nodes)
            depth[order] = _reference_bfs_levels(pos[pred[order[1:]]], n_nodes)
            parent[order[1:]] = pred[order[1:]]
            return _reference_forest_of(edges, parent, depth, np.zeros(1, dtype=np.int64),
                                        np.zeros(n_nodes, dtype=np.int32))
    _, labels = csgraph.connected_components(adj, directed=False)
    new_label = np.ones(n_nodes, dtype=bool)
    new_label[1:] = labels[1:] > np.maximum.accumulate(labels)[:-1]
    roots = np.flatnonzero(new_label).astype(np.int64)
    if n_nodes:
        counts = np.diff(adj.indptr).astype(np.int64)
        extra = np.zeros(n_nodes + 1, dtype=np.int64)
        extra[roots] = 1
        new_counts = np.concatenate([counts, [0]]) + extra
        new_counts[n_nodes] = roots.size
        indptr = np.concatenate([[0], np.cumsum(new_counts)])
        indices = np.empty(int(indptr[-1]), dtype=np.int64)
        real = np.ones(indices.size, dtype=bool)
        real[indptr[roots + 1] - 1] = False
        real[indptr[n_nodes]:] = False
        indices[real] = adj.indices
        indices[indptr[roots + 1] - 1] = n_nodes
        indices[indptr[n_nodes]:] = roots
        aug = sp.csr_array((np.ones(indices.size), indices, indptr), shape=(n_nodes + 1,) * 2)
        order, pred = csgraph.breadth_first_order(aug, n_nodes, directed=True,
                                                  return_predecessors=True)
        pos = np.empty(n_nodes + 1, dtype=np.int64)
        pos[order] = np.arange(order.size)
        level = _reference_bfs_levels(pos[pred[order[1:]]], order.size)
        members = order[1:]
        depth[members] = level[1:] - 1
        p = pred[members].astype(np.int64)
        p[p == n_nodes] = -1
        parent[members] = p
    return _reference_forest_of(edges, parent, depth, roots, labels)


def _reference_lca(forest: SpanningForest, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    depth = forest.depth
    up = np.where(forest.parent >= 0, forest.parent, np.arange(depth.size))
    levels = max(1, int(depth.max(initial=0)).bit_length())
    table = [up]
    for _ in range(1, levels):
        table.append(table[-1][table[-1]])
    swap = depth[a] < depth[b]
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    lift = depth[a] - depth[b]
    for k in range(levels):
        bit = ((lift >> k) & 1).astype(bool)
        a = np.where(bit, table[k][a], a)
    for k in reversed(range(levels)):
        ta, tb = table[k][a], table[k][b]
        differ = ta != tb
        a = np.where(differ, ta, a)
        b = np.where(differ, tb, b)
    return np.where(a == b, a, up[a])


def _reference_fundamental_cycles(edges: np.ndarray, n_nodes: int, forest: SpanningForest):
    edges = np.asarray(edges).astype(np.int64, copy=False)
    nontree = forest.nontree_edges
    q, m = nontree.size, edges.shape[0]
    parent, pedge, depth = forest.parent, forest.parent_edge, forest.depth
    has_parent = pedge >= 0
    up_sign = np.zeros(n_nodes)
    up_sign[has_parent] = np.where(
        edges[pedge[has_parent], 0] == np.flatnonzero(has_parent), 1.0, -1.0
    )
    u = edges[nontree, 0]
    v = edges[nontree, 1]
    if q:
        top = depth[_reference_lca(forest, u, v)]
    else:
        top = np.zeros(0, dtype=np.int64)
    steps_v, steps_u = depth[v] - top, depth[u] - top
    indptr = np.zeros(q + 1, dtype=np.int64)
    np.cumsum(1 + steps_v + steps_u, out=indptr[1:])
    nnz = int(indptr[-1])
    index_dtype = np.int32 if max(nnz, m) < np.iinfo(np.int32).max else np.int64
    indptr = indptr.astype(index_dtype, copy=False)
    indices = np.empty(nnz, dtype=index_dtype)
    indices[indptr[:-1]] = nontree
    data = np.empty(nnz)
    data[indptr[:-1]] = 1.0
    node = np.stack([v, u], axis=1).reshape(-1).astype(index_dtype, copy=False)
    steps = np.stack([steps_v, steps_u], axis=1).reshape(-1)
    pos = np.stack([indptr[:-1] + 1, indptr[:-1] + 1 + steps_v], axis=1).reshape(-1)
    flip = np.tile(np.array([1.0, -1.0]), q)
    live = steps > 0
    node, steps, pos, flip = node[live], steps[live], pos[live].astype(index_dtype), flip[live]
    pedge_i = pedge.astype(index_dtype, copy=False)
    parent_i = parent.astype(index_dtype, copy=False)
    while node.size:
        indices[pos] = pedge_i[node]
        data[pos] = flip * up_sign[node]
        node = parent_i[node]
        pos += 1
        steps -= 1
        live = steps > 0
        if not live.all():
            node, steps, pos, flip = node[live], steps[live], pos[live], flip[live]
    C = sp.csr_array((data, indices, indptr), shape=(q, m))
    C.sort_indices()
    return C, nontree


# ---------------------------------------------------------------- comparison

_FOREST_FIELDS = ("parent", "parent_edge", "depth", "roots", "is_tree_edge", "labels")


def _assert_identical_arrays(got: np.ndarray, want: np.ndarray, what: str) -> None:
    assert got.dtype == want.dtype, f"{what}: dtype {got.dtype}, reference {want.dtype}"
    assert got.shape == want.shape, f"{what}: shape {got.shape}, reference {want.shape}"
    np.testing.assert_array_equal(got, want, err_msg=what)


def _assert_same_forest(got: SpanningForest, want: SpanningForest) -> None:
    for name in _FOREST_FIELDS:
        _assert_identical_arrays(getattr(got, name), getattr(want, name), f"forest.{name}")


def _assert_same_cycles(got, want) -> None:
    (C, nontree), (C_ref, nontree_ref) = got, want
    _assert_identical_arrays(nontree, nontree_ref, "nontree")
    assert C.shape == C_ref.shape
    assert C.format == "csr" and C.has_sorted_indices and C.has_canonical_format
    for name in ("indptr", "indices", "data"):
        _assert_identical_arrays(getattr(C, name), getattr(C_ref, name), f"C.{name}")


def _check_against_reference(edges: np.ndarray, n: int) -> tuple[sp.csr_array, SpanningForest]:
    forest = cochains.spanning_forest(edges, n)
    forest_ref = _reference_spanning_forest(edges, n)
    _assert_same_forest(forest, forest_ref)
    got = cochains.fundamental_cycles(edges, n, forest)
    _assert_same_cycles(got, _reference_fundamental_cycles(edges, n, forest_ref))
    # the forest computed inside gives the same C
    _assert_same_cycles(cochains.fundamental_cycles(edges, n), got)
    return got[0], forest


# ---------------------------------------------------------------- graphs


@st.composite
def multigraphs(draw, max_nodes: int = 30, max_edges: int = 90):
    """Random multigraphs: parallel edges, both orientations, self-loops, isolated nodes."""
    n = draw(st.integers(1, max_nodes))
    pairs = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)),
                          max_size=max_edges))
    return n, np.array(pairs, dtype=np.int64).reshape(-1, 2)


@st.composite
def forests_plus(draw, max_nodes: int = 40):
    """A random forest (each node's parent drawn among smaller labels, or none), relabelled and
    shuffled, with a few extra edges: a forest itself (q = 0) when there are none."""
    n = draw(st.integers(1, max_nodes))
    seed = draw(st.integers(0, 2**32 - 1))
    extra = draw(st.integers(0, 12))
    rng = np.random.default_rng(seed)
    pairs = [(int(rng.integers(0, i)), i) for i in range(1, n) if rng.random() < 0.85]
    pairs += [tuple(int(x) for x in rng.integers(0, n, 2)) for _ in range(extra)]
    edges = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    flip = rng.random(len(edges)) < 0.5
    edges[flip] = edges[flip][:, ::-1]
    relabel = rng.permutation(n)
    return n, relabel[edges[rng.permutation(len(edges))]]


@st.composite
def several_components(draw):
    """Disjoint dense-ish random graphs on interleaved node labels (components not contiguous)."""
    seed = draw(st.integers(0, 2**32 - 1))
    k = draw(st.integers(2, 5))
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 12, k)
    n = int(sizes.sum())
    labels = rng.permutation(n)
    parts, base = [], 0
    for size in sizes.tolist():
        nodes = labels[base:base + size]
        base += size
        if size > 1:
            count = int(rng.integers(size - 1, 3 * size))
            ends = rng.integers(0, size, (count, 2))
            parts.append(nodes[ends])
    edges = np.concatenate(parts) if parts else np.zeros((0, 2), dtype=np.int64)
    return n, edges[rng.permutation(len(edges))].astype(np.int64)


@given(multigraphs())
def test_multigraphs_match_the_reference(graph):
    n, edges = graph
    _check_against_reference(edges, n)


@given(forests_plus())
def test_forests_and_nearly_forests_match_the_reference(graph):
    n, edges = graph
    C, forest = _check_against_reference(edges, n)
    assert C.shape[0] == cochains.cycle_space_dim(len(edges), n, forest.n_components)


@given(several_components())
def test_several_components_match_the_reference(graph):
    n, edges = graph
    C, forest = _check_against_reference(edges, n)
    assert forest.n_components >= 2 or n == 1


@st.composite
def simple_graphs(draw, max_nodes: int = 30):
    """What a Scene accepts: no self-loops, no two edges on one unordered pair."""
    n = draw(st.integers(1, max_nodes))
    seed = draw(st.integers(0, 2**32 - 1))
    density = draw(st.floats(0.0, 0.6))
    rng = np.random.default_rng(seed)
    i, j = np.triu_indices(n, 1)
    keep = rng.random(i.size) < density
    edges = np.stack([i[keep], j[keep]], axis=1)
    flip = rng.random(len(edges)) < 0.5
    edges[flip] = edges[flip][:, ::-1]
    return n, edges[rng.permutation(len(edges))].astype(np.int64)


@given(simple_graphs())
def test_the_scene_builds_the_reference_forest_and_cycles(graph):
    n, edges = graph
    scene = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=edges)
    forest_ref = _reference_spanning_forest(edges, n)
    _assert_same_forest(scene.forest, forest_ref)
    C_ref, _ = _reference_fundamental_cycles(edges, n, forest_ref)
    for name in ("indptr", "indices", "data"):
        _assert_identical_arrays(getattr(scene.C, name), getattr(C_ref, name), f"scene.C.{name}")
    assert scene.constraints_kind == "fundamental"


def _bench_geometric_edges(m_target: int, seed: int) -> np.ndarray:
    """benchmarks/bench_scale_core.py's generator (random geometric graph, largest component),
    loaded from its file (the test runs from any directory)."""
    import importlib.util
    import os
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_scale_core.py"
    spec = importlib.util.spec_from_file_location("_bench_scale_core", path)
    module = importlib.util.module_from_spec(spec)
    environ = dict(os.environ)
    try:
        spec.loader.exec_module(module)
    finally:  # the bench sets BLAS thread variables at import: not for the rest of the session
        os.environ.clear()
        os.environ.update(environ)
    return module.geometric_edges(m_target, seed)


@pytest.mark.parametrize("seed", [10000, 1])
def test_the_benchmark_graph_at_1e4_edges_matches_the_reference(seed):
    edges = _bench_geometric_edges(10000, seed)
    n = int(edges.max()) + 1
    C, forest = _check_against_reference(edges, n)
    assert C.indices.dtype == np.int32 and C.indptr.dtype == np.int32
    assert C.shape[0] == len(edges) - n + 1 > 7000
    # and as the bench builds it: a Scene with weights and a signal, through its own C
    rng = np.random.default_rng(seed)
    scene = Scene(node_ids=tuple(map(str, range(n))), edges=edges,
                  x_hat=rng.normal(size=len(edges)), edge_weights=rng.uniform(0.5, 2.0, len(edges)),
                  name="bench")
    for name in ("indptr", "indices", "data"):
        _assert_identical_arrays(getattr(scene.C, name), getattr(C, name), f"scene.C.{name}")


def test_a_cycle_longer_than_the_int16_walk_keys():
    # one ring of 2 * 33_000 nodes: BFS from node 0 goes both ways round, and the one closing
    # edge's two ends climb 33_000 steps each, past the int16 keys of the walk order
    n = 66_000
    edges = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    C, _ = _check_against_reference(edges, n)
    assert C.shape == (1, n) and C.nnz == n
    # the cycle is the whole ring, each edge walked along its orientation or against it
    assert abs(C.data.sum()) == n


def test_a_graph_without_edges_and_one_without_nodes():
    for n in (0, 1, 5):
        C, forest = _check_against_reference(np.zeros((0, 2), dtype=np.int64), n)
        assert C.shape == (0, 0) and C.indptr.tolist() == [0]


def test_walk_order_puts_the_longest_first_and_counts_the_walkers_still_walking():
    lengths = np.array([2, 0, 3, 2, 1, 3])
    order, live = _walk_order(lengths)
    assert order.tolist() == [2, 5, 0, 3, 4, 1]  # longest first, ties in input order
    assert live.tolist() == [5, 4, 2]  # length > 0, > 1, > 2
    long = np.array([1, 40_000, 7, 40_000])
    order, live = _walk_order(long)
    assert order.tolist() == [1, 3, 2, 0] and live.size == 40_000
    assert live[0] == 4 and live[1] == 3 and live[7] == 2 and live[-1] == 2
    order, live = _walk_order(np.zeros(0, dtype=np.int64))
    assert order.size == 0 and live.size == 0
