"""The optional compiled kernels (``onnverify._internal._compiled``, issue 17's per-frame and cold
CPL goals).

The prepared CPL frame runs the fused frame's steps in one C call; the grounded Laplacian's
triangle is assembled from the edge list in C; the structured CPL's residual check makes its
products and norms in one pass over ``C`` (its bit-for-bit test against
``solvers.compute_residuals`` runs on both paths: tests/unit/test_qp_fast_paths.py). Each test
checks a kernel against a second computation written another way: the numpy path it replaces,
which must give the same numbers bit for bit (the frame's four dot products to rounding), on
random inputs, multigraphs and overflowing data; its guards, by arrays it must refuse; the
frame's fallback, by a compiled frame that lies."""

from __future__ import annotations

import math
import pickle
import shutil
import sysconfig
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onnverify._internal import frame_kernel as fk
from onnverify.errors import InvalidValueError
from onnverify.programs.prepared import prepare_projection
from onnverify.strategies.scene_strategies import scenes

EPS = np.finfo(float).eps
needs_compiled = pytest.mark.skipif(fk._CompiledFrame is None,
                                    reason="the compiled frame was not built (no C compiler)")


@pytest.fixture(autouse=True)
def _qdldl(monkeypatch):
    # the fused frame holds QDLDL's factor (CI's second pass forces CHOLMOD for whole files)
    from onnverify._internal.program_factor import FACTORIZATION_ENV

    monkeypatch.setenv(FACTORIZATION_ENV, "qdldl")
    monkeypatch.delenv(fk._compiled.KERNELS_ENV, raising=False)


def _frames(scene, seed: int, count: int, spread: float = 3.0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-spread, spread, size=(count, scene.n_edges)),
            rng.uniform(-spread, spread, size=(count, scene.C.shape[0])))


def _geometric(edges: int, seed: int):
    from onnverify.benchsets import generate_scene

    return generate_scene("geometric", edges, seed=seed)


def _pair(scene, monkeypatch):
    """The same scene prepared twice: on the compiled frame and on the fused numpy calls."""
    compiled = prepare_projection(scene)
    monkeypatch.setenv(fk._compiled.KERNELS_ENV, "numpy")
    numpy_ = prepare_projection(scene)
    monkeypatch.delenv(fk._compiled.KERNELS_ENV)
    assert compiled._kernel.implementation == "compiled"
    assert numpy_._kernel.implementation == "fused"
    return compiled, numpy_


def _same(a, b) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _assert_same_frame(a, b, scale: float) -> None:
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.multipliers, b.multipliers)
    for key in ("primal_abs", "primal_rel", "stationarity_abs", "stationarity_rel",
                "dual_sign_abs", "complementarity_abs"):
        assert _same(a.residuals[key], b.residuals[key]), key
    # the four dot products are summed in another order than BLAS's: the gap to rounding
    for key in ("gap_abs", "gap_rel"):
        u, v = a.residuals[key], b.residuals[key]
        assert _same(u, v) or abs(u - v) <= 8 * EPS * scale, key
    assert _same(a.objective, b.objective) or abs(a.objective - b.objective) <= 8 * EPS * scale
    assert a.accurate == b.accurate


def test_the_compiled_frame_is_built_where_a_compiler_is():
    # setup.py's extension is optional; where the interpreter's compiler exists it must build, so
    # that CI tests the compiled frame rather than silently skipping it
    cc = (sysconfig.get_config_var("CC") or "").split()
    if not cc or shutil.which(cc[0]) is None:
        pytest.skip("no C compiler for this interpreter")
    assert fk._CompiledFrame is not None


@needs_compiled
@settings(max_examples=25, deadline=None)
@given(scene=scenes(min_nodes=3, max_nodes=14), seed=st.integers(0, 2**31 - 1),
       spread=st.sampled_from([1e-3, 3.0, 1e6]))
def test_the_compiled_frame_is_the_fused_numpy_frame(scene, seed, spread):
    import os

    old = os.environ.pop(fk._compiled.KERNELS_ENV, None)
    try:
        compiled = prepare_projection(scene)
        os.environ[fk._compiled.KERNELS_ENV] = "numpy"
        numpy_ = prepare_projection(scene)
    finally:
        os.environ.pop(fk._compiled.KERNELS_ENV, None)
        if old is not None:
            os.environ[fk._compiled.KERNELS_ENV] = old
    assert compiled._kernel.implementation == "compiled"
    assert numpy_._kernel.implementation == "fused"
    w = compiled.weights
    for x_hat, tau in zip(*_frames(scene, seed, 3, spread)):
        a, b = compiled.solve(x_hat, tau), numpy_.solve(x_hat, tau)
        x, y = a.x, a.multipliers
        scale = 1.0 + abs(x @ (w * x)) + abs((w * x_hat) @ x) + abs(tau @ y)
        _assert_same_frame(a, b, scale)


@needs_compiled
def test_at_the_benchmarks_size_the_compiled_frame_is_the_numpy_frame(monkeypatch):
    scene = _geometric(1000, 0)
    compiled, numpy_ = _pair(scene, monkeypatch)
    w = compiled.weights
    X, T = _frames(scene, 1, 4)
    for x_hat, tau in zip(X, T):
        a, b = compiled.solve(x_hat, tau), numpy_.solve(x_hat, tau)
        assert a.accurate
        r = a.x - x_hat
        scale = 1.0 + float(np.abs(w * a.x * a.x).sum() + np.abs(w * x_hat * a.x).sum()
                            + np.abs(tau * a.multipliers).sum())
        _assert_same_frame(a, b, scale)
        assert a.objective == pytest.approx(0.5 * float(np.sum(w * r * r)), rel=1e-12)
    assert compiled.solve(X[0], T[0]).details["frame_kernel"] == "compiled"
    assert numpy_.solve(X[0], T[0]).details["frame_kernel"] == "fused"


@needs_compiled
@pytest.mark.parametrize("where", ["x_hat", "tau"])
def test_frames_whose_products_overflow_are_judged_alike(where, monkeypatch):
    # finite data whose products overflow to inf and NaN inside the frame: the norms' NaN and
    # infinities, and so the verdict on the frame, are the numpy frame's
    scene = _geometric(120, 5)
    compiled, numpy_ = _pair(scene, monkeypatch)
    X, T = _frames(scene, 3, 2)
    for value in (1e200, 1.7e308, -1e300):
        x_hat, tau = X[0].copy(), T[0].copy()
        (x_hat if where == "x_hat" else tau)[4] = value
        with np.errstate(all="ignore"):
            a, b = compiled.solve(x_hat, tau), numpy_.solve(x_hat, tau)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.multipliers, b.multipliers)
        for key in ("primal_abs", "primal_rel", "stationarity_abs", "stationarity_rel"):
            assert _same(a.residuals[key], b.residuals[key]), (value, key)
        for key in ("gap_abs", "gap_rel"):
            assert math.isfinite(a.residuals[key]) == math.isfinite(b.residuals[key]), key
        assert a.accurate == b.accurate


@needs_compiled
def test_a_nan_frame_is_refused_and_named_on_the_compiled_path():
    scene = _geometric(100, 1)
    prepared = prepare_projection(scene)
    assert prepared._kernel.implementation == "compiled"
    X, T = _frames(scene, 2, 1)
    x_hat = X[0].copy()
    x_hat[7] = np.nan
    assert prepared._kernel.frame(x_hat, T[0]) is None  # the kernel refuses ...
    with pytest.raises(InvalidValueError, match=r"x_hat\[0, 7\]"):  # ... the caller names it
        prepared.solve(x_hat, T[0])
    good = prepared.solve(X[0], T[0])
    assert good.accurate and np.isfinite(good.x).all()


@needs_compiled
def test_run_refuses_arrays_of_another_layout_and_the_numpy_calls_answer():
    scene = _geometric(100, 6)
    prepared = prepare_projection(scene)
    kernel = prepared._kernel
    X, T = _frames(scene, 7, 1)
    want = prepared.solve(X[0], T[0])
    ws = kernel._local.fws
    compiled = kernel._fused.compiled
    m, q = kernel.m, kernel.q
    x, y = np.empty(m), np.empty(q)
    run = compiled.run
    assert run(ws.buf, kernel.w, X[0], T[0], x, y) is not NotImplemented
    np.testing.assert_array_equal(x, want.x)
    strided = np.repeat(X[0], 2)[::2]
    bad_calls = [
        (ws.buf[:-1], kernel.w, X[0], T[0], x, y),  # a short buffer
        (ws.buf, kernel.w[:-1], X[0], T[0], x, y),  # weights of another length
        (ws.buf, kernel.w, strided, T[0], x, y),  # a strided x_hat
        (ws.buf, kernel.w, X[0].astype(np.float32), T[0], x, y),  # another dtype
        (ws.buf, kernel.w, X[0], T[0][:-1], x, y),  # a short tau
        (ws.buf, kernel.w, X[0], T[0], ws.buf[:m], y),  # x written into the buffer
        (ws.buf, kernel.w, X[0], T[0], x, x[:q]),  # y written over x
        (ws.buf, kernel.w, ws.buf[-m:], T[0], x, y),  # x_hat inside the buffer
    ]
    readonly = np.empty(m)
    readonly.setflags(write=False)
    bad_calls.append((ws.buf, kernel.w, X[0], T[0], readonly, y))
    for args in bad_calls:
        assert run(*args) is NotImplemented
    with pytest.raises(TypeError):
        run(ws.buf, X[0], T[0], x, y)
    # the solve still answers a strided frame, by the numpy calls, with the same numbers
    np.testing.assert_array_equal(prepared.solve(strided, T[0]).x, want.x)


def _compiled_args(kernel):
    f = kernel._fused
    return dict(m=kernel.m, q=kernel.q, k=kernel.k, offsets=f._offsets,
                solve_indptr=f.A.indptr, solve_indices=f.A.indices, solve_data=f.A.data,
                check_indptr=f.check.indptr, check_indices=f.check.indices,
                check_data=f.check.data, closing=f._closing)


@needs_compiled
def test_the_compiled_frame_refuses_products_it_could_not_run_safely():
    kernel = prepare_projection(_geometric(100, 2))._kernel
    good = _compiled_args(kernel)
    fk._CompiledFrame(**good)  # accepted as built

    def changed(**kw):
        return {**good, **kw}

    out_of_range = good["solve_indices"].copy()
    out_of_range[0] = int(good["offsets"][-1])  # the buffer's length: one past its end
    early = good["solve_indices"].copy()
    row0 = slice(good["solve_indptr"][0], good["solve_indptr"][1])
    early[row0] = 5  # row 0 reads z[5], written after it
    check_reads = good["check_indices"].copy()
    check_reads[0] = 0  # a check row reads z, not x or h
    decreasing = good["solve_indptr"].copy()
    decreasing[1], decreasing[2] = decreasing[2], decreasing[1]
    closing = good["closing"].copy()
    closing[0] = kernel.m
    offsets = good["offsets"].copy()
    offsets[3] += 1
    cases = {
        "solve: column index out of range": changed(solve_indices=out_of_range),
        "solve: a row reads a value before it is written": changed(solve_indices=early),
        "check: a row reads outside x and h": changed(check_indices=check_reads),
        "solve: indptr must not decrease": changed(solve_indptr=decreasing),
        "closing: an edge index out of range": changed(closing=closing),
        "offsets: not the fused frame's layout": changed(offsets=offsets),
        "solve: expected": changed(solve_indices=good["solve_indices"].astype(np.int64)),
        "m, q and k must be positive": changed(k=0),
    }
    for message, args in cases.items():
        with pytest.raises(ValueError, match=message.split(": ", 1)[0]):
            fk._CompiledFrame(**args)
    frame = fk._CompiledFrame(**good)
    with pytest.raises(RuntimeError, match="once"):
        frame.__init__(**good)


@needs_compiled
def test_a_compiled_frame_that_disagrees_is_dropped_for_the_numpy_calls(monkeypatch):
    real = fk._CompiledFrame

    class Lying:
        def __init__(self, *args, **kwargs):
            self._real = real(*args, **kwargs)

        def run(self, buf, w, x_hat, tau, x, y):
            got = self._real.run(buf, w, x_hat, tau, x, y)
            x[0] += 1e-3  # a wrong x, residuals computed for the right one
            return got

    scene = _geometric(120, 2)
    honest = prepare_projection(scene)
    monkeypatch.setattr(fk, "_CompiledFrame", Lying)
    checked = prepare_projection(scene)
    assert honest._kernel.implementation == "compiled"
    assert checked._kernel.implementation == "fused"
    X, T = _frames(scene, 4, 2)
    for x_hat, tau in zip(X, T):
        np.testing.assert_array_equal(checked.solve(x_hat, tau).x, honest.solve(x_hat, tau).x)


def test_the_environment_switch_is_checked_and_obeyed(monkeypatch):
    scene = _geometric(80, 3)
    monkeypatch.setenv(fk._compiled.KERNELS_ENV, "numpy")
    assert prepare_projection(scene)._kernel.implementation == "fused"
    monkeypatch.setenv(fk._compiled.KERNELS_ENV, "fortran")
    with pytest.raises(InvalidValueError, match=fk._compiled.KERNELS_ENV):
        prepare_projection(scene)


@needs_compiled
def test_an_unpickled_fused_frame_rebuilds_its_compiled_frame():
    # (a prepared program does not pickle: its factor does not; its fused frame does, and the
    # compiled object, which holds C memory, is rebuilt from the arrays on the other side)
    scene = _geometric(150, 8)
    prepared = prepare_projection(scene)
    kernel = prepared._kernel
    fused = kernel._fused
    copy = pickle.loads(pickle.dumps(fused))
    assert copy.compiled is not None and copy.compiled is not fused.compiled
    X, T = _frames(scene, 9, 1)
    want = prepared.solve(X[0], T[0])
    ws = kernel._local.fws
    x, y = np.empty(kernel.m), np.empty(kernel.q)
    got = copy.compiled.run(ws.buf, kernel.w, X[0], T[0], x, y)
    np.testing.assert_array_equal(x, want.x)
    np.testing.assert_array_equal(y, want.multipliers)
    assert got[0] == want.residuals["primal_abs"] and got[1] == want.residuals["stationarity_abs"]


@needs_compiled
def test_frames_from_several_threads_are_the_frames_solved_alone():
    # the compiled frame releases the GIL; each thread has its own work buffer
    scene = _geometric(400, 11)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 12, 16)
    alone = [prepared.solve(x_hat, tau).x for x_hat, tau in zip(X, T)]
    got: dict[int, list] = {}

    def work(t: int) -> None:
        got[t] = [prepared.solve(X[f], T[f]).x for f in range(len(X)) for _ in range(5)]

    threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for t in range(4):
        for i, x in enumerate(got[t]):
            np.testing.assert_array_equal(x, alone[i // 5])


# ---------------------------------------------------------------- the grounded Laplacian
needs_module = pytest.mark.skipif(fk._compiled.module is None,
                                  reason="the compiled kernels were not built (no C compiler)")


@st.composite
def _multigraphs(draw):
    """An edge list with self-loops, parallel edges and isolated nodes allowed, some nodes
    grounded (``keep_index = -1``), the kept ones numbered in any order, and any weights."""
    n = draw(st.integers(1, 25))
    m = draw(st.integers(0, 60))
    edges = np.array(draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)),
                                   min_size=m, max_size=m)), dtype=np.int64).reshape(m, 2)
    grounded = draw(st.sets(st.integers(0, n - 1), max_size=max(0, n - 1)))
    kept = [i for i in range(n) if i not in grounded]
    order = draw(st.permutations(kept))
    keep = np.full(n, -1, dtype=np.int64)
    keep[np.array(kept, dtype=np.int64)] = np.array(order, dtype=np.int64).argsort() if kept else []
    weights = np.array(draw(st.lists(st.floats(1e-3, 1e3), min_size=m, max_size=m)), dtype=float)
    return edges, keep, weights


@needs_module
@settings(max_examples=200)
@given(graph=_multigraphs(), lower=st.booleans())
def test_the_compiled_triangle_is_the_numpy_triangle_bit_for_bit(graph, lower):
    from onnverify._internal import program_factor as pf

    edges, keep, weights = graph
    nk = int(keep.max()) + 1
    got = pf._compiled_triangle(edges, keep, weights, nk, lower)
    want = pf._numpy_triangle(edges, keep, weights, nk, lower)
    assert got.shape == want.shape == (nk, nk) and got.has_canonical_format
    np.testing.assert_array_equal(got.indptr, want.indptr)
    np.testing.assert_array_equal(got.indices, want.indices)
    np.testing.assert_array_equal(got.data, want.data)
    # and the matrix is the grounded Laplacian B1r' W B1r (dense, from the incidence matrix)
    B = np.zeros((edges.shape[0], keep.size))
    for e, (s, t) in enumerate(edges):
        if s != t:
            B[e, s], B[e, t] = -1.0, 1.0
    L = (B.T * weights) @ B
    order = np.flatnonzero(keep >= 0)[np.argsort(keep[keep >= 0])]
    L = L[np.ix_(order, order)]
    tri = np.tril(L) if lower else np.triu(L)
    np.testing.assert_allclose(got.toarray(), tri, rtol=1e-12, atol=1e-12 * (1 + np.abs(L).max()))


@needs_module
def test_the_compiled_triangle_serves_the_structured_cpl_and_numpy_agrees(monkeypatch):
    from onnverify._internal import program_factor as pf

    scene = _geometric(2000, 4)
    affine = __import__("onnverify").build_projection(scene).affine
    w = np.asarray(scene.edge_weights, dtype=float)
    for lower in (True, False):
        a = pf._grounded_triangle(affine.edges, affine.keep_index, w, lower=lower)
        monkeypatch.setenv(fk._compiled.KERNELS_ENV, "numpy")
        b = pf._grounded_triangle(affine.edges, affine.keep_index, w, lower=lower)
        monkeypatch.delenv(fk._compiled.KERNELS_ENV)
        assert a.indices.dtype == np.int32
        for part in ("indptr", "indices", "data"):
            np.testing.assert_array_equal(getattr(a, part), getattr(b, part))


@needs_module
def test_the_compiled_triangle_refuses_what_it_cannot_index():
    kernel = fk._compiled.module.grounded_triangle
    edges = np.array([[0, 1], [1, 2]], dtype=np.int64)
    keep = np.array([-1, 0, 1], dtype=np.int64)
    w = np.ones(2)

    def outs(nk=2, extra=0):
        return (np.empty(nk + 1, np.int32), np.empty(2 + nk + extra, np.int32),
                np.empty(2 + nk + extra))

    assert kernel(edges, keep, w, 2, True, *outs()) == 3  # diag (1, 1), (2, 1), diag (2, 2)
    with pytest.raises(ValueError, match="node number out of range"):
        kernel(np.array([[0, 3], [1, 2]], dtype=np.int64), keep, w, 2, True, *outs())
    with pytest.raises(ValueError, match="keep_index"):
        kernel(edges, np.array([-1, 0, 2], dtype=np.int64), w, 2, True, *outs())
    with pytest.raises(ValueError, match="indices, data"):
        kernel(edges, keep, w, 2, True, np.empty(3, np.int32), np.empty(3, np.int32), np.empty(3))
    with pytest.raises(ValueError, match="indptr"):
        kernel(edges, keep, w, 2, True, np.empty(2, np.int32), *outs()[1:])
    with pytest.raises(ValueError, match="edges"):
        kernel(edges.astype(np.int32), keep, w, 2, True, *outs())


# ---------------------------------------------------------------- the residual check's pass
@needs_module
def test_the_compiled_residual_pass_refuses_a_malformed_c_or_overlapping_outputs():
    import scipy.sparse as sp

    check = fk._compiled.module.equality_check
    C = sp.csr_array(np.array([[1.0, -1.0, 0.0], [0.0, 1.0, 1.0]]))
    w, q, tau = np.ones(3), np.zeros(3), np.zeros(2)
    x, y = np.arange(3.0), np.ones(2)
    px, cty, cx = np.empty(3), np.empty(3), np.empty(2)
    got = check(w, q, C.indptr, C.indices, C.data, tau, x, y, px, cty, cx)
    np.testing.assert_array_equal(cx, C @ x)
    np.testing.assert_array_equal(cty, C.T @ y)
    assert got[5] == np.abs(C @ x).max() and got[7] == np.abs(C @ x - tau).max()
    bad = C.indices.copy()
    bad[0] = 3
    with pytest.raises(ValueError, match="not a valid CSR"):
        check(w, q, C.indptr, bad, C.data, tau, x, y, px, cty, cx)
    with pytest.raises(ValueError, match="overlaps"):
        check(w, q, C.indptr, C.indices, C.data, tau, x, y, px, px, cx)
    with pytest.raises(ValueError, match="x"):
        check(w, q, C.indptr, C.indices, C.data, tau, x[:2], y, px, cty, cx)
    with pytest.raises(TypeError):
        check(w, q)
    wide = check(w, q, C.indptr.astype(np.int64), C.indices.astype(np.int64), C.data, tau, x, y,
                 px, cty, cx)
    assert wide == got


# ---------------------------------------------------------------- fundamental cycles
def _cycles_both(edges: np.ndarray, n: int):
    import os

    from onnverify import cochains

    forest = cochains.spanning_forest(edges, n)
    old = os.environ.get(fk._compiled.KERNELS_ENV)
    try:
        os.environ[fk._compiled.KERNELS_ENV] = "compiled"
        got = cochains.fundamental_cycles(edges, n, forest)
        os.environ[fk._compiled.KERNELS_ENV] = "numpy"
        want = cochains.fundamental_cycles(edges, n, forest)
    finally:
        os.environ.pop(fk._compiled.KERNELS_ENV, None)
        if old is not None:
            os.environ[fk._compiled.KERNELS_ENV] = old
    return got, want, forest


@needs_module
@settings(max_examples=200)
@given(n=st.integers(1, 30), data=st.data())
def test_the_compiled_cycles_are_the_numpy_cycles_bit_for_bit(n, data):
    # multigraphs: self-loops, parallel edges, several components
    pairs = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)),
                               max_size=70))
    edges = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    (C, nontree), (C_ref, nontree_ref), _ = _cycles_both(edges, n)
    np.testing.assert_array_equal(nontree, nontree_ref)
    assert C.shape == C_ref.shape
    for part in ("indptr", "indices", "data"):
        a, b = getattr(C, part), getattr(C_ref, part)
        assert a.dtype == b.dtype, part
        np.testing.assert_array_equal(a, b)
    assert C.has_sorted_indices
    # and each row is a cycle: C B1' = 0 (a closed walk crosses each node in and out)
    if C.shape[0] and edges.shape[0]:
        B = np.zeros((edges.shape[0], n))
        for e, (s, t) in enumerate(edges):
            if s != t:
                B[e, s], B[e, t] = -1.0, 1.0
        np.testing.assert_array_equal(C.toarray() @ B, 0.0)


@needs_module
def test_the_compiled_cycles_at_scale_are_the_numpy_cycles():
    scene = _geometric(20000, 3)
    edges = np.asarray(scene.edges, dtype=np.int64)
    (C, _), (C_ref, _), _ = _cycles_both(edges, int(edges.max()) + 1)
    assert C.nnz == C_ref.nnz > 100_000
    for part in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(C, part), getattr(C_ref, part))


@needs_module
def test_the_compiled_cycles_refuse_a_malformed_forest():
    from onnverify import cochains

    module = fk._compiled.module
    edges = np.array([[0, 1], [1, 2], [2, 0], [3, 4]], dtype=np.int64)
    forest = cochains.spanning_forest(edges, 5)
    nontree = forest.nontree_edges
    arrays = [edges, nontree, forest.parent.copy(), forest.parent_edge.copy(), forest.depth.copy()]
    lengths = np.empty(nontree.size, dtype=np.int64)
    assert module.cycle_lengths(*arrays, lengths) == 3  # the triangle
    deep = [a.copy() for a in arrays]
    deep[4][2] = 5  # node 2 not one level below its parent
    with pytest.raises(ValueError, match="not a forest"):
        module.cycle_lengths(*deep, lengths)
    wrong_edge = [a.copy() for a in arrays]
    wrong_edge[3][1] = 3  # node 1's parent edge does not join it to its parent
    with pytest.raises(ValueError, match="not a forest"):
        module.cycle_lengths(*wrong_edge, lengths)
    # a "non-tree" edge whose ends lie in two trees of the forest
    apart_edges = np.array([[0, 1], [1, 2], [2, 0], [0, 3]], dtype=np.int64)
    f2 = cochains.spanning_forest(np.array([[0, 1], [1, 2], [2, 0]], dtype=np.int64), 4)
    with pytest.raises(ValueError, match="different trees"):
        module.cycle_lengths(apart_edges, np.array([3], dtype=np.int64), f2.parent, f2.parent_edge,
                             f2.depth, np.empty(1, dtype=np.int64))
    with pytest.raises(ValueError, match="nontree"):
        module.cycle_lengths(edges, np.array([7], dtype=np.int64), *arrays[2:],
                             np.empty(1, dtype=np.int64))
    indptr = np.array([0, 2], dtype=np.int64)  # the triangle's row has 3 entries
    with pytest.raises(ValueError, match="lengths"):
        module.cycle_fill(*arrays, indptr, np.empty(2, np.int32), np.empty(2))
