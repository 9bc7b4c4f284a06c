"""Prepared CPL and consensus (issue 17, the per-frame path): every frame equals a cold build and
solve, batches equal frames, residuals are recomputed every frame, bad frames raise named errors."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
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
from onnverify.strategies.scene_strategies import scenes, scenes_with_cycle_constraints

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
    # the column-block path (used where there is no one-frame kernel) agrees with the kernel
    generic = prepare(scene)
    generic._kernel = None
    columns = generic.solve(X, T)
    assert columns.accurate.all()
    np.testing.assert_allclose(columns.x, batch.x, rtol=0, atol=1e-10 * (1 + np.abs(batch.x).max()))
    np.testing.assert_allclose(columns.multipliers, batch.multipliers, rtol=0,
                               atol=1e-10 * (1 + np.abs(batch.multipliers).max()))
    np.testing.assert_allclose(columns.objective, batch.objective, rtol=1e-10, atol=1e-10)
    one = generic.solve(X[0], T[0])
    assert one.residuals.primal_rel == pytest.approx(batch[0].residuals.primal_rel, abs=1e-13)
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
    for p in (prepared, consensus):  # batches on the column-block path
        batch = p.solve(X, T)
        assert batch.accurate.all()
        for k in range(len(X)):
            np.testing.assert_allclose(batch.x[k], p.solve(X[k], T[k]).x, atol=1e-12)


def _lie(prepared, monkeypatch, lie):
    """Make every route by which the kept factorization answers return ``lie(honest answer)``:
    the one-frame kernel's solve and the factor object's (batches)."""
    honest = prepared._factor.solve
    monkeypatch.setattr(prepared._factor, "solve", lambda rhs: lie(honest(rhs)))
    if prepared._kernel is not None:
        honest_1d = prepared._kernel.solve
        monkeypatch.setattr(prepared._kernel, "solve", lambda rhs: lie(honest_1d(rhs)))


@pytest.mark.parametrize("prepare", [prepare_projection, prepare_consensus], ids=["projection", "consensus"])
def test_a_lying_factor_is_reported_not_hidden(prepare, monkeypatch):
    from onnverify.benchsets import generate_scene
    from solvers.solution import NotAccurate

    scene = generate_scene("geometric", 80, seed=1)
    prepared = prepare(scene)
    assert prepared._kernel is not None  # the one-frame fast path is what is tested here
    X, T = _frames(scene, 7, 3)
    assert prepared.solve(X, T).accurate.all()
    assert prepared.solve(X[0], T[0]).accurate
    _lie(prepared, monkeypatch, lambda phi: 1.01 * phi)
    frame = prepared.solve(X[0], T[0])
    assert not frame.accurate
    assert frame.residuals.stationarity_rel > 1e-6  # the residual is the recomputed one
    with pytest.raises(NotAccurate):
        frame.check_accurate()
    batch = prepared.solve(X, T)
    assert list(batch.inaccurate_frames) == [0, 1, 2]
    with pytest.raises(NotAccurate):
        batch.check_accurate()


@pytest.mark.parametrize("bad_value", [np.nan, np.inf, -np.inf])
def test_a_factor_answering_nan_or_inf_is_inaccurate_not_an_exception(bad_value, monkeypatch):
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 80, seed=1)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 3, 2)

    def lie(phi):
        phi = np.array(phi, dtype=float)
        phi[0] = bad_value  # the first entry of every column
        return phi

    _lie(prepared, monkeypatch, lie)
    with np.errstate(invalid="ignore", over="ignore"):
        frame = prepared.solve(X[0], T[0])
        batch = prepared.solve(X, T)
    assert not frame.accurate and not frame.residuals.is_accurate("low")
    assert not np.isfinite(frame.residuals.stationarity_rel)
    assert not batch.accurate.any()


def test_a_factor_answer_of_another_shape_is_coerced_or_named(monkeypatch):
    # the kernel's compiled products read exactly k doubles: what the factor returns is checked
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 60, seed=2)
    prepared = prepare_projection(scene)
    x_hat, tau = (a[0] for a in _frames(scene, 1, 1))
    ref = prepared.solve(x_hat, tau)
    honest = prepared._kernel.solve
    monkeypatch.setattr(prepared._kernel, "solve", lambda rhs: honest(rhs)[:, None].astype(np.float32))
    np.testing.assert_allclose(prepared.solve(x_hat, tau).x, ref.x, rtol=1e-5, atol=1e-5)
    monkeypatch.setattr(prepared._kernel, "solve", lambda rhs: honest(rhs)[:-1])
    with pytest.raises(ShapeError, match="factor"):
        prepared.solve(x_hat, tau)


def test_the_factor_of_other_weights_is_caught():
    # a realistic corruption: the factorization kept is that of another W (stale weights)
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 120, seed=4)
    prepared = prepare_projection(scene)
    stale = prepare_projection(scene, weights=1.5 * np.asarray(scene.edge_weights))
    X, T = _frames(scene, 9, 2)
    assert prepared.solve(X[0], T[0]).accurate
    prepared._kernel.solve = stale._kernel.solve
    prepared._factor = stale._factor
    frame = prepared.solve(X[0], T[0])
    assert not frame.accurate and frame.residuals.stationarity_rel > 1e-6
    assert not prepared.solve(X, T).accurate.any()


@pytest.mark.parametrize("prepare", [prepare_projection, prepare_consensus], ids=["projection", "consensus"])
@settings(max_examples=12)
@given(scene=scenes(min_nodes=3, max_nodes=10), seed=st.integers(0, 2**31 - 1),
       shift=st.floats(-1e-3, 1e-3))
def test_frame_residuals_are_those_of_compute_residuals(prepare, scene, seed, shift):
    # the fused one-frame residuals equal solvers.compute_residuals on the frame's own QP, for
    # the frame's answer and for a perturbed candidate (a competitor's answer) alike
    from solvers import QP, compute_residuals

    prepared = prepare(scene)
    x_hat, tau = (a[0] for a in _frames(scene, seed, 1))
    frame = prepared.solve(x_hat, tau)
    P = sp.csc_array(prepared.P)
    qp = QP(P=P, q=-(prepared.weights * x_hat), A=scene.C, b=tau)
    rng = np.random.default_rng(seed)
    candidates = [(frame.x, frame.multipliers)]
    candidates.append((frame.x + shift * rng.standard_normal(frame.x.size),
                       frame.multipliers + shift * rng.standard_normal(frame.multipliers.size)))
    for k, (x, y) in enumerate(candidates):
        ref = compute_residuals(qp, x, y)
        mine = frame.residuals if k == 0 else prepared._kernel.judge(x, y, x_hat, tau)
        for key in ("primal", "stationarity", "gap"):
            for part in ("_abs", "_rel"):
                a, b = mine[key + part], float(getattr(ref, key + part))
                # the same formulas; sums in another order differ by rounding (terms are O(1e2))
                assert a == pytest.approx(b, rel=1e-9, abs=1e-11 if part == "_abs" else 1e-13), \
                    (key + part, a, b)
        assert mine["dual_sign_rel"] == 0.0 and mine["complementarity_rel"] == 0.0


@settings(max_examples=10)
@given(scene=scenes_with_cycle_constraints(), seed=st.integers(0, 2**31 - 1))
def test_cycle_combinations_as_constraints(scene, seed):
    # C = M C_f: the closing-edge block M is not the identity (its LU is used every frame), or C
    # does not span the cycle space (the Schur route)
    for prepare, build in PAIRS:
        prepared = prepare(scene)
        X, T = _frames(scene, seed, 2)
        for x_hat, tau in zip(X, T):
            frame = prepared.solve(x_hat, tau)
            cold = _cold(build, scene, x_hat, tau)
            assert frame.accurate and cold.accurate
            np.testing.assert_allclose(frame.x, cold.x, rtol=0, atol=1e-9 * (1 + np.abs(cold.x).max()))


def test_every_input_type_takes_the_same_path_to_the_same_answer():
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 90, seed=3)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 2, 1)
    ref = prepared.solve(X[0], T[0])
    wide = np.zeros((2, scene.n_edges))
    wide[0] = X[0]
    for x_hat, tau in [(list(X[0]), list(T[0])), (X[0].astype(np.float32).astype(float), T[0]),
                       (wide.T[:, 0], T[0]), (X[0], np.asfortranarray(T[0]))]:
        frame = prepared.solve(x_hat, tau)
        np.testing.assert_allclose(frame.x, prepared.solve(np.asarray(x_hat, dtype=float),
                                                           np.asarray(tau, dtype=float)).x, atol=1e-12)
    np.testing.assert_allclose(prepared.solve(list(X[0]), list(T[0])).x, ref.x, atol=1e-12)
    # the returned arrays are the caller's: a later frame does not overwrite them
    x_before = ref.x.copy()
    prepared.solve(X[0] + 1.0, T[0])
    np.testing.assert_array_equal(ref.x, x_before)


@pytest.mark.parametrize("prepare", [prepare_projection, prepare_consensus], ids=["projection", "consensus"])
def test_the_chunked_dot_products_of_large_scenes_agree(prepare, monkeypatch):
    # above BLAS_MAX_ENTRIES entries the kernel's dot products run chunk by chunk; force that
    # path on a small scene and compare with the one-call path
    import onnverify._internal.frame_kernel as fk
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 120, seed=6)
    X, T = _frames(scene, 4, 2)
    whole = prepare(scene)
    monkeypatch.setattr(fk, "BLAS_MAX_ENTRIES", 37)
    chunked = prepare(scene)
    assert whole._kernel._blas and not chunked._kernel._blas
    for x_hat, tau in zip(X, T):
        a, b = whole.solve(x_hat, tau), chunked.solve(x_hat, tau)
        np.testing.assert_array_equal(a.x, b.x)
        assert b.objective == pytest.approx(a.objective, rel=1e-12)
        for key in ("primal_rel", "stationarity_rel", "gap_rel"):
            assert b.residuals[key] == pytest.approx(a.residuals[key], rel=1e-9, abs=1e-15)
        assert b.accurate


def test_frames_from_several_threads_are_independent():
    from concurrent.futures import ThreadPoolExecutor

    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 150, seed=5)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 11, 16)
    alone = [prepared.solve(x, t).x for x, t in zip(X, T)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        together = list(pool.map(lambda k: prepared.solve(X[k], T[k]).x, range(len(X))))
    for a, b in zip(alone, together):
        np.testing.assert_array_equal(a, b)


def test_factorization_is_what_the_factor_object_records(monkeypatch):
    from onnverify.benchsets import generate_scene

    prepared = prepare_projection(generate_scene("geometric", 60, seed=0))
    assert prepared.factorization in ("qdldl", "cholmod", "superlu")
    assert prepared.solve(np.asarray(prepared.scene.x_hat, dtype=float)).details["factorization"] \
        == prepared.factorization
    inner = prepared._inner_factor()
    monkeypatch.setattr(type(inner), "method", "cholmod", raising=False)
    assert prepared.factorization == "cholmod"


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


# ---------------------------------------------------------------- the fused frame
def qdldl_only(test):
    """Run ``test`` with the QDLDL factorization forced: the fused frame is QDLDL's (its factor's
    entries go into the product), and CI's second pass forces CHOLMOD for the whole file."""
    import functools
    import os

    from onnverify._internal.program_factor import FACTORIZATION_ENV

    @functools.wraps(test)
    def run(*args, **kwargs):
        old = os.environ.get(FACTORIZATION_ENV)
        os.environ[FACTORIZATION_ENV] = "qdldl"
        try:
            return test(*args, **kwargs)
        finally:
            if old is None:
                os.environ.pop(FACTORIZATION_ENV, None)
            else:
                os.environ[FACTORIZATION_ENV] = old

    return run


def _unfused(prepared):
    """Replace the kernel's solve by a wrapper of itself: the kernel then runs the separate
    steps (the fused product holds a copy of the factor, valid only for that very solve)."""
    honest = prepared._kernel.solve
    prepared._kernel.solve = lambda rhs: honest(rhs)
    assert not prepared._kernel.fused
    return prepared


@settings(max_examples=15)
@given(scene=scenes(min_nodes=3, max_nodes=12), seed=st.integers(0, 2**31 - 1))
@qdldl_only
def test_the_fused_frame_is_the_frame_of_separate_steps(scene, seed):
    prepare = prepare_projection
    fused = prepare(scene)
    assert fused._kernel.fused  # QDLDL factor, M = I, P = W: one fused product per frame
    assert not prepare_consensus(scene)._kernel.fused  # (its Hessian's rows would run twice)
    plain = _unfused(prepare(scene))
    for x_hat, tau in zip(*_frames(scene, seed, 3)):
        a, b = fused.solve(x_hat, tau), plain.solve(x_hat, tau)
        assert a.accurate and b.accurate
        scale = 1.0 + np.abs(b.x).max() + np.abs(b.multipliers).max()
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(a.multipliers, b.multipliers, rtol=0, atol=1e-12 * scale)
        assert a.objective == pytest.approx(b.objective, rel=1e-12, abs=1e-12)
        for key in ("primal_rel", "stationarity_rel", "gap_rel"):
            assert a.residuals[key] == pytest.approx(b.residuals[key], rel=1e-6, abs=1e-13)


@pytest.mark.parametrize("corrupt", ["scaled", "nan", "inf"])
@qdldl_only
def test_a_lying_fused_factor_is_reported_not_hidden(corrupt):
    # the factor's entries inside the fused product, corrupted: every frame judged inaccurate
    # by its recomputed residuals (no exception, no silent pass)
    from onnverify.benchsets import generate_scene
    from solvers.solution import NotAccurate

    scene = generate_scene("geometric", 200, seed=8)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 5, 3)
    assert prepared._kernel.fused and prepared.solve(X[0], T[0]).accurate
    fused = prepared._kernel._fused
    slots = fused.factor_slots
    if corrupt == "scaled":
        fused.A.data[slots] *= 1.01
    else:
        fused.A.data[slots[len(slots) // 2]] = np.nan if corrupt == "nan" else np.inf
    with np.errstate(invalid="ignore", over="ignore"):
        frame = prepared.solve(X[0], T[0])
        batch = prepared.solve(X, T)
    assert not frame.accurate and not frame.residuals.is_accurate("low")
    if corrupt == "scaled":
        assert frame.residuals.stationarity_rel > 1e-6
    else:
        assert not np.isfinite(frame.residuals.stationarity_rel)
    with pytest.raises(NotAccurate):
        frame.check_accurate()
    assert not batch.accurate.any()


@qdldl_only
def test_a_fused_factor_of_other_weights_is_caught():
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 150, seed=4)
    prepared = prepare_projection(scene)
    stale = prepare_projection(scene, weights=1.5 * np.asarray(scene.edge_weights))
    X, T = _frames(scene, 9, 2)
    assert prepared.solve(X[0], T[0]).accurate
    prepared._kernel._fused = stale._kernel._fused  # the product of another W's factor
    assert prepared._kernel.fused
    frame = prepared.solve(X[0], T[0])
    assert not frame.accurate and frame.residuals.stationarity_rel > 1e-6


def test_the_sequential_kernel_is_a_forward_substitution():
    # the contract the fused frame relies on: one compiled CSR product over a buffer that is
    # both its input and output evaluates rows in order, each seeing what earlier rows wrote
    import onnverify._internal.frame_kernel as fk
    from scipy.linalg import solve_triangular

    assert fk.SEQUENTIAL_KERNEL and fk._sequential_kernel_works()
    rng = np.random.default_rng(0)
    n = 40
    Lo = np.tril(rng.uniform(-1, 1, (n, n)) * (rng.random((n, n)) < 0.3), k=-1)
    b = rng.standard_normal(n)
    # rows z_i = b_i - sum_j Lo_ij z_j over buf = [b | z]
    A = sp.hstack([sp.eye(n), -sp.csr_array(Lo)], format="csr")
    buf = np.concatenate([b, np.zeros(n)])
    fk._csr_matvec(n, 2 * n, A.indptr, A.indices, A.data, buf, buf[n:])
    np.testing.assert_allclose(buf[n:], solve_triangular(np.eye(n) + Lo, b, lower=True),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("flag, value", [("SEQUENTIAL_KERNEL", False), ("FUSED_MAX_ENTRIES", 100)])
@qdldl_only
def test_without_the_sequential_kernel_or_above_the_size_frames_run_step_by_step(flag, value,
                                                                                monkeypatch):
    import onnverify._internal.frame_kernel as fk
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 120, seed=2)
    X, T = _frames(scene, 1, 2)
    fused = prepare_projection(scene)
    monkeypatch.setattr(fk, flag, value)
    plain = prepare_projection(scene)
    assert fused._kernel.fused and not plain._kernel.fused
    for x_hat, tau in zip(X, T):
        a, b = fused.solve(x_hat, tau), plain.solve(x_hat, tau)
        assert a.accurate and b.accurate
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12 * (1 + np.abs(b.x).max()))


def test_a_frame_with_huge_finite_data_is_judged_not_raised():
    # finite inputs whose products overflow: the frame is answered and judged (the old
    # finiteness test refused them to the general path, which judged them the same way)
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 80, seed=1)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 2, 1)
    x_hat = X[0].copy()
    x_hat[3] = 1e200
    with np.errstate(invalid="ignore", over="ignore"):
        frame = prepared.solve(x_hat, T[0])
        general = _unfused(prepare_projection(scene)).solve(x_hat, T[0])
    assert frame.accurate == general.accurate


@qdldl_only
def test_a_product_that_does_not_run_its_rows_in_order_is_caught_at_the_kernels_own_size(monkeypatch):
    # SEQUENTIAL_KERNEL is checked on three rows at import; a product that split its rows above
    # some size (threads) would read values not yet written. Each kernel checks its own fused
    # product once against the separate steps and runs step by step when they differ.
    import onnverify._internal.frame_kernel as fk
    from onnverify.benchsets import generate_scene

    monkeypatch.setenv(fk._compiled.KERNELS_ENV, "numpy")  # the fused numpy calls (the compiled
    # frame's own check: tests/unit/test_compiled_frame.py)
    real = fk._csr_matvec

    def stale_rows(n_row, n_col, indptr, indices, data, x, y):
        if np.shares_memory(x, y):  # the fused call: every row reads the buffer as it was
            x = x.copy()
        real(n_row, n_col, indptr, indices, data, x, y)

    scene = generate_scene("geometric", 120, seed=2)
    X, T = _frames(scene, 3, 2)
    good = prepare_projection(scene)
    want = [good.solve(x_hat, tau) for x_hat, tau in zip(X, T)]
    monkeypatch.setattr(fk, "_csr_matvec", stale_rows)
    checked = prepare_projection(scene)
    assert good._kernel.fused and not checked._kernel.fused
    for x_hat, tau, a in zip(X, T, want):
        b = checked.solve(x_hat, tau)
        assert a.accurate and b.accurate
        np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12 * (1 + np.abs(a.x).max()))
