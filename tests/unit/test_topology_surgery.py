"""Neck surgery (alg:neck_surgery): a constructed neck, the documented choices, and the measured
properties of thm:neck_surgery on random graphs (recorded, since they are claims)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from onnverify import strategies as ost
from onnverify.errors import InvalidValueError
from onnverify.topology import (
    algebraic_connectivity,
    diagrams,
    edge_filtration,
    forman_ricci,
    neck_surgery,
    ricci_internal_loss,
)


def square_with_late_diagonal():
    # unit square closed at 1 whose diagonal (0, 2) arrives at sqrt(2): an H1 bar (1, sqrt 2);
    # a triangle hangs off vertex 3
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2], [3, 4], [4, 5], [5, 3]])
    states = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 2.0], [0.5, 2.0]])
    return edges, states


def test_short_cycle_is_detected_and_cut():
    edges, states = square_with_late_diagonal()
    f = edge_filtration(edges, states, alpha=1.0, beta=0.0)
    d1 = diagrams(f, complex="clique", max_dim=1)[1]
    finite = d1[np.isfinite(d1[:, 1])]
    np.testing.assert_allclose(finite, [[1.0, np.sqrt(2.0)]])  # the square, filled by the diagonal
    r = neck_surgery(edges, states, eps_neck=5.0, alpha=1.0, beta=0.0, reweight=False)
    assert len(r.cycles) == 1
    c = r.cycles[0]
    assert c.persistence == pytest.approx(finite[0, 1] - finite[0, 0])
    ric = forman_ricci(edges)
    assert c.validated == (np.abs(ric[list(c.edge_indices)]).mean() > ric.mean() + 2 * ric.std())
    if c.validated:
        assert r.removed == (c.cut_edge,)
        assert c.cut_edge in c.edge_indices
        assert abs(ric[c.cut_edge]) == np.abs(ric[list(c.edge_indices)]).max()
    assert r.edges.shape[0] == edges.shape[0] - len(r.removed)
    # below the bar's persistence nothing is unstable
    r0 = neck_surgery(edges, states, eps_neck=1e-9, alpha=1.0, beta=0.0)
    assert r0.cycles == () and r0.removed == ()
    np.testing.assert_array_equal(r0.edges, edges)


@settings(max_examples=15)
@given(ost.connected_weighted_graphs(min_nodes=5, max_nodes=9, max_extra_edges=14), st.floats(0.2, 2.0),
       st.booleans())
def test_surgery_records_and_measured_properties(g, eps, reweight):
    r = neck_surgery(g, eps_neck=eps, beta=0.2, reweight=reweight)
    # what the code guarantees: cuts only on validated cycles, the graph stays connected,
    # the weight update never ends above where it started
    for c in r.cycles:
        assert 0 < c.persistence < eps
        if c.cut_edge is not None:
            assert c.validated and c.cut_edge in c.edge_indices
    lam_before, lam_after = algebraic_connectivity(g), algebraic_connectivity(r)
    assert lam_after > 0
    unweighted_after_cut = ricci_internal_loss(forman_ricci(g.edges[r.kept], g.edge_weights[r.kept],
                                                             g.node_weights, n_nodes=g.n_nodes))
    assert r.loss_after <= unweighted_after_cut + 1e-9
    assert r.loss_before == pytest.approx(ricci_internal_loss(g))
    if not reweight:
        # removing edges never raises lambda_2 (L' <= L in the Loewner order), so thm:neck_surgery's
        # "connectivity preservation" can only hold with equality without the weight update
        assert lam_after <= lam_before + 1e-9
    # the theorem's other properties are claims: record how often they fail (certificate NS.surgery)
    if r.removed:
        event(f"L_ricci-internal increased: {r.loss_after > r.loss_before + 1e-9}")
        event(f"lambda_2 decreased: {lam_after < lam_before - 1e-9}")


def test_bad_input():
    edges, states = square_with_late_diagonal()
    with pytest.raises(InvalidValueError, match=r"eps_neck=0"):
        neck_surgery(edges, states, eps_neck=0)
    with pytest.raises(InvalidValueError, match=r"states: eq:filtration_function needs"):
        neck_surgery(edges, eps_neck=1.0)
