"""neck_surgery's fast paths give what the networkx / finite-difference code they replace gave, to the bit.

* ``_shortest_path`` (a BFS over one CSR adjacency) returns the node sequence
  ``networkx.shortest_path`` returns on the sublevel graph the old code built for every cycle, ties
  included: on graphs drawn with many equal filtration values and many equal-length paths (grids,
  complete graphs, random edge orders).
* ``_CurvatureVariance`` (the weight update's objective, patched for the one-weight differences of
  L-BFGS-B's forward differences) equals ``ricci_internal_loss(forman_ricci(...))`` bit for bit.
* ``neck_surgery`` equals the previous implementation (kept below as ``_reference_neck_surgery``:
  a networkx graph per cycle, the objective through forman_ricci) field by field, with and without
  the weight update.
"""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import onnverify.topology.surgery as surgery
from onnverify.errors import InvalidValueError
from onnverify.topology import forman_ricci, neck_surgery, ricci_internal_loss
from onnverify.topology._internal.graph_input import resolve_graph
from onnverify.topology.filtration import edge_filtration
from onnverify.topology.persistence import simplex_tree
from onnverify.topology.surgery import NeckCycle, SurgeryResult

# ------------------------------------------------------------------ the replaced implementation


def _reference_path(edges: np.ndarray, n: int, level: np.ndarray, b: float, skip: int, u: int, v: int) -> list | None:
    sub = nx.Graph()
    sub.add_nodes_from(range(n))
    before = np.flatnonzero(level <= b)
    sub.add_edges_from(edges[before[before != skip]].tolist())
    try:
        return nx.shortest_path(sub, u, v)
    except nx.NetworkXNoPath:
        return None


def _reference_reweight(edges, w, node_w, n, ratio):
    from scipy.optimize import minimize

    if edges.shape[0] == 0:
        return w, True
    log_w0 = np.log(w)

    def loss(z):
        return ricci_internal_loss(forman_ricci(edges, np.exp(z), node_w, n_nodes=n))

    bounds = [(lw - np.log(ratio), lw + np.log(ratio)) for lw in log_w0]
    res = minimize(loss, log_w0, method="L-BFGS-B", bounds=bounds, options={"maxiter": 200})
    if not np.all(np.isfinite(res.x)) or loss(res.x) > loss(log_w0):
        return w, False
    return np.exp(res.x), bool(res.success)


def _reference_neck_surgery(edges, states, *, eps_neck, alpha=1.0, beta=1.0, edge_weight=None, node_weight=None,
                            n_nodes=None, reweight=True, weight_ratio=4.0) -> SurgeryResult:
    g = resolve_graph(edges, edge_weight, node_weight, n_nodes=n_nodes)
    f = edge_filtration(g.edges, states, alpha=alpha, beta=beta, edge_weight=g.edge_weight,
                        node_weight=g.node_weight, n_nodes=g.n_nodes)
    ric = f.curvature
    st_ = simplex_tree(f, 2)
    st_.compute_persistence(persistence_dim_max=True)
    key = {(min(a, b), max(a, b)): k for k, (a, b) in enumerate(g.edges.tolist())}
    threshold = float(ric.mean() + 2.0 * ric.std()) if ric.size else 0.0
    found = []
    for birth_s, death_s in st_.persistence_pairs():
        if len(birth_s) != 2 or len(death_s) != 3:
            continue
        b, d = st_.filtration(birth_s), st_.filtration(death_s)
        if not (0 < d - b < eps_neck):
            continue
        e0 = key[(min(birth_s), max(birth_s))]
        path = _reference_path(g.edges, g.n_nodes, f.values, b, e0, int(g.edges[e0, 0]), int(g.edges[e0, 1]))
        if path is None:
            continue
        cyc = tuple(sorted({e0, *(key[(min(u, v), max(u, v))] for u, v in zip(path[:-1], path[1:]))}))
        ric_avg = float(np.abs(ric[list(cyc)]).mean())
        found.append((float(b), float(d), e0, cyc, ric_avg, ric_avg > threshold))
    found.sort(key=lambda c: (c[0], c[2]))
    removed: list[int] = []
    cycles = []
    for b, d, e0, cyc, ric_avg, ok in found:
        cut = None
        if ok and not set(cyc) & set(removed):
            cut = max(cyc, key=lambda k: (abs(ric[k]), -k))
            removed.append(cut)
        cycles.append(NeckCycle(b, d, d - b, e0, cyc, ric_avg, ok, cut))
    kept = np.setdiff1d(np.arange(g.n_edges), np.array(removed, dtype=np.int64))
    new_edges, new_w = g.edges[kept], g.edge_weight[kept]
    optimizer_success = None
    if reweight and removed:
        new_w, optimizer_success = _reference_reweight(new_edges, new_w, g.node_weight, g.n_nodes, weight_ratio)
    loss_after = ricci_internal_loss(forman_ricci(new_edges, new_w, g.node_weight, n_nodes=g.n_nodes))
    return SurgeryResult(edges=new_edges, edge_weights=new_w, node_weights=g.node_weight, n_nodes=g.n_nodes,
                         states=np.asarray(states, dtype=np.float64), removed=tuple(sorted(removed)), kept=kept,
                         cycles=tuple(cycles), threshold=threshold, eps_neck=float(eps_neck),
                         reweighted=bool(reweight and removed), optimizer_success=optimizer_success,
                         loss_before=ricci_internal_loss(ric), loss_after=loss_after, source=g.source)


def _assert_same_result(new: SurgeryResult, old: SurgeryResult) -> None:
    for name in SurgeryResult.__dataclass_fields__:
        a, b = getattr(new, name), getattr(old, name)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, name
            assert np.array_equal(a, b), name  # bit for bit (no NaN can occur: weights are > 0)
        else:
            assert a == b, name


# ------------------------------------------------------------------ tie-heavy graphs


@st.composite
def tied_graphs(draw):
    """A simple graph in a random edge order with filtration values on a coarse grid (many ties):
    a grid graph (many equal-length paths), a triangulated grid, a complete graph or a random edge set."""
    kind = draw(st.sampled_from(["grid", "triangulated", "complete", "random"]))
    if kind in ("grid", "triangulated"):
        r, c = draw(st.integers(2, 4)), draw(st.integers(2, 4))
        pairs = [tuple(sorted(p)) for p in nx.convert_node_labels_to_integers(nx.grid_2d_graph(r, c)).edges()]
        n = r * c
        if kind == "triangulated":  # one diagonal per square, either way: triangles, so finite H1 bars
            for a, b in itertools.product(range(r - 1), range(c - 1)):
                flip = draw(st.booleans())
                pairs.append((a * c + b + flip, (a + 1) * c + b + 1 - flip))
    elif kind == "complete":
        n = draw(st.integers(3, 6))
        pairs = list(itertools.combinations(range(n), 2))
    else:
        n = draw(st.integers(3, 9))
        every = list(itertools.combinations(range(n), 2))
        pairs = draw(st.lists(st.sampled_from(every), min_size=2, max_size=min(len(every), 18), unique=True))
    pairs = draw(st.permutations(pairs))
    edges = np.array([(b, a) if draw(st.booleans()) else (a, b) for a, b in pairs], dtype=np.int64)
    level = np.array(draw(st.lists(st.sampled_from([0.0, 0.5, 1.0, 1.5]), min_size=len(pairs),
                                   max_size=len(pairs))))
    return edges, n, level


@given(tied_graphs(), st.sampled_from([0.0, 0.5, 1.0, 1.5, 2.0]), st.data())
def test_bfs_path_is_networkx_path(graph, b, data):
    edges, n, level = graph
    skip = data.draw(st.integers(-1, len(edges) - 1))  # -1: skip nothing
    adjacency = surgery._adjacency(edges, n)
    for u, v in [tuple(edges[skip])] if skip >= 0 else itertools.combinations(range(n), 2):
        got = surgery._shortest_path(adjacency, level.tolist(), b, skip, int(u), int(v))
        assert got == _reference_path(edges, n, level, b, skip, int(u), int(v))


def test_bfs_path_on_a_grid_picks_networkx_tie():
    # every pair of opposite corners of a 4 x 4 grid has 20 shortest paths; all at one level
    g = nx.convert_node_labels_to_integers(nx.grid_2d_graph(4, 4))
    edges = np.array(list(g.edges()), dtype=np.int64)[::-1].copy()
    level = np.zeros(len(edges))
    adjacency = surgery._adjacency(edges, 16)
    for u, v in itertools.product(range(16), repeat=2):
        assert surgery._shortest_path(adjacency, level.tolist(), 0.0, -1, u, v) == _reference_path(
            edges, 16, level, 0.0, -1, u, v)
    assert surgery._shortest_path(adjacency, level.tolist(), -1.0, -1, 0, 15) is None  # no edge below -1


# ------------------------------------------------------------------ the weight update's objective


@settings(max_examples=30)
@given(tied_graphs(), st.integers(0, 2**32 - 1))
def test_patched_objective_is_the_reference_to_the_bit(graph, seed):
    edges, n, _ = graph
    rng = np.random.default_rng(seed)
    node_w = rng.choice([1.0, 2.0, 0.7], size=n)
    loss = surgery._CurvatureVariance(edges, node_w, n)
    z0 = np.log(rng.choice([1.0, 2.0, 3.0], size=len(edges)))
    assert loss(z0) == loss.reference(z0)  # the base
    for count in (0, 1, 1, 2, 3, len(edges)):
        z = z0.copy()
        k = rng.choice(len(edges), size=min(count, len(edges)), replace=False)
        z[k] += rng.choice([1e-8, -1e-8, 0.3, 1.0], size=k.size)
        assert loss(z) == loss.reference(z)
    assert loss.mirrored


def test_patched_objective_on_a_scene_sized_graph():
    rng = np.random.default_rng(7)
    pts = rng.random((300, 2))
    edges = np.array([(a, b) for a, b in itertools.combinations(range(300), 2)
                      if np.hypot(*(pts[a] - pts[b])) < 0.1], dtype=np.int64)
    node_w = rng.uniform(0.5, 2.0, 300)
    loss = surgery._CurvatureVariance(edges, node_w, 300)
    z0 = rng.normal(size=len(edges))
    loss(z0)
    for k in rng.choice(len(edges), size=40, replace=False):
        z = z0.copy()
        z[k] += 1.4901161193847656e-08 * max(1.0, abs(z0[k]))
        assert loss(z) == loss.reference(z)
    z = z0.copy()
    z[:50] *= 0.9  # more than one weight: the vectorized patch
    assert loss(z) == loss.reference(z)


@pytest.mark.parametrize("bad", [np.nan, -np.inf, np.inf])
def test_patched_objective_raises_as_the_reference_on_a_bad_weight(bad):
    edges = np.array([[0, 1], [1, 2], [2, 0], [2, 3]])
    loss = surgery._CurvatureVariance(edges, np.ones(4), 4)
    z = np.zeros(4)
    loss(z)  # the base
    z[1] = bad  # exp: NaN, 0 or inf, one weight from the base
    with pytest.raises(InvalidValueError, match="edge_weight"):
        loss.reference(z)
    with pytest.raises(InvalidValueError, match="edge_weight"):
        loss(z)


def test_objective_falls_back_to_the_reference_when_forman_ricci_changes(monkeypatch):
    edges = np.array([[0, 1], [1, 2], [2, 0], [2, 3]])
    loss = surgery._CurvatureVariance(edges, np.ones(4), 4)
    monkeypatch.setattr(surgery, "forman_ricci", lambda *a, **k: forman_ricci(*a, **k) * 2.0)
    z = np.log(np.array([1.0, 2.0, 3.0, 4.0]))
    assert loss(z) == loss.reference(z)
    assert not loss.mirrored
    z[0] += 1e-8
    assert loss(z) == loss.reference(z)


# ------------------------------------------------------------------ neck_surgery, old against new


@settings(max_examples=20)
@given(tied_graphs(), st.integers(0, 2**32 - 1), st.sampled_from([0.5, 1.0, 2.0, 5.0]), st.booleans(), st.booleans())
def test_neck_surgery_equals_the_networkx_implementation(graph, seed, eps, reweight, tied):
    edges, n, _ = graph
    rng = np.random.default_rng(seed)
    # states on a grid (ties in f_t: equal births, equal-length paths) or continuous (more finite bars)
    states = rng.integers(-1, 2, size=(n, 2)).astype(float) if tied else rng.standard_normal((n, 2))
    we = rng.integers(1, 4, size=len(edges)).astype(float)
    wv = rng.integers(1, 3, size=n).astype(float)
    kw = dict(eps_neck=eps, beta=0.2, edge_weight=we, node_weight=wv, n_nodes=n, reweight=reweight)
    _assert_same_result(neck_surgery(edges, states, **kw), _reference_neck_surgery(edges, states, **kw))


@pytest.mark.parametrize(("n", "radius", "reweight"), [(30, 0.3, True), (70, 0.2, False)])
def test_neck_surgery_equals_the_networkx_implementation_on_a_scene(n, radius, reweight):
    # random geometric graphs (99 and 188 edges): several short-lived cycles, cuts, a real weight update
    rng = np.random.default_rng(3)
    pts = rng.random((n, 2))
    edges = np.array([(a, b) for a, b in itertools.combinations(range(n), 2)
                      if np.hypot(*(pts[a] - pts[b])) < radius], dtype=np.int64)
    states = rng.standard_normal((n, 3))
    we = rng.uniform(0.5, 2.0, len(edges))
    kw = dict(eps_neck=2.0, edge_weight=we, n_nodes=n, reweight=reweight)
    new = neck_surgery(edges, states, **kw)
    _assert_same_result(new, _reference_neck_surgery(edges, states, **kw))
    assert len(new.removed) >= 5 and new.reweighted == reweight
    if reweight:
        assert not np.array_equal(new.edge_weights, we[new.kept])  # the update moved the weights
