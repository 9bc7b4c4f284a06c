"""Positive semidefiniteness of ``P`` decided for any ``n``, with a certificate either way.

The decision is made at the tolerance ``tau = PSD_TOLERANCE * max|P_ij|`` (scale-invariant):

* **accepted** only with a certified lower bound ``lambda_min(P) >= -tau``;
* **refused** only with a certified witness: a direction ``d`` whose Rayleigh quotient, with
  its floating-point error bound added, is below ``-tau / 4`` (so ``lambda_min(P) < -tau/4``).

A matrix whose smallest eigenvalue lies in ``[-tau, -tau/4]`` may go either way.

Routes, cheapest first (each is exact or carries a rounding-error bound):

1. diagonal ``P``: ``lambda_min = min P_ii``, exactly;
2. a negative diagonal entry or a 2x2 principal submatrix with a negative eigenvalue: a
   witness (eigenvalue interlacing);
3. Gershgorin: ``lambda_min >= min_i (P_ii - sum_{j != i} |P_ij|)`` (graph Laplacians and
   every diagonally dominant ``P`` stop here, in O(nnz));
4. a Cholesky / LDL' factorization of ``B = P + (tau/2) I`` without pivoting: dense LAPACK
   ``potrf`` for small or dense ``P``, sparse QDLDL (AMD ordering) otherwise. Its computed
   factors satisfy ``B + E = L D L'`` with ``|E| <= gamma_{c+1} |L| D |L'|`` (Higham, *Accuracy
   and Stability of Numerical Algorithms*, 2nd ed., Thm 10.3; ``c`` the longest inner
   product), so ``||E||_2 <= gamma_{c+1} || |L| D |L'| 1 ||_inf``; all pivots positive then
   proves ``lambda_min(P) >= -tau/2 - ||E||_2`` (Sylvester's law of inertia). A non-positive
   pivot ``d_j`` gives the witness ``v = L^-T e_j`` (``v'Bv = d_j``), re-checked on ``P``.
5. when the factor would be too large (``FILL_BUDGET``), or the factorization's witness does
   not survive the re-check: Lanczos (``eigsh``) for a witness; without one the matrix is
   accepted as *not certified* (``Convexity.certified is False``), which is recorded, never
   silent.

A caller that built ``P = Q + K K'`` may pass the two parts (:func:`gram_convexity`, the
``psd_factors`` of :class:`solvers.QP`): ``lambda_min(P) >= lambda_min(Q) - ||P - Q - K K'||_2``
(Weyl's inequality, ``K K'`` being PSD), with ``Q`` decided by the routes above (a diagonal ``Q``
by route 1) and the difference recomputed from the three matrices, its rounding bounded. No
factorization of ``P``: the consensus Hessian ``W + B1 B1'`` of a 1e5-edge scene fails
Gershgorin, its RCM envelope exceeds ``FILL_BUDGET``, and route 5's Lanczos took 5 s. A
decomposition that does not certify (a wrong ``K``, a ``Q`` that is not PSD) decides nothing:
the routes above then decide ``P`` itself.

Positive definiteness (``lambda_min > 0``, certified) is decided on demand the same way on
``P - s I`` (:func:`positive_definiteness`): a strictly convex QP cannot be unbounded below,
so a DUAL_INFEASIBLE claim on it is refused without looking at the certificate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["Convexity", "NotPSD", "check_convexity", "gram_convexity", "positive_definiteness"]

#: ``tau / max|P_ij|``: the relative tolerance of the decision.
PSD_TOLERANCE = 1e-9
#: Dense LAPACK Cholesky up to this ``n`` when ``P`` is dense enough (density >= 5 %) ...
DENSE_MAX_N = 3000
#: ... and always below this ``n`` (a 300 x 300 potrf costs less than QDLDL's setup).
DENSE_ALWAYS_N = 300
#: Sparse LDL' only when an upper bound on nnz(L) (the envelope after reverse Cuthill-McKee)
#: stays below this many entries (80 MB of factor); above it, route 5.
FILL_BUDGET = 10_000_000

#: Work bound of the Lanczos witness search of route 5 (products with P).
LANCZOS_MATVECS = 1500

_U = np.finfo(float).eps / 2  # unit roundoff


def _gamma(k: int) -> float:
    """Higham's ``gamma_k = k u / (1 - k u)``."""
    return k * _U / (1.0 - k * _U)


@dataclass(frozen=True)
class Convexity:
    """How ``P`` was found positive semidefinite.

    Attributes:
        method: ``"diagonal"``, ``"gershgorin"``, ``"cholesky"`` (dense), ``"ldl"`` (sparse
            QDLDL), ``"gram"`` (a given ``P = Q + K K'``), ``"eigh"`` or ``"lanczos"``
            (fallbacks).
        lambda_min_lower: certified lower bound on the smallest eigenvalue of ``P`` (``None``
            when not certified).
        tolerance: ``tau``, the absolute tolerance of the decision.
        certified: whether ``lambda_min_lower`` is a rigorous bound (rounding errors included).
        note: how the fallback decided, when one was used.
    """

    method: str
    lambda_min_lower: float | None
    tolerance: float
    certified: bool
    note: str = ""


class NotPSD(Exception):
    """Internal: a certified witness that ``P`` is not PSD (``problem.py`` turns it into
    :class:`solvers.errors.NotConvexError`)."""

    def __init__(self, how: str, direction: np.ndarray, rayleigh_upper: float) -> None:
        super().__init__(how)
        self.how = how
        self.direction = direction
        self.rayleigh_upper = rayleigh_upper


def _scale(P: sp.csc_matrix) -> float:
    d = P.data  # max |P_ij| without a temporary |data|
    return float(max(d.max(), -d.min())) + 0.0 if d.size else 0.0


def rayleigh_upper(P: sp.csc_matrix, v: np.ndarray) -> float:
    """A rigorous upper bound on ``v'Pv / v'v`` from a floating-point evaluation."""
    v = np.asarray(v, dtype=float)
    absv = np.abs(v)
    num = float(v @ (P @ v))
    den = float(v @ v)
    if not (np.isfinite(num) and den > 0):
        return float("inf")
    k = int(np.diff(P.tocsr().indptr).max(initial=0)) + P.shape[0]
    err = _gamma(k + 2) * float(absv @ (abs(P) @ absv))
    upper = num + err
    # for a negative numerator the ratio grows with the denominator: take its upper bound
    return upper / (den * (1 + _gamma(P.shape[0] + 1))) if upper < 0 else upper / (
        den * (1 - _gamma(P.shape[0] + 1)))


def _witness(P: sp.csc_matrix, v: np.ndarray, tau: float, how: str) -> NotPSD | None:
    rho = rayleigh_upper(P, v)
    if rho < -tau / 4:
        nv = np.linalg.norm(v)
        return NotPSD(how, v / nv, rho)
    return None


def _diagonal_witness(P: sp.csc_matrix, diag: np.ndarray, tau: float) -> None:
    neg = np.flatnonzero(diag < -tau / 4)
    if neg.size:
        i = int(neg[np.argmin(diag[neg])])
        e = np.zeros(P.shape[0])
        e[i] = 1.0
        raise NotPSD(f"a negative diagonal entry P[{i},{i}] = {diag[i]:.6g}", e, float(diag[i]))


def _minor_witness(P: sp.csc_matrix, diag: np.ndarray, tau: float) -> None:
    coo = P.tocoo()
    off = coo.row < coo.col
    r, c, b = coo.row[off], coo.col[off], coo.data[off]
    if not r.size:
        return
    a, d = diag[r], diag[c]
    # smallest eigenvalue of [[a, b], [b, d]]: (a + d)/2 - hypot((a - d)/2, b)
    lam = (a + d) / 2 - np.hypot((a - d) / 2, b)
    k = int(np.argmin(lam))
    if lam[k] < -tau / 4:
        i, j = int(r[k]), int(c[k])
        # its eigenvector
        vec = np.array([b[k], lam[k] - a[k]]) if b[k] != 0 else np.array([1.0, 0.0])
        if not np.any(vec):
            vec = np.array([lam[k] - d[k], b[k]])
        v = np.zeros(P.shape[0])
        v[i], v[j] = vec
        found = _witness(P, v, tau,
                         f"the 2x2 principal minor at rows ({i}, {j}) negative: "
                         f"P[{i},{j}]^2 = {b[k] ** 2:.6g} > P[{i},{i}] P[{j},{j}] = {a[k] * d[k]:.6g}")
        if found is not None:
            raise found


def _gershgorin_lower(P: sp.csc_matrix, diag: np.ndarray) -> float:
    """Certified ``min_i (P_ii - sum_{j != i} |P_ij|)`` (rounding of the sums included)."""
    A = abs(P).tocsr()
    radius = np.asarray(A.sum(axis=1)).reshape(-1) - np.abs(diag)
    k = int(np.diff(A.indptr).max(initial=0))
    # |fl(row sum) - row sum| <= gamma_k * row sum, and once more for the subtraction
    err = _gamma(k + 2) * float((np.abs(diag) + np.abs(radius)).max(initial=0.0))
    return float((diag - np.maximum(radius, 0.0)).min(initial=np.inf)) - 2 * err


def _envelope(P: sp.csc_matrix) -> int:
    """nnz of the lower envelope of ``P`` after reverse Cuthill-McKee: a bound on nnz(L) for
    that ordering (the sparse factor's size, before we commit to computing it)."""
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    perm = reverse_cuthill_mckee(P.tocsr(), symmetric_mode=True)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    coo = P.tocoo()
    rows, cols = inv[coo.row], inv[coo.col]
    first = np.arange(P.shape[0])
    np.minimum.at(first, rows, cols)
    return int((np.arange(P.shape[0]) - first).sum())


def _dense_factor(P: sp.csc_matrix, shift: float, tau: float,
                  need: float | None = None) -> tuple[bool, float, np.ndarray | None]:
    """Cholesky of ``P + shift I``: ``(success, ||E|| bound, witness or None)``; the O(n) bound
    is returned when it is at most ``need`` (default ``tau / 2``, what the PSD test needs)."""
    import scipy.linalg.lapack as lapack

    n = P.shape[0]
    B = P.toarray()
    B[np.diag_indices(n)] += shift
    trace = float(np.trace(B))
    L, info = lapack.dpotrf(B, lower=1, clean=1, overwrite_a=1)
    if info == 0:
        # ||E||_2 <= gamma || |L||L'| ||_2 <= gamma ||L||_F^2, and ||L||_F^2 = trace(LL') =
        # trace(B + E) <= trace(B) / (1 - gamma) (|E_ii| <= gamma ||L_i||^2): O(n), enough
        # whenever n max|P_ij| is not too large; else the O(n^2) row sums of |L||L'| below
        g = _gamma(n + 2)
        bound = g * trace * (1 + _gamma(n + 1)) / (1 - g)
        if bound * (1 + _gamma(2 * n)) + _U * abs(shift) > (tau / 2 if need is None else need):
            absL = np.abs(L)
            bound = min(bound, g * float((absL @ (absL.T @ np.ones(n))).max(initial=0.0)))
        return True, bound * (1 + _gamma(2 * n)) + _U * abs(shift), None
    if info < 0:  # pragma: no cover - an argument error of ours
        raise RuntimeError(f"dpotrf: illegal argument {-info}")
    # leading block k-1 factorized, Schur complement at k is <= 0: v = [-B11^-1 b; 1; 0]
    k = info - 1
    v = np.zeros(n)
    v[k] = 1.0
    if k:
        import scipy.linalg as sl

        L11 = np.tril(L[:k, :k])
        Bfull = P.toarray()
        b = Bfull[:k, k]
        v[:k] = -sl.solve_triangular(L11.T, sl.solve_triangular(L11, b, lower=True), lower=False)
    return False, np.inf, v


def _sparse_factor(P: sp.csc_matrix, shift: float) -> tuple[bool, float, np.ndarray | None]:
    """QDLDL of ``P + shift I``: ``(all pivots > 0, ||E|| bound, witness or None)``."""
    import qdldl

    n = P.shape[0]
    B = (P + shift * sp.eye(n, format="csc")).tocsc()
    try:
        solver = qdldl.Solver(B)
    except RuntimeError:  # an exact zero pivot
        return False, np.inf, None
    L, d, perm = solver.factors()
    L = sp.csc_matrix(L)
    if np.all(d > 0):
        absL = abs(L)
        col = 1.0 + np.asarray(absL.sum(axis=0)).reshape(-1)  # |I + L|' 1
        w = d * col
        rows = w + absL @ w  # |I + L| D |I + L|' 1
        c = int(np.diff(L.tocsr().indptr).max(initial=0)) + 1
        bound = 2 * _gamma(c + 2) * float(rows.max(initial=0.0))
        return True, bound * (1 + _gamma(2 * c + 2)) + _U * abs(shift), None
    j = int(np.flatnonzero(d <= 0)[0])  # the first non-positive pivot in elimination order
    from scipy.sparse.linalg import spsolve_triangular

    U = (sp.eye(n, format="csr") + L.T.tocsr()).tocsr()
    e = np.zeros(n)
    e[j] = 1.0
    w = spsolve_triangular(U, e, lower=False, unit_diagonal=True)
    v = np.empty(n)
    v[perm] = w
    return False, np.inf, v


def _lanczos(P: sp.csc_matrix, tau: float) -> tuple[NotPSD | None, str]:
    from scipy.sparse.linalg import ArpackNoConvergence, eigsh

    n = P.shape[0]
    v0 = np.random.default_rng(0).standard_normal(n)
    try:
        # bounded work (about LANCZOS_MATVECS products with P): a witness search, not a proof
        theta, vec = eigsh(P, k=1, which="SA", v0=v0, tol=1e-6, ncv=min(n, 24),
                           maxiter=LANCZOS_MATVECS // 24)
    except ArpackNoConvergence as err:
        theta, vec = err.eigenvalues, err.eigenvectors
    if vec is None or not np.size(theta):
        return None, "Lanczos did not converge"
    u = vec[:, 0]
    residual = float(np.linalg.norm(P @ u - theta[0] * u))
    found = _witness(P, u, tau, f"a Lanczos direction (Ritz value {theta[0]:.6g})")
    return found, f"Lanczos: an eigenvalue in [{theta[0] - residual:.3g}, {theta[0] + residual:.3g}]"


def _factor(P: sp.csc_matrix, shift: float, tau: float,
            need: float | None = None) -> tuple[str, bool, float, np.ndarray | None]:
    n = P.shape[0]
    if _is_dense_route(P):
        ok, err, v = _dense_factor(P, shift, tau, need)
        return "cholesky", ok, err, v
    if _envelope(P) <= FILL_BUDGET:
        ok, err, v = _sparse_factor(P, shift)
        return "ldl", ok, err, v
    if n <= DENSE_MAX_N:
        ok, err, v = _dense_factor(P, shift, tau, need)
        return "cholesky", ok, err, v
    return "none", False, np.inf, None


def _sharpen(P: sp.csc_matrix, found: NotPSD, tau: float) -> NotPSD:
    """A witness as negative as cheaply possible (the refusal path only): the eigenvector of
    the smallest eigenvalue (dense, small ``n``) or Lanczos started from the witness."""
    n = P.shape[0]
    try:
        if n <= DENSE_ALWAYS_N:
            u = np.linalg.eigh(P.toarray())[1][:, 0]
        else:
            from scipy.sparse.linalg import eigsh

            u = eigsh(P, k=1, which="SA", v0=found.direction, tol=1e-6, ncv=min(n, 24),
                      maxiter=LANCZOS_MATVECS // 24)[1][:, 0]
    except Exception:  # noqa: BLE001 - ARPACK's failures; the first witness stands
        return found
    better = _witness(P, u, tau, found.how)
    if better is not None and better.rayleigh_upper < found.rayleigh_upper:
        return better
    return found


def check_convexity(P: sp.csc_matrix) -> Convexity:
    """Decide whether the symmetric ``P`` is positive semidefinite (see the module docstring).

    Raises:
        NotPSD: with a certified witness direction.
    """
    tau = PSD_TOLERANCE * _scale(P)
    try:
        return _decide(P)
    except NotPSD as found:
        raise _sharpen(P, found, tau) from None


def _max_abs_sum(A, axis: int) -> float:
    """The largest row (``axis=1``) or column (``axis=0``) sum of the nonnegative sparse ``A``."""
    return float(np.asarray(A.sum(axis=axis)).max(initial=0.0)) if A.nnz else 0.0


def gram_convexity(P: sp.csc_matrix, Q, K) -> Convexity | None:
    """A certificate that ``P`` is PSD from a claimed decomposition ``P = Q + K K'``, or ``None``
    when it does not certify ``lambda_min(P) >= -tau`` (see the module docstring).

    ``lambda_min(P) >= lambda_min(Q) - ||E||_2``, ``E = P - Q - K K'`` (Weyl; ``K K' >= 0``), where
    ``lambda_min(Q)`` is :func:`check_convexity`'s certified bound and ``||E||_2 <= sqrt(||E||_1
    ||E||_inf)`` for the computed ``E``, plus its rounding: each entry of ``fl(K K')`` is a dot
    product of at most ``d`` terms (``d`` the most entries in a row of ``K``), so ``|fl(K K') - K K'|
    <= gamma_d |K||K|'``, and the two subtractions add ``u`` of their terms; ``|| |K||K|' ||_2 <=
    || |K| ||_inf || |K| ||_1``.

    Args:
        P: the symmetric matrix (as :class:`solvers.QP` holds it).
        Q: ``(n, n)`` the claimed PSD part (any scipy.sparse format or dense).
        K: ``(n, r)`` the claimed Gram factor.
    """
    n = P.shape[0]
    try:
        Qm = sp.csc_matrix(Q, dtype=float)
        Km = sp.csr_matrix(K, dtype=float)
    except (TypeError, ValueError):
        return None
    if Qm.shape != (n, n) or Km.shape[0] != n or Km.shape[1] == 0:
        return None
    if not (np.all(np.isfinite(Qm.data)) and np.all(np.isfinite(Km.data))):
        return None
    if Qm.nnz and abs(Qm - Qm.T).max() != 0:  # the routes for Q assume a symmetric matrix
        return None
    try:
        cq = check_convexity(Qm)
    except NotPSD:
        return None
    if not cq.certified or cq.lambda_min_lower is None:
        return None
    tau = PSD_TOLERANCE * _scale(P)
    absK = abs(Km)
    d = int(np.diff(Km.indptr).max(initial=0))
    E = sp.csr_matrix(P - Qm - (Km @ Km.T))
    absE = abs(E)
    e_inf, e_one = _max_abs_sum(absE, 1), _max_abs_sum(absE, 0)
    norm_P, norm_Q = _max_abs_sum(abs(P), 1), _max_abs_sum(abs(Qm), 1)
    kk = _max_abs_sum(absK, 1) * _max_abs_sum(absK, 0)
    rows = int(max(np.diff(absE.indptr).max(initial=0), 1))
    # rounding: of E's entries (gamma_{d+2} of their terms) and of the norms' own sums
    err = _gamma(d + 2) * (norm_P + norm_Q + kk) * (1 + _gamma(n + 2))
    e_norm = float(np.sqrt(e_one * e_inf)) * (1 + _gamma(rows + 2)) * (1 + 4 * _U)
    lam = cq.lambda_min_lower
    lower = lam - e_norm - err - 4 * _U * (abs(lam) + e_norm + err)  # the two subtractions' rounding
    if not (lower >= -tau):
        return None
    return Convexity("gram", float(lower), tau, True,
                     f"P = Q + K K' (K: {n} x {Km.shape[1]}): lambda_min(Q) >= {cq.lambda_min_lower:.6g} "
                     f"({cq.method}), ||P - Q - K K'||_2 <= {e_norm + err:.3g}")


def _is_dense_route(P: sp.csc_matrix) -> bool:
    n = P.shape[0]
    return n <= DENSE_ALWAYS_N or (n <= DENSE_MAX_N and P.nnz >= 0.05 * n * n)


def _decide(P: sp.csc_matrix) -> Convexity:
    n = P.shape[0]
    scale = _scale(P)
    tau = PSD_TOLERANCE * scale
    diag = P.diagonal()
    if scale == 0.0:
        return Convexity("diagonal", 0.0, 0.0, True)
    _diagonal_witness(P, diag, tau)
    if P.nnz == np.count_nonzero(diag):
        return Convexity("diagonal", float(diag.min()), tau, True)
    if P.nnz < 0.05 * n * n:
        # O(nnz) checks before a factorization that costs more (dense P: potrf is cheaper)
        _minor_witness(P, diag, tau)
        lower = _gershgorin_lower(P, diag)
        if lower >= -tau:
            return Convexity("gershgorin", float(lower), tau, True)
    method, ok, err, v = _factor(P, tau / 2, tau)
    if ok and err <= tau / 2:
        return Convexity(method, float(-tau / 2 - err), tau, True)
    if P.nnz >= 0.05 * n * n:
        _minor_witness(P, diag, tau)  # the clearest message when a 2x2 minor is the cause
    if v is not None:
        found = _witness(P, v, tau, "a direction from a negative pivot of P + (tau/2) I")
        if found is not None:
            raise found
    # the factorization neither certified nor found a witness: fallbacks
    if n <= DENSE_MAX_N:
        w, V = np.linalg.eigh(P.toarray())
        found = _witness(P, V[:, 0], tau, f"the eigenvector of the smallest eigenvalue {w[0]:.6g}")
        if found is not None:
            raise found
        return Convexity("eigh", None, tau, False,
                         f"eigh: smallest eigenvalue {w[0]:.3g} (backward-stable, not certified)")
    found, note = _lanczos(P, tau)
    if found is not None:
        raise found
    return Convexity("lanczos", None, tau, False, note + f"; factorization {method} was not "
                     "attempted or not conclusive (its fill exceeds the budget)")


def positive_definiteness(P: sp.csc_matrix, convexity: Convexity) -> tuple[bool, float | None]:
    """Whether ``P`` is certified positive definite, and the certified lower bound used.

    ``False`` means *not certified* (``P`` may still be definite with ``lambda_min`` at the
    level of rounding errors).
    """
    lower = convexity.lambda_min_lower
    if convexity.method in ("diagonal", "gershgorin") and lower is not None:
        return lower > 0, lower
    scale = _scale(P)
    if scale == 0.0:
        return False, 0.0
    n = P.shape[0]
    # a shift above the factorization's own rounding error (a priori gamma * ||P||_inf)
    norm_inf = float(np.asarray(abs(P).sum(axis=1)).max())
    s = 8 * _gamma(min(n, int(np.diff(P.tocsr().indptr).max()) * 4) + 2) * norm_inf
    for _ in range(2):
        _, ok, err, _ = _factor(P, -s, PSD_TOLERANCE * scale, need=0.0)  # the sharpest bound
        if ok and err < s:
            return True, s - err
        if not (ok and np.isfinite(err)):
            break
        s = 4 * err  # the a-posteriori bound beat the a-priori shift: once more, above it
    return False, None
