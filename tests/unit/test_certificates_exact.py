"""certificates.exact: exact rationals, exact small linear algebra, certified ball arithmetic."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from certificates import exact
from certificates.core import Rigor, decide
from certificates.errors import ExactArithmeticError

finite_floats = st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e12, max_value=1e12)
small_ints = st.integers(min_value=-6, max_value=6)


def int_matrices(rows: int, cols: int):
    return st.lists(st.lists(small_ints, min_size=cols, max_size=cols), min_size=rows, max_size=rows)


@given(finite_floats)
def test_to_fraction_is_the_stored_binary_value(x):
    f = exact.to_fraction(x)
    assert f == x  # Fraction == float compares exactly
    assert f.denominator & (f.denominator - 1) == 0  # dyadic


def test_to_fraction_known_values():
    assert exact.to_fraction(0.1) == Fraction(3602879701896397, 36028797018963968)
    assert exact.to_fraction("0.1") == Fraction(1, 10)
    assert exact.to_fraction("2/3") == Fraction(2, 3)
    assert exact.to_fraction(np.int64(7)) == 7
    assert exact.to_fraction(np.float32(0.5)) == Fraction(1, 2)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (float("nan"), "expected a finite number"),
        (float("inf"), "expected a finite number"),
        (True, "boolean"),
        ("abc", "not a rational literal"),
        (object(), "expected a real number"),
    ],
)
def test_to_fraction_rejects(value, match):
    with pytest.raises(ExactArithmeticError, match=match):
        exact.to_fraction(value)


def test_to_fractions_names_the_bad_entry():
    with pytest.raises(ExactArithmeticError, match=r"A\[1, 0\]"):
        exact.to_fractions([[1.0, 2.0], [float("nan"), 1.0]], name="A")


def test_exact_residual_of_float_arithmetic_is_not_zero():
    # 0.1 + 0.2 != 0.3 in binary64; the exact arithmetic says by how much.
    a = exact.to_fractions([0.1, 0.2])
    assert sum(a) - exact.to_fraction(0.3) == Fraction(1, 36028797018963968)


@given(int_matrices(3, 3))
def test_det_matches_integer_determinant(rows):
    a = np.array(rows, dtype=float)
    d = exact.det(a)
    assert d.denominator == 1
    assert abs(float(d) - np.linalg.det(a)) < 1e-6


def test_det_known():
    assert exact.det([[1, 2], [3, 4]]) == -2
    assert exact.det([["1/2", 0], [0, "2/3"]]) == Fraction(1, 3)
    assert exact.det(np.zeros((0, 0))) == 1


@given(int_matrices(3, 4))
def test_rank_nullity_and_kernel(rows):
    a = exact.to_fractions(rows)
    r = exact.rank(a)
    basis = exact.nullspace(a)
    assert basis.shape == (4, 4 - r)
    assert all(v == 0 for v in (a @ basis).ravel())
    # The basis is independent: its rank is its column count.
    if basis.shape[1]:
        assert exact.rank(basis) == basis.shape[1]
    assert r == np.linalg.matrix_rank(np.array(rows, dtype=float))


@given(int_matrices(3, 3), st.lists(small_ints, min_size=3, max_size=3))
def test_solve_is_exact_or_refuses_singular(rows, b):
    a = exact.to_fractions(rows)
    if exact.det(a) == 0:
        with pytest.raises(ExactArithmeticError, match="singular"):
            exact.solve(a, b)
        with pytest.raises(ExactArithmeticError, match="singular"):
            exact.inverse(a)
    else:
        x = exact.solve(a, b)
        assert list(a @ x) == [Fraction(v) for v in b]
        inv = exact.inverse(a)
        assert all((inv @ a)[i, j] == (i == j) for i in range(3) for j in range(3))


def test_solve_with_matrix_rhs_and_shape_errors():
    x = exact.solve([[2, 0], [0, 4]], [[1, 2], [3, 4]])
    assert x.tolist() == [[Fraction(1, 2), Fraction(1)], [Fraction(3, 4), Fraction(1)]]
    with pytest.raises(ExactArithmeticError, match="square"):
        exact.solve([[1, 2, 3], [4, 5, 6]], [1, 2])
    with pytest.raises(ExactArithmeticError, match="rows"):
        exact.solve([[1, 0], [0, 1]], [1, 2, 3])
    with pytest.raises(ExactArithmeticError, match="2-D"):
        exact.rank([1, 2, 3])


@given(int_matrices(3, 3))
def test_positive_definite_agrees_with_gram_construction(rows):
    m = np.array(rows, dtype=float)
    gram = m @ m.T  # PSD; PD exactly when m is nonsingular
    assert exact.is_positive_definite(gram) == (exact.det(m) != 0)
    assert exact.is_positive_definite(-gram - np.eye(3)) is False


def test_positive_definite_rejects_nonsymmetric():
    with pytest.raises(ExactArithmeticError, match="symmetric"):
        exact.is_positive_definite([[1, 2], [0, 1]])


def test_polyval_and_rational_eval_exact():
    # p(x) = 3x^2 - 2x + 1 at x = 1/3 is 1/3 - 2/3 + 1 = 2/3.
    assert exact.polyval([3, -2, 1], Fraction(1, 3)) == Fraction(2, 3)
    assert exact.rational_eval([1, 0], [1, 1], Fraction(1, 2)) == Fraction(1, 3)
    with pytest.raises(ExactArithmeticError, match="D\\(x\\) = 0"):
        exact.rational_eval([1], [1, -1], 1)


def test_compare_and_recheck_violation():
    assert exact.compare(Fraction(1, 3), 0.3333333333333333, ">=") is True  # 1/3 > float(1/3)
    assert exact.compare(Fraction(1, 3), 0.3333333333333333, "<=") is False
    confirmed = exact.recheck_violation(lambda: (Fraction(2, 3), Fraction(1, 2)), sense="<=")
    assert confirmed() == (True, Rigor.EXACT)
    refuted_by_recheck = exact.recheck_violation(lambda: (Fraction(1, 2), Fraction(1, 2)), sense="<=")
    assert refuted_by_recheck() == (False, Rigor.EXACT)

    def singular():
        exact.solve([[1, 1], [1, 1]], [1, 2])
        return 0, 0

    assert exact.recheck_violation(singular)() == (None, Rigor.EXACT)


def test_recheck_drives_decide():
    # Float says 0.1 + 0.2 <= 0.3 fails by 5.5e-17; with band 0 decide asks the recheck.
    measured, bound = 0.1 + 0.2, 0.3
    decision = decide(
        measured=measured,
        bound=bound,
        sense="<=",
        band=0.0,
        rigor=Rigor.NUMERICAL,
        recheck=exact.recheck_violation(lambda: (sum(exact.to_fractions([0.1, 0.2])), Fraction(3, 10))),
    )
    # Exactly, 0.1 + 0.2 (the stored binary values) exceeds 3/10: confirmed.
    assert decision.verdict.value == "REFUTED" and decision.rigor is Rigor.EXACT
    decision = decide(
        measured=measured,
        bound=bound,
        sense="<=",
        band=0.0,
        rigor=Rigor.NUMERICAL,
        recheck=exact.recheck_violation(lambda: (Fraction(1, 10) + Fraction(2, 10), Fraction(3, 10))),
    )
    assert decision.verdict.value == "INCONCLUSIVE"


def test_certified_sign():
    from flint import arb

    assert exact.certified_sign(lambda: arb.pi() - exact.ball(Fraction(355, 113))) == -1
    assert exact.certified_sign(lambda: arb(2).sqrt() - exact.ball("1.4142135623730950")) == 1
    assert exact.certified_sign(lambda: exact.ball(0.0)) == 0
    # sqrt(2)^2 - 2 is zero but never an exact ball: undecided, not a guess.
    assert exact.certified_sign(lambda: arb(2).sqrt() ** 2 - 2, precisions_bits=(53, 128)) is None
    # A difference of 1e-40 needs more than double precision to see.
    assert exact.certified_sign(lambda: exact.ball(Fraction(1, 3)) + exact.ball(Fraction(1, 10**40)) - exact.ball(Fraction(1, 3))) == 1


@given(
    st.floats(min_value=1e-3, max_value=1e3),
    st.floats(min_value=0.0, max_value=2.0),
    st.lists(st.floats(min_value=0.1, max_value=10), min_size=2, max_size=4),
)
def test_freq_response_encloses_float_value(omega, delay, den):
    num = [2.0, 1.0]
    jw = 1j * omega
    if abs(np.polyval(den, jw)) < 1e-9:  # a pole on the imaginary axis (s^3 + s^2 + s + 1 at w = 1)
        with pytest.raises(ExactArithmeticError, match="contains 0"):
            exact.freq_response(num, den, omega, delay_s=delay)
        return
    value = exact.freq_response(num, den, omega, delay_s=delay)
    expected = np.polyval(num, jw) / np.polyval(den, jw) * np.exp(-1j * omega * delay)
    mag = exact.magnitude(value)
    assert abs(float(mag.mid()) - abs(expected)) <= 1e-9 * max(1.0, abs(expected))
    ph = exact.phase_rad(value)
    diff = (float(ph.mid()) - np.angle(expected) + math.pi) % (2 * math.pi) - math.pi
    assert abs(diff) < 1e-8


def test_freq_response_known_value():
    # 1/(s + 1) at w = 1: magnitude 1/sqrt(2), phase -pi/4, both contained in the balls.
    from flint import arb

    value = exact.freq_response([1], [1, 1], 1.0)
    assert exact.magnitude(value).overlaps(1 / arb(2).sqrt())
    assert exact.phase_rad(value).overlaps(-arb.pi() / 4)
    assert exact.magnitude(value).rad() < 1e-14


def test_eigvalsh_encloses_known_spectrum():
    # Path-graph Laplacian on 3 nodes: eigenvalues 0, 1, 3.
    lap = np.array([[1, -1, 0], [-1, 2, -1], [0, -1, 1]], dtype=float)
    values = exact.eigvalsh(lap)
    for ball, truth in zip(values, (0, 1, 3)):
        assert ball.contains(truth)
        assert ball.rad() < 1e-10
    # A repeated eigenvalue still gets (wider) enclosures that contain it.
    values = exact.eigvalsh(np.eye(2))
    assert all(v.contains(1) for v in values)
    with pytest.raises(ExactArithmeticError, match="symmetric"):
        exact.eigvalsh([[1.0, 2.0], [0.0, 1.0]])


def test_exact_errors_are_arithmetic_errors_so_check_is_inconclusive():
    assert issubclass(ExactArithmeticError, ArithmeticError)


@given(int_matrices(3, 3))
def test_eigvalsh_balls_agree_with_lapack(rows):
    m = np.array(rows, dtype=float)
    sym = m + m.T
    balls = exact.eigvalsh(sym)
    reference = np.linalg.eigvalsh(sym)
    scale = max(1.0, float(np.abs(reference).max()))
    for ball, value in zip(balls, reference):
        assert abs(float(ball.mid()) - value) <= float(ball.rad()) + 1e-9 * scale
    # The enclosures' sum contains the exact trace.
    total = balls[0] + balls[1] + balls[2]
    assert total.contains(int(np.trace(sym)))
