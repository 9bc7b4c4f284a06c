"""Prepared CPL and consensus (issue 17, the per-frame path): every frame equals a cold build and
solve, batches equal frames, residuals are recomputed every frame, bad frames raise named errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onnverify.errors import InvalidValueError, ShapeError
from onnverify.programs import build_consensus, build_projection
from onnverify.programs.prepared import (
    PreparedBatch,
    PreparedConsensus,
    PreparedProjection,
    prepare_consensus,
    prepare_projection,
)
from onnverify.strategies.scene_strategies import scenes

PAIRS = [(prepare_projection, build_projection), (prepare_consensus, build_consensus)]


def _frames(scene, seed: int, count: int):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-3, 3, size=(count, scene.n_edges))
    T = rng.uniform(-3, 3, size=(count, scene.C.shape[0]))
    return X, T


def _cold(build, scene, x_hat, tau):
    return build(scene.with_(x_hat=x_hat, tau=tau)).solve()


@pytest.mark.parametrize("prepare, build", PAIRS, ids=["projection", "consensus"])
@settings(max_examples=15)
@given(scene=scenes(min_nodes=3, max_nodes=9), seed=st.integers(0, 2**31 - 1))
def test_every_frame_equals_a_cold_solve(prepare, build, scene, seed):
    prepared = prepare(scene)
    X, T = _frames(scene, seed, 3)
    for x_hat, tau in zip(X, T):
        frame = prepared.solve(x_hat, tau)
        cold = _cold(build, scene, x_hat, tau)
        assert frame.accurate and cold.accurate
        scale = 1.0 + np.abs(cold.x).max()
        np.testing.assert_allclose(frame.x, cold.x, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(frame.multipliers, cold.multipliers, rtol=0,
                                   atol=1e-10 * (1.0 + np.abs(cold.multipliers).max()))
        assert frame.objective == pytest.approx(cold.objective, rel=1e-10, abs=1e-10)
        assert frame.backend == "prepared"


@settings(max_examples=10)
@given(scene=scenes(min_nodes=3, max_nodes=9), seed=st.integers(0, 2**31 - 1))
def test_weights_given_at_preparation_are_used_and_copied(scene, seed):
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.5, 3.0, size=scene.n_edges)
    prepared = prepare_projection(scene, weights=w)
    w_given = w.copy()
    w[:] = 1.0  # a later edit of the caller's array changes nothing
    x_hat, tau = (a[0] for a in _frames(scene, seed + 1, 1))
    cold = build_projection(scene.with_(x_hat=x_hat, tau=tau), weights=w_given).solve()
    np.testing.assert_allclose(prepared.solve(x_hat, tau).x, cold.x, rtol=0, atol=1e-10)


def test_closed_form_known_answer_on_a_grid():
    # the W-projection onto {Cx = tau} in closed form: x_hat - W^-1 C'(C W^-1 C')^-1 (C x_hat - tau)
    from onnverify.benchsets import generate_scene

    scene = generate_scene("grid", 12, seed=0)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 3, 2)
    C = scene.C.toarray()
    W = np.asarray(scene.edge_weights)
    for x_hat, tau in zip(X, T):
        y = np.linalg.solve((C / W) @ C.T, C @ x_hat - tau)
        np.testing.assert_allclose(prepared.solve(x_hat, tau).x, x_hat - (C.T @ y) / W, atol=1e-12)


@pytest.mark.parametrize("prepare", [prepare_projection, prepare_consensus], ids=["projection", "consensus"])
@settings(max_examples=10)
@given(scene=scenes(min_nodes=3, max_nodes=9), seed=st.integers(0, 2**31 - 1),
       count=st.integers(1, 5))
def test_batch_equals_frame_by_frame(prepare, scene, seed, count):
    prepared = prepare(scene)
    X, T = _frames(scene, seed, count)
    batch = prepared.solve(X, T)
    assert isinstance(batch, PreparedBatch) and len(batch) == count
    assert batch.accurate.all() and batch.inaccurate_frames.size == 0
    for k in range(count):
        one = prepared.solve(X[k], T[k])
        np.testing.assert_allclose(batch.x[k], one.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.multipliers[k], one.multipliers, rtol=0, atol=1e-12)
        assert batch[k].residuals.primal_rel == pytest.approx(one.residuals.primal_rel, abs=1e-15)
    # one tau for every frame, and the scene's own tau by default
    shared = prepared.solve(X, T[0])
    np.testing.assert_allclose(shared.x[-1], prepared.solve(X[-1], T[0]).x, atol=1e-12)
    np.testing.assert_allclose(prepared.solve(X).x[0], prepared.solve(X[0], scene.tau).x, atol=1e-12)


def test_schur_route_when_C_does_not_span_the_cycle_space():
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 60, seed=2)
    sub = scene.with_(C=scene.C[:3], tau=np.asarray(scene.tau)[:3])
    prepared = prepare_projection(sub)
    assert prepared.route == "schur"
    X, T = _frames(sub, 5, 2)
    for x_hat, tau in zip(X, T):
        frame = prepared.solve(x_hat, tau)
        cold = _cold(build_projection, sub, x_hat, tau)
        assert frame.accurate
        np.testing.assert_allclose(frame.x, cold.x, atol=1e-10)
    consensus = prepare_consensus(sub)
    assert consensus.route == "kkt"
    frame = consensus.solve(X[0], T[0])
    np.testing.assert_allclose(frame.x, _cold(build_consensus, sub, X[0], T[0]).x, atol=1e-10)


@pytest.mark.parametrize("prepare", [prepare_projection, prepare_consensus], ids=["projection", "consensus"])
def test_a_lying_factor_is_reported_not_hidden(prepare, monkeypatch):
    from onnverify.benchsets import generate_scene
    from solvers.solution import NotAccurate

    scene = generate_scene("geometric", 80, seed=1)
    prepared = prepare(scene)
    X, T = _frames(scene, 7, 3)
    assert prepared.solve(X, T).accurate.all()
    honest = prepared._factor.solve
    monkeypatch.setattr(prepared._factor, "solve", lambda rhs: 1.01 * honest(rhs))
    frame = prepared.solve(X[0], T[0])
    assert not frame.accurate
    assert frame.residuals.stationarity_rel > 1e-6  # the residual is the recomputed one
    with pytest.raises(NotAccurate):
        frame.check_accurate()
    batch = prepared.solve(X, T)
    assert list(batch.inaccurate_frames) == [0, 1, 2]
    with pytest.raises(NotAccurate):
        batch.check_accurate()


@pytest.mark.parametrize("bad, field, error", [
    (np.zeros(3), "x_hat", ShapeError),
    (np.zeros((2, 3, 1)), "x_hat", ShapeError),
    (["a"] * 12, "x_hat", InvalidValueError),
    (np.full(12, np.nan), "x_hat", InvalidValueError),
])
def test_named_errors_for_x_hat(bad, field, error):
    from onnverify.benchsets import generate_scene

    prepared = prepare_projection(generate_scene("grid", 12, seed=0))
    with pytest.raises(error, match=field) as info:
        prepared.solve(bad)
    assert info.value.field == field


def test_named_errors_name_the_frame_and_entry_of_a_nan():
    from onnverify.benchsets import generate_scene

    scene = generate_scene("grid", 12, seed=0)
    prepared = prepare_consensus(scene)
    X, T = _frames(scene, 0, 3)
    X[1, 4] = np.nan
    with pytest.raises(InvalidValueError, match=r"x_hat\[1, 4\]"):
        prepared.solve(X, T)
    X[1, 4] = 0.0
    T[2, 0] = np.inf
    with pytest.raises(InvalidValueError, match=r"tau\[2, 0\]"):
        prepared.solve(X, T)
    with pytest.raises(ShapeError, match="tau"):
        prepared.solve(X, T[:2])
    with pytest.raises(ShapeError, match="tau"):
        prepared.solve(X[0], T[0][:-1])


def test_bad_weights_are_named():
    from onnverify.benchsets import generate_scene

    scene = generate_scene("grid", 12, seed=0)
    with pytest.raises(InvalidValueError, match="weights"):
        prepare_projection(scene, weights=-np.ones(scene.n_edges))
    with pytest.raises((ShapeError, InvalidValueError), match="weights"):
        prepare_consensus(scene, weights=np.ones(3))


def test_repr_and_types():
    from onnverify.benchsets import generate_scene

    scene = generate_scene("grid", 12, seed=0)
    assert isinstance(prepare_projection(scene), PreparedProjection)
    assert isinstance(prepare_consensus(scene), PreparedConsensus)
    assert "laplacian" in repr(prepare_projection(scene))
