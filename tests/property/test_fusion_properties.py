"""Invariants of fuse() (eq:fusion_obj): transform recovery, monotone objective, label gating."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from onnverify.fusion import RigidTransform, SemanticMap, fuse

EPS = 0.2


def _rotation(dim: int, seed: int) -> np.ndarray:
    if dim == 3:
        return Rotation.random(random_state=seed).as_matrix()
    th = np.random.default_rng(seed).uniform(-np.pi, np.pi)
    return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


@st.composite
def map_pairs(draw):
    dim = draw(st.sampled_from([2, 3]))
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(8, 40))
    # Noise std per coordinate <= eps / (8 sqrt(d)): a true pair's distance (std ~ sqrt(2 d) noise)
    # then stays below 0.18 eps on average and inside the gate eps far into the tails.
    noise = draw(st.floats(0.0, EPS / (8 * np.sqrt(dim))))
    rng = np.random.default_rng(seed)
    P = rng.uniform(0, 6, (n, dim))
    # Objects at least 4 eps apart so the true correspondence is the only one in the gate.
    keep = [0]
    for k in range(1, n):
        if np.min(np.linalg.norm(P[keep] - P[k], axis=1)) > 4 * EPS:
            keep.append(k)
    P = P[keep]
    labels = tuple(f"C{c}" for c in rng.integers(0, 3, len(P)))
    T = RigidTransform(_rotation(dim, seed), rng.normal(0, 10, dim))
    a = SemanticMap(P + rng.normal(0, noise, P.shape), labels)
    b = SemanticMap(T.apply(P) + rng.normal(0, noise, P.shape), labels)
    return a, b, T, noise


@given(map_pairs())
def test_fusion_recovers_the_rigid_transform(case):
    a, b, T, noise = case
    if len(a) < 4:
        return
    r = fuse(a, b, eps=EPS, lam=1.0)
    # With every object matched, the residual rotation error is O(noise / spread).
    assert len(r.matches) == len(a)
    assert np.array_equal(r.matches[:, 0], r.matches[:, 1])
    err_t = np.abs(r.transform.apply(a.positions) - T.apply(a.positions)).max()
    assert err_t < 6 * noise + 1e-9
    assert np.linalg.det(r.rotation) > 0


@given(map_pairs(), st.floats(0.0, 2.0), st.integers(0, 10))
def test_objective_never_increases(case, lam, seed):
    a, b, _, _ = case
    rng = np.random.default_rng(seed)
    # Start from a perturbed transform so that descent has work to do.
    init = RigidTransform(_rotation(a.dim, seed + 1), rng.normal(0, 0.3, a.dim))
    r = fuse(a, b, eps=EPS, lam=lam, init=init)
    h = np.array(r.objective_history)
    assert np.all(np.diff(h) <= 1e-9 * (1.0 + h[:-1]))
    assert r.objective == min(h)


@given(map_pairs(), st.integers(0, 2**31 - 1))
def test_large_lambda_never_matches_label_conflicts(case, seed):
    a, b, T, _ = case
    rng = np.random.default_rng(seed)
    flipped = tuple(lab if rng.random() < 0.6 else "Other" for lab in b.labels)
    b2 = SemanticMap(b.positions, flipped)
    r = fuse(a, b2, eps=EPS, lam=EPS**2, init=T)  # lam >= eps^2 makes a conflict dearer than no match
    assert all(a.labels[i] == flipped[j] for i, j in r.matches.tolist())
    assert r.label_conflicts == ()


@given(st.integers(0, 2**31 - 1), st.integers(1, 5), st.integers(1, 4), st.floats(0.05, 1.0), st.floats(0.0, 0.5))
def test_correspondence_step_is_the_exact_minimum(seed, n_a, n_b, eps, lam):
    import itertools

    from scipy.spatial import cKDTree

    from onnverify.fusion._internal.assignment import assign

    rng = np.random.default_rng(seed)
    TA, B = rng.uniform(0, 1, (n_a, 2)), rng.uniform(0, 1, (n_b, 2))
    ca, cb = rng.integers(0, 2, n_a), rng.integers(0, 2, n_b)
    _, _, J = assign(TA, ca, cKDTree(B), cb, eps=eps, lam=lam)
    best = eps * eps * n_a  # J(T, M) minimized over every one-to-one partial matching M
    for k in range(1, min(n_a, n_b) + 1):
        for rows in itertools.combinations(range(n_a), k):
            for cols in itertools.permutations(range(n_b), k):
                cost = sum(np.sum((TA[i] - B[j]) ** 2) + lam * (ca[i] != cb[j]) for i, j in zip(rows, cols))
                best = min(best, cost + eps * eps * (n_a - k))
    assert abs(J - best) <= 1e-12 * (1 + best)


@given(st.integers(0, 2**31 - 1), st.integers(1, 5), st.integers(2, 6))
def test_posterior_fusion_is_a_normalized_geometric_mean(seed, n_frames, n_classes):
    from onnverify.fusion import fuse_posteriors

    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(n_classes), size=n_frames)
    out = fuse_posteriors(P)
    g = np.prod(P, axis=0) ** (1.0 / n_frames)
    np.testing.assert_allclose(out, g / g.sum(), rtol=1e-10)
    np.testing.assert_allclose(fuse_posteriors(P[::-1]), out, rtol=1e-12)  # frame order is irrelevant
