"""NS.surgery's exact positive-definiteness test: the ball-arithmetic certificate of a float
decomposition agrees with the exact characteristic-polynomial decision, and hands over to it
(returns None) when the smallest eigenvalue is too close to 0 to certify."""

from __future__ import annotations

from fractions import Fraction

import flint
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from certificates.catalog._topology_graph import _interval_definiteness, is_positive_definite
from certificates.catalog.topology_spectral import fmpq_matrix


def _charpoly_definite(M) -> bool:
    coeffs = M.charpoly().coeffs()
    n = len(coeffs) - 1
    return all(c != 0 and (c > 0) == ((n - k) % 2 == 0) for k, c in enumerate(coeffs))


@given(st.integers(1, 9), st.integers(0, 2**32 - 1), st.fractions(-4, 4, max_denominator=9))
def test_certified_decision_equals_the_characteristic_polynomial(n, seed, shift):
    B = np.random.default_rng(seed).integers(-3, 4, size=(n, n))
    S = B @ B.T
    rows = [[Fraction(int(S[i, j])) + (shift if i == j else 0) for j in range(n)] for i in range(n)]
    M = fmpq_matrix(rows)
    quick = _interval_definiteness(M)
    assert quick is None or quick == _charpoly_definite(M)
    assert is_positive_definite(rows) == _charpoly_definite(M)
    assert is_positive_definite(M) == _charpoly_definite(M)


def test_a_tiny_positive_eigenvalue_goes_to_the_exact_route():
    # [[1, 1], [1, 1 + 1e-30]] is positive definite, lambda_min ~ 5e-31: no float certificate
    eps = Fraction(1, 10**30)
    rows = [[Fraction(1), Fraction(1)], [Fraction(1), 1 + eps]]
    assert _interval_definiteness(fmpq_matrix(rows)) is None
    assert is_positive_definite(rows) is True
    rows[1][1] = Fraction(1)  # singular: not definite
    assert is_positive_definite(rows) is False


def test_a_laplacian_shift_both_ways():
    # path graph on 4 nodes: lambda_2 = 2 - sqrt(2) ~ 0.586; L + (t + 1)/n 11' - t I is definite
    # iff t < lambda_2
    n = 4
    L = np.diag([1, 2, 2, 1]) - np.eye(n, k=1) - np.eye(n, k=-1)
    for t, expected in ((Fraction(58, 100), True), (Fraction(59, 100), False)):
        rows = [[Fraction(int(L[i, j])) + (t + 1) / n - (t if i == j else 0) for j in range(n)] for i in range(n)]
        M = fmpq_matrix(rows)
        assert _interval_definiteness(M) is expected
        assert is_positive_definite(M) is expected
    assert isinstance(M, flint.fmpq_mat)
