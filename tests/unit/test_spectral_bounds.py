"""Certified eigenvalue enclosures (certificates._internal.spectral_bounds) against dense eigvalsh.

The invariant: a ``certified`` interval always contains the eigenvalue computed densely (an
independent computation), on random SPD matrices, graph Laplacians and pencils, and on the
adversarial cases (clusters, multiplicities, a zero eigenvalue, an indefinite matrix); where the
certification cannot be made it says ``certified=False``. The positive-definiteness test never
proves a matrix whose smallest eigenvalue is exactly negative, with either factorization.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from certificates._internal import spectral_bounds as sb
from certificates.errors import ClaimInputError


def laplacian(n: int, edges: list[tuple[int, int]], weights=None) -> sp.csr_array:
    """Weighted graph Laplacian (integer entries for unit weights: exact in floating point)."""
    i, j = np.array(edges).T
    w = np.ones(len(edges)) if weights is None else np.asarray(weights)
    A = sp.coo_array((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    return sp.csr_array(sp.diags_array(np.asarray(A.sum(axis=1)).ravel()) - A)


def symmetric(M) -> sp.csr_array:
    M = sp.csr_array(M)
    return sp.csr_array(sp.triu(M) + sp.triu(M, k=1).T)  # exactly symmetric


def check(A, B=None, *, require=False, **kw):
    dense = sla.eigh(A.toarray(), None if B is None else B.toarray(), eigvals_only=True)
    # the dense reference has its own backward error, ~ n u ||A||_2 (a zero eigenvalue comes out as 1e-17)
    slack = 8 * A.shape[0] * 2.0**-53 * max(abs(dense[0]), abs(dense[-1]))
    for which, exact in (("min", dense[0]), ("max", dense[-1])):
        b = sb.eigenvalue_bounds(A, B=B, which=which, **kw)
        assert b.certified or not require, b
        if b.certified:
            assert b.lo - slack <= exact <= b.hi + slack, (which, b, exact)
            assert b.lo <= b.ritz + 1e-9 * max(1, abs(b.ritz)) and b.ritz - 1e-9 * max(1, abs(b.ritz)) <= b.hi
        else:  # never a wrong certified interval; the inner end is still a valid bound
            assert (b.lo - slack <= exact) if which == "max" else (exact <= b.hi + slack)
    return dense


@st.composite
def sparse_spd(draw):
    n = draw(st.integers(5, 120))
    seed = draw(st.integers(0, 2**31))
    density = draw(st.floats(0.02, 0.3))
    shift = draw(st.sampled_from([0.0, 1e-6, 0.1, 3.0]))
    rng = np.random.default_rng(seed)
    F = sp.random_array((n, n), density=density, rng=rng)
    return symmetric(F @ F.T + shift * sp.eye_array(n))


@settings(max_examples=25)
@given(sparse_spd())
def test_random_spd_interval_contains_dense(A):
    check(A)


@st.composite
def random_graph(draw):
    n = draw(st.integers(4, 150))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    edges = [(k, k + 1) for k in range(n - 1)]  # a path keeps it connected
    extra = draw(st.integers(0, 2 * n))
    edges += [tuple(sorted(e)) for e in rng.integers(0, n, (extra, 2)) if e[0] != e[1]]
    weighted = draw(st.booleans())
    return n, edges, (rng.uniform(0.25, 4.0, len(edges)) if weighted else None)


@settings(max_examples=25)
@given(random_graph())
def test_random_laplacian_interval_contains_dense(graph):
    n, edges, w = graph
    L = laplacian(n, edges, w)
    dense = check(L)
    assert abs(dense[0]) < 1e-9 * max(1.0, dense[-1])  # the zero eigenvalue is enclosed above


@settings(max_examples=15)
@given(random_graph(), st.integers(0, 2**31))
def test_random_pencil_contains_dense(graph, seed):
    n, edges, _ = graph
    L = laplacian(n, edges)
    M = sp.csr_array(L[1:, 1:])  # grounded: positive definite
    rng = np.random.default_rng(seed)
    d = sp.diags_array(rng.uniform(0.5, 2.0, n - 1))
    A = sb.SparseOperator(((M, d, M), (d,)))
    dense = sla.eigh(A.formed.toarray(), M.toarray(), eigvals_only=True)
    for which, exact in (("min", dense[0]), ("max", dense[-1])):
        b = sb.eigenvalue_bounds(A, B=M, which=which)
        assert b.certified and b.lo <= exact <= b.hi


def test_cycle_known_answer():
    # the cycle C_n (n even): Laplacian eigenvalues 2 - 2 cos(2 pi k / n), in [0, 4], max exactly 4
    n = 200
    L = laplacian(n, [(k, (k + 1) % n) for k in range(n)])
    top = sb.eigenvalue_bounds(L, which="max")
    assert top.certified and top.lo <= 4.0 <= top.hi and top.width < 1e-7
    low = sb.eigenvalue_bounds(L, which="min")
    assert low.certified and low.lo <= 0.0 <= low.hi
    # every eigenvalue but 0 and 4 is double: multiplicity does not break the enclosure
    grounded = sp.csr_array(L[1:, 1:])
    exact = np.linalg.eigvalsh(grounded.toarray())
    g = sb.eigenvalue_bounds(grounded, which="min")
    assert g.certified and g.lo <= exact[0] <= g.hi


@pytest.mark.parametrize("case", ["clustered", "multiple", "indefinite", "negative_definite", "diagonal"])
def test_adversarial_spectra(case):
    rng = np.random.default_rng(7)
    n = 150
    if case == "clustered":
        vals = np.r_[1.0 + 1e-13 * np.arange(5), np.linspace(2, 3, n - 10), 10.0 - 1e-13 * np.arange(5)]
    elif case == "multiple":
        vals = np.r_[np.full(20, 0.5), np.linspace(1, 2, n - 40), np.full(20, 7.0)]
    elif case == "indefinite":
        vals = np.linspace(-3.0, 5.0, n)
    elif case == "negative_definite":
        vals = -np.linspace(1.0, 4.0, n)
    else:
        A = sp.diags_array(rng.uniform(-2, 2, n), format="csr")
        check(A, require=True)
        return
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = symmetric(sp.csr_array((Q * vals) @ Q.T))
    check(A, require=True)


def test_a_wrong_ritz_pair_is_never_certified(monkeypatch):
    # Lanczos "converging" to the second eigenvalue (5) instead of the largest (10): no shift
    # near 5 makes sigma I - A positive definite, so the result must say certified=False.
    rng = np.random.default_rng(11)
    n = 100
    vals = np.r_[np.linspace(1, 5, n - 1), 10.0]
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = symmetric(sp.csr_array((Q * vals) @ Q.T))
    monkeypatch.setattr(sb, "_ritz", lambda *a, **k: (5.0, Q[:, n - 2].copy(), 1, "planted"))
    b = sb.eigenvalue_bounds(A, which="max")
    assert not b.certified and b.hi == np.inf and b.lo <= 10.0


def test_lanczos_failure_is_reported_uncertified():
    A = laplacian(300, [(k, k + 1) for k in range(299)])
    b = sb.eigenvalue_bounds(A, which="max", maxiter=1)
    assert not b.certified and b.lo == -np.inf and b.hi == np.inf


def test_zero_eigenvalue_is_not_certified_positive():
    n = 60
    L = laplacian(n, [(k, k + 1) for k in range(n - 1)] + [(0, 30), (5, 45)])
    assert not sb.certify_positive_definite(L).proved  # lambda_min = 0 exactly
    eps = 2.0**-40  # exactly representable; L - eps I is exact and has lambda_min = -eps
    assert not sb.certify_positive_definite(L, shift=eps).proved
    assert sb.certify_positive_definite(L, shift=-0.01).proved  # L + 0.01 I


@pytest.fixture(params=["cholmod", "qdldl"])
def backend(request, monkeypatch):
    if request.param == "qdldl":
        monkeypatch.setitem(sys.modules, "sksparse.cholmod", None)  # import fails: QDLDL path
    else:
        pytest.importorskip("sksparse.cholmod")
    return request.param


def test_pd_test_detects_indefinite_with_either_factorization(backend):
    rng = np.random.default_rng(3)
    n = 80
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    vals = np.r_[-1e-3, np.linspace(1, 2, n - 1)]
    A = symmetric(sp.csr_array((Q * vals) @ Q.T))
    out = sb.certify_positive_definite(A)
    assert not out.proved and out.backend in (backend, "none")
    proved = sb.certify_positive_definite(A, shift=-0.01)
    assert proved.proved and proved.backend == backend and proved.delta > proved.error_bound
    b = sb.eigenvalue_bounds(A, which="min")
    assert b.certified and b.lo <= -1e-3 <= b.hi and backend in b.method


def test_sparse_operator_formation_error_covers_rounding():
    rng = np.random.default_rng(5)
    F = sp.random_array((40, 30), density=0.2, rng=rng)
    d = sp.diags_array(rng.uniform(0.1, 10.0, 40))
    op = sb.SparseOperator(((F.T, d, F),))
    exact = (F.T.toarray().astype(np.longdouble) @ d.toarray().astype(np.longdouble)
             @ F.toarray().astype(np.longdouble))
    err = float(np.linalg.norm((op.formed.toarray() - exact).astype(float), 2))
    assert err <= op.formation_error
    assert (op.formed != op.formed.T).nnz == 0


def test_bad_input_raises_named_errors():
    with pytest.raises(ClaimInputError, match="symmetric"):
        sb.eigenvalue_bounds(sp.csr_array(np.array([[1.0, 2.0], [0.0, 1.0]])))
    with pytest.raises(ClaimInputError, match="which"):
        sb.eigenvalue_bounds(sp.eye_array(3), which="middle")
    with pytest.raises(ClaimInputError, match="NaN"):
        sb.eigenvalue_bounds(sp.csr_array(np.array([[np.nan]])))
    with pytest.raises(ClaimInputError, match="B: not proved positive definite"):
        sb.eigenvalue_bounds(sp.eye_array(3), B=-sp.eye_array(3))
    with pytest.raises(ClaimInputError, match="shift"):
        sb.certify_positive_definite(sp.eye_array(3), shift=float("inf"))
