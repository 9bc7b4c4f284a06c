"""The ``direct`` backend: one sparse factorization of the KKT matrix, reused at will.

For ``min 1/2 x'Px + q'x  s.t.  Ax = b`` the optimality conditions (our sign convention
``Px + q + A'y = 0``) are the linear system

.. math::

    K \\begin{bmatrix} x \\\\ y \\end{bmatrix} =
    \\begin{bmatrix} P & A^\\top \\\\ A & 0 \\end{bmatrix}
    \\begin{bmatrix} x \\\\ y \\end{bmatrix} =
    \\begin{bmatrix} -q \\\\ b \\end{bmatrix}.

``K`` is nonsingular exactly when ``A`` has full row rank and ``P`` is positive definite on
``null(A)``.

Factorization (chosen by measurement, see ``benchmarks/bench_backends.py``): QDLDL, the
sparse LDL' with AMD ordering that OSQP itself uses, applied to the quasi-definite
``K_reg = [[P + sigma I, A'], [A, -delta I]]`` (``sigma = delta = 1e-12 * scale``), which
always has an LDL' factorization without pivoting; iterative refinement against the exact
``K`` then removes the regularization from the answer. On the benchmark's sparse KKT
systems it factorizes 1.6x (n = 2000) and 2.3x (n = 20000) faster in CPU time than SuperLU
(``scipy.sparse.linalg.splu`` with COLAMD, the other candidate, still available as
``method="splu"`` and used as the fallback); at n = 500 the two tie.

Singularity: two steps of inverse iteration from a fixed random vector estimate
``||K_reg^-1||`` for the price of two solves. A singular ``K`` makes ``K_reg`` nearly
singular at the scale of the regularization, so an estimated condition number above
``CONDITION_LIMIT`` triggers a dense diagnosis (which rows of ``A`` are dependent, or a
direction of ``null(A)`` without curvature) raised as :class:`solvers.errors.SingularKKTError`;
the system is never solved into garbage. ``factorize(qp).solve(q=..., b=...)`` reuses the
factors for new right-hand sides.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solvers.errors import SingularKKTError, UnsupportedProblem
from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance, ToleranceLike
from solvers._internal.linalg import norm2
from solvers._internal.options import WarmStart
from solvers._internal.timing import stopwatch

__all__ = ["KKTFactorization", "factorize", "solve_qp"]

# Regularization of K (relative to its largest entry). Smaller is not better: QDLDL does
# not pivot, so a pivot of size delta amplifies rounding by eps/delta, while the
# regularization error per refinement step is about delta * ||K^-1||; 1e-8 balances both, so
# one refinement step usually reaches REFINE_TOL on a well-conditioned system.
REGULARIZATION = 1e-8
# A condition estimate above this is treated as singular (SuperLU, unregularized, puts a
# singular K at 1e16 and beyond; well-posed problems with cond(K) <= 1e12 pass).
CONDITION_LIMIT = 1e12
# Iterative refinement stops at this relative residual (1000x below the "high" tier) or
# after MAX_REFINE steps; it counts as converged below REFINE_OK.
REFINE_TOL = 1e-12
REFINE_OK = 1e-9
MAX_REFINE = 10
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
    """The factors of the KKT matrix of ``qp``, for repeated right-hand sides.

    Attributes:
        qp: the equality-constrained problem factorized.
        method: ``"qdldl"`` (regularized LDL' plus refinement) or ``"splu"`` (SuperLU).
        setup_time_s: time to assemble and factorize ``K`` and estimate its condition.
        condition_estimate: estimate of ``cond(K)`` (a lower bound, from inverse iteration).
    """

    qp: QP
    method: str
    setup_time_s: float
    condition_estimate: float
    _K: sp.csc_matrix
    _solve_reg: Callable[[np.ndarray], np.ndarray]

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
            rhs = np.concatenate([-qp.q, qp.b])
            sol, steps = self._refined(rhs)
        return make_solution(
            qp, backend="direct", claimed=Status.OPTIMAL, native_status="solved",
            tolerance=tolerance, x=sol[:n], y=sol[n:], iterations=steps,
            setup_time_s=setup_time_s, solve_time_s=t[0],
            info={"condition_estimate": self.condition_estimate, "method": self.method},
        )

    def _refined(self, rhs: np.ndarray) -> tuple[np.ndarray, int]:
        if self.method == "splu":
            return self._solve_reg(rhs), 0
        sol, steps, _ = _refine(self._K, self._solve_reg, rhs)
        return sol, steps


def _refine(K: sp.csc_matrix, solve_reg: Callable[[np.ndarray], np.ndarray],
            rhs: np.ndarray) -> tuple[np.ndarray, int, bool]:
    """Iterative refinement of ``K_reg^-1 rhs`` towards ``K^-1 rhs``.

    Returns the best iterate, the number of refinement steps, and whether the relative
    residual went below ``REFINE_OK`` (it cannot when ``K`` is singular or so ill-conditioned
    that ``delta * ||K^-1|| >= 1``).
    """
    scale = max(1.0, float(np.abs(rhs).max(initial=0.0)))
    with np.errstate(all="ignore"):
        sol = solve_reg(rhs)
        best, best_res, steps = sol, np.inf, 0
        for step in range(MAX_REFINE + 1):
            r = rhs - K @ sol
            res = float(np.abs(r).max(initial=0.0))
            if not res < best_res:  # stagnation or divergence (or NaN): keep the best
                break
            best, best_res, steps = sol, res, step
            if res <= REFINE_TOL * scale or step == MAX_REFINE:
                break
            sol = sol + solve_reg(r)
    return best, steps, bool(best_res <= REFINE_OK * scale)


def _condition_estimate(K: sp.csc_matrix, solve: Callable[[np.ndarray], np.ndarray | None]
                        ) -> float:
    """``||K||_2`` bound times two-step inverse-iteration estimate of ``||K^-1||_2``
    (``inf`` when ``solve`` returns ``None``: the solve itself failed)."""
    v = np.random.default_rng(0).standard_normal(K.shape[0])
    v /= norm2(v)
    with np.errstate(all="ignore"):
        for _ in range(2):
            w = solve(v)
            if w is None:
                return float("inf")
            growth = norm2(w)
            if not np.isfinite(growth) or growth == 0.0:
                return float("inf")
            v = w / growth
        # sqrt(||K||_1 ||K||_inf) bounds ||K||_2 from above
        norm_K = float(np.sqrt(spla.norm(K, 1) * spla.norm(K, np.inf))) if K.nnz else 0.0
    return norm_K * growth if norm_K > 0 else float("inf")


def factorize(qp: QP, *, method: str = "qdldl") -> KKTFactorization:
    """Factorize the KKT matrix ``[[P, A'], [A, 0]]`` of an equality-constrained ``qp``.

    Args:
        qp: the problem; it must have no inequalities and no finite bounds.
        method: ``"qdldl"`` (default, the fastest measured) or ``"splu"``.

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
    if method not in ("qdldl", "splu"):
        from solvers.errors import InvalidOptionError

        raise InvalidOptionError(
            f"method={method!r}: expected 'qdldl' or 'splu'", field="method"
        )
    n, m = qp.n, qp.n_eq
    with stopwatch() as t:
        K = _kkt_matrix(qp)
        if method == "qdldl":
            solve_reg = _qdldl_factor(K, n, m)
            if solve_reg is not None:

                def refined(v: np.ndarray) -> np.ndarray | None:
                    sol, _, converged = _refine(K, solve_reg, v)
                    return sol if converged else None

                condition = _condition_estimate(K, refined)
                if condition <= CONDITION_LIMIT:
                    return KKTFactorization(
                        qp=qp, method="qdldl", setup_time_s=t.elapsed(),
                        condition_estimate=condition, _K=K, _solve_reg=solve_reg,
                    )
            # Refinement cannot undo the regularization on a (nearly) singular or very
            # ill-conditioned K: fall back to the pivoted LU, which needs no regularization.
        try:
            lu = spla.splu(K, permc_spec="COLAMD", diag_pivot_thresh=1.0)
        except RuntimeError as err:  # SuperLU: "Factor is exactly singular"
            cause = _diagnose(qp, np.inf) or SingularKKTError("undiagnosed",
                                                               condition_estimate=np.inf)
            raise cause from err
        condition = _condition_estimate(K, lu.solve)
    if not np.isfinite(condition) or condition > CONDITION_LIMIT:
        cause = _diagnose(qp, condition)
        if cause is not None:
            raise cause
    return KKTFactorization(qp=qp, method="splu", setup_time_s=t[0],
                            condition_estimate=condition, _K=K, _solve_reg=lu.solve)


def _qdldl_factor(K: sp.csc_matrix, n: int, m: int) -> Callable[[np.ndarray], np.ndarray] | None:
    """QDLDL factors of ``K_reg = K + diag(delta I_n, -delta I_m)``; ``None`` on a zero pivot."""
    import qdldl

    reg = REGULARIZATION * max(1.0, float(np.abs(K.data).max(initial=0.0)))
    shift = sp.diags(np.concatenate([np.full(n, reg), np.full(m, -reg)]), format="csc")
    try:
        return qdldl.Solver((K + shift).tocsc()).solve
    except RuntimeError:  # "not quasi-definite": a zero pivot despite the shift
        return None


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
