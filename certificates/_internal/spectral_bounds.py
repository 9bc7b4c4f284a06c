"""Certified enclosures of the extreme eigenvalues of a sparse symmetric matrix (or pencil).

For a symmetric ``A`` (``n x n``, sparse) and optionally a symmetric positive definite ``B``,
:func:`eigenvalue_bounds` returns an interval ``[lo, hi]`` that provably contains
``lambda_max`` (or ``lambda_min``) of the pencil ``A v = lambda B v`` (``B = I`` when omitted):

* a Ritz estimate ``theta`` from Lanczos (:func:`scipy.sparse.linalg.eigsh`; shift-invert for
  ``lambda_min``);
* the **inner** end is the Rayleigh quotient ``v'Av / v'Bv`` of the Ritz vector, which lies in
  ``[lambda_min, lambda_max]`` for every ``v != 0`` (Courant-Fischer), computed with a bound on
  its rounding error (Higham, *Accuracy and Stability*, Sec. 3.1: ``|fl(x'y) - x'y| <= gamma_k
  |x|'|y|``, ``gamma_k = k u / (1 - k u)``, ``u = 2^-53``);
* the **outer** end is a shift ``sigma`` at which :func:`certify_positive_definite` proves
  ``sigma B - A > 0`` (then ``lambda_max < sigma``) or ``A - sigma B > 0`` (then
  ``lambda_min > sigma``).

What :func:`certify_positive_definite` proves. Let ``S = A - sigma B`` (exact, on the exact
float entries of the factors). It forms ``S~ = fl(A - sigma B - delta I)`` with a margin
``delta > 0``, factors ``P S~ P' = L D L'`` (CHOLMOD from scikit-sparse when installed, else
QDLDL, else dense LAPACK for small ``n``), and trusts nothing of the factorization but its output:
it checks that every pivot ``D_ii`` (or ``L_ii`` of an ``LL'``) is positive and finite, then
bounds the residual ``R = P S~ P' - L D L'`` *a posteriori* (computed in floating point, plus
``gamma_{c+2} (|L| D |L'| + |S~|)`` for the rounding of that computation, ``c`` the largest row
count of ``L``), and the formation error ``E = S - delta I - S~`` (``gamma_3 (|A~| + |sigma||B~| +
delta I)`` plus the error of forming ``A~`` and ``B~`` from their factors, see
:class:`SparseOperator`). Every matrix 2-norm is bounded by ``sqrt(||.||_1 ||.||_inf)`` of an
entrywise nonnegative majorant, evaluated with inflated sums. Then

    ``S = P'(L D L')P + P'R P + E + delta I >= (delta - ||R||_2 - ||E||_2) I``  (L D L' >= 0),

so ``delta > ||R||_2 + ||E||_2`` proves ``S`` positive definite. This is the a-posteriori form
of the Demmel/Rump criterion for Cholesky success (Rump, "Verification of positive
definiteness", BIT 46 (2006)): the shift covers the floating-point error of the factorization,
here measured on the computed factor rather than bounded a priori, so it holds for any
algorithm (supernodal, LDL', blocked) the backend used. A zero or negative pivot (an indefinite
matrix: QDLDL does not raise on one, CHOLMOD does) means "not proved", never "proved".

Rounding of the last few operations of the bound itself (sums of nonnegative numbers) is
covered by inflating each by ``1/(1 - gamma_N)``; underflow is ignored (entries are far above
``2^-1022`` in every use here). Nothing here reads a backend's status as proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from certificates.errors import ClaimInputError

__all__ = ["PDTest", "SparseOperator", "SpectralBound", "certify_positive_definite", "eigenvalue_bounds", "gamma"]

_U = 2.0**-53
#: Below this side the Ritz pair comes from dense ``eigh`` (Lanczos needs ``k < n``); the
#: certification is the same sparse factorization test either way.
DENSE_RITZ_MAX = 64


def gamma(k: float) -> float:
    """``gamma_k = k u / (1 - k u)`` with ``u = 2^-53`` (Higham's rounding constant)."""
    k = float(k)
    if k * _U >= 0.5:
        return math.inf
    return k * _U / (1.0 - k * _U)


def _up(x: float, k: float) -> float:
    """``x`` (a sum of ``k`` nonnegative terms computed in floating point) inflated to an upper bound."""
    g = gamma(k + 2)
    return float(x) / (1.0 - g) if g < 1 else math.inf


def _norm2_majorant(N: sp.sparray, *, symmetric: bool = False) -> float:
    """An upper bound on ``||N||_2`` for an entrywise nonnegative sparse ``N``: ``sqrt(||N||_1 ||N||_inf)``."""
    N = sp.csr_array(N)
    if N.nnz == 0:
        return 0.0
    n_terms = max(N.shape)
    rows = _up(float(np.max(N.sum(axis=1))), n_terms)
    if symmetric:
        return rows
    cols = _up(float(np.max(N.sum(axis=0))), n_terms)
    return math.sqrt(rows * cols) * (1 + 4 * _U)


def _max_row_nnz(M: sp.sparray) -> int:
    M = sp.csr_array(M)
    return int(np.max(np.diff(M.indptr))) if M.shape[0] else 0


@dataclass(frozen=True, eq=False)
class SparseOperator:
    """A symmetric matrix given exactly as a sum of products of sparse factors,
    ``A = sum_t F_t1 F_t2 ... F_tk`` (e.g. ``Y'WY + N'N``), on the exact float entries of the factors.

    :attr:`formed` is the floating-point product, made exactly symmetric by mirroring its upper
    triangle; :attr:`formation_error` bounds ``||formed - A||_2``: each product of ``k`` factors
    errs entrywise by at most ``gamma_K |F_1| ... |F_k|`` with ``K`` the summed inner-product
    lengths (Higham Sec. 3.5), the sum of ``T`` terms by ``gamma_T`` of their absolute sum, and
    mirroring at most doubles the 2-norm bound.

    Attributes:
        terms: the products, each a tuple of sparse (or dense) factors.
    """

    terms: tuple[tuple[Any, ...], ...]

    def __post_init__(self) -> None:
        if not self.terms or any(not t for t in self.terms):
            raise ClaimInputError("terms: expected at least one non-empty product of factors", field="terms")

    @cached_property
    def _formed_and_error(self) -> tuple[sp.csr_array, float]:
        total, err, abs_sum = None, 0.0, 0.0
        for term in self.terms:
            factors = [sp.csr_array(F, dtype=float) for F in term]
            prod = factors[0]
            K = 0
            for F in factors[1:]:
                K += max(_max_row_nnz(prod), 1)
                prod = sp.csr_array(prod @ F)
            ones = np.ones(factors[-1].shape[1])
            onesl = np.ones(factors[0].shape[0])
            row, col = ones, onesl
            for F in reversed(factors):
                row = abs(F) @ row
            for F in factors:
                col = abs(F).T @ col
            n_terms = sum(F.shape[1] for F in factors)
            majorant = math.sqrt(_up(float(row.max(initial=0.0)), n_terms) * _up(float(col.max(initial=0.0)), n_terms))
            err += gamma(K) * majorant
            abs_sum += _norm2_majorant(abs(prod))
            total = prod if total is None else sp.csr_array(total + prod)
        err += gamma(len(self.terms)) * abs_sum
        upper = sp.triu(total, format="csr")
        sym = sp.csr_array(upper + sp.triu(total, k=1, format="csr").T)
        return sym, 2.0 * err * (1 + 8 * _U)

    @property
    def formed(self) -> sp.csr_array:
        """The floating-point matrix (exactly symmetric)."""
        return self._formed_and_error[0]

    @property
    def formation_error(self) -> float:
        """An upper bound on ``||formed - A||_2``."""
        return self._formed_and_error[1]


def _as_exact(A: Any, name: str) -> tuple[sp.csr_array, float]:
    """``(matrix, formation error bound)`` for a SparseOperator or an exactly symmetric matrix."""
    if isinstance(A, SparseOperator):
        return A.formed, A.formation_error
    try:
        M = sp.csr_array(A, dtype=float)
    except (TypeError, ValueError) as err:
        raise ClaimInputError(f"{name}: expected a sparse or dense matrix ({err})", field=name) from None
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ClaimInputError(f"{name}: expected a square matrix, got shape {M.shape}", field=name)
    if M.nnz and not np.all(np.isfinite(M.data)):
        raise ClaimInputError(f"{name}: has NaN or infinite entries", field=name)
    if (M != M.T).nnz:
        raise ClaimInputError(f"{name}: not exactly symmetric", field=name)
    return M, 0.0


@dataclass(frozen=True)
class PDTest:
    """The outcome of :func:`certify_positive_definite`.

    Attributes:
        proved: whether ``A - shift B`` is proved positive definite.
        delta: the identity margin subtracted before factoring.
        error_bound: the bound on ``||R||_2 + ||E||_2`` that ``delta`` had to exceed (``inf``
            when the factorization failed).
        backend: ``"cholmod"``, ``"qdldl"`` or ``"lapack"``.
        reason: why it was not proved (empty when proved).
    """

    proved: bool
    delta: float
    error_bound: float
    backend: str
    reason: str = ""


def _factor(S: sp.csc_array) -> tuple[sp.csc_array, np.ndarray, np.ndarray, str] | str:
    """``(L, d, p, backend)`` with ``S[p][:, p] ~ L diag(d) L'`` (``L`` unit or not), or a reason string."""
    n = S.shape[0]
    try:
        from sksparse.cholmod import CholmodError, cholesky
    except ImportError:  # pragma: no cover - exercised where scikit-sparse is absent
        cholesky = None
    if cholesky is not None:
        import warnings

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                F = cholesky(sp.csc_matrix(S), mode="simplicial")
            L, D = F.L_D()
            return sp.csc_array(L), np.asarray(D.diagonal(), dtype=float), np.asarray(F.P()), "cholmod"
        except (CholmodError, Warning) as err:
            return f"CHOLMOD: {type(err).__name__}: not positive definite to working precision"
    try:
        import qdldl

        Lq, d, p = qdldl.Solver(S).factors()
        L = sp.csc_array(Lq) + sp.eye_array(n, format="csc")
        return sp.csc_array(L), np.asarray(d, dtype=float), np.asarray(p), "qdldl"
    except ImportError:  # pragma: no cover
        pass
    except RuntimeError as err:
        return f"QDLDL: {err}"
    if n <= 2000:  # pragma: no cover - only without both sparse factorizations
        import scipy.linalg as sla

        try:
            Ld = sla.cholesky(S.toarray(), lower=True)
        except sla.LinAlgError as err:
            return f"LAPACK: {err}"
        return sp.csc_array(Ld), np.ones(n), np.arange(n), "lapack"
    return "no sparse positive-definiteness test available (install scikit-sparse or qdldl)"  # pragma: no cover


def certify_positive_definite(A: Any, *, shift: float = 0.0, B: Any = None, sign: int = 1) -> PDTest:
    """Prove ``sign (A - shift B)`` positive definite (``B = I`` when omitted), or say why not.

    See the module docstring for exactly what is proved: a success is a proof, on the exact
    float entries of ``A`` and ``B`` (or of their factors, :class:`SparseOperator`), that the
    smallest eigenvalue of ``sign (A - shift B)`` is positive; a failure proves nothing.

    Args:
        A: symmetric matrix (exactly symmetric sparse/dense array) or :class:`SparseOperator`.
        shift: ``sigma``.
        B: symmetric matrix or :class:`SparseOperator`, ``None`` for the identity.
        sign: ``1`` to test ``A - sigma B``, ``-1`` to test ``sigma B - A``.
    """
    if sign not in (1, -1):
        raise ClaimInputError(f"sign={sign!r}: expected 1 or -1", field="sign")
    if not math.isfinite(float(shift)):
        raise ClaimInputError(f"shift={shift!r}: expected a finite number", field="shift")
    Af, eA = _as_exact(A, "A")
    n = Af.shape[0]
    if B is None:
        Bf, eB = sp.eye_array(n, format="csr"), 0.0
    else:
        Bf, eB = _as_exact(B, "B")
        if Bf.shape != Af.shape:
            raise ClaimInputError(f"B: expected shape {Af.shape}, got {Bf.shape}", field="B")
    if n == 0:
        return PDTest(True, 0.0, 0.0, "empty")
    sigma = float(shift)
    base = sp.csr_array(sign * (Af - sigma * Bf)) if sigma != 0 else sp.csr_array(sign * Af)
    scale = _norm2_majorant(abs(Af), symmetric=True) + abs(sigma) * _norm2_majorant(abs(Bf), symmetric=True)
    delta = max(1e-13 * scale, 1e-300)
    backend = "none"
    for _ in range(3):
        S = sp.csc_array(base - delta * sp.eye_array(n, format="csr"))
        S.sum_duplicates()
        # formation: A~ - sigma B~ - delta I in floating point, plus the error of A~ and B~
        e_form = (gamma(3) * (scale + delta) + eA + abs(sigma) * eB) * (1 + 8 * _U)
        out = _factor(S)
        if isinstance(out, str):
            return PDTest(False, delta, math.inf, backend, out)
        L, d, p, backend = out
        if not (np.all(np.isfinite(d)) and np.all(d > 0) and np.all(np.isfinite(L.data))):
            return PDTest(False, delta, math.inf, backend, "a zero, negative or non-finite pivot")
        Sp = sp.csc_array(S[p][:, p])
        absL = abs(L)
        LD = L @ sp.diags_array(d)
        R = sp.csr_array(Sp - LD @ L.T)
        c = _max_row_nnz(L)
        # |L| D |L'| row sums, through vectors (nonnegative)
        ldl_rows = _up(float(np.max(absL @ (d * (absL.T @ np.ones(n))))), 2 * n + 2)  # column counts <= n
        s_rows = _norm2_majorant(abs(Sp), symmetric=True)
        r_bound = (_norm2_majorant(abs(R)) + gamma(c + 2) * (ldl_rows + s_rows)) * (1 + 8 * _U)
        total = r_bound + e_form
        if delta > total:
            return PDTest(True, delta, total, backend)
        delta = 4.0 * total
    return PDTest(False, delta, total, backend, f"the residual bound {total:.3g} exceeds every margin tried")


@dataclass(frozen=True)
class SpectralBound:
    """A certified enclosure of one extreme eigenvalue (see :func:`eigenvalue_bounds`).

    Attributes:
        lo, hi: the interval; when ``certified`` it provably contains the eigenvalue.
        which: ``"max"`` or ``"min"``.
        ritz: the Lanczos (Ritz) estimate.
        method: how it was obtained, in words.
        certified: whether both ends are proved (otherwise the outer end is ``+-inf``).
        iterations: Lanczos matrix-vector products (operator applications).
        vector: the Ritz vector (unit ``B``-norm), for witnesses.
        pd_test: the positive-definiteness test that gave the outer end.
    """

    lo: float
    hi: float
    which: str
    ritz: float
    method: str
    certified: bool
    iterations: int
    vector: np.ndarray | None = field(default=None, repr=False)
    pd_test: PDTest | None = None

    @property
    def width(self) -> float:
        """``hi - lo``."""
        return self.hi - self.lo

    def contains(self, value: float) -> bool:
        """Whether ``lo <= value <= hi``."""
        return self.lo <= value <= self.hi


def _rayleigh_bounds(Af: sp.csr_array, eA: float, Bf: sp.csr_array | None, eB: float,
                     v: np.ndarray) -> tuple[float, float]:
    """A rigorous enclosure of the exact Rayleigh quotient ``v'Av / v'Bv`` (``B = I`` when ``None``)."""
    n = v.size
    av = np.abs(v)
    vv = _up(float(v @ v), n)

    def quad(M: sp.csr_array, e: float) -> tuple[float, float]:
        k = _max_row_nnz(M) + n
        val = float(v @ (M @ v))
        err = gamma(k) * _up(float(av @ (abs(M) @ av)), k) + e * vv
        err = err * (1 + 8 * _U) + 4 * _U * abs(val)
        return val - err, val + err

    a_lo, a_hi = quad(Af, eA)
    if Bf is None:
        vv_lo = float(v @ v) * (1 - gamma(n + 2))
        b_lo, b_hi = vv_lo, vv
    else:
        b_lo, b_hi = quad(Bf, eB)
    if b_lo <= 0:
        return -math.inf, math.inf
    lo = a_lo / b_hi if a_lo >= 0 else a_lo / b_lo
    hi = a_hi / b_lo if a_hi >= 0 else a_hi / b_hi
    return float(np.nextafter(lo, -math.inf)) - 2 * _U * abs(lo), float(np.nextafter(hi, math.inf)) + 2 * _U * abs(hi)


class _Counter:
    def __init__(self, f: Any) -> None:
        self.f, self.calls = f, 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self.calls += 1
        return self.f(x)


def _ritz(Af: sp.csr_array, Bf: sp.csr_array | None, which: str, rtol: float,
          maxiter: int | None) -> tuple[float, np.ndarray, int, str]:
    """Ritz value and vector of the extreme eigenvalue of the pencil ``(A, B)``."""
    n = Af.shape[0]
    if n <= DENSE_RITZ_MAX:
        import scipy.linalg as sla

        vals, vecs = sla.eigh(Af.toarray(), None if Bf is None else Bf.toarray())
        k = -1 if which == "max" else 0
        return float(vals[k]), vecs[:, k], 1, "dense eigh (Ritz pair)"
    Bop = None
    Binv = None
    if Bf is not None:
        import qdldl

        fac = qdldl.Solver(sp.csc_array(Bf))
        Bop = Bf
        Binv = spla.LinearOperator((n, n), matvec=fac.solve, dtype=float)
    count = _Counter(lambda x: Af @ x)
    Aop = spla.LinearOperator((n, n), matvec=count, dtype=float)
    v0 = np.random.default_rng(0).standard_normal(n)
    if which == "max":
        vals, vecs = spla.eigsh(Aop, k=1, M=Bop, Minv=Binv, which="LA", tol=rtol, v0=v0, maxiter=maxiter)
        return float(vals[0]), vecs[:, 0], count.calls, "Lanczos (eigsh, largest algebraic)"
    # lambda_min: shift-invert below the spectrum when A - s B is positive definite there.
    scale = _norm2_majorant(abs(Af), symmetric=True)
    s0 = -1e-3 * max(scale, 1e-300)
    shifted = sp.csc_array(Af - s0 * (sp.eye_array(n) if Bf is None else Bf))
    try:
        import qdldl

        fac = qdldl.Solver(shifted)
        _, d, _ = fac.factors()
        ok = bool(np.all(d > 0))
    except RuntimeError:
        ok = False
    if ok:
        solves = _Counter(fac.solve)
        OPinv = spla.LinearOperator((n, n), matvec=solves, dtype=float)
        vals, vecs = spla.eigsh(Aop, k=1, M=Bop, sigma=s0, OPinv=OPinv, which="LM", tol=rtol, v0=v0,
                                maxiter=maxiter)
        return float(vals[0]), vecs[:, 0], solves.calls, "shift-invert Lanczos (eigsh, sigma below the spectrum)"
    vals, vecs = spla.eigsh(Aop, k=1, M=Bop, Minv=Binv, which="SA", tol=rtol, v0=v0, maxiter=maxiter)
    return float(vals[0]), vecs[:, 0], count.calls, "Lanczos (eigsh, smallest algebraic)"


def eigenvalue_bounds(A: Any, *, B: Any = None, which: str = "max", rtol: float = 1e-9,
                      maxiter: int | None = None, tries: int = 8) -> SpectralBound:
    """A certified interval ``[lo, hi]`` for ``lambda_max`` (or ``lambda_min``) of ``A v = lambda B v``.

    ``A`` symmetric (an exactly symmetric sparse/dense matrix, or a :class:`SparseOperator`),
    ``B`` symmetric positive definite (checked: its definiteness is proved first) or ``None``
    for the identity. The inner end is the rigorously rounded Rayleigh quotient of the Ritz vector,
    the outer end the Ritz value moved out by ``4 rtol 10^j max(1, |theta|)`` (``j = 0 .. tries-1``)
    until :func:`certify_positive_definite` proves it. When no shift is proved (Lanczos missed the
    extreme eigenvalue, or the factorization is too inaccurate) the result has ``certified=False``
    and an infinite outer end: it is never a wrong certified interval.

    Args:
        A: the matrix.
        B: the positive definite right-hand matrix, or ``None``.
        which: ``"max"`` or ``"min"``.
        rtol: Lanczos' relative tolerance (and the first relative gap tried).
        maxiter: Lanczos iterations cap (``None``: scipy's default).
        tries: how many widening gaps to try.
    """
    if which not in ("max", "min"):
        raise ClaimInputError(f"which={which!r}: expected 'max' or 'min'", field="which")
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
        raise ClaimInputError(f"rtol={rtol!r}: expected a number in (0, 1)", field="rtol")
    Af, eA = _as_exact(A, "A")
    Bf, eB = (None, 0.0) if B is None else _as_exact(B, "B")
    n = Af.shape[0]
    if n == 0:
        raise ClaimInputError("A: empty matrix has no eigenvalues", field="A")
    if Bf is not None:
        if Bf.shape != Af.shape:
            raise ClaimInputError(f"B: expected shape {Af.shape}, got {Bf.shape}", field="B")
        bt = certify_positive_definite(B)
        if not bt.proved:
            raise ClaimInputError(f"B: not proved positive definite ({bt.reason})", field="B")
    try:
        theta, v, iters, method = _ritz(Af, Bf, which, rtol, maxiter)
    except (spla.ArpackNoConvergence, spla.ArpackError, RuntimeError) as err:
        inf = math.inf
        return SpectralBound(-inf, inf, which, math.nan, f"Lanczos failed ({type(err).__name__})", False, 0)
    r_lo, r_hi = _rayleigh_bounds(Af, eA, Bf, eB, v)
    sign = -1 if which == "max" else 1
    last = None
    for j in range(tries):
        gap = 4.0 * rtol * 10.0**j * max(1.0, abs(theta))
        sigma = theta + gap if which == "max" else theta - gap
        test = certify_positive_definite(A, shift=sigma, B=B, sign=sign)
        last = test
        if test.proved:
            label = (f"{method} + certified {test.backend} factorization bound (sigma B - A > 0 at sigma = {sigma:.9g})"
                     if which == "max" else
                     f"{method} + certified {test.backend} factorization bound (A - sigma B > 0 at sigma = {sigma:.9g})")
            lo, hi = (r_lo, sigma) if which == "max" else (sigma, r_hi)
            return SpectralBound(min(lo, hi), max(lo, hi), which, theta, label, True, iters, v, test)
    lo, hi = (r_lo, math.inf) if which == "max" else (-math.inf, r_hi)
    return SpectralBound(lo, hi, which, theta, f"{method}; outer end not certified ({last.reason if last else ''})",
                         False, iters, v, last)
