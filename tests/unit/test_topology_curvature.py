"""Forman-Ricci curvature (eq:forman_ricci) against a plain per-edge evaluation of the formula."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given

from onnverify import strategies as ost
from onnverify.errors import InvalidValueError, SceneError, ShapeError
from onnverify.topology import WeightedGraph, forman_ricci, ricci_internal_loss, ricci_loss


def plain_forman(edges, we, wv):
    """eq:forman_ricci written out edge by edge, exactly as in alg:forman_ricci."""
    out = []
    for k, (i, j) in enumerate(edges):
        w_e = we[k]
        w_vertex = (wv[i] + wv[j]) / w_e
        w_par = 0.0
        for l, (a, b) in enumerate(edges):
            if l == k:
                continue
            if i in (a, b):
                w_par += wv[i] / math.sqrt(w_e * we[l])
            if j in (a, b):
                w_par += wv[j] / math.sqrt(w_e * we[l])
        out.append(w_e * (w_vertex - w_par))
    return np.array(out)


@given(ost.connected_weighted_graphs(max_nodes=9))
def test_matches_the_per_edge_formula(g):
    ours = forman_ricci(g.edges, g.edge_weights, g.node_weights, n_nodes=g.n_nodes)
    ref = plain_forman(g.edges.tolist(), g.edge_weights, g.node_weights)
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)
    # the scene-like object gives the same
    np.testing.assert_array_equal(forman_ricci(g), ours)


@given(ost.connected_weighted_graphs(max_nodes=10, weighted=False))
def test_unit_weights_give_four_minus_degrees(g):
    deg = np.bincount(g.edges.ravel(), minlength=g.n_nodes)
    expected = 4 - deg[g.edges[:, 0]] - deg[g.edges[:, 1]]
    np.testing.assert_array_equal(forman_ricci(g.edges, n_nodes=g.n_nodes), expected)


def test_known_answers():
    # star K_{1,3}: every edge has deg 3 + deg 1 -> 0
    star = np.array([[0, 1], [0, 2], [0, 3]])
    np.testing.assert_array_equal(forman_ricci(star), [0, 0, 0])
    # one edge with weights: w_e [ (w_i + w_j) / w_e ] = w_i + w_j
    assert forman_ricci(np.array([[0, 1]]), [2.5], [0.5, 3.0])[0] == pytest.approx(3.5)
    # path 0-1-2, w_e = (1, 4), unit vertices: Ric(01) = 1*(2 - 1/sqrt(4)) = 1.5, Ric(12) = 4*(2/4 - 1/2) = 0
    np.testing.assert_allclose(forman_ricci(np.array([[0, 1], [1, 2]]), [1.0, 4.0]), [1.5, 0.0])


def test_losses():
    ric = np.array([1.0, -1.0, 3.0])
    assert ricci_loss(ric) == pytest.approx(11.0)
    assert ricci_internal_loss(ric) == pytest.approx(8.0)  # mean 1: 0 + 4 + 4
    tri = np.array([[0, 1], [1, 2], [2, 0]])
    assert ricci_internal_loss(tri) == 0.0  # all equal curvatures
    assert ricci_loss(tri) == pytest.approx(0.0)  # 4 - 2 - 2 = 0


def test_does_not_mutate_input():
    e = np.array([[0, 1], [1, 2]])
    w = np.array([1.0, 2.0])
    e0, w0 = e.copy(), w.copy()
    forman_ricci(e, w)
    np.testing.assert_array_equal(e, e0)
    np.testing.assert_array_equal(w, w0)


E3 = np.array([[0, 1], [1, 2]])
BAD = [
    (dict(edges=np.array([0, 1, 2])), ShapeError, r"edges: expected an \(m, 2\)"),
    (dict(edges=np.array([[0, 0], [0, 1]])), SceneError, r"edges\[0\]: self-loop"),
    (dict(edges=np.array([[0, 1], [1, 0]])), SceneError, r"edges\[1\]: duplicate of edges\[0\]"),
    (dict(edges=np.array([[0, -1]])), InvalidValueError, r"node indices must be >= 0"),
    (dict(edges=np.array([[0.5, 1]])), InvalidValueError, r"integer node indices"),
    (dict(edges=E3, edge_weight=[1.0, np.nan]), InvalidValueError, r"edge_weight\[1\]: expected a finite"),
    (dict(edges=E3, edge_weight=[1.0, np.inf]), InvalidValueError, r"edge_weight\[1\]: expected a finite"),
    (dict(edges=E3, edge_weight=[1.0, 0.0]), InvalidValueError, r"edge_weight\[1\]: expected a weight > 0"),
    (dict(edges=E3, edge_weight=[1.0]), ShapeError, r"edge_weight: expected shape \(2\)"),
    (dict(edges=E3, node_weight=[1.0, -2.0, 1.0]), InvalidValueError, r"node_weight\[1\]: expected a weight > 0"),
    (dict(edges=E3, node_weight=[1.0, 1.0]), ShapeError, r"node_weight: expected shape \(3\)"),
    (dict(edges=E3, n_nodes=2), InvalidValueError, r"node index 2 out of range for n_nodes=2"),
]


@pytest.mark.parametrize("kwargs, error, match", BAD)
def test_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        forman_ricci(**kwargs)


def test_weighted_graph_validates():
    with pytest.raises(ShapeError, match=r"states: expected shape \(3x\?\)"):
        WeightedGraph(E3, 3, states=np.zeros((2, 2)))
