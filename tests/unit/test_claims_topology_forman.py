"""FR.unit_weights and FR.loss_formula: both formulas recomputed here by hand from an adjacency list
(plain floats, networkx degrees), against the claims' rational / ball evaluation and symbolic check."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings

import certificates
from certificates import Verdict, check
from certificates.catalog._topology_inputs import GraphInput
from onnverify import strategies as ost


def by_hand(edges, we, wv, *, exclude_self):
    """eq:forman_ricci (exclude_self) / eq:onn_ricci_curvature, from a networkx multigraph-free adjacency."""
    g = nx.Graph()
    for k, (i, j) in enumerate(edges):
        g.add_edge(int(i), int(j), k=k)
    out = []
    for k, (i, j) in enumerate(edges):
        total = (wv[i] + wv[j]) / we[k]
        for end in (i, j):
            for nb in g.neighbors(int(end)):
                l = g.edges[int(end), nb]["k"]
                if l == k and exclude_self:
                    continue
                total -= wv[end] / math.sqrt(we[k] * we[l])
        out.append(we[k] * total)
    return np.array(out)


@settings(max_examples=20, deadline=None)
@given(ost.connected_weighted_graphs(max_nodes=10, weighted=False))
def test_unit_weight_identity_by_hand_and_proved(g):
    edges = np.asarray(g.edges)
    deg = dict(nx.Graph([tuple(e) for e in edges.tolist()]).degree()) if len(edges) else {}
    ric = by_hand(edges, np.ones(len(edges)), np.ones(g.n_nodes), exclude_self=True)
    assert all(r == 4 - deg[i] - deg[j] for r, (i, j) in zip(ric, edges.tolist()))
    cert = check("FR.unit_weights", GraphInput(edges, g.n_nodes))
    assert cert.verdict is Verdict.HOLDS and cert.rigor.value == "exact"
    assert cert.quantity("symbolic residual").value == 0.0
    assert certificates.claim("FR.unit_weights").decides_statement


def test_unit_weight_identity_needs_its_assumptions():
    edges = np.array([[0, 1], [1, 2]])
    cert = check("FR.unit_weights", GraphInput(edges, 3, [1.0, 1.5]))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert [a.name for a in cert.assumptions if a.holds is False] == ["unit_weights"]
    multi = check("FR.unit_weights", GraphInput(np.array([[0, 1], [1, 0]]), 2))
    assert [a.name for a in multi.assumptions if a.holds is False] == ["simple_graph"]


@settings(max_examples=20, deadline=None)
@given(ost.connected_weighted_graphs(min_nodes=2, max_nodes=9))
def test_loss_formula_differs_by_the_end_weights(g):
    edges = np.asarray(g.edges)
    we = np.ones(len(edges)) if g.edge_weights is None else np.asarray(g.edge_weights)
    wv = np.ones(g.n_nodes) if g.node_weights is None else np.asarray(g.node_weights)
    gap = by_hand(edges, we, wv, exclude_self=False) - by_hand(edges, we, wv, exclude_self=True)
    assert gap == pytest.approx(-(wv[edges[:, 0]] + wv[edges[:, 1]]), rel=1e-12)
    cert = check("FR.loss_formula", GraphInput(edges, g.n_nodes, we, wv))
    assert cert.verdict is Verdict.REFUTED and cert.rigor.value == "exact"
    assert cert.measured == pytest.approx(np.abs(gap).max(), rel=1e-12)


def test_loss_formula_canonical_is_the_unit_weight_gap_of_two():
    cert = check("FR.loss_formula", certificates.claim("FR.loss_formula").canonical_input())
    assert cert.verdict is Verdict.REFUTED
    assert cert.quantity("min_e |Ric_onn(e) - Ric_F(e)|").value == 2.0  # every edge, not one
    assert cert.quantity("symbolic Ric_onn - Ric_F at unit weights").value == -2.0


def test_loss_formula_irrational_roots_use_balls():
    # weights 2 and 3: sqrt(6) is irrational, the recheck runs in ball arithmetic
    cert = check("FR.loss_formula", GraphInput(np.array([[0, 1], [1, 2]]), 3, [2.0, 3.0]))
    assert cert.verdict is Verdict.REFUTED and cert.rigor.value == "exact"
