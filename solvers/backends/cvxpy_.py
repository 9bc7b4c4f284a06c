"""The ``cvxpy`` backends: the CVXPY modelling layer over Clarabel (default) or another solver.

The QP is written as ``1/2 quad_form(x, psd_wrap(P)) + q'x`` with ``A x == b``,
``G x <= h`` (finite rows of ``h`` only) and the finite bounds. CVXPY's dual of ``A x == b``
has our sign; the dual ``d >= 0`` of ``x >= lb`` enters stationarity as ``-d`` and that of
``x <= ub`` as ``+d``, giving ``z_box``.

Tolerance mapping: Clarabel's ``tol_gap_abs/tol_gap_rel/tol_feas/tol_ktratio`` are set to
``tightest / 10``. CVXPY would otherwise pick OSQP at 1e-5 for a QP; the ``cvxpy:osqp``
variant passes our OSQP settings (tight eps, polishing) explicitly. ``options={"solver":
"SCS"}`` selects any solver CVXPY has; the other options go to the solver verbatim.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance
from solvers._internal.native import native_call
from solvers._internal.options import WarmStart
from solvers._internal.timing import stopwatch

__all__ = ["solve_qp"]

_STATUS = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.INACCURATE,
    "infeasible": Status.PRIMAL_INFEASIBLE,
    "infeasible_inaccurate": Status.PRIMAL_INFEASIBLE,
    "unbounded": Status.DUAL_INFEASIBLE,
    "unbounded_inaccurate": Status.DUAL_INFEASIBLE,
    "user_limit": Status.MAX_ITER,
}


def _solver_options(solver: str, tolerance: Tolerance, max_iter: int | None,
                    time_limit_s: float | None) -> dict[str, Any]:
    eps = tolerance.tightest / 10
    if solver == "CLARABEL":
        opts: dict[str, Any] = {"tol_gap_abs": eps, "tol_gap_rel": eps, "tol_feas": eps,
                                "tol_ktratio": max(eps, 1e-12)}
        if max_iter is not None:
            opts["max_iter"] = max_iter
        if time_limit_s is not None:
            opts["time_limit"] = time_limit_s
        return opts
    if solver == "OSQP":
        from solvers.backends.osqp_ import native_settings

        opts = native_settings(tolerance, max_iter, time_limit_s)
        # CVXPY's own OSQP defaults are eps 1e-5 with polishing; ours replace them.
        opts.pop("verbose")
        return opts
    opts = {}
    if max_iter is not None:
        opts["max_iters"] = max_iter
    return opts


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
    """Solve ``qp`` through CVXPY with solver ``options.get("solver", spec.variant)``."""
    import cvxpy as cp

    options = dict(options)
    solver = str(options.pop("solver", spec.variant)).upper()
    with stopwatch() as t_build:
        x = cp.Variable(qp.n)
        cost = 0.5 * cp.quad_form(x, cp.psd_wrap(qp.P)) + qp.q @ x
        cons: list[Any] = []
        eq = ineq = lower = upper = None
        if qp.n_eq:
            eq = qp.A @ x == qp.b
            cons.append(eq)
        rows = np.flatnonzero(np.isfinite(qp.h))
        if rows.size:
            ineq = qp.G[rows] @ x <= qp.h[rows]
            cons.append(ineq)
        lo = np.flatnonzero(np.isfinite(qp.lb))
        hi = np.flatnonzero(np.isfinite(qp.ub))
        if lo.size:
            lower = x[lo] >= qp.lb[lo]
            cons.append(lower)
        if hi.size:
            upper = x[hi] <= qp.ub[hi]
            cons.append(upper)
        problem = cp.Problem(cp.Minimize(cost), cons)
    solver_opts = _solver_options(solver, tolerance, max_iter, time_limit_s)
    solver_opts.update(options)
    with stopwatch() as t_all, warnings.catch_warnings():
        # CVXPY warns "Solution may be inaccurate"; our residuals say how inaccurate.
        warnings.simplefilter("ignore", UserWarning)
        native_call(spec.name, problem.solve, solver=solver, verbose=False, **solver_opts)
    native = problem.status
    claimed = _STATUS.get(native, Status.ERROR)
    if claimed is Status.MAX_ITER and time_limit_s is not None and t_all[0] >= time_limit_s:
        # CVXPY folds iteration and time budgets into one "user_limit" status.
        claimed = Status.TIME_LIMIT
    def duals() -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        values = [c.dual_value for c in (eq, ineq, lower, upper) if c is not None]
        if any(v is None for v in values):
            return None
        yv = np.zeros(qp.n_eq) if eq is None else np.asarray(eq.dual_value, dtype=float)
        zv = np.zeros(qp.n_ineq)
        if ineq is not None:
            zv[rows] = np.asarray(ineq.dual_value, dtype=float)
        zb = np.zeros(qp.n)
        if lower is not None:
            zb[lo] -= np.asarray(lower.dual_value, dtype=float)
        if upper is not None:
            zb[hi] += np.asarray(upper.dual_value, dtype=float)
        return yv, zv, zb

    xv = y = z = z_box = certificate = None
    if x.value is not None and claimed in (Status.OPTIMAL, Status.INACCURATE, Status.MAX_ITER):
        xv = np.asarray(x.value, dtype=float)
        y, z, z_box = duals() or (None, None, None)
    elif claimed is Status.PRIMAL_INFEASIBLE:
        # On infeasibility CVXPY leaves a Farkas certificate in the duals, in our signs.
        certificate = duals()
    compile_s = float(problem.compilation_time or 0.0)
    stats = problem.solver_stats
    return make_solution(
        qp, backend=spec.name, claimed=claimed, native_status=native, tolerance=tolerance,
        x=xv, y=y, z=z, z_box=z_box, certificate=certificate,
        iterations=None if stats is None else stats.num_iters,
        setup_time_s=t_build[0] + compile_s, solve_time_s=max(t_all[0] - compile_s, 0.0),
        info={"solver": solver,
              "native_solve_time_s": None if stats is None else stats.solve_time},
    )
