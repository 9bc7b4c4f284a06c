"""Scene model and cochains: known answers, round trips, and the table of bad inputs."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from onnverify import cochains
from onnverify.errors import (
    ConnectivityError,
    InvalidValueError,
    SceneError,
    SceneFileError,
    ShapeError,
)
from onnverify.scene import Scene


def square_with_diagonal(**kw) -> Scene:
    # a -> b -> c -> d -> a plus the diagonal a -> c: two fundamental cycles
    return Scene(node_ids=("a", "b", "c", "d"),
                 edges=[("a", "b"), ("b", "c"), ("c", "d"), ("d", "a"), ("a", "c")], **kw)


def test_incidence_orientation_and_laplacian():
    s = square_with_diagonal()
    B1 = s.B1.toarray()
    assert B1.shape == (5, 4)
    np.testing.assert_array_equal(B1[0], [-1, 1, 0, 0])  # edge a->b: -1 at source, +1 at target
    np.testing.assert_array_equal(B1[4], [-1, 0, 1, 0])
    np.testing.assert_allclose(s.L1.toarray(), B1 @ B1.T)
    v = np.arange(5.0)
    np.testing.assert_allclose(s.L1_operator @ v, B1 @ (B1.T @ v))


def test_fundamental_cycles_are_cycles_and_identity_on_closing_edges():
    s = square_with_diagonal()
    C = s.C.toarray()
    assert C.shape == (2, 5) == (s.cycle_space_dim, s.n_edges)
    np.testing.assert_allclose(C @ s.B1.toarray(), 0.0)
    np.testing.assert_allclose(C[:, s.forest.nontree_edges], np.eye(2))
    assert np.linalg.matrix_rank(C) == 2


def test_fundamental_cycles_on_a_random_geometric_graph():
    G = nx.random_geometric_graph(80, 0.25, seed=3)
    G = G.subgraph(max(nx.connected_components(G), key=len))
    s = Scene.from_networkx(nx.convert_node_labels_to_integers(G))
    C = s.C.toarray()
    assert C.shape[0] == s.n_edges - s.n_nodes + 1
    assert np.abs(C @ s.B1.toarray()).max() == 0.0
    assert np.linalg.matrix_rank(C) == C.shape[0]


def test_hodge_split_is_orthogonal_and_harmonic_part_is_in_ker_B1T():
    rng = np.random.default_rng(0)
    s = square_with_diagonal(x_hat=rng.normal(size=5))
    h = s.hodge_split()
    np.testing.assert_allclose(h.gradient + h.harmonic, s.x_hat)
    np.testing.assert_allclose(s.B1.T @ h.harmonic, 0.0, atol=1e-12)
    np.testing.assert_allclose(h.gradient, s.B1 @ h.potential, atol=1e-12)
    assert abs(h.gradient @ h.harmonic) < 1e-12


def test_norm_L1_dense_matches_lanczos_and_known_value():
    # path graph on 3 nodes: L0 eigenvalues 0, 1, 3
    s = Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c")])
    assert s.norm_L1.exact and s.norm_L1.value == pytest.approx(3.0)
    G = nx.grid_2d_graph(8, 8)
    big = Scene.from_networkx(nx.convert_node_labels_to_integers(G))
    dense = cochains.norm_L1(big.B1, method="dense")
    lanczos = cochains.norm_L1(big.B1, method="lanczos")
    assert dense.value == pytest.approx(lanczos.value, rel=1e-9)
    assert not lanczos.exact


def test_defaults_and_anchor():
    s = square_with_diagonal(states=[[1.0, 2.0]] * 4)
    assert s.state_dim == 2 and s.x_hat.shape == (5,) and np.all(s.tau == 0)
    A, a = s.anchors
    np.testing.assert_array_equal(A.toarray()[:, :2], np.eye(2))
    np.testing.assert_array_equal(a, [1.0, 2.0])
    assert s.constraints_kind == "fundamental" and s.anchors_kind == "default"


def test_scene_is_frozen_and_updates_return_new_scenes():
    s = square_with_diagonal(x_hat=np.ones(5))
    with pytest.raises(Exception):
        s.x_hat = np.zeros(5)
    with pytest.raises(ValueError):
        s.x_hat[0] = 3.0  # read-only array
    t = s.replace_signal(np.zeros(5))
    assert t is not s and np.all(s.x_hat == 1) and np.all(t.x_hat == 0)
    u = s.replace_tau([1.0, 2.0])
    np.testing.assert_array_equal(u.tau, [1.0, 2.0])
    assert u.constraints_kind == "fundamental"
    v = s.replace_constraints(np.ones((1, 5)), [0.5])
    assert v.constraints_kind == "explicit" and v.C.shape == (1, 5)


def test_dict_and_file_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    s = square_with_diagonal(
        states=rng.normal(size=(4, 2)), x_hat=rng.normal(size=5),
        transforms=rng.normal(size=(5, 2, 2)), offsets=rng.normal(size=(5, 2)),
        edge_weights=rng.uniform(0.5, 2, 5), relations=("On",) * 5, tau=[0.1, -0.2],
        state_blocks={"L": 1, "B": 1}, levels=("consensus",),
    )
    back = Scene.from_dict(json.loads(json.dumps(s.to_dict())))
    for name in ("states", "x_hat", "transforms", "offsets", "edge_weights", "tau", "edges"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
    np.testing.assert_array_equal(back.C.toarray(), s.C.toarray())
    assert back.relations == s.relations and back.state_blocks == s.state_blocks
    path = s.to_file(tmp_path / "s.json")
    again = Scene.from_file(path)
    np.testing.assert_array_equal(again.anchors[0].toarray(), s.anchors[0].toarray())
    explicit = s.replace_constraints(sp.csr_array(np.ones((1, 5))), [2.0]).replace_anchors(
        sp.csr_array(np.eye(2, 8)), [1.0, 1.0])
    back2 = Scene.from_dict(json.loads(json.dumps(explicit.to_dict())))
    np.testing.assert_array_equal(back2.C.toarray(), explicit.C.toarray())
    np.testing.assert_array_equal(back2.anchors[0].toarray(), explicit.anchors[0].toarray())


def test_networkx_round_trip():
    G = nx.DiGraph()
    G.add_node("u", state=[1.0, 0.0], label="Cup")
    G.add_node("v", state=[0.0, 1.0])
    G.add_node("w", state=[1.0, 1.0])
    G.add_edge("u", "v", relation="On", weight=2.0, signal=0.5)
    G.add_edge("v", "w", signal=-1.0)
    G.add_edge("w", "u")
    s = Scene.from_networkx(G)
    assert s.node_labels[0] == "Cup" and s.relations[0] == "On" and s.edge_weights[0] == 2.0
    np.testing.assert_array_equal(s.x_hat, [0.5, -1.0, 0.0])
    H = s.to_networkx()
    assert list(H.edges) == [("u", "v"), ("v", "w"), ("w", "u")]


def test_disconnected_scene_is_allowed_but_programs_name_components():
    import onnverify as ov

    s = Scene(node_ids=("a", "b", "c", "d"), edges=[("a", "b"), ("c", "d")])
    assert s.n_components == 2 and s.C.shape == (0, 2)
    with pytest.raises(ConnectivityError, match=r"2 components: \{a, b\}, \{c, d\}"):
        ov.build_projection(s)


NODES = ("a", "b", "c")
GOOD_EDGES = [("a", "b"), ("b", "c")]

BAD_SCENES = [
    (dict(edges=[("a", "a")]), SceneError, r"edges\[0\]: self-loop on node 'a'"),
    (dict(edges=[("a", "b"), ("b", "a")]), SceneError, r"edges\[1\]: duplicate of edges\[0\]"),
    (dict(edges=[("a", "z")]), SceneError, r"edges\[0\]\.target: unknown node id 'z'"),
    (dict(node_ids=("a", "a", "c")), SceneError, r"node_ids\[1\]: duplicate id 'a'"),
    (dict(x_hat=[1.0, np.nan]), InvalidValueError, r"x_hat\[1\]: contains NaN"),
    (dict(x_hat=[1.0, 2.0, 3.0]), ShapeError, r"x_hat: expected shape \(2,\)"),
    (dict(states=[[0.0], [np.inf], [1.0]]), InvalidValueError, r"states\[1\]: contains inf"),
    (dict(transforms=[np.eye(2), np.ones((2, 3))], states=np.zeros((3, 2))), ShapeError,
     r"transforms\[1\]: expected 2x2, got 2x3"),
    (dict(edge_weights=[1.0, 0.0]), InvalidValueError, r"edge_weights\[1\]: expected a weight > 0"),
    (dict(node_weights=[1.0, -1.0, 1.0]), InvalidValueError, r"node_weights\[1\]"),
    (dict(tau=[1.0, 2.0]), ShapeError, r"tau: expected shape \(0,\)"),
    (dict(C=np.ones((1, 3)), tau=[0.0]), ShapeError, r"C\[0\]: expected length 2, got length 3"),
    (dict(anchors=(np.eye(1, 3), [0.0, 1.0])), ShapeError, r"anchors\.a: expected shape \(1,\)"),
    (dict(state_blocks={"L": 2}), SceneError, r"state_blocks: blocks cover \[0, 2\) but states have dimension 1"),
    (dict(relations=("On",)), ShapeError, r"relations: expected 2 labels"),
]


@pytest.mark.parametrize("changes, error, pattern", BAD_SCENES)
def test_bad_scene_inputs_name_the_field(changes, error, pattern):
    kw = dict(node_ids=NODES, edges=GOOD_EDGES)
    kw.update(changes)
    with pytest.raises(error, match=pattern):
        Scene(**kw)
