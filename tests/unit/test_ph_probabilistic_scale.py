"""The scale paths of PH.probabilistic (issue 17): the minimum-spanning-forest diagrams against Kruskal's
union-find, the O(log m) tail against the per-edge product, the quadrature of E[xi_t] against the
per-edge integrand, the exact bottleneck the draws use against a brute-force matcher (gudhi 3.13.0's
``bottleneck_distance(e=0)`` over-estimates one of these), and the first-draw cross-check that turns a
wrong distance into an error."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from certificates.catalog import _topology_probability as tp
from certificates.catalog._topology_inputs import NoiseInput
from onnverify.topology.diagram_distance import bottleneck


def _per_edge_tail(f: np.ndarray, sigma: float, t: float) -> float:
    """P(xi_t > t) as the product over the edges, one factor each (the formula before issue 17)."""
    if t < 0:
        return 1.0
    q = 0.5 * math.erfc(t / (sigma * math.sqrt(2))) * (1.0 + (np.asarray(f) > t))
    with np.errstate(divide="ignore"):
        return float(-np.expm1(np.sum(np.log1p(-np.minimum(q, 1.0)))))


@st.composite
def simple_graphs(draw):
    n = draw(st.integers(2, 14))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    chosen = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=min(len(pairs), 30), unique=True))
    edges = np.array([(j, i) if draw(st.booleans()) else (i, j) for i, j in chosen])
    # ties and zeros on purpose: the stable order decides which tied edge closes a cycle
    values = np.array(draw(st.lists(st.sampled_from([0.0, 0.5, 1.0, 1.0, 2.0, 0.25]) | st.floats(0, 3),
                                    min_size=len(edges), max_size=len(edges))))
    return edges, values, n


@settings(max_examples=80)
@given(simple_graphs())
def test_spanning_forest_diagrams_equal_union_find(g):
    edges, values, n = g
    assert tp.simple_graph(edges)
    slow = tp.bare_graph_diagrams(edges, values, n)
    fast = tp._values_diagrams(tp.bare_graph_values(edges, values, n))
    for a, b in zip(slow, fast):
        assert np.array_equal(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])])


def test_simple_graph_detects_loops_and_parallel_edges():
    assert tp.simple_graph(np.array([[0, 1], [1, 2]]))
    assert not tp.simple_graph(np.array([[0, 1], [1, 0]]))
    assert not tp.simple_graph(np.array([[0, 1], [2, 2]]))


@settings(max_examples=120)
@given(st.lists(st.floats(0, 5) | st.sampled_from([0.0, 1.0]), min_size=1, max_size=40),
       st.sampled_from([0.01, 0.05, 0.3]), st.floats(-0.5, 6) | st.sampled_from([0.0, 1.0]))
def test_counted_tail_equals_the_per_edge_product(f, sigma, t):
    f = np.array(f)
    assert tp.tail_xi(f, sigma, t) == pytest.approx(_per_edge_tail(f, sigma, t), rel=1e-13, abs=1e-300)


def test_mean_quadrature_equals_the_per_edge_integrand():
    rng = np.random.default_rng(3)
    f = np.round(1.0 + 0.05 * rng.random(25), 3)
    sigma = 0.05
    ref = sum(quad(lambda t: _per_edge_tail(f, sigma, t), a, b, limit=200)[0]
              for a, b in zip([0.0, *np.unique(f)], [*np.unique(f), f.max() + 40 * sigma]))
    value, err = tp.mean_xi(f, sigma)
    assert value == pytest.approx(ref, rel=1e-10) and err < 1e-8


def _brute_bottleneck(a: np.ndarray, b: np.ndarray) -> float:
    """Bottleneck between {(0, a_i)} and {(0, b_j)} by Hopcroft-Karp at every candidate radius (networkx)."""
    cands = sorted({abs(x - y) for x in a for y in b} | {x / 2 for x in a} | {y / 2 for y in b} | {0.0})
    for c in cands:
        G = nx.Graph()
        top = [("a", i) for i in range(len(a))] + [("bd", j) for j in range(len(b))]
        G.add_nodes_from(top)
        G.add_nodes_from([("b", j) for j in range(len(b))] + [("ad", i) for i in range(len(a))])
        G.add_edges_from((("a", i), ("b", j)) for i in range(len(a)) for j in range(len(b)) if abs(a[i] - b[j]) <= c)
        G.add_edges_from((("a", i), ("ad", i)) for i in range(len(a)) if a[i] / 2 <= c)
        G.add_edges_from((("bd", j), ("b", j)) for j in range(len(b)) if b[j] / 2 <= c)
        G.add_edges_from((("bd", j), ("ad", i)) for i in range(len(a)) for j in range(len(b)))
        if len(nx.bipartite.hopcroft_karp_matching(G, top_nodes=top)) // 2 == len(top):
            return c
    raise AssertionError("no radius matched")


def test_the_draws_distance_is_exact_where_gudhi_over_estimates():
    # four H0 points against four: every point to the diagonal costs max(a)/2; gudhi 3.13.0's
    # bottleneck_distance(e=0) returns 3.766 here (GUDHI/gudhi-devel#1367)
    a = np.array([5.0302384, 5.04690037, 4.5050841, 4.19755837])
    b = np.array([0.92337777, 0.73906374, 0.04712696, 0.38494551])
    A, B = np.column_stack([np.zeros(4), a]), np.column_stack([np.zeros(4), b])
    assert bottleneck(A, B) == pytest.approx(_brute_bottleneck(a, b), rel=1e-15) == pytest.approx(5.04690037 / 2)


@settings(max_examples=40)
@given(st.lists(st.floats(0, 4), max_size=7), st.lists(st.floats(0, 4), max_size=7))
def test_zero_birth_bottleneck_equals_brute_force(a, b):
    a, b = np.array(a), np.array(b)
    A, B = np.column_stack([np.zeros(a.size), a]), np.column_stack([np.zeros(b.size), b])
    assert bottleneck(A, B) == pytest.approx(_brute_bottleneck(a, b), rel=1e-12, abs=1e-15)


def _path_input(m: int = 40) -> NoiseInput:
    edges = np.array([[k, k + 1] for k in range(m)] + [[0, m]])  # one cycle: H1 is not empty
    return NoiseInput(edges, m + 1, 1.0 + 0.01 * np.arange(m + 1) / m, 0.05, 0.1, None, 30, 0)


def test_draws_agree_with_the_union_find_route():
    inp = _path_input()
    fast = tp._draw(inp, 12, 0)
    rng = np.random.default_rng([inp.seed, 0])
    df = tp.bare_graph_diagrams(inp.edges, inp.f, inp.n_nodes)
    for k in range(12):
        g = np.maximum(inp.f + rng.normal(0.0, inp.sigma, inp.edges.shape[0]), 0.0)
        dg = tp.bare_graph_diagrams(inp.edges, g, inp.n_nodes)
        assert fast.d[k] == pytest.approx(max(bottleneck(x, y) for x, y in zip(df, dg)), rel=1e-15)
        assert fast.d[k] <= fast.xi[k] + 1e-15  # bottleneck stability


def test_a_wrong_distance_on_the_first_draw_is_an_error(monkeypatch):
    import onnverify.topology.diagram_distance as dd

    real = dd.bottleneck
    monkeypatch.setattr(dd, "bottleneck", lambda a, b: real(a, b) * (1 + 1e-6) + 1e-9)
    with pytest.raises(ArithmeticError, match="first draw"):
        tp._draw(_path_input(), 3, 0)
