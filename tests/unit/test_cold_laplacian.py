"""The structured CPL's cold factor+solve (issue 17): the grounded Laplacian assembled as the
triangle its factorization reads (the lower one for CHOLMOD), CHOLMOD's rule for one factor+solve
on graphs with small separators, and the equality programs' shared structured method (the CPL
through its hooks): the same answers and the same judgement as the separate computations they
replace (``triu(B1r' W B1r)``, QDLDL, ``solvers.compute_residuals`` on the program's QP).

Tests that need CHOLMOD skip where scikit-sparse is absent, except under
``ONNVERIFY_FACTORIZATION=cholmod`` (the second CI pass), where a missing CHOLMOD fails them.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st

import onnverify as ov
from onnverify import cochains
from onnverify._internal import program_factor as pf
from onnverify._internal.program_factor import (
    grounded_laplacian_lower,
    grounded_laplacian_upper,
    spd_factor,
)
from onnverify.benchsets import generate_scene
from solvers import compute_residuals

ENV = "ONNVERIFY_FACTORIZATION"


def _need_cholmod():
    if os.environ.get(ENV, "").strip().lower() == "cholmod":
        import sksparse.cholmod as cholmod  # the CHOLMOD pass must not skip

        return cholmod
    return pytest.importorskip("sksparse.cholmod", reason="scikit-sparse is not installed")


def _methods() -> list[str]:
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return ["qdldl", "superlu"]
    return ["cholmod", "qdldl", "superlu"]


@st.composite
def _graphs(draw):
    """``(n, edges, keep_index, w)``: a random multigraph (parallel edges and self-loops allowed)
    with at least one grounded node."""
    n = draw(st.integers(2, 40))
    m = draw(st.integers(1, 120))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    edges = rng.integers(0, n, (m, 2)).astype(np.int64)
    if not draw(st.booleans()):  # half the graphs without self-loops: the cut-off assembly
        loops = edges[:, 0] == edges[:, 1]
        edges[loops, 1] = (edges[loops, 0] + 1) % n
    grounded = rng.choice(n, size=draw(st.integers(1, n - 1)), replace=False)
    keep_index = np.full(n, -1, dtype=np.int64)
    kept = np.setdiff1d(np.arange(n), grounded)
    keep_index[kept] = np.arange(kept.size)
    w = 10.0 ** rng.uniform(-2, 2, m)
    return n, edges, keep_index, w


@given(_graphs())
def test_the_lower_assembly_is_the_transpose_of_the_upper_and_the_lower_triangle_of_b1r_w_b1r(g):
    n, edges, keep_index, w = g
    L = grounded_laplacian_lower(edges, keep_index, w)
    U = grounded_laplacian_upper(edges, keep_index, w)
    assert L.has_canonical_format and U.has_canonical_format
    # canonical: indices sorted within each column, no duplicates (CHOLMOD is told so)
    for T in (L, U):
        for j in range(T.shape[1]):
            col = T.indices[T.indptr[j]:T.indptr[j + 1]]
            assert np.all(np.diff(col) > 0)
    kept = np.flatnonzero(keep_index >= 0)
    B1r = cochains.incidence(edges, n)[:, kept]
    full = (B1r.T @ sp.diags_array(w) @ B1r).toarray()
    np.testing.assert_allclose(L.toarray(), np.tril(full), rtol=1e-12, atol=1e-12 * w.max())
    # the same sums (parallel edges may be added in another order: to rounding)
    np.testing.assert_allclose(L.toarray(), U.T.toarray(), rtol=1e-14, atol=0)
    if len(np.unique(np.sort(edges, axis=1), axis=0)) == len(edges):
        np.testing.assert_array_equal(L.toarray(), U.T.toarray())  # no parallel edges: exactly
    assert np.all(L.indices >= np.repeat(np.arange(L.shape[1]), np.diff(L.indptr)))


@given(_graphs())
def test_every_factorization_of_the_lower_triangle_solves_as_the_upper_one(g):
    n, edges, keep_index, w = g
    # a connected one: the chords plus a path through every node
    path = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    edges = np.vstack([edges, path])
    w = np.concatenate([w, np.ones(n - 1)])
    L = grounded_laplacian_lower(edges, keep_index, w)
    U = grounded_laplacian_upper(edges, keep_index, w)
    full = sp.csr_array(L + sp.tril(L, k=-1).T)
    b = np.random.default_rng(n).standard_normal((L.shape[0], 2))
    for method in _methods():
        lo = spd_factor(L, lower=True, method=method)
        up = spd_factor(U, upper=True, method=method)
        assert lo.method == up.method == method
        X = lo.solve(b)
        assert np.linalg.norm(full @ X - b) <= 1e-9 * np.linalg.norm(b) * max(1.0, w.max() / w.min())
        np.testing.assert_allclose(X, up.solve(b), rtol=0, atol=1e-9 * np.abs(X).max())


def test_upper_and_lower_together_are_refused():
    with pytest.raises(ValueError, match="exclusive"):
        spd_factor(sp.csc_array(np.eye(2)), upper=True, lower=True)


def test_the_cold_rule_takes_cholmod_from_its_own_size_and_the_kept_rule_is_unchanged(monkeypatch):
    _need_cholmod()
    monkeypatch.delenv(ENV, raising=False)
    k = pf.CHOLMOD_MIN_UNKNOWNS_COLD
    assert k < pf.CHOLMOD_MIN_UNKNOWNS
    assert pf.choose_factorization(k - 1, cold=True) == "qdldl"
    assert pf.choose_factorization(k, cold=True) == "cholmod"
    assert pf.choose_factorization(k) == "qdldl"  # a kept factor: the fused QDLDL frame
    assert pf.choose_factorization(pf.CHOLMOD_MIN_UNKNOWNS) == "cholmod"
    for forced in ("qdldl", "superlu"):  # a forced choice is the choice, cold or not
        monkeypatch.setenv(ENV, forced)
        assert pf.choose_factorization(10 * k, cold=True) == forced


def test_without_scikit_sparse_the_cold_rule_is_qdldl(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "sksparse", None)
    monkeypatch.setitem(sys.modules, "sksparse.cholmod", None)
    monkeypatch.delenv(ENV, raising=False)
    assert pf.choose_factorization(10 * pf.CHOLMOD_MIN_UNKNOWNS, cold=True) == "qdldl"
    scene = generate_scene("grid", 2000, seed=0)  # 1023 unknowns: the cold rule's size
    r = ov.solve(ov.build_projection(scene), backend="structured", tolerance="high")
    assert r.accurate and r.details["factorization"] == "qdldl"


@pytest.fixture(scope="module")
def grid_scene():
    scene = generate_scene("grid", 2000, seed=0)
    assert scene.n_nodes - 1 >= pf.CHOLMOD_MIN_UNKNOWNS_COLD
    return scene


def _recorded_cholmod_modes(monkeypatch):
    cholmod = _need_cholmod()
    modes = []
    real = cholmod.cholesky

    def spy(A, *args, **kwargs):
        modes.append((kwargs.get("mode"), A.shape[0]))
        return real(A, *args, **kwargs)

    monkeypatch.setattr(cholmod, "cholesky", spy)
    return modes


def test_the_structured_cpl_factors_cold_by_cholmod_simplicial_and_agrees_with_qdldl(
        grid_scene, monkeypatch):
    modes = _recorded_cholmod_modes(monkeypatch)
    monkeypatch.delenv(ENV, raising=False)
    program = ov.build_projection(grid_scene)
    r = ov.solve(program, backend="structured", tolerance="high")
    assert r.accurate and r.details["route"] == "laplacian"
    assert r.details["factorization"] == r.details["laplacian_solver"] == "cholmod"
    assert modes == [("simplicial", grid_scene.n_nodes - 1)]
    # the residuals it judged itself by are compute_residuals' on the QP, bit for bit
    res = compute_residuals(program.qp, r.x, r.multipliers)
    assert dict(r.residuals) == {k: float(getattr(res, k)) for k in r.residuals}
    # the same answer as QDLDL's factorization of the upper triangle (the rule below the size)
    monkeypatch.setenv(ENV, "qdldl")
    q = ov.solve(ov.build_projection(grid_scene), backend="structured", tolerance="high")
    assert q.accurate and q.details["factorization"] == "qdldl"
    scale = 1.0 + np.abs(q.x).max()
    np.testing.assert_allclose(r.x, q.x, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(r.multipliers, q.multipliers, rtol=0,
                               atol=1e-10 * (1.0 + np.abs(q.multipliers).max()))
    assert r.objective == pytest.approx(q.objective, rel=1e-12)


def test_a_prepared_program_keeps_the_kept_rule(grid_scene, monkeypatch):
    """Below CHOLMOD_MIN_UNKNOWNS a prepared CPL keeps QDLDL's factor (its fused frame)."""
    monkeypatch.delenv(ENV, raising=False)
    affine = ov.build_projection(grid_scene).affine
    assert affine._laplacian_factor(grid_scene.edge_weights).method == "qdldl"
    from onnverify.programs import prepare_projection

    assert prepare_projection(grid_scene).factorization == "qdldl"


def test_a_prepared_program_on_a_grid_keeps_a_simplicial_cholmod_factor(monkeypatch):
    """From CHOLMOD_MIN_UNKNOWNS a prepared CPL's kept factor is CHOLMOD's, in its simplicial mode on
    a graph that is not small-world: the automatic mode goes supernodal on grids from 5e3 unknowns,
    1.6-3x slower per re-solve on the reference BLAS (bench_scale_core.py --kept-factorizations);
    its frames agree with QDLDL's."""
    from onnverify.programs import prepare_projection

    modes = _recorded_cholmod_modes(monkeypatch)
    monkeypatch.delenv(ENV, raising=False)
    scene = generate_scene("grid", 10000, seed=0)
    assert scene.n_nodes - 1 >= pf.CHOLMOD_MIN_UNKNOWNS
    prepared = prepare_projection(scene)
    assert prepared.factorization == "cholmod" and modes == [("simplicial", scene.n_nodes - 1)]
    rng = np.random.default_rng(0)
    x_hat = np.asarray(scene.x_hat) + 0.1 * rng.standard_normal(scene.n_edges)
    frame = prepared.solve(x_hat)
    monkeypatch.setenv(ENV, "qdldl")
    reference = prepare_projection(scene)
    assert reference.factorization == "qdldl"
    other = reference.solve(x_hat)
    assert frame.accurate and other.accurate
    np.testing.assert_allclose(frame.x, other.x, rtol=0, atol=1e-10 * (1.0 + np.abs(other.x).max()))


def test_small_world_graphs_stay_on_the_kept_rule_when_cold(monkeypatch):
    import onnverify._internal.laplacian_solve as ls

    monkeypatch.delenv(ENV, raising=False)
    monkeypatch.setattr(ls, "_CG_MAX_ITER", 1)  # CG misses: the factorization answers
    scene = generate_scene("scale_free", 3000, seed=3)  # 1003 nodes, small-world
    r = ov.solve(ov.build_projection(scene), backend="structured", tolerance="high")
    assert r.accurate and r.details["laplacian_solver"] == "pcg, then qdldl"


@pytest.mark.parametrize("budget", [None, 1])
def test_the_cpl_through_the_shared_method_judges_as_compute_residuals_on_its_qp(budget, monkeypatch):
    """The hooks (q, W's diagonal, residuals from the data) give the generic method's decision:
    the same residuals as compute_residuals on program.qp, the answer of the direct backend, and
    after a CG that missed the tier, the factorization's."""
    import onnverify._internal.laplacian_solve as ls

    if budget is not None:
        monkeypatch.setattr(ls, "_CG_MAX_ITER", budget)
    scene = generate_scene("scale_free", 3000, seed=4)
    rng = np.random.default_rng(4)
    scene = scene.with_(edge_weights=10.0 ** rng.uniform(-2, 2, scene.n_edges))
    program = ov.build_projection(scene)
    r = ov.solve(program, backend="structured", tolerance="high")
    assert r.accurate
    assert r.details["laplacian_solver"].startswith("pcg")
    if budget is not None:
        assert r.details["laplacian_solver"].startswith("pcg, then ")
        assert 0 < r.details["cg_iterations"] <= budget
    res = compute_residuals(program.qp, r.x, r.multipliers)
    assert dict(r.residuals) == {k: float(getattr(res, k)) for k in r.residuals}
    assert r.accurate == bool(res.is_accurate(r.tolerance))
    ref = ov.solve(program, backend="direct", tolerance="high")
    np.testing.assert_allclose(r.x, ref.x, atol=1e-7 * (1.0 + np.abs(ref.x).max()))


def test_a_tree_scene_has_no_constraint_and_is_judged_on_its_qp():
    """No cycle, no row of C: the hook declines and the QP's residuals judge (as before)."""
    edges = np.array([[0, 1], [1, 2], [1, 3], [3, 4]])
    from onnverify.scene import Scene

    scene = Scene(node_ids=tuple("abcde"), edges=edges, x_hat=np.array([1.0, -2.0, 0.5, 3.0]))
    program = ov.build_projection(scene)
    assert program.scene.C.shape[0] == 0
    assert program._data_residuals(program._q(), scene.x_hat, np.zeros(0)) is None
    r = ov.solve(program, backend="structured")
    assert r.accurate
    np.testing.assert_allclose(r.x, scene.x_hat, rtol=0, atol=1e-14)  # nothing to project


def test_the_default_weights_give_the_linear_term_edge_products_gives():
    scene = generate_scene("geometric", 600, seed=5)
    from onnverify.programs._base import edge_products

    program = ov.build_projection(scene)
    np.testing.assert_array_equal(
        program._q(), edge_products(scene.edge_weights, scene.x_hat, "signal", "-weight*signal"))
    np.testing.assert_array_equal(program._q(), ov.build_projection(
        scene, weights=np.array(scene.edge_weights))._q())


@given(st.integers(1, 30), st.integers(0, 200), st.integers(0, 2**32 - 1))
def test_the_counting_conversion_is_scipys_canonical_csc(n, nnz, seed):
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(0, n, nnz), rng.integers(0, n, nnz)  # unsorted, repeated
    data = rng.standard_normal(nnz)
    want = sp.csc_array((data, (rows, cols)), shape=(n, n))
    want.sum_duplicates()
    assert pf._COUNTING  # this scipy's kernels passed the import check
    got = pf.canonical_csc(rows, cols, data, n)
    assert got.has_canonical_format and got.shape == (n, n)
    np.testing.assert_array_equal(got.indptr, want.indptr)
    np.testing.assert_array_equal(got.indices, want.indices)
    # repeated entries summed (scipy's sort may add them in another order: to rounding)
    np.testing.assert_allclose(got.data, want.data, rtol=1e-13, atol=1e-13)


@given(_graphs())
def test_without_the_counting_kernels_the_assembly_is_the_same(g):
    n, edges, keep_index, w = g
    fast = (grounded_laplacian_lower(edges, keep_index, w), grounded_laplacian_upper(edges, keep_index, w))
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(pf, "_COUNTING", False)  # scipy's own conversion
        slow = (grounded_laplacian_lower(edges, keep_index, w), grounded_laplacian_upper(edges, keep_index, w))
    finally:
        mp.undo()
    for a, b in zip(fast, slow):
        assert b.has_canonical_format
        np.testing.assert_array_equal(a.indptr, b.indptr)
        np.testing.assert_array_equal(a.indices, b.indices)
        np.testing.assert_allclose(a.data, b.data, rtol=1e-13, atol=1e-13 * w.max())
