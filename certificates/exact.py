"""Exact and certified arithmetic for re-checking an apparent violation (the ``recheck`` of
:func:`certificates.decide`).

Two tools, both exact in the sense of DESIGN.md (rigor ``exact``):

- **Rationals.** :func:`to_fraction` turns a float into the rational number it *is* (every
  binary64 value is a dyadic rational, so nothing is rounded); small linear algebra on such
  matrices (:func:`rank`, :func:`det`, :func:`solve`, :func:`inverse`, :func:`nullspace`,
  :func:`is_positive_definite`) is done exactly by FLINT's ``fmpq_mat`` and handed back as
  :class:`fractions.Fraction`; :func:`polyval` and :func:`rational_eval` evaluate
  polynomials and rational functions exactly.
- **Balls.** :func:`ball` encloses a number in an ``arb`` (midpoint-radius interval);
  :func:`certified_sign` evaluates an expression at increasing working precision until the
  enclosure excludes zero; :func:`freq_response` encloses ``P(j w) e^{-j w dt}`` with
  :func:`magnitude` / :func:`phase_rad` of it; :func:`eigvalsh` encloses the spectrum of a
  symmetric matrix.

:func:`recheck_violation` packages either tool into the ``(confirmed, rigor)`` pair that
``decide(recheck=...)`` expects. Everything raises :class:`ExactArithmeticError` (an
:class:`ArithmeticError`, so :func:`certificates.check` reports INCONCLUSIVE) rather than
returning a rounded answer.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterable, Sequence
from fractions import Fraction
from typing import Any, Literal

import numpy as np

from certificates.core import Rigor
from certificates.errors import ExactArithmeticError

__all__ = [
    "PRECISIONS_BITS",
    "ball",
    "ball_matrix",
    "certified_sign",
    "compare",
    "det",
    "eigvalsh",
    "freq_response",
    "inverse",
    "is_positive_definite",
    "magnitude",
    "matmul",
    "nullspace",
    "phase_rad",
    "polyval",
    "rank",
    "rational_eval",
    "recheck_violation",
    "solve",
    "to_fraction",
    "to_fractions",
]

#: Working precisions (bits) tried in turn by the ball helpers; 53 is double precision.
PRECISIONS_BITS: tuple[int, ...] = (53, 128, 256, 1024)

Sense = Literal["<=", ">=", "=="]

# Largest matrix whose exact characteristic polynomial is computed as a fallback (its
# coefficients grow quickly; beyond this the ball eigensolver must succeed on its own).
_CHARPOLY_MAX_N = 40


# --------------------------------------------------------------------------- rationals


def to_fraction(value: Any, *, name: str = "value") -> Fraction:
    """The exact rational value of ``value``.

    A float (or numpy float) gives the dyadic rational it stores (``to_fraction(0.1)`` is
    ``3602879701896397/36028797018963968``, not ``1/10``); an integer or Fraction is itself; a
    string is parsed as written (``"0.1"`` is ``1/10``, ``"2/3"`` is ``2/3``), which is how a
    paper's decimal constants should be entered. NaN, infinities and booleans raise.
    """
    if isinstance(value, Fraction):
        return value
    if isinstance(value, (bool, np.bool_)):
        raise ExactArithmeticError(f"{name}={value!r}: expected a number, got a boolean", field=name)
    if isinstance(value, numbers.Integral):
        return Fraction(int(value))
    if isinstance(value, str):
        try:
            return Fraction(value.strip())
        except (ValueError, ZeroDivisionError) as err:
            raise ExactArithmeticError(f"{name}={value!r}: not a rational literal ({err})", field=name) from err
    if hasattr(value, "p") and hasattr(value, "q"):  # flint.fmpq
        return Fraction(int(value.p), int(value.q))
    try:
        as_float = float(value)
    except (TypeError, ValueError) as err:
        raise ExactArithmeticError(
            f"{name}={value!r}: expected a real number, got {type(value).__name__}", field=name
        ) from err
    if not math.isfinite(as_float):
        raise ExactArithmeticError(f"{name}={as_float!r}: expected a finite number", field=name)
    return Fraction(as_float)


def to_fractions(values: Any, *, name: str = "values") -> np.ndarray:
    """An object array of exact :class:`Fraction` entries with the shape of ``values``.

    Numpy's ``+ - * @`` on the result are exact (they call Fraction's operators), so a claim
    can write ``to_fractions(A) @ to_fractions(x) - to_fractions(b)`` for an exact residual.
    """
    array = np.asarray(values, dtype=object)
    out = np.empty(array.shape, dtype=object)
    for index, entry in np.ndenumerate(array):
        out[index] = to_fraction(entry, name=f"{name}{list(index)}")
    return out


def matmul(a: Any, b: Any) -> np.ndarray:
    """The exact product ``a @ b`` of two arrays of numbers (converted by :func:`to_fractions`)."""
    return to_fractions(a, name="a") @ to_fractions(b, name="b")


def _fmpq_mat(matrix: Any, name: str) -> Any:
    from flint import fmpq, fmpq_mat

    entries = to_fractions(matrix, name=name)
    if entries.ndim != 2:
        raise ExactArithmeticError(f"{name}: expected a 2-D matrix, got shape {entries.shape}", field=name)
    rows, cols = entries.shape
    out = fmpq_mat(rows, cols)
    for (i, j), f in np.ndenumerate(entries):
        out[i, j] = fmpq(f.numerator, f.denominator)
    return out


def _from_fmpq_mat(matrix: Any) -> np.ndarray:
    out = np.empty((matrix.nrows(), matrix.ncols()), dtype=object)
    for i in range(matrix.nrows()):
        for j in range(matrix.ncols()):
            entry = matrix[i, j]
            out[i, j] = Fraction(int(entry.p), int(entry.q))
    return out


def rank(matrix: Any) -> int:
    """The exact rank of ``matrix`` (rational Gaussian elimination, FLINT ``fmpq_mat.rref``)."""
    m = _fmpq_mat(matrix, "matrix")
    if m.nrows() == 0 or m.ncols() == 0:
        return 0
    return int(m.rank())


def det(matrix: Any) -> Fraction:
    """The exact determinant of a square ``matrix``."""
    m = _fmpq_mat(matrix, "matrix")
    if m.nrows() != m.ncols():
        raise ExactArithmeticError(
            f"matrix: expected a square matrix, got {m.nrows()}x{m.ncols()}", field="matrix"
        )
    if m.nrows() == 0:
        return Fraction(1)
    value = m.det()
    return Fraction(int(value.p), int(value.q))


def solve(matrix: Any, rhs: Any) -> np.ndarray:
    """The exact solution ``x`` of ``A x = b`` for square nonsingular ``A``.

    ``rhs`` may be a vector (the result is a vector) or a matrix of right-hand sides.
    A singular ``A`` raises :class:`ExactArithmeticError` (exactly singular, not "nearly").
    """
    a = _fmpq_mat(matrix, "matrix")
    rhs_array = np.asarray(rhs, dtype=object)
    vector = rhs_array.ndim == 1
    b = _fmpq_mat(rhs_array.reshape(-1, 1) if vector else rhs_array, "rhs")
    if a.nrows() != a.ncols():
        raise ExactArithmeticError(f"matrix: expected a square matrix, got {a.nrows()}x{a.ncols()}", field="matrix")
    if b.nrows() != a.nrows():
        raise ExactArithmeticError(f"rhs: expected {a.nrows()} rows, got {b.nrows()}", field="rhs")
    try:
        x = a.solve(b)
    except ZeroDivisionError as err:
        raise ExactArithmeticError(
            f"matrix: exactly singular (rank {a.rank()} < {a.nrows()}), no unique solution", field="matrix"
        ) from err
    out = _from_fmpq_mat(x)
    return out[:, 0] if vector else out


def inverse(matrix: Any) -> np.ndarray:
    """The exact inverse of a square nonsingular ``matrix``."""
    m = _fmpq_mat(matrix, "matrix")
    if m.nrows() != m.ncols():
        raise ExactArithmeticError(f"matrix: expected a square matrix, got {m.nrows()}x{m.ncols()}", field="matrix")
    try:
        return _from_fmpq_mat(m.inv())
    except ZeroDivisionError as err:
        raise ExactArithmeticError(f"matrix: exactly singular (rank {m.rank()})", field="matrix") from err


def nullspace(matrix: Any) -> np.ndarray:
    """An exact basis of ``ker A`` as the columns of an ``n x (n - rank A)`` Fraction array.

    Read off the reduced row echelon form: one basis vector per free column.
    """
    m = _fmpq_mat(matrix, "matrix")
    n = m.ncols()
    if m.nrows() == 0:
        out = np.empty((n, n), dtype=object)
        for i in range(n):
            for j in range(n):
                out[i, j] = Fraction(int(i == j))
        return out
    reduced, r = m.rref()
    reduced_f = _from_fmpq_mat(reduced)
    pivots: list[int] = []
    for i in range(int(r)):
        row = reduced_f[i]
        pivots.append(next(j for j in range(n) if row[j] != 0))
    free = [j for j in range(n) if j not in pivots]
    basis = np.empty((n, len(free)), dtype=object)
    basis[:, :] = Fraction(0)
    for k, j in enumerate(free):
        basis[j, k] = Fraction(1)
        for i, p in enumerate(pivots):
            basis[p, k] = -reduced_f[i, j]
    return basis


def is_positive_definite(matrix: Any) -> bool:
    """Whether the symmetric ``matrix`` is positive definite, decided exactly.

    Symmetric Gaussian elimination without pivoting (``A = L D L^T``): ``A`` is positive
    definite iff every pivot is positive (Sylvester's criterion). A non-symmetric input raises.
    """
    a = to_fractions(matrix, name="matrix")
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ExactArithmeticError(f"matrix: expected a square matrix, got shape {a.shape}", field="matrix")
    n = a.shape[0]
    if any(a[i, j] != a[j, i] for i in range(n) for j in range(i)):
        raise ExactArithmeticError("matrix: expected a symmetric matrix (exactly)", field="matrix")
    work = a.copy()
    for k in range(n):
        pivot = work[k, k]
        if pivot <= 0:
            return False
        for i in range(k + 1, n):
            factor = work[i, k] / pivot
            if factor:
                work[i, k:] = work[i, k:] - factor * work[k, k:]
    return True


def polyval(coefficients: Sequence[Any], x: Any) -> Any:
    """``p(x)`` by Horner's rule, coefficients highest degree first (as :func:`numpy.polyval`).

    Exact when ``x`` is a Fraction (or converts to one); ``x`` may also be an ``arb``/``acb``
    ball, in which case the result is an enclosure.
    """
    coeffs = [to_fraction(c, name=f"coefficients[{i}]") for i, c in enumerate(coefficients)]
    if not coeffs:
        raise ExactArithmeticError("coefficients: expected at least one coefficient", field="coefficients")
    if _is_ball(x):
        from flint import fmpq

        value = x * 0
        for c in coeffs:
            value = value * x + fmpq(c.numerator, c.denominator)
        return value
    xf = to_fraction(x, name="x")
    value = Fraction(0)
    for c in coeffs:
        value = value * xf + c
    return value


def rational_eval(numerator: Sequence[Any], denominator: Sequence[Any], x: Any) -> Any:
    """``N(x) / D(x)`` exactly (or as a ball for a ball ``x``); ``D(x) = 0`` raises."""
    den = polyval(denominator, x)
    if _is_ball(den):
        if den.contains(0):
            raise ExactArithmeticError(f"denominator: its enclosure {den} at x contains 0", field="denominator")
    elif den == 0:
        raise ExactArithmeticError(f"denominator: D(x) = 0 at x = {x}", field="denominator")
    return polyval(numerator, x) / den


def compare(lhs: Any, rhs: Any, sense: Sense) -> bool | None:
    """Whether ``lhs (sense) rhs`` holds, decided exactly: ``True``/``False``, or ``None`` when
    a ball comparison straddles (never a guess)."""
    if _is_ball(lhs) or _is_ball(rhs):
        diff = ball(lhs) - ball(rhs)
        sign = _ball_sign(diff)
        if sign is None:
            return None
        return {"<=": sign <= 0, ">=": sign >= 0, "==": sign == 0}[sense]
    left, right = to_fraction(lhs, name="lhs"), to_fraction(rhs, name="rhs")
    if sense == "<=":
        return left <= right
    if sense == ">=":
        return left >= right
    if sense == "==":
        return left == right
    raise ValueError(f"sense={sense!r}: expected '<=', '>=' or '=='")


def recheck_violation(
    compute: Callable[[], tuple[Any, Any]],
    *,
    sense: Sense = "<=",
) -> Callable[[], tuple[bool | None, Rigor]]:
    """A ``recheck`` for :func:`certificates.decide` built from an exact computation.

    ``compute()`` returns ``(measured, bound)`` recomputed exactly: as Fractions (or numbers
    converted exactly by :func:`to_fraction`) or as ``arb`` balls. The recheck confirms the
    violation when ``measured (sense) bound`` is exactly false, reports "not confirmed" when
    it is exactly true, and "could not recheck" (``None``) when a ball straddles or the exact
    computation itself fails (:class:`ExactArithmeticError`, e.g. an exactly singular system).
    """

    def recheck() -> tuple[bool | None, Rigor]:
        try:
            measured, bound = compute()
            holds = compare(measured, bound, sense)
        except ExactArithmeticError:
            return None, Rigor.EXACT
        return (None if holds is None else not holds), Rigor.EXACT

    return recheck


# --------------------------------------------------------------------------- balls


def _is_ball(value: Any) -> bool:
    from flint import acb, arb

    return isinstance(value, (arb, acb))


def ball(value: Any) -> Any:
    """An ``arb`` enclosing ``value``: exact for a float or integer, the rounding of a
    Fraction or decimal string enclosed at the current working precision."""
    from flint import arb, fmpq

    if _is_ball(value):
        return value
    if isinstance(value, str):
        f = to_fraction(value)
        return arb(fmpq(f.numerator, f.denominator))
    if isinstance(value, Fraction):
        return arb(fmpq(value.numerator, value.denominator))
    f = to_fraction(value)
    if f.denominator & (f.denominator - 1) == 0:  # dyadic: a float, exactly representable
        return arb(float(value)) if not isinstance(value, numbers.Integral) else arb(int(value))
    return arb(fmpq(f.numerator, f.denominator))


def ball_matrix(matrix: Any) -> Any:
    """An ``arb_mat`` whose entries are the exact values of ``matrix`` (floats are exact)."""
    from flint import arb_mat

    a = np.asarray(matrix, dtype=object)
    if a.ndim != 2:
        raise ExactArithmeticError(f"matrix: expected a 2-D matrix, got shape {a.shape}", field="matrix")
    return arb_mat([[ball(a[i, j]) for j in range(a.shape[1])] for i in range(a.shape[0])])


def _ball_sign(value: Any) -> int | None:
    if value.is_zero():
        return 0
    if value > 0:
        return 1
    if value < 0:
        return -1
    return None


def certified_sign(
    expression: Callable[[], Any],
    *,
    precisions_bits: Iterable[int] = PRECISIONS_BITS,
) -> int | None:
    """The sign (+1, -1, or 0 when the value is exactly zero) of the real ``expression()``,
    re-evaluated at each working precision in turn until its enclosure excludes zero.

    ``expression`` builds its value from balls (:func:`ball`, ``flint.arb`` functions) inside
    the call, so that it is recomputed at each precision. ``None``: undecided even at the
    highest precision (the value may be zero, or the inputs are themselves too wide).
    """
    import flint

    for bits in precisions_bits:
        with flint.ctx.workprec(int(bits)):
            value = expression()
            if _is_ball(value) and not isinstance(value, flint.arb):
                raise ExactArithmeticError(f"expression: expected a real ball, got {value}", field="expression")
            sign = _ball_sign(ball(value))
        if sign is not None:
            return sign
    return None


def freq_response(
    numerator: Sequence[Any],
    denominator: Sequence[Any],
    omega_rad_s: Any,
    *,
    delay_s: Any = 0.0,
) -> Any:
    """An ``acb`` enclosure of ``N(j w) / D(j w) * e^{-j w dt}`` (coefficients highest degree
    first, as python-control's ``TransferFunction.num/den``), with the delay kept exact."""
    from flint import acb

    w = ball(omega_rad_s)
    dt = ball(delay_s)
    jw = acb(0, w)
    value = rational_eval(numerator, denominator, jw)
    if not dt.is_zero():
        value = value * acb(0, -w * dt).exp()
    return value


def magnitude(value: Any) -> Any:
    """An ``arb`` enclosure of ``|z|`` for a ball ``z`` (e.g. from :func:`freq_response`)."""
    from flint import acb

    return abs(acb(value))


def phase_rad(value: Any) -> Any:
    """An ``arb`` enclosure of the principal argument of ``z`` in ``(-pi, pi]``.

    Near the negative real axis the enclosure may straddle the branch cut (it is then wide);
    compare the phase of the delay-free part and add ``-w dt`` separately when that matters.
    """
    from flint import acb

    return acb(value).arg()


def eigvalsh(matrix: Any, *, precisions_bits: Iterable[int] = PRECISIONS_BITS) -> list[Any]:
    """Certified enclosures (``arb``) of the eigenvalues of the symmetric ``matrix``, ascending
    by midpoint. Clustered eigenvalues come back as overlapping (wider) balls, never wrong ones.
    """
    import flint

    a = np.asarray(matrix, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ExactArithmeticError(f"matrix: expected a square matrix, got shape {a.shape}", field="matrix")
    if not np.array_equal(a, a.T):
        raise ExactArithmeticError("matrix: expected a symmetric matrix (exactly)", field="matrix")
    if a.shape[0] == 0:
        return []
    bits_tried = [int(b) for b in precisions_bits]
    for bits in bits_tried:
        with flint.ctx.workprec(bits):
            m = flint.acb_mat(ball_matrix(a))
            try:
                values = m.eig()
            except ValueError:
                try:
                    values = m.eig(multiple=True)
                except ValueError:
                    continue
            reals = [v.real for v in values]
        if all(r.is_finite() for r in reals):
            return sorted(reals, key=lambda r: float(r.mid()))
    # Clusters FLINT's eigensolver cannot separate (e.g. exactly repeated eigenvalues): the roots
    # of the exact characteristic polynomial, isolated with their multiplicities, are certain.
    if a.shape[0] <= _CHARPOLY_MAX_N:
        with flint.ctx.workprec(max(bits_tried)):
            roots = _fmpq_mat(a, "matrix").charpoly().complex_roots()
            reals = [root.real for root, multiplicity in roots for _ in range(int(multiplicity))]
        return sorted(reals, key=lambda r: float(r.mid()))
    raise ExactArithmeticError(
        f"matrix: could not enclose the eigenvalues at up to {max(bits_tried)} bits", field="matrix"
    )
