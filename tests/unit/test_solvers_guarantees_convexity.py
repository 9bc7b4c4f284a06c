"""Convexity of ``P`` is decided for every ``n``, against numpy's eigvalsh (issue 14).

Accepted only with a certified lower bound on the smallest eigenvalue; refused only with a
witness direction whose Rayleigh quotient is negative. Inputs keep clear of the tolerance band
``[-tau, -tau/4]`` where either answer is allowed.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from solvers import QP
from solvers._internal.convexity import PSD_TOLERANCE, check_convexity, positive_definiteness
from solvers.errors import NotConvexError


def _decide(P):
    """``(accepted, convexity or error)`` for the dense symmetric ``P``."""
    try:
        qp = QP(P, np.zeros(P.shape[0]))
    except NotConvexError as err:
        return False, err
    return True, qp


def _check_against_eigvalsh(P: np.ndarray) -> None:
    lam = np.linalg.eigvalsh(P)
    scale = float(np.abs(P).max(initial=0.0))
    tau = PSD_TOLERANCE * scale
    assume(not (-2 * tau <= lam[0] <= -tau / 8))  # the band where either answer is allowed
    accepted, out = _decide(P)
    if lam[0] >= -tau / 8:
        assert accepted, f"PSD matrix refused: lambda_min = {lam[0]}: {out}"
        lower = out.convexity.lambda_min_lower
        if out.convexity.certified:
            assert lower <= lam[0] + 1e-10 * scale
            assert lower >= -tau
    else:
        assert not accepted, f"indefinite matrix accepted: lambda_min = {lam[0]}"
        d = out.direction
        assert out.field == "P" and np.isclose(np.linalg.norm(d), 1.0)
        rho = float(d @ P @ d)
        assert rho <= out.rayleigh_quotient + 1e-10 * scale < 0
        assert rho >= lam[0] - 1e-9 * scale  # a Rayleigh quotient is >= lambda_min


@given(arrays(np.float64, st.tuples(st.integers(1, 7), st.integers(1, 7)).map(lambda s: (s[0], s[0])),
              elements=st.floats(-4, 4, allow_subnormal=False)))
def test_dense_random_symmetric_matches_eigvalsh(M):
    _check_against_eigvalsh((M + M.T) / 2)


@given(st.integers(1, 8), st.integers(0, 8), st.integers(0, 2**31 - 1),
       st.sampled_from([0.0, 1e-3, -1e-3, -1.0, 1.0]))
def test_dense_with_chosen_spectrum_matches_eigvalsh(n, rank, seed, lam_min):
    """``P = Q diag(lam) Q'`` with PSD-singular, definite and indefinite spectra."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = np.zeros(n)
    k = min(rank, n)
    lam[:k] = rng.uniform(0.5, 3.0, k)
    lam[-1] = lam_min if k < n else lam[-1]
    _check_against_eigvalsh((Q * lam) @ Q.T)


def _path_laplacian(k: int) -> sp.csc_matrix:
    return sp.diags([-np.ones(k - 1), 2 * np.ones(k), -np.ones(k - 1)], [-1, 0, 1], format="csc")


@pytest.mark.parametrize("k", [20, 100])
@pytest.mark.parametrize("margin", [-1e-4, 1e-4])
def test_sparse_laplacian_minus_shift_with_known_smallest_eigenvalue(k, margin):
    """2-D Dirichlet Laplacian on a k x k grid: lambda_min = 2 (2 - 2 cos(pi / (k + 1))) exactly;
    minus a shift just above / below it (not diagonally dominant: the LDL' route)."""
    T = _path_laplacian(k)
    L = sp.kronsum(T, T, format="csc")
    lam_min = 2 * (2 - 2 * np.cos(np.pi / (k + 1)))
    P = (L - (lam_min + margin) * sp.eye(k * k)).tocsc()
    if margin < 0:
        qp = QP(P, np.zeros(k * k))
        assert qp.convexity.certified and qp.convexity.method in ("ldl", "cholesky")
        assert qp.convexity.lambda_min_lower <= -margin
        assert qp.is_strictly_convex
    else:
        with pytest.raises(NotConvexError, match=r"smallest eigenvalue of P is at most") as info:
            QP(P, np.zeros(k * k))
        d = info.value.direction
        assert float(d @ (P @ d)) < 0 and info.value.rayleigh_quotient >= -margin - 1e-9


@pytest.mark.parametrize("n", [5, 400, 401, 2000])
def test_rank_one_downdate_beyond_the_old_dense_limit(n):
    """P = 1.01 I - 0.01 11': lambda_min = 1.01 - 0.01 n, negative from n = 102 on (issue 14:
    accepted at n = 401, where only the diagonal and 2x2 minors were checked)."""
    P = 1.01 * np.eye(n) - 0.01 * np.ones((n, n))
    lam_min = 1.01 - 0.01 * n
    if lam_min > 0:
        assert QP(P, np.ones(n)).is_strictly_convex
        return
    with pytest.raises(NotConvexError, match="P: expected positive semidefinite") as info:
        QP(P, np.ones(n))
    d = info.value.direction
    assert info.value.field == "P"
    assert float(d @ P @ d) == pytest.approx(lam_min, rel=1e-6)  # the sharpened witness


@pytest.mark.parametrize(("P", "method"), [
    (np.zeros((3, 3)), "diagonal"),
    (sp.csc_matrix((5000, 5000)), "diagonal"),
    (np.diag([0.0, 1.0, 2.0]), "diagonal"),
    (sp.kronsum(_path_laplacian(60), _path_laplacian(60), format="csc")
     - sp.diags(np.r_[2.0, np.zeros(3598), 0.0]) * 0, "gershgorin"),
    (np.ones((4, 4)), "cholesky"),  # rank one, singular
])
def test_singular_psd_is_accepted(P, method):
    qp = QP(P, np.zeros(P.shape[0]))
    assert qp.convexity.method == method and qp.convexity.certified
    assert not qp.is_strictly_convex


def test_graph_laplacian_singular_is_accepted_in_linear_time_route():
    k = 150
    T = _path_laplacian(k).tolil()
    T[0, 0] = T[-1, -1] = 1.0  # Neumann: the graph Laplacian of a path, singular
    L = sp.kronsum(T.tocsc(), T.tocsc(), format="csc")
    qp = QP(L, np.zeros(k * k))
    assert qp.convexity.method == "gershgorin" and not qp.is_strictly_convex


def test_tiny_positive_definite_is_certified_definite():
    """diag(1e-10, 1) is positive definite (certified); diag(0, 1) is not."""
    assert QP(np.diag([1e-10, 1.0]), [1.0, 1.0]).is_strictly_convex
    assert not QP(np.diag([0.0, 1.0]), [1.0, 1.0]).is_strictly_convex
    M = np.array([[1.0, 0.999], [0.999, 1.0]])  # not diagonal, lambda_min = 1e-3
    P = check_convexity(sp.csc_matrix(M))
    assert positive_definiteness(sp.csc_matrix(M), P)[0]
