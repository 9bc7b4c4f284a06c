"""Persistence diagrams: known answers, the union-find path against gudhi, the clique complex, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from onnverify import strategies as ost
from onnverify.errors import InvalidValueError, OverBudgetError, SceneError, ShapeError
from onnverify.topology import clique_complex_size_bound, diagrams, edge_filtration, from_values

CYCLE4 = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])


def test_cycle_known_answer():
    d = diagrams(CYCLE4, [1.0, 2.0, 3.0, 4.0], 4)
    np.testing.assert_array_equal(d[0], [[0, 1], [0, 2], [0, 3], [0, np.inf]])
    np.testing.assert_array_equal(d[1], [[4, np.inf]])  # the closing edge, never filled
    assert d.convention == "zero" and d.complex == "graph" and d.method == "union_find"


def test_min_incident_convention_known_answer():
    # path 0-1-2 then edge 3-4 born early: components {3,4} (born 0.5) and {0,1,2} (born 1)
    edges = np.array([[0, 1], [1, 2], [3, 4], [2, 3]])
    d = diagrams(edges, [1.0, 2.0, 0.5, 5.0], 5, convention="min_incident")
    # vertex 2 is born at 2 with edge (1,2): zero-length; {0,1,2} (born 1) dies at 5 merging into {3,4}
    np.testing.assert_array_equal(d[0], [[0.5, np.inf], [1.0, 5.0]])
    assert d[1].shape == (0, 2)
    assert d.method == "gudhi"  # auto: gudhi under min_incident


def test_isolated_vertices_are_components():
    d = diagrams(np.array([[0, 1]]), [1.0], 4)
    np.testing.assert_array_equal(d[0], [[0, 1], [0, np.inf], [0, np.inf], [0, np.inf]])
    g = diagrams(np.array([[0, 1]]), [1.0], 4, method="gudhi")
    np.testing.assert_array_equal(g[0], d[0])


def test_clique_complex_kills_filled_cycles():
    # 4-cycle born at 4 (edge 3-0), diagonal 0-2 at 6 fills it with two triangles: bar (4, 6)
    edges = np.vstack([CYCLE4, [[0, 2]]])
    d = diagrams(edges, [1.0, 2.0, 3.0, 4.0, 6.0], 4, complex="clique", max_dim=1)
    np.testing.assert_array_equal(d[1], [[4.0, 6.0]])
    d2 = diagrams(edges, [1.0, 2.0, 3.0, 4.0, 6.0], 4, complex="clique", max_dim=2)
    assert d2[2].shape == (0, 2)


def test_h2_of_the_octahedron_boundary():
    # octahedron: K_{2,2,2}; its clique complex is a 2-sphere (H2 = 1, never dies below dim 3)
    parts = [(0, 1), (2, 3), (4, 5)]
    edges = np.array([(a, b) for a in range(6) for b in range(a + 1, 6) if (a, b) not in parts])
    d = diagrams(edges, np.ones(len(edges)), 6, complex="clique", max_dim=2)
    np.testing.assert_array_equal(d[2], [[1.0, np.inf]])
    assert d[1].shape == (0, 2)


@given(ost.filtration_pairs(), st.sampled_from(["zero", "min_incident"]))
def test_union_find_equals_gudhi(pair, convention):
    f = from_values(pair[0].edges, pair[0].values, pair[0].n_nodes, convention=convention)
    a = diagrams(f, method="union_find")
    b = diagrams(f, method="gudhi")
    for k in range(2):
        np.testing.assert_array_equal(a[k], b[k])


def test_union_find_equals_gudhi_on_a_larger_graph():
    rng = np.random.default_rng(3)
    n = 300
    pairs = {(int(a), int(b)) for a, b in rng.integers(0, n, (1500, 2)) if a < b}
    edges = np.array(sorted(pairs))
    values = rng.integers(0, 50, len(edges)) / 7.0  # many ties
    for conv in ("zero", "min_incident"):
        a = diagrams(edges, values, n, convention=conv, method="union_find")
        b = diagrams(edges, values, n, convention=conv, method="gudhi")
        for k in range(2):
            np.testing.assert_array_equal(a[k], b[k])


def test_filtration_from_states():
    states = np.array([[0.0], [3.0], [7.0]])
    f = edge_filtration(np.array([[0, 1], [1, 2]]), states, alpha=2.0, beta=0.5)
    # Ric = 4 - 1 - 2 = 1 on both edges: 2*3 + 0.5, 2*4 + 0.5
    np.testing.assert_allclose(f.values, [6.5, 8.5])
    assert f.convention == "zero" and f.alpha == 2.0


def test_size_bound_is_exact_for_triangles():
    k5 = np.array([(a, b) for a in range(5) for b in range(a + 1, 5)])
    assert clique_complex_size_bound(k5, 5, 2) == 5 + 10 + 10
    assert clique_complex_size_bound(k5, 5, 3) >= 5 + 10 + 10 + 5


E = np.array([[0, 1], [1, 2]])
BAD = [
    (dict(edges=E, values=[1.0, np.nan], n_nodes=3), InvalidValueError, r"values\[1\]: expected a finite"),
    (dict(edges=E, values=[1.0], n_nodes=3), ShapeError, r"values: expected shape \(2\)"),
    (dict(edges=E, values=[1.0, -1.0], n_nodes=3), InvalidValueError, r"'zero' vertex convention"),
    (dict(edges=E, values=[1.0, 2.0], n_nodes=3, convention="max"), InvalidValueError, r"convention='max'"),
    (dict(edges=E, values=[1.0, 2.0], n_nodes=3, max_dim=2), InvalidValueError, r"only H0 and H1"),
    (dict(edges=E, values=[1.0, 2.0], n_nodes=3, max_dim=-1), InvalidValueError, r"max_dim=-1"),
    (dict(edges=E, values=[1.0, 2.0], n_nodes=3, complex="rips"), InvalidValueError, r"complex='rips'"),
    (dict(edges=E, values=[1.0, 2.0], n_nodes=3, method="fast"), InvalidValueError, r"method='fast'"),
    (dict(edges=E, values=[1.0, 2.0], n_nodes=3, complex="clique", method="union_find"), InvalidValueError,
     r"only for complex='graph'"),
    (dict(edges=E, values=None, n_nodes=3), InvalidValueError, r"values: expected \(m,\)"),
    (dict(edges=np.array([[0, 1], [0, 1]]), values=[1.0, 2.0], n_nodes=2), SceneError, r"duplicate"),
]


@pytest.mark.parametrize("kwargs, error, match", BAD)
def test_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        diagrams(**kwargs)


def test_expansion_over_budget_is_refused():
    k12 = np.array([(a, b) for a in range(12) for b in range(a + 1, 12)])
    with pytest.raises(OverBudgetError, match=r"max_simplices=100"):
        diagrams(k12, np.ones(len(k12)), 12, complex="clique", max_dim=3, max_simplices=100)


def test_edge_filtration_bad_input():
    with pytest.raises(InvalidValueError, match=r"states: eq:filtration_function needs"):
        edge_filtration(E)
    with pytest.raises(InvalidValueError, match=r"alpha=-1"):
        edge_filtration(E, np.zeros((3, 1)), alpha=-1)
    with pytest.raises(InvalidValueError, match=r"states\[1, 0\]: expected a finite"):
        edge_filtration(E, np.array([[0.0], [np.nan], [1.0]]))


def test_scene_like_input_uses_its_filtration():
    from onnverify.topology import WeightedGraph, multiscale_diagrams

    g = WeightedGraph(CYCLE4, 4, states=np.array([[0.0], [1.0], [3.0], [6.0]]))
    d = diagrams(g)
    ref = diagrams(edge_filtration(g))
    for a, b in zip(d, ref):
        np.testing.assert_array_equal(a, b)
    ms = multiscale_diagrams(g, [0.0, 1.0])
    np.testing.assert_array_equal(ms.diagrams[0][1], ref[1])
