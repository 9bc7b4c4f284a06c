"""The ``direct`` backend: one sparse factorization of the KKT matrix, reused at will.

For ``min 1/2 x'Px + q'x  s.t.  Ax = b`` the optimality conditions (our sign convention
``Px + q + A'y = 0``) are the linear system

.. math::

    K \\begin{bmatrix} x \\\\ y \\end{bmatrix} =
    \\begin{bmatrix} P & A^\\top \\\\ A & 0 \\end{bmatrix}
    \\begin{bmatrix} x \\\\ y \\end{bmatrix} =
    \\begin{bmatrix} -q \\\\ b \\end{bmatrix}.

``K`` is nonsingular exactly when ``A`` has full row rank and ``P`` is positive definite
on ``null(A)``. ``K`` is factorized once with SuperLU (``scipy.sparse.linalg.splu``, partial
pivoting, which the indefinite ``K`` needs) and its 1-norm condition is estimated
(Hager-Higham, ``scipy.sparse.linalg.onenormest``) from the factors. A singular or
numerically singular ``K`` is diagnosed (which rows of ``A`` are dependent, or a direction
of ``null(A)`` with no curvature) and raised as :class:`solvers.errors.SingularKKTError`,
never solved into garbage. ``factorize(qp).solve(q=..., b=...)`` reuses the factors for new
right-hand sides.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solvers.errors import SingularKKTError, UnsupportedProblem
from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance, ToleranceLike
from solvers._internal.options import WarmStart
from solvers._internal.timing import stopwatch

__all__ = ["KKTFactorization", "factorize", "solve_qp"]

# K with a 1-norm condition estimate above this is treated as singular: its solution would
# carry no correct digits at all in double precision (unit roundoff 1.1e-16).
CONDITION_LIMIT = 1e14
# Above this many entries of a dense copy of A (or of P on null(A)), diagnosis is skipped.
_DIAGNOSIS_MAX_ENTRIES = 4_000_000


def _kkt_matrix(qp: QP) -> sp.csc_matrix:
    m = qp.n_eq
    return sp.bmat([[qp.P, qp.A.T], [qp.A, sp.csc_matrix((m, m)) if m else None]],
                   format="csc") if m else qp.P.tocsc()


def _diagnose(qp: QP, condition: float) -> SingularKKTError | None:
    """Find why K is singular, densely; ``None`` if A has full rank and P is PD on null(A)."""
    n, m = qp.n, qp.n_eq
    if max(n * m, n * n) > _DIAGNOSIS_MAX_ENTRIES:
        return SingularKKTError("undiagnosed", condition_estimate=condition)
    if m:
        At = qp.A.T.toarray()
        R, piv = scipy.linalg.qr(At, mode="r", pivoting=True)
        diag = np.abs(np.diag(R))
        tol = max(n, m) * np.finfo(float).eps * (diag[0] if diag.size else 0.0) * 100
        rank = int(np.count_nonzero(diag > tol))
        if rank < m:
            return SingularKKTError(
                "rank_deficient_A", condition_estimate=condition,
                dependent_rows=sorted(int(i) for i in piv[rank:]),
            )
        Z = scipy.linalg.null_space(qp.A.toarray())
    else:
        Z = np.eye(n)
    if Z.shape[1] == 0:
        return None
    Pd = qp.P.toarray()
    w, V = np.linalg.eigh(Z.T @ Pd @ Z)
    scale = max(1.0, float(np.abs(Pd).max()))
    if w[0] <= 1e3 * n * np.finfo(float).eps * scale:
        d = Z @ V[:, 0]
        return SingularKKTError(
            "P_not_pd_on_nullspace", condition_estimate=condition,
            direction=d / np.linalg.norm(d), curvature=float(w[0]),
        )
    return None


@dataclass(frozen=True, eq=False)
class KKTFactorization:
    """The SuperLU factors of the KKT matrix of ``qp``, for repeated right-hand sides.

    Attributes:
        qp: the equality-constrained problem factorized.
        setup_time_s: time to assemble and factorize ``K`` and estimate its condition.
        condition_estimate: 1-norm condition estimate of ``K``.
    """

    qp: QP
    setup_time_s: float
    condition_estimate: float
    _lu: Any

    def solve(self, *, q: Any = None, b: Any = None,
              tolerance: ToleranceLike = "default") -> Solution:
        """Solve ``K [x; y] = [-q; b]`` with the stored factors.

        Args:
            q: new linear cost (default: ``self.qp.q``).
            b: new equality right-hand side (default: ``self.qp.b``).
            tolerance: the tolerance the returned status is judged against.

        Returns:
            A :class:`Solution` whose ``qp`` is ``self.qp`` with ``q``/``b`` replaced and whose
            ``setup_time_s`` is 0 (the factorization is reused; see ``self.setup_time_s``).
        """
        qp = self.qp if q is None and b is None else self.qp.with_vectors(q=q, b=b)
        return self._solve(qp, tolerance, setup_time_s=0.0)

    def _solve(self, qp: QP, tolerance: ToleranceLike, *, setup_time_s: float) -> Solution:
        n = qp.n
        with stopwatch() as t:
            sol = self._lu.solve(np.concatenate([-qp.q, qp.b]))
        return make_solution(
            qp, backend="direct", claimed=Status.OPTIMAL, native_status="solved",
            tolerance=tolerance, x=sol[:n], y=sol[n:], iterations=0,
            setup_time_s=setup_time_s, solve_time_s=t[0],
            info={"condition_estimate": self.condition_estimate},
        )


def factorize(qp: QP) -> KKTFactorization:
    """Factorize the KKT matrix ``[[P, A'], [A, 0]]`` of an equality-constrained ``qp``.

    Raises:
        UnsupportedProblem: ``qp`` has inequalities or finite bounds.
        SingularKKTError: ``A`` is rank-deficient (``dependent_rows``) or ``P`` is not positive
            definite on ``null(A)`` (``direction``), found from the condition estimate.
    """
    if qp.has_inequalities or qp.has_bounds:
        raise UnsupportedProblem(
            "direct", "inequality constraints or bounds (it solves equality-constrained QPs)",
            supported_by=["osqp", "proxsuite", "cvxpy", "casadi:qpoases"],
        )
    with stopwatch() as t:
        K = _kkt_matrix(qp)
        try:
            lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1)
        except RuntimeError as err:  # SuperLU: "Factor is exactly singular"
            cause = _diagnose(qp, np.inf) or SingularKKTError("undiagnosed",
                                                               condition_estimate=np.inf)
            raise cause from err
        inv = spla.LinearOperator(
            K.shape, matvec=lu.solve, rmatvec=lambda v: lu.solve(v, trans="T"), dtype=float
        )
        with np.errstate(all="ignore"):
            condition = float(spla.norm(K, 1) * spla.onenormest(inv))
    if not np.isfinite(condition) or condition > CONDITION_LIMIT:
        cause = _diagnose(qp, condition)
        if cause is not None:
            raise cause
    return KKTFactorization(qp=qp, setup_time_s=t[0], condition_estimate=condition, _lu=lu)


def solve_qp(
    qp: QP,
    spec: BackendSpec,
    *,
    tolerance: Tolerance,
    warm_start: WarmStart | None,
    max_iter: int | None,
    time_limit_s: float | None,
    options: dict[str, Any],
) -> Solution:
    """Registry entry point: factorize and solve once (``max_iter``/``time_limit_s`` unused)."""
    if options:
        from solvers.errors import InvalidOptionError

        raise InvalidOptionError(
            f"options: backend 'direct' takes no native options, got {sorted(options)}",
            field="options",
        )
    fac = factorize(qp)
    return fac._solve(qp, tolerance, setup_time_s=fac.setup_time_s)
