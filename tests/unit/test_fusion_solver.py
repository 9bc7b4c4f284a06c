"""fuse(): known answers of the Umeyama step, the assignment step, and small fusions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from onnverify.errors import FusionError
from onnverify.fusion import RigidTransform, SemanticMap, estimate_transform, fuse
from onnverify.fusion._internal.assignment import assign


def test_umeyama_recovers_exact_transform():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(10, 3))
    T = RigidTransform(Rotation.from_euler("zyx", [40, -20, 70], degrees=True).as_matrix(), [1.0, -2.0, 0.5], 2.5)
    fit = estimate_transform(src, T.apply(src), scale=True)
    np.testing.assert_allclose(fit.rotation, T.rotation, atol=1e-12)
    np.testing.assert_allclose(fit.translation, T.translation, atol=1e-12)
    assert fit.scale == pytest.approx(2.5, rel=1e-12)


def test_umeyama_never_returns_a_reflection():
    src = np.array([[0.0, 0.0, 0.0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    mirrored = src * np.array([1.0, 1.0, -1.0])
    fit = estimate_transform(src, mirrored)
    assert np.linalg.det(fit.rotation) == pytest.approx(1.0)
    # The best proper fit of a mirrored tetrahedron cannot be exact.
    assert np.abs(fit.apply(src) - mirrored).max() > 0.1


def test_transform_inverse_and_compose():
    T = RigidTransform(Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix(), [1.0, 2.0, 3.0], 1.5)
    p = np.array([[0.2, -0.4, 1.0]])
    np.testing.assert_allclose(T.inverse().apply(T.apply(p)), p, atol=1e-14)
    np.testing.assert_allclose(T.compose(T.inverse()).as_matrix(), np.eye(4), atol=1e-14)


def test_rotation_with_det_minus_one_is_rejected():
    with pytest.raises(ValueError, match="det"):
        RigidTransform(np.diag([1.0, -1.0]), [0.0, 0.0])


def _brute_force_J(TA, ca, B, cb, eps, lam):
    best = eps * eps * len(TA)
    n_a, n_b = len(TA), len(B)
    for k in range(1, min(n_a, n_b) + 1):
        for rows in itertools.combinations(range(n_a), k):
            for cols in itertools.permutations(range(n_b), k):
                cost = sum(np.sum((TA[i] - B[j]) ** 2) + lam * (ca[i] != cb[j]) for i, j in zip(rows, cols))
                best = min(best, cost + eps * eps * (n_a - k))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_assignment_is_optimal_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    TA = rng.uniform(0, 1, (5, 2))
    B = rng.uniform(0, 1, (4, 2))
    ca, cb = rng.integers(0, 2, 5), rng.integers(0, 2, 4)
    matches, costs, J = assign(TA, ca, cKDTree(B), cb, eps=0.5, lam=0.1)
    assert J == pytest.approx(_brute_force_J(TA, ca, B, cb, 0.5, 0.1), abs=1e-12)
    assert len(set(matches[:, 0])) == len(matches) and len(set(matches[:, 1])) == len(matches)
    d = np.linalg.norm(TA[matches[:, 0]] - B[matches[:, 1]], axis=1)
    assert np.all(d < 0.5)  # every correspondence is inside the gate of eq:correspondence


def _tabletop(rng):
    P = np.array([[0, 0, 0.7], [0.3, 0.2, 0.75], [-0.3, 0.1, 0.8], [1.5, 0.0, 1.0], [1.2, 0.8, 0.2], [0.5, -0.9, 0.1]])
    labels = ("Table", "Book", "Cup", "Shelf", "Box", "Chair")
    return P, labels


def test_fusion_with_large_misalignment_and_mislabel():
    rng = np.random.default_rng(4)
    P, labels = _tabletop(rng)
    T = RigidTransform(Rotation.from_euler("z", 150, degrees=True).as_matrix(), [3.0, -2.0, 0.0])
    classes = ("Book", "Box", "Chair", "Cup", "Shelf", "Table")
    post_a = np.full((6, 6), 0.02)
    post_b = np.full((6, 6), 0.02)
    for k, lab in enumerate(labels):
        post_a[k, classes.index(lab)] = 0.9
        post_b[k, classes.index(lab)] = 0.9
    # B mislabels the book as a box, but only weakly.
    labels_b = ("Table", "Box", "Cup", "Shelf", "Box", "Chair")
    post_b[1] = 0.02
    post_b[1, classes.index("Box")] = 0.5
    post_b[1, classes.index("Book")] = 0.42
    a = SemanticMap(P, labels, post_a / post_a.sum(1, keepdims=True), classes=classes)
    b = SemanticMap(T.apply(P) + rng.normal(0, 0.005, P.shape), labels_b, post_b / post_b.sum(1, keepdims=True), classes=classes)
    r = fuse(a, b, eps=0.1, lam=0.001)
    np.testing.assert_allclose(r.rotation, T.rotation, atol=0.05)
    assert sorted(map(tuple, r.matches.tolist())) == [(k, k) for k in range(6)]
    assert [(c.index_a, c.label_a, c.label_b, c.fused_label) for c in r.label_conflicts] == [(1, "Book", "Box", "Book")]
    assert r.fused.labels[1] == "Book"
    assert np.all(np.diff(r.objective_history) <= 1e-12)


def test_unmatched_objects_are_kept_and_sources_recorded():
    a = SemanticMap([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]], ("A", "B", "C", "D"), ids=("a", "b", "c", "d"))
    b = SemanticMap([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-3.0, 2.0]], ("A", "B", "C", "E"), ids=("a", "b", "c", "e"))
    r = fuse(a, b, eps=0.1, lam=1.0, init=RigidTransform.identity(2))
    assert r.fused.ids == ("a", "b", "c", "e", "d")
    assert r.sources == ((0, 0), (1, 1), (2, 2), (-1, 3), (3, -1))
    assert r.objective == pytest.approx(0.01)  # one unmatched object of A pays eps^2


def test_no_overlap_raises_without_init():
    a = SemanticMap(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.3]]), ("A", "B", "C"))
    b = SemanticMap(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.3]]), ("X", "Y", "Z"))
    with pytest.raises(FusionError, match="pass init="):
        fuse(a, b, eps=0.1, lam=1.0)


def test_collinear_map_without_init_says_why():
    a = SemanticMap(np.c_[np.arange(6.0), np.zeros(6)], ("A", "B", "C", "A", "B", "C"))
    with pytest.raises(FusionError, match="nearly collinear"):
        fuse(a, a, eps=0.1, lam=1.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_similarity_recovered_from_ransac(dim):
    rng = np.random.default_rng(dim)
    P = rng.uniform(0, 5, (60, dim))
    labels = tuple(f"C{k}" for k in rng.integers(0, 4, 60))
    R = Rotation.from_rotvec([0.4, -1.1, 2.0]).as_matrix() if dim == 3 else np.array([[0.0, -1.0], [1.0, 0.0]])
    T = RigidTransform(R, rng.normal(0, 5, dim), 1.7)
    a = SemanticMap(P, labels)
    b = SemanticMap(T.apply(P) + rng.normal(0, 0.005, P.shape), labels)
    r = fuse(a, b, eps=0.1, lam=1.0, scale=True)
    assert r.scale == pytest.approx(1.7, rel=1e-2)
    np.testing.assert_allclose(r.rotation, R, atol=1e-2)
    assert len(r.matches) == 60


def test_dense_map_still_finds_a_start():
    # Nearest neighbours closer than 4 eps cannot form a usable triplet; farther ones are used.
    rng = np.random.default_rng(11)
    P = rng.uniform(0, 0.5, (200, 3))
    labels = tuple(f"C{k}" for k in rng.integers(0, 5, 200))
    T = RigidTransform(Rotation.from_rotvec([2.0, 0.5, -0.3]).as_matrix(), [0.3, -1.0, 2.0])
    a = SemanticMap(P + rng.normal(0, 0.001, P.shape), labels)
    b = SemanticMap(T.apply(P) + rng.normal(0, 0.001, P.shape), labels)
    r = fuse(a, b, eps=0.02, lam=1.0)
    assert r.initialization == "ransac" and len(r.matches) == 200
    np.testing.assert_allclose(r.rotation, T.rotation, atol=1e-2)
