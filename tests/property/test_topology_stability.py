"""The stability theorem d_B(D_k(f), D_k(g)) <= ||f - g||_inf (Patch-A step 1) on random filtrations,
and the four properties of the smoothing operators (alg:multiscale_topology)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from onnverify import strategies as ost
from onnverify.topology import bottleneck_by_dim, diagrams, from_values, multiscale_diagrams, smooth

TOL = 1e-12  # hera's rounding (it agrees with the rational matcher to a few ulps)


@given(ost.filtration_pairs(), st.sampled_from(["zero", "min_incident"]))
def test_bottleneck_stability_on_the_graph(pair, convention):
    f = from_values(pair[0].edges, pair[0].values, pair[0].n_nodes, convention=convention)
    g = from_values(pair[1].edges, pair[1].values, pair[1].n_nodes, convention=convention)
    d = bottleneck_by_dim(diagrams(f), diagrams(g))
    assert (d <= f.sup_distance(g) + TOL).all(), (d, f.sup_distance(g))


@given(ost.filtration_pairs(ost.connected_weighted_graphs(min_nodes=3, max_nodes=7, max_extra_edges=10,
                                                           weighted=False)))
def test_bottleneck_stability_on_the_clique_complex(pair):
    f, g = pair
    d = bottleneck_by_dim(diagrams(f, complex="clique", max_dim=2), diagrams(g, complex="clique", max_dim=2))
    assert (d <= f.sup_distance(g) + TOL).all()


def test_the_bound_is_attained():
    # shifting every edge by c moves every H0 death by c (vertices stay at 0): d_B = c = ||f - g||
    e = np.array([[0, 1], [1, 2], [2, 0]])
    f = from_values(e, [1.0, 2.0, 3.0], 3)
    g = from_values(e, [1.5, 2.5, 3.5], 3)
    d = bottleneck_by_dim(diagrams(f), diagrams(g))
    assert d.max() == f.sup_distance(g) == 0.5


values = st.lists(st.floats(0, 5, allow_nan=False), min_size=1, max_size=12).map(np.array)
KINDS = st.sampled_from(["shrink", "soft_threshold"])


@given(values, values, st.floats(0, 3), KINDS)
def test_pointwise_smoothing_properties(x, y, sigma, kind):
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    np.testing.assert_array_equal(smooth(x, 0.0, kind=kind), x)  # identity at scale 0
    px, py = smooth(x, sigma, kind=kind), smooth(y, sigma, kind=kind)
    assert np.all(np.abs(px - py) <= np.abs(x - y) + 1e-15)  # 1-Lipschitz
    lo, hi = np.minimum(x, y), np.maximum(x, y)
    assert np.all(smooth(lo, sigma, kind=kind) <= smooth(hi, sigma, kind=kind))  # order preserving
    spread = lambda v: float(v.max() - v.min())
    assert spread(smooth(x, sigma + 1.0, kind=kind)) <= spread(px) + 1e-15  # more smoothing later


@given(ost.filtration_pairs(), st.floats(0, 3))
def test_heat_smoothing_properties(pair, sigma):
    f, g = pair
    e = f.edges
    np.testing.assert_allclose(smooth(f.values, 0.0, kind="heat", edges=e), f.values)
    pf, pg = smooth(f.values, sigma, kind="heat", edges=e), smooth(g.values, sigma, kind="heat", edges=e)
    assert np.abs(pf - pg).max() <= np.abs(f.values - g.values).max() + 1e-10
    lo, hi = np.minimum(f.values, g.values), np.maximum(f.values, g.values)
    assert np.all(smooth(lo, sigma, kind="heat", edges=e) <= smooth(hi, sigma, kind="heat", edges=e) + 1e-10)
    from onnverify.topology.multiscale import line_graph_laplacian

    lap = line_graph_laplacian(e)
    energy = lambda v: float(v @ (lap @ v))
    assert energy(smooth(f.values, sigma + 1.0, kind="heat", edges=e)) <= energy(pf) + 1e-9


@given(ost.filtration_pairs(), st.lists(st.floats(0, 3), min_size=1, max_size=3), st.sampled_from(
    ["shrink", "soft_threshold", "heat"]))
def test_multiscale_stability(pair, scales, kind):
    f, g = pair
    mf, mg = multiscale_diagrams(f, scales, kind=kind), multiscale_diagrams(g, scales, kind=kind)
    bound = f.sup_distance(g)
    for a, b in zip(mf.diagrams, mg.diagrams):
        assert bottleneck_by_dim(a, b).max() <= bound + 1e-10
