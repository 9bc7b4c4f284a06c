"""lambda_2 and effective resistances against closed forms and a dense pseudo-inverse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from onnverify import strategies as ost
from onnverify.errors import ConnectivityError, InvalidValueError
from onnverify.topology import algebraic_connectivity, effective_resistance, laplacian, laplacian_eigenvalues


def path(n):
    return np.array([[i, i + 1] for i in range(n - 1)])


def cycle(n):
    return np.array([[i, (i + 1) % n] for i in range(n)])


@pytest.mark.parametrize("n", [2, 5, 9])
def test_lambda2_closed_forms(n):
    assert algebraic_connectivity(path(n)) == pytest.approx(2 * (1 - np.cos(np.pi / n)), abs=1e-12)
    if n >= 3:
        assert algebraic_connectivity(cycle(n)) == pytest.approx(2 * (1 - np.cos(2 * np.pi / n)), abs=1e-12)


def test_lambda2_large_graph_uses_the_sparse_path():
    n = 2500
    lam = algebraic_connectivity(cycle(n))
    assert lam == pytest.approx(2 * (1 - np.cos(2 * np.pi / n)), rel=1e-4)


def test_disconnected_graph_has_zero_lambda2():
    assert algebraic_connectivity(np.array([[0, 1], [2, 3]])) == 0.0


def test_series_resistance():
    w = np.array([1.0, 2.0, 4.0])
    r = effective_resistance(path(4), np.array([[0, 3], [1, 2], [3, 0]]), w)
    np.testing.assert_allclose(r, [1 + 0.5 + 0.25, 0.5, 1.75], atol=1e-12)
    # a cycle of n unit edges: R between neighbours = (n - 1) / n
    np.testing.assert_allclose(effective_resistance(cycle(5)), np.full(5, 4 / 5), atol=1e-12)


@given(ost.connected_weighted_graphs(max_nodes=9))
def test_resistance_matches_pseudo_inverse(g):
    r = effective_resistance(g)
    lp = np.linalg.pinv(laplacian(g).toarray())
    i, j = g.edges[:, 0], g.edges[:, 1]
    np.testing.assert_allclose(r, lp[i, i] + lp[j, j] - 2 * lp[i, j], atol=1e-9)
    # Foster's theorem: sum_e w_e R_e = n - 1 on a connected graph
    assert float(np.dot(g.edge_weights, r)) == pytest.approx(g.n_nodes - 1, abs=1e-8)
    ev = laplacian_eigenvalues(g)
    assert ev[0] == pytest.approx(0.0, abs=1e-9)
    assert algebraic_connectivity(g) == pytest.approx(ev[1], abs=1e-9)


def test_bad_input():
    with pytest.raises(ConnectivityError, match=r"2 components"):
        effective_resistance(np.array([[0, 1], [2, 3]]))
    with pytest.raises(InvalidValueError, match=r"pairs: expected a \(k, 2\) integer array"):
        effective_resistance(path(3), np.array([[0, 5]]))
