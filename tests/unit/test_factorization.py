"""The SPD factorization behind the Laplacian and Schur routes (``spd_factor``): CHOLMOD, QDLDL and
SuperLU give the same solutions; the factor says which one answered, and so does the solution's
info; a singular Laplacian is a SingularSystemError on every path; without scikit-sparse the
automatic choice is QDLDL and a forced CHOLMOD is a named error.

Tests that need CHOLMOD skip where scikit-sparse is absent, except under
``ONNVERIFY_FACTORIZATION=cholmod`` (the second CI pass), where a missing CHOLMOD fails them.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st

import onnverify as ov
from onnverify._internal import program_factor as pf
from onnverify._internal.laplacian_solve import LaplacianSolver, reduced_hessian_solver
from onnverify._internal.program_factor import grounded_laplacian_upper, spd_factor
from onnverify.benchsets import generate_scene
from onnverify.errors import InvalidValueError, SingularSystemError

ENV = "ONNVERIFY_FACTORIZATION"


def _need_cholmod():
    """``sksparse.cholmod``; a skip where it is absent, a failure where CI forces CHOLMOD."""
    if os.environ.get(ENV, "").strip().lower() == "cholmod":
        import sksparse.cholmod as cholmod  # the CHOLMOD pass must not skip

        return cholmod
    return pytest.importorskip("sksparse.cholmod", reason="scikit-sparse is not installed: "
                               "apt-get install libsuitesparse-dev && pip install '.[cholmod]'")


def _methods() -> list[str]:
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        if os.environ.get(ENV, "").strip().lower() == "cholmod":
            raise
        return ["qdldl", "superlu"]
    return ["cholmod", "qdldl", "superlu"]


def _random_graph(rng: np.random.Generator, n: int, chords: int) -> np.ndarray:
    """A random recursive tree on ``n`` nodes plus ``chords`` random non-loop edges (parallel
    edges allowed: the assembly sums them)."""
    parents = np.array([rng.integers(0, i) for i in range(1, n)], dtype=np.int64)
    tree = np.column_stack([parents, np.arange(1, n)])
    a = rng.integers(0, n, chords)
    b = (a + rng.integers(1, n, chords)) % n
    return np.vstack([tree, np.column_stack([a, b])]).astype(np.int64)


def _grounded(edges: np.ndarray, n: int, w: np.ndarray) -> sp.csc_array:
    keep_index = np.arange(n, dtype=np.int64) - 1  # node 0 grounded
    return grounded_laplacian_upper(edges, keep_index, w)


def _full(U: sp.csc_array) -> sp.csr_array:
    return sp.csr_array(U + sp.triu(U, k=1).T)


graphs = st.tuples(st.integers(2, 160), st.integers(0, 300), st.integers(0, 2**32 - 1),
                   st.floats(0.0, 2.0))


@given(graphs)
def test_every_factorization_gives_the_same_laplacian_solution(params):
    n, chords, seed, spread = params
    rng = np.random.default_rng(seed)
    edges = _random_graph(rng, n, chords)
    w = 10.0 ** rng.uniform(-spread / 2, spread / 2, len(edges))
    U = _grounded(edges, n, w)
    L = _full(U)
    B = rng.standard_normal((n - 1, 3))
    sols = {}
    for method in _methods():
        f = spd_factor(U, upper=True, method=method)
        assert f.method == method
        X = f.solve(B)
        assert X.shape == B.shape
        np.testing.assert_array_equal(X[:, 1], f.solve(B[:, 1]))  # 2-D = column by column
        # backward error at rounding level, then agreement between the factorizations
        assert np.linalg.norm(L @ X - B) <= 1e-12 * np.linalg.norm(B) * max(1.0, float(w.max()) * n)
        sols[method] = X
        # the full symmetric matrix (upper=False) gives the same factor's answer
        np.testing.assert_allclose(spd_factor(L, method=method).solve(B), X, rtol=0,
                                   atol=1e-10 * np.abs(X).max())
    ref = sols["qdldl"]
    for method, X in sols.items():
        assert np.linalg.norm(X - ref) <= 1e-10 * np.linalg.norm(ref), method


@given(st.integers(1, 30), st.integers(0, 200), st.integers(0, 2**32 - 1))
def test_the_upper_triangle_handed_to_qdldl_is_triu_with_summed_duplicates(n, nnz, seed):
    # CSC arrays written directly: rows unsorted and repeated within a column (not canonical)
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(nnz, np.ones(n) / n)
    indptr = np.r_[0, np.cumsum(counts)]
    A = sp.csc_array((rng.standard_normal(nnz), rng.integers(0, n, nnz), indptr), shape=(n, n))
    T = pf._upper_triangle(A)
    assert T.has_canonical_format
    np.testing.assert_allclose(T.toarray(), np.triu(A.toarray()), rtol=0, atol=1e-13 * max(1, nnz))


@given(st.integers(3, 60), st.integers(1, 80), st.integers(0, 2**32 - 1))
def test_every_factorization_gives_the_same_reduced_hessian_solution(n, chords, seed):
    # H = B1r' (Q + K K') B1r, the consensus program's reduced Hessian, formed and factored
    import pytest as _pytest

    rng = np.random.default_rng(seed)
    edges = _random_graph(rng, n, chords)
    m = len(edges)
    B1 = sp.csc_array((np.r_[-np.ones(m), np.ones(m)],
                       (np.r_[np.arange(m), np.arange(m)], np.r_[edges[:, 0], edges[:, 1]])),
                      shape=(m, n))
    Z = sp.csc_array(B1[:, 1:])
    K = sp.csc_array(rng.standard_normal((m, 2)) * (rng.random((m, 2)) < 0.3))
    P = sp.csc_array(sp.diags_array(rng.uniform(0.5, 2.0, m)) + K @ K.T)
    H = (Z.T @ (P @ Z)).toarray()
    r = rng.standard_normal(n - 1)
    sols = {}
    mp = _pytest.MonkeyPatch()
    try:
        for method in _methods():
            mp.setenv(ENV, method)
            solver = reduced_hessian_solver(Z, P, None, rtol=None, small_world=False)
            assert solver.method == method and solver.factorization == method
            sols[method] = solver.solve(r)
    finally:
        mp.undo()
    ref = np.linalg.solve(H, r)
    for method, x in sols.items():
        assert np.linalg.norm(x - sols["qdldl"]) <= 1e-10 * np.linalg.norm(sols["qdldl"]), method
        assert np.linalg.norm(x - ref) <= 1e-9 * np.linalg.norm(ref) * max(1.0, np.linalg.cond(H) * 1e-6)


@pytest.mark.parametrize("method", ["qdldl", "cholmod", "superlu"])
def test_a_singular_laplacian_is_a_singular_system_error_on_every_path(method, monkeypatch):
    if method == "cholmod":
        _need_cholmod()
    monkeypatch.setenv(ENV, method)
    # node 3's only edges carry weight 0: its row and column of B1r' W B1r are exactly zero
    edges = np.array([[0, 1], [1, 2], [2, 0], [2, 3], [3, 1]])
    w = np.array([1.0, 2.0, 1.5, 0.0, 0.0])
    U = _grounded(edges, 4, w)
    with pytest.raises(SingularSystemError, match="weights: the grounded Laplacian") as info:
        LaplacianSolver(U)
    assert info.value.field == "weights"
    with pytest.raises(RuntimeError):  # what spd_factor's callers turn into that error
        spd_factor(U, upper=True)


@pytest.mark.parametrize("method", ["qdldl", "cholmod"])
def test_a_zero_pivot_hands_the_matrix_to_superlu(method):
    if method == "cholmod":
        _need_cholmod()
    # symmetric and nonsingular, but no positive pivot in the natural order: QDLDL meets a zero
    # pivot, CHOLMOD a pivot that is not positive; SuperLU (diagonal pivots preferred) answers
    M = sp.csc_array(np.array([[0.0, 1.0], [1.0, 0.0]]))
    f = spd_factor(M, method=method)
    assert f.method == "superlu"
    np.testing.assert_allclose(f.solve(np.array([2.0, 3.0])), [3.0, 2.0], rtol=1e-15)


def test_auto_takes_cholmod_from_the_measured_size_on_when_installed(monkeypatch):
    _need_cholmod()
    monkeypatch.delenv(ENV, raising=False)
    k = pf.CHOLMOD_MIN_UNKNOWNS
    assert pf.choose_factorization(k - 1) == "qdldl"
    assert pf.choose_factorization(k) == "cholmod"
    # a path graph with k + 1 nodes: k unknowns once node 0 is grounded
    edges = np.column_stack([np.arange(k), np.arange(1, k + 1)])
    U = _grounded(edges, k + 1, np.ones(k))
    assert spd_factor(U, upper=True).method == "cholmod"
    assert spd_factor(U[: k - 1, : k - 1], upper=True).method == "qdldl"
    assert LaplacianSolver(U).method == "cholmod"


def test_without_scikit_sparse_auto_is_qdldl_and_a_forced_cholmod_is_a_named_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "sksparse", None)  # import sksparse now raises ImportError
    monkeypatch.setitem(sys.modules, "sksparse.cholmod", None)
    monkeypatch.delenv(ENV, raising=False)
    k = pf.CHOLMOD_MIN_UNKNOWNS
    assert pf.choose_factorization(10 * k) == "qdldl"
    edges = np.column_stack([np.arange(k), np.arange(1, k + 1)])
    U = _grounded(edges, k + 1, np.ones(k))
    assert spd_factor(U, upper=True).method == "qdldl"
    monkeypatch.setenv(ENV, "cholmod")
    with pytest.raises(InvalidValueError, match=f"{ENV}='cholmod': scikit-sparse .* not installed"):
        spd_factor(U, upper=True)
    with pytest.raises(InvalidValueError, match="method='cholmod'"):
        spd_factor(U, upper=True, method="cholmod")


@pytest.mark.parametrize("value", ["mkl", "QDLDL ", "cholmod2"])
def test_an_unknown_factorization_is_a_named_error(value, monkeypatch):
    monkeypatch.setenv(ENV, value)
    A = sp.csc_array(np.eye(2))
    if value.strip().lower() == "qdldl":  # case and blanks do not matter
        assert spd_factor(A).method == "qdldl"
        return
    with pytest.raises(InvalidValueError, match=f"{ENV}={value.strip().lower()!r}: expected one of "
                                                "auto, cholmod, qdldl, superlu") as info:
        spd_factor(A)
    assert info.value.field == ENV
    with pytest.raises(InvalidValueError, match="method='lu': expected one of"):
        spd_factor(A, method="lu")


@pytest.mark.parametrize("method", ["auto", "qdldl", "cholmod"])
def test_the_solution_info_names_the_factorization(method, monkeypatch):
    if method == "cholmod":
        _need_cholmod()
    monkeypatch.setenv(ENV, method)
    scene = generate_scene("geometric", 600, seed=3)  # not small-world: the Laplacian is factored
    r = ov.solve(ov.build_projection(scene), backend="structured", tolerance="high")
    expected = pf.choose_factorization(scene.n_nodes - 1)
    assert r.accurate and r.details["route"] == "laplacian"
    assert r.details["factorization"] == expected == r.details["laplacian_solver"]
    if method != "auto":
        assert expected == method


def test_the_solution_info_says_none_when_cg_alone_answered(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    scene = generate_scene("scale_free", 4000, seed=1)  # small-world and large enough for CG
    r = ov.solve(ov.build_projection(scene), backend="structured", tolerance="high")
    assert r.accurate
    if r.details["laplacian_solver"] == "pcg":
        assert r.details["factorization"] == "none"
    else:  # CG missed its target: the factorization answered and both fields say which
        assert r.details["laplacian_solver"] == "pcg, then " + r.details["factorization"]
