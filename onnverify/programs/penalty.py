"""The exact penalty of Theorem 5: ``min E_rho(x) = L(x) + rho ||C x - tau||``
(eq:penalty_function, eq:constraint_violation), ``L(x) = 1/2 x'Qx + c'x`` strongly convex.

l2 (the paper's norm), solved exactly through its dual. With ``K = Q^-1``,
``S = C K C'`` and ``g = tau + C K c``,
``max_{||lambda|| <= rho} D(lambda) = -1/2 (c + C'lambda)' K (c + C'lambda) - lambda' tau``
is a concave quadratic over a ball. Its KKT system is ``(S + nu I) lambda = -g``,
``nu >= 0``, ``||lambda|| <= rho``, ``nu (rho - ||lambda||) = 0``; with ``S = V diag(s) V'``,
``||lambda(nu)||`` decreases monotonically in ``nu``, so ``nu`` is the root of the
one-dimensional secular equation ``1/||lambda(nu)|| = 1/rho`` (or ``nu = 0`` when the minimum-
norm multiplier already lies in the ball). Then ``x = -K(c + C'lambda)`` and
``C x - tau = nu lambda``: the penalty solution is feasible iff ``nu = 0``.

l1: ``min L(x) + rho 1's  s.t.  -s <= Cx - tau <= s``, a QP with slacks for any QP backend.

``rho*``: the dual norm of the minimum-norm multiplier of ``min L s.t. Cx = tau`` (l2 norm for
the l2 penalty, max norm for l1); infinite when ``tau`` is not in ``range(C)``.

Sparse route first. When ``C`` has full row rank (fundamental cycles, or any basis of the cycle
space), the constrained minimizer and its unique multiplier ``lambda*`` come from one sparse
solve (a grounded graph Laplacian when ``C`` spans the cycle space). If ``||lambda*|| <= rho``
that pair satisfies the penalty's optimality condition ``0 in Qx + c + rho C' d||Cx - tau||``
at a feasible ``x`` (the subdifferential of the norm at 0 is the unit ball), so it *is* the
penalty minimizer (Theorem 5) and the dense dual above is never formed. Only ``rho < rho*``,
a rank-deficient ``C`` or an inconsistent ``tau`` need the secular equation.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.optimize as opt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from onnverify._internal.program_factor import spd_factor
from onnverify.errors import InvalidValueError, OnnverifyError, OverBudgetError
from onnverify.programs._base import (
    ProgramResiduals,
    ProgramResult,
    QPProgramMixin,
    QuadraticTask,
    no_point_result,
    qp_result,
    resolve_tolerance,
    task_for,
)

__all__ = ["LeastViolation", "PenaltyProgram", "build_penalty"]

_DENSE_Q_MAX = 5000


@dataclass(frozen=True, eq=False)
class LeastViolation:
    """The answer when ``tau`` may lie outside ``range(C)``: ``x`` minimizes ``L`` over the points
    of least violation ``{x : C'C x = C' tau}``; ``violation = ||C x - tau||`` (``> 0`` iff
    ``tau`` is not in ``range(C)``); ``tau_reachable`` is the projection of ``tau`` on ``range(C)``."""

    x: np.ndarray
    violation: float
    tau_reachable: np.ndarray
    consistent: bool


@dataclass(frozen=True, eq=False)
class PenaltyProgram(QPProgramMixin):
    """``min L(x) + rho ||Cx - tau||`` (``norm`` ``"l2"`` or ``"l1"``).

    Attributes:
        scene, task, rho, norm.
        qp: for ``"l1"``, the slack QP in ``(x, s)``; for ``"l2"`` ``None`` (a second-order cone
            program: use ``backend="structured"`` or ``"cvxpy"``).
        constrained_qp: ``min L(x) s.t. Cx = tau`` (the problem Theorem 5 compares with).
    """

    scene: Any
    task: QuadraticTask
    rho: float
    norm: str
    qp: Any
    constrained_qp: Any
    kind: str = "penalty"
    _cache: dict = field(default_factory=dict, repr=False)

    def objective(self, x: np.ndarray) -> float:
        """``E_rho(x) = L(x) + rho ||Cx - tau||`` (eq:penalty_function)."""
        x = np.asarray(x, dtype=float)
        return self.task.value(x) + self.rho * self.violation(x)

    def violation(self, x: np.ndarray) -> float:
        """``v(x) = ||Cx - tau||`` in the program's norm (eq:constraint_violation)."""
        r = self.scene.C @ np.asarray(x, dtype=float) - self.scene.tau
        return float(np.linalg.norm(r, 2 if self.norm == "l2" else 1))

    # ---------------------------------------------------------------- dual data
    @cached_property
    def _dual(self):
        C = self.scene.C
        q = C.shape[0]
        if q > _DENSE_Q_MAX:
            raise OverBudgetError(
                f"C: the exact penalty forms the dense {q}x{q} matrix C Q^-1 C'; over the budget "
                f"of {_DENSE_Q_MAX} rows", field="C",
            )
        Q = sp.csc_array(self.task.Q)
        if self.task.is_diagonal:
            qd = Q.diagonal()
            if np.any(qd <= 0):
                raise InvalidValueError("task.Q: must be positive definite", field="task.Q")
            Ksolve = lambda v: (v.T / qd).T  # noqa: E731
        else:
            lu = spd_factor(Q)
            Ksolve = lu.solve
        c = self.task.c
        KCt = Ksolve(C.T.toarray()) if q else np.zeros((C.shape[1], 0))
        S = np.asarray(C @ KCt)
        S = (S + S.T) / 2
        Kc = Ksolve(c)
        g = self.scene.tau + C @ Kc
        s, V = np.linalg.eigh(S) if q else (np.zeros(0), np.zeros((0, 0)))
        smax = s.max(initial=0.0)
        s_tol = max(q, 1) * np.finfo(float).eps * max(1.0, smax) * 100
        ghat = V.T @ g
        zero = s <= s_tol
        scale_g = max(1.0, float(np.abs(g).max(initial=0.0)))
        consistent = bool(np.all(np.abs(ghat[zero]) <= 1e-9 * scale_g))
        return dict(KCt=KCt, Kc=Kc, S=S, g=g, s=s, V=V, ghat=ghat, zero=zero,
                    consistent=consistent, Ksolve=Ksolve)

    def _lambda(self, nu: float) -> np.ndarray:
        dd = self._dual
        s, V, ghat, zero = dd["s"], dd["V"], dd["ghat"], dd["zero"]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            coef = np.where(zero & (nu == 0), 0.0, -ghat / (s + nu))
        return V @ coef

    def _x_of(self, lam: np.ndarray) -> np.ndarray:
        dd = self._dual
        return -(dd["Kc"] + dd["KCt"] @ lam)

    @cached_property
    def multiplier(self) -> np.ndarray | None:
        """The minimum-norm multiplier ``lambda*`` of ``min L s.t. Cx = tau`` (sign
        ``Qx + c + C'lambda = 0``), or ``None`` when ``tau`` is not in ``range(C)``."""
        sparse = self._sparse_constrained
        if sparse is not None:
            return sparse[1]
        return self._lambda(0.0) if self._dual["consistent"] else None

    @cached_property
    def _sparse_constrained(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(x*, lambda*)`` of ``min L s.t. Cx = tau`` by one sparse solve, when ``C`` has full
        row rank (then ``lambda*`` is unique); ``None`` otherwise (the dense dual decides)."""
        from onnverify._internal.program_affine import AffineSet
        from onnverify._internal.program_constraints import analyze_constraints

        try:
            analysis = analyze_constraints(self.scene, program="build_penalty", check_rank=False)
            if not analysis.full_row_rank:
                return None
            # On small-world scenes CG to 1e-13 instead of factorizing a Laplacian that fills in
            # (40 ms -> 4 ms at 1e4 scale-free edges); x* and lambda* feed rho*, so CG must reach
            # (nearly) the factorization's accuracy or hand over to it.
            solve = AffineSet(self.scene, analysis).minimizer(
                sp.csc_array(self.task.Q), self.task.c, rtol=1e-13)
            x, lam = solve(self.task.c)
        except OnnverifyError:  # over a dense budget or singular: the dense route decides
            return None
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(lam))):
            return None
        return np.asarray(x, dtype=float), np.asarray(lam, dtype=float)

    @property
    def rho_star(self) -> float:
        """Theorem 5's threshold: ``||lambda*||_2`` (l2) or ``||lambda*||_inf`` (l1); ``inf``
        when ``tau`` is not in ``range(C)`` (no penalty weight makes the answer feasible)."""
        lam = self.multiplier
        if lam is None:
            return math.inf
        return float(np.linalg.norm(lam, 2 if self.norm == "l2" else np.inf))

    def least_violation(self) -> LeastViolation:
        """Minimize ``L`` over the least-violation set (the limit of the penalty as rho -> inf)."""
        dd = self._dual
        C, tau = self.scene.C, self.scene.tau
        lam = self._lambda(0.0)
        # Components of g outside range(S) = range(C) are exactly the unreachable part of tau.
        ghat = dd["ghat"].copy()
        ghat[~dd["zero"]] = 0.0
        tau_reach = tau - dd["V"] @ ghat
        x = self._x_of(lam)
        return LeastViolation(
            x=x, violation=float(np.linalg.norm(C @ x - tau)), tau_reachable=tau_reach,
            consistent=dd["consistent"],
        )

    # ---------------------------------------------------------------- residuals
    def penalty_residuals(self, x: np.ndarray, lam: np.ndarray | None = None, *, tolerance="default") -> dict[str, float]:
        """Optimality residuals of the l2 penalty at ``x``, from the problem data alone.

        ``stationarity``: ``||Qx + c + C'lambda||_inf`` relative; ``subgradient``: distance of
        ``lambda`` from ``rho (Cx - tau)/||Cx - tau||`` when ``x`` is infeasible, else
        ``max(0, ||lambda|| - rho)``; ``lambda`` defaults to the one stationarity implies.
        """
        tol = resolve_tolerance(tolerance)
        C, tau = self.scene.C, self.scene.tau
        x = np.asarray(x, dtype=float)
        r = C @ x - tau
        v = float(np.linalg.norm(r))
        grad = self.task.gradient(x)
        feas_scale = 1.0 + float(np.abs(tau).max(initial=0.0)) + float(np.abs(C @ x).max(initial=0.0))
        feasible = v <= tol.primal * feas_scale
        if lam is None:
            if feasible:
                lam = spla.lsqr(C.T, -grad, atol=1e-15, btol=1e-15, iter_lim=100 * max(1, C.shape[0]))[0]
            else:
                lam = self.rho * r / v
        stat = grad + C.T @ lam
        stat_scale = 1.0 + max(float(np.abs(grad).max(initial=0.0)), float(np.abs(C.T @ lam).max(initial=0.0)))
        if feasible:
            sub = max(0.0, float(np.linalg.norm(lam)) - self.rho)
        else:
            sub = float(np.linalg.norm(lam - self.rho * r / v))
        return {
            "violation": v,
            "primal_rel": v / feas_scale if feasible else 0.0,
            "stationarity_abs": float(np.abs(stat).max(initial=0.0)),
            "stationarity_rel": float(np.abs(stat).max(initial=0.0)) / stat_scale,
            "subgradient_abs": sub,
            "subgradient_rel": sub / max(1.0, self.rho),
        }

    # ---------------------------------------------------------------- solving
    @property
    def default_backend(self) -> str:
        """``"structured"`` (the exact dual root) for the l2 penalty; ``"osqp"`` for the l1
        penalty, a QP with inequalities that has no structured method."""
        return "structured" if self.norm == "l2" else "osqp"

    def _solve_backend(self, backend: str, tol, kw: dict) -> ProgramResult:
        """The l2 penalty is a second-order cone program: ``"cvxpy"`` is the conic route and
        no QP backend applies; the l1 penalty goes to the QP backend."""
        if self.norm == "l2":
            if backend == "cvxpy":
                return self._conic(tol)
            raise InvalidValueError(
                f"backend: {backend!r} cannot solve the l2 exact penalty (a second-order cone "
                "program, not a QP); use 'structured' (exact) or 'cvxpy' (conic), or norm='l1'",
                field="backend",
            )
        return super()._solve_backend(backend, tol, kw)

    def _structured(self, tolerance):
        if self.norm != "l2":
            raise InvalidValueError(
                "backend: 'structured' solves the l2 penalty; the l1 penalty is a QP: use "
                "osqp, proxsuite, cvxpy or casadi:<plugin>", field="backend",
            )
        t0 = time.perf_counter()
        sparse = self._sparse_constrained
        if sparse is not None and np.linalg.norm(sparse[1]) <= self.rho:
            # rho >= rho*: the constrained minimizer is the penalty minimizer (module docstring)
            x, lam = sparse
            elapsed = time.perf_counter() - t0
            res = self.penalty_residuals(x, lam, tolerance=tolerance)
            res["nu"] = 0.0
            kkt = float(np.abs(self.scene.C @ x - self.scene.tau).max(initial=0.0))
            res["ball_kkt_rel"] = kkt / (1.0 + float(np.abs(self.scene.tau).max(initial=0.0)))
            return self._result("structured", x, lam, None, tolerance, res, elapsed,
                                {"nu": 0.0, "route": "sparse"})
        dd = self._dual
        lam0 = self._lambda(0.0)
        if dd["consistent"] and np.linalg.norm(lam0) <= self.rho:
            nu, lam = 0.0, lam0
        else:
            ghat_norm = float(np.linalg.norm(dd["ghat"]))

            def secular(nu: float) -> float:
                # increasing in nu: ||lambda(nu)|| decreases monotonically; lambda(nu) = 0
                # gives 1/0 = +inf, the right limit for brentq (no console warning)
                with np.errstate(over="ignore", divide="ignore"):
                    return 1.0 / np.linalg.norm(self._lambda(nu)) - 1.0 / self.rho

            hi = ghat_norm / self.rho  # ||lambda(hi)|| <= ||g|| / hi = rho
            # Inconsistent tau: ||lambda(nu)|| -> inf as nu -> 0+, so start just above 0.
            lo = 0.0 if dd["consistent"] else np.finfo(float).tiny
            nu = opt.brentq(secular, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=1000)
            lam = self._lambda(nu)
        x = self._x_of(lam)
        elapsed = time.perf_counter() - t0
        res = self.penalty_residuals(x, lam, tolerance=tolerance)
        res["nu"] = float(nu)
        kkt = float(np.abs(self.scene.C @ x - self.scene.tau - nu * lam).max(initial=0.0))
        res["ball_kkt_rel"] = kkt / (1.0 + float(np.abs(self.scene.tau).max(initial=0.0)))
        return self._result("structured", x, lam, None, tolerance, res, elapsed, {"nu": float(nu), "route": "dense"})

    def _result(self, backend, x, lam, solution, tolerance, res, elapsed, details):
        tol = resolve_tolerance(tolerance)
        accurate = bool(
            np.all(np.isfinite(x))
            and res["stationarity_rel"] <= tol.dual
            and res["subgradient_rel"] <= tol.dual
            and res.get("ball_kkt_rel", 0.0) <= tol.primal
        )
        bounds = {"stationarity_rel": "dual", "subgradient_rel": "dual"}
        if "ball_kkt_rel" in res:
            bounds["ball_kkt_rel"] = "primal"
        return ProgramResult(
            program=self, backend=backend, x=x, f=None, solution=solution, accurate=accurate,
            residuals=ProgramResiduals(res, bounds), objective=self.objective(x), tolerance=tol,
            multipliers=lam,
            solve_time_s=elapsed, details={**details, "violation": self.violation(x),
                                           "feasible": res["violation"] <= tol.primal * (1 + float(np.abs(self.scene.tau).max(initial=0.0)))},
        )

    def _conic(self, tolerance):
        """The l2 penalty through cvxpy (Clarabel), checked with our own residuals."""
        import cvxpy as cp

        if self.norm != "l2":
            raise InvalidValueError("backend: 'cvxpy' here means the conic l2 route", field="backend")
        tol = resolve_tolerance(tolerance)
        m = self.scene.n_edges
        x = cp.Variable(m)
        Q = sp.csc_array(self.task.Q)
        if self.task.is_diagonal:
            quad = 0.5 * cp.sum(cp.multiply(Q.diagonal(), cp.square(x)))
        else:
            quad = 0.5 * cp.quad_form(x, cp.psd_wrap(Q))
        obj = quad + self.task.c @ x + self.rho * cp.norm(self.scene.C @ x - self.scene.tau, 2)
        prob = cp.Problem(cp.Minimize(obj))
        # The x error is about sqrt(objective gap / mu): ask for a much smaller gap than tol.
        eps = min(1e-10, tol.tightest * 1e-4)  # Clarabel stalls near 1e-6 in x below this
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            # cvxpy warns on "optimal_inaccurate"; our own residuals decide, and the native
            # status is kept in details["native_status"].
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=eps, tol_gap_rel=eps, tol_feas=eps, max_iter=500)
        elapsed = time.perf_counter() - t0
        if x.value is None:
            xv = np.full(m, np.nan)
            res = {"violation": float("nan"), "primal_rel": float("nan"), "stationarity_abs": float("nan"),
                   "stationarity_rel": float("nan"), "subgradient_abs": float("nan"), "subgradient_rel": float("nan")}
            return self._result("cvxpy", xv, None, None, tolerance, res, elapsed, {"native_status": prob.status})
        xv = np.asarray(x.value, dtype=float)
        res = self.penalty_residuals(xv, tolerance=tolerance)
        return self._result("cvxpy", xv, None, None, tolerance, res, elapsed, {"native_status": prob.status})

    def _invert(self, solution, tolerance):
        """Map a solution of the l1 slack QP back to ``x`` (its first ``m`` entries)."""
        m = self.scene.n_edges
        if solution.x is None:
            return no_point_result(self, solution, tolerance)
        z = np.asarray(solution.x)
        x = z[:m]
        q = self.scene.n_constraints
        zi = None if solution.z is None else np.asarray(solution.z)
        lam = None if zi is None else zi[:q] - zi[q:]
        result = qp_result(self, solution.backend, x, solution.y, solution, tolerance,
                           solve_time_s=solution.setup_time_s + solution.solve_time_s,
                           objective=self.objective(x), z=zi, z_box=solution.z_box,
                           vector=z, details={"slack": z[m:]})
        return result if lam is None else _with_multipliers(result, lam)


def _with_multipliers(result: ProgramResult, lam: np.ndarray) -> ProgramResult:
    import dataclasses

    return dataclasses.replace(result, multipliers=lam)


def build_penalty(scene, rho: float, norm: str = "l2", *, task: QuadraticTask | None = None) -> PenaltyProgram:
    """Build Theorem 5's exact penalty ``min L(x) + rho ||Cx - tau||``.

    Args:
        scene: the scene; ``C`` may be rank-deficient and ``tau`` outside ``range(C)``.
        rho: the penalty weight, ``> 0``.
        norm: ``"l2"`` (the paper's, solved exactly or by cvxpy) or ``"l1"`` (a QP with slacks).
        task: the task energy (default ``1/2 ||x - x_hat||_W^2``); ``Q`` must be positive definite.
    """
    from solvers import QP

    if isinstance(rho, bool) or not isinstance(rho, (int, float)) or not math.isfinite(rho) or rho <= 0:
        raise InvalidValueError(f"rho: expected a finite number > 0, got {rho!r}", field="rho")
    if norm not in ("l2", "l1"):
        raise InvalidValueError(f"norm: expected 'l2' or 'l1', got {norm!r}", field="norm")
    scene.require_connected(program="build_penalty")
    task = task_for(scene, task)
    _, mu, _ = task.curvature()
    if mu <= 0:
        raise InvalidValueError(
            f"task.Q: the exact penalty needs a strongly convex task (lambda_min(Q) > 0), got {mu:.3g}",
            field="task.Q",
        )
    C, tau = scene.C, scene.tau
    m, q = scene.n_edges, scene.n_constraints
    qp = None
    if norm == "l1":
        I = sp.identity(q, format="csc")
        P = sp.block_diag([task.Q, sp.csc_array((q, q))], format="csc")
        G = sp.bmat([[C, -I], [-C, -I]], format="csc")
        qp = QP(P=P, q=np.concatenate([task.c, np.full(q, float(rho))]), G=G, h=np.concatenate([tau, -tau]))
    constrained = QP(P=sp.csc_array(task.Q), q=task.c, A=C, b=tau)
    return PenaltyProgram(scene=scene, task=task, rho=float(rho), norm=norm, qp=qp, constrained_qp=constrained)
