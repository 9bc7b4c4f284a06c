"""D_context (eq:contextual_distance) between two scene-like objects."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from onnverify.errors import InvalidValueError, ShapeError
from onnverify.topology import context_distance, diagrams, edge_filtration, ph_distance

TRI = np.array([[0, 1], [1, 2], [2, 0]])


def scene(edges=TRI, states=None, C=None, tau=None, n=3):
    states = np.array([[0.0], [1.0], [3.0]]) if states is None else states
    C = np.array([[1.0, 1.0, 1.0]]) if C is None else C
    tau = np.array([0.0]) if tau is None else tau
    return SimpleNamespace(edges=edges, states=states, edge_weights=None, node_weights=None, n_nodes=n, C=C, tau=tau)


def test_identical_scenes_are_at_distance_zero():
    a = scene()
    assert context_distance(a, a).total == 0.0


def test_the_three_terms():
    a = scene()
    b = scene(states=np.array([[0.0], [1.5], [3.0]]), C=np.array([[1.0, 1.0, 0.0]]), tau=np.array([0.75]))
    d = context_distance(a, b)
    ref = ph_distance(diagrams(edge_filtration(a)), diagrams(edge_filtration(b)))
    assert d.d_ph == pytest.approx(ref)
    assert d.c_frobenius == pytest.approx(1.0)
    assert d.tau_norm == pytest.approx(0.75)
    assert d.total == pytest.approx(ref + 1.75)
    assert float(d) == d.total


def test_same_edges_in_another_order_are_aligned():
    a = scene()
    # edges reordered and (2,1) reversed: the reversed edge's column of C changes sign
    b = scene(edges=np.array([[2, 0], [0, 1], [2, 1]]), C=np.array([[1.0, 1.0, -1.0]]))
    assert context_distance(a, b).c_frobenius == pytest.approx(0.0)


BAD = [
    (dict(edges=np.array([[0, 1], [1, 2]]), C=np.array([[1.0, 1.0]])), ShapeError, r"scene_b.edges: 2 edges"),
    (dict(edges=np.array([[0, 1], [1, 2], [0, 3]]), n=4, states=np.zeros((4, 1))), ShapeError,
     r"scene_b.edges: no edge \(2, 0\)"),
    (dict(C=np.ones((2, 3))), ShapeError, r"scene_b.C: shape \(2, 3\)"),
    (dict(tau=np.zeros(2)), ShapeError, r"scene_b.tau: length 2"),
    (dict(C=np.array([[np.nan, 1.0, 1.0]])), InvalidValueError, r"scene_b.C\[0, 0\]: expected a finite"),
]


@pytest.mark.parametrize("kwargs, error, match", BAD)
def test_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        context_distance(scene(), scene(**kwargs))


def test_missing_constraints():
    b = scene()
    b.C = None
    with pytest.raises(InvalidValueError, match=r"scene_b.C: eq:contextual_distance needs"):
        context_distance(scene(), b)
    with pytest.raises(InvalidValueError, match=r"scene_b.tau: missing"):
        context_distance(scene(), SimpleNamespace(edges=TRI, states=np.zeros((3, 1)), n_nodes=3, C=np.ones((1, 3))))
