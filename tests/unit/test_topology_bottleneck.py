"""Bottleneck distance (eq:ph_distance): hera against a brute-force matcher and the exact matcher."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from onnverify import strategies as ost
from onnverify.errors import InvalidValueError, ShapeError
from onnverify.topology import bottleneck, bottleneck_by_dim, bottleneck_exact, diagrams, ph_distance


def brute_force(a, b):
    """Min over all bijections of the diagonal-augmented diagrams of the max cost (tiny inputs)."""
    a = [tuple(p) for p in a]
    b = [tuple(p) for p in b]
    left = [("pt", p) for p in a] + [("diag", q) for q in b]
    right = [("pt", q) for q in b] + [("diag", p) for p in a]

    def cost(x, y):
        if x[0] == "pt" and y[0] == "pt":
            p, q = x[1], y[1]
            if np.isinf(p[1]) != np.isinf(q[1]):
                return np.inf
            return max(abs(p[0] - q[0]), 0.0 if np.isinf(p[1]) else abs(p[1] - q[1]))
        if x[0] == "pt":
            return np.inf if np.isinf(x[1][1]) else (x[1][1] - x[1][0]) / 2
        if y[0] == "pt":
            return np.inf if np.isinf(y[1][1]) else (y[1][1] - y[1][0]) / 2
        return 0.0

    # exhaustive over all bijections, by dynamic programming over subsets of the right side
    n = len(left)
    best = {0: 0.0}
    for i in range(n):
        nxt = {}
        for mask, val in best.items():
            for j in range(n):
                if not mask & (1 << j):
                    key = mask | (1 << j)
                    v = max(val, cost(left[i], right[j]))
                    if key not in nxt or v < nxt[key]:
                        nxt[key] = v
        best = nxt
    return best.get((1 << n) - 1, 0.0)


@given(ost.persistence_diagrams(max_points=3), ost.persistence_diagrams(max_points=3))
def test_hera_matches_brute_force_and_exact(a, b):
    ours = bottleneck(a, b)
    ref = brute_force(a, b)
    exact = bottleneck_exact(a, b)
    if np.isinf(ref):
        assert np.isinf(ours) and np.isinf(float(exact))
    else:
        assert float(exact) == pytest.approx(ref, abs=1e-12)
        assert ours == pytest.approx(ref, abs=1e-12)


@given(ost.persistence_diagrams(max_points=5))
def test_distance_to_itself_is_zero_and_symmetric(a):
    assert bottleneck(a, a) == 0.0
    b = a + 0.25
    assert bottleneck(a, b) == bottleneck(b, a)


def test_infinite_bars():
    a = [[0.0, 1.0], [0.0, np.inf]]
    assert bottleneck(a, [[0.0, 2.0], [0.5, np.inf]]) == pytest.approx(1.0)
    assert bottleneck(a, [[0.0, 1.0]]) == np.inf  # one infinite bar against none
    assert bottleneck([[0.0, np.inf], [3.0, np.inf]], [[2.5, np.inf], [0.25, np.inf]]) == pytest.approx(0.5)
    assert bottleneck([], [[0.0, 1.0]]) == pytest.approx(0.5)
    assert bottleneck([], []) == 0.0
    # diagonal points are ignored (hera refuses them)
    assert bottleneck([[1.0, 1.0], [0.0, 2.0]], [[0.0, 2.0]]) == 0.0


def test_weighted_and_max_distance():
    e = np.array([[0, 1], [1, 2], [2, 0]])
    a = diagrams(e, [1.0, 2.0, 3.0], 3)
    b = diagrams(e, [1.0, 2.5, 3.0], 3)
    per_dim = bottleneck_by_dim(a, b)
    np.testing.assert_allclose(per_dim, [0.5, 0.0])
    assert ph_distance(a, b) == pytest.approx(0.5)
    assert ph_distance(a, b, dim_weights=[0.25, 0.75]) == pytest.approx(0.125)


def test_different_conventions_are_refused():
    e = np.array([[0, 1], [1, 2]])
    a = diagrams(e, [1.0, 2.0], 3)
    b = diagrams(e, [1.0, 2.0], 3, convention="min_incident")
    with pytest.raises(InvalidValueError, match=r"different conventions"):
        ph_distance(a, b)


BAD = [
    ([[0.0, 1.0, 2.0]], ShapeError, r"D1: expected a \(k, 2\)"),
    ([[np.nan, 1.0]], InvalidValueError, r"D1\[0\]: NaN"),
    ([[2.0, 1.0]], InvalidValueError, r"D1\[0\]: death 1.0 < birth 2.0"),
    ([[np.inf, np.inf]], InvalidValueError, r"D1\[0\]: birth must be finite"),
]


@pytest.mark.parametrize("d, error, match", BAD)
def test_bad_diagrams(d, error, match):
    with pytest.raises(error, match=match):
        bottleneck(d, [[0.0, 1.0]])


def test_bad_weights():
    e = np.array([[0, 1]])
    a = diagrams(e, [1.0], 2)
    with pytest.raises(InvalidValueError, match=r"dim_weights: expected 2"):
        ph_distance(a, a, dim_weights=[1.0])


deaths = st.lists(st.one_of(st.integers(1, 8).map(lambda k: k / 4), st.floats(0.01, 3.0)), max_size=7)


@given(deaths, deaths, st.sampled_from([0.0, 0.5]))
def test_line_algorithm_for_equal_births(a, b, birth):
    # all births equal (H0 under the "zero" convention): the line algorithm against the rational
    # matcher, the brute force and hera
    from gudhi.hera import bottleneck_distance

    da = np.array([[birth, birth + x] for x in a]).reshape(-1, 2)
    db = np.array([[birth, birth + x] for x in b]).reshape(-1, 2)
    ours = bottleneck(da, db)
    assert ours == pytest.approx(float(bottleneck_exact(da, db)), abs=1e-12)
    if len(a) + len(b) <= 8:
        assert ours == pytest.approx(brute_force(da, db), abs=1e-12)
    if len(a) and len(b):
        assert ours == pytest.approx(bottleneck_distance(da, db, delta=0), abs=1e-12)
