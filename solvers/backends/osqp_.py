"""The ``osqp`` backend: OSQP (ADMM on the two-sided form ``l <= Cx <= u``).

Tolerance mapping: ``eps_abs = eps_rel = tightest / 10`` and polishing on, because OSQP's
stopping test is looser than our residuals (it is measured on the scaled problem and has no
dual-sign check); the iteration budget grows with the tier. OSQP's "solved" is then re-judged
by our residuals: OSQP is known to report "solved" with large errors on ill-conditioned
problems, which we report as INACCURATE.
"""

from __future__ import annotations

from typing import Any

from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance
from solvers._internal.cache import derived
from solvers._internal.native import native_call, silenced_fds
from solvers._internal.options import WarmStart
from solvers._internal.stacking import cached_two_sided
from solvers._internal.timing import stopwatch

__all__ = ["native_settings", "solve_qp"]

_STATUS = {
    "OSQP_SOLVED": Status.OPTIMAL,
    "OSQP_SOLVED_INACCURATE": Status.INACCURATE,
    "OSQP_PRIMAL_INFEASIBLE": Status.PRIMAL_INFEASIBLE,
    "OSQP_PRIMAL_INFEASIBLE_INACCURATE": Status.PRIMAL_INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE_INACCURATE": Status.DUAL_INFEASIBLE,
    "OSQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "OSQP_TIME_LIMIT_REACHED": Status.TIME_LIMIT,
}


def native_settings(tolerance: Tolerance, max_iter: int | None,
                    time_limit_s: float | None) -> dict[str, Any]:
    """OSQP settings that aim at ``tolerance`` (before the user's ``options=`` override)."""
    eps = tolerance.tightest / 10
    settings: dict[str, Any] = {
        "verbose": False,
        "eps_abs": eps,
        "eps_rel": eps,
        "eps_prim_inf": min(1e-5, eps),
        "eps_dual_inf": min(1e-5, eps),
        "polishing": True,
        "polish_refine_iter": 10,
        "max_iter": max_iter if max_iter is not None else (4000 if eps >= 1e-5 else 20000),
    }
    if time_limit_s is not None:
        settings["time_limit"] = time_limit_s
    return settings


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
    """Solve ``qp`` with OSQP; see :func:`solvers.solve`."""
    import osqp
    import scipy.sparse as sp

    ts = cached_two_sided(qp)
    P_upper = derived(qp, "P_upper", lambda: sp.triu(qp.P, format="csc"))
    settings = native_settings(tolerance, max_iter, time_limit_s)
    settings.update(options)
    solver = osqp.OSQP()
    with stopwatch() as t_setup:
        native_call(spec.name, solver.setup, P_upper, qp.q, ts.C, ts.l, ts.u, **settings)
        if warm_start is not None:
            w = ts.stack(warm_start.y, warm_start.z, warm_start.z_box)
            native_call(spec.name, solver.warm_start, x=warm_start.x, y=w)
    # OSQP prints "Polishing not needed" with printf even when verbose is off.
    with silenced_fds(), stopwatch() as t_solve:
        result = native_call(spec.name, solver.solve, raise_error=False)
    native = osqp.SolverStatus(result.info.status_val).name
    claimed = _STATUS.get(native, Status.ERROR)
    has_x = claimed in (Status.OPTIMAL, Status.INACCURATE, Status.MAX_ITER, Status.TIME_LIMIT)
    y = z = z_box = certificate = None
    if has_x:
        y, z, z_box = ts.split(result.y)
    elif claimed is Status.PRIMAL_INFEASIBLE:
        certificate = ts.split(result.prim_inf_cert)
    elif claimed is Status.DUAL_INFEASIBLE:
        certificate = result.dual_inf_cert
    return make_solution(
        qp, backend=spec.name, claimed=claimed, native_status=native, tolerance=tolerance,
        x=result.x if has_x else None, y=y, z=z, z_box=z_box,
        certificate=certificate, iterations=result.info.iter, setup_time_s=t_setup[0], solve_time_s=t_solve[0],
        info={"status_polish": int(result.info.status_polish),
              "native_setup_time_s": result.info.setup_time,
              "native_solve_time_s": result.info.solve_time},
    )
