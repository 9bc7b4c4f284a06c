"""The ``proxsuite`` and ``proxsuite:dense`` backends: ProxQP, sparse or dense.

ProxQP takes ``min 1/2 x'Hx + g'x  s.t.  Ax = b, l <= Cx <= u`` (dense also ``l_box <= x <=
u_box``) with stationarity ``Hx + g + A'y + C'z (+ z_box) = 0`` and ``z`` positive at an active
upper side: the same signs as ours, so the multipliers map block for block.

Tolerance mapping: ProxQP's default ``eps_abs = 1e-3`` does not even meet our "default" tier;
we set ``eps_abs = eps_rel = tightest / 10`` and switch on its duality-gap test with the same
bound, then re-judge with our residuals. Infinite bounds are passed as ``+-1e20`` (ProxQP's
own convention for "no bound").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance
from solvers._internal.cache import derived
from solvers._internal.native import native_call
from solvers._internal.options import WarmStart
from solvers._internal.stacking import cached_two_sided
from solvers._internal.timing import stopwatch

__all__ = ["solve_qp"]

_BIG = 1e20
_STATUS = {
    "PROXQP_SOLVED": Status.OPTIMAL,
    "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE": Status.INACCURATE,
    "PROXQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "PROXQP_PRIMAL_INFEASIBLE": Status.PRIMAL_INFEASIBLE,
    "PROXQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
}


def _writable(M):
    """``M`` itself, or a copy when one of its arrays is read-only: ProxQP's sparse ``init`` refuses
    read-only index or value arrays ("incompatible function arguments"), which a QP holding a frozen
    matrix (a scene's ``C``) passes on."""
    if M is None or all(a.flags.writeable for a in (M.data, M.indices, M.indptr)):
        return M
    return M.copy()


def _finite(v: np.ndarray) -> np.ndarray:
    return np.clip(v, -_BIG, _BIG)


def _configure(settings: Any, proxqp: Any, tolerance: Tolerance, max_iter: int | None,
               warm: bool, options: dict[str, Any]) -> None:
    eps = tolerance.tightest / 10
    settings.verbose = False
    settings.eps_abs = eps
    settings.eps_rel = eps
    settings.check_duality_gap = True
    settings.eps_duality_gap_abs = eps
    settings.eps_duality_gap_rel = eps
    # ProxQP's default infeasibility eps (1e-4) fires on merely ill-conditioned problems
    # (a P eigenvalue of 1e-7 is read as a direction of no curvature).
    settings.eps_primal_inf = min(1e-4, tolerance.tightest * 1e-3)
    settings.eps_dual_inf = min(1e-4, tolerance.tightest * 1e-3)
    settings.max_iter = max_iter if max_iter is not None else 10000
    settings.initial_guess = (
        proxqp.InitialGuess.WARM_START if warm
        else proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
    )
    for key, value in options.items():
        if not hasattr(settings, key):
            from solvers.errors import InvalidOptionError

            raise InvalidOptionError(
                f"options[{key!r}]: not a ProxQP setting", field="options"
            )
        setattr(settings, key, value)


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
    """Solve ``qp`` with ProxQP (``spec.variant`` is ``"sparse"`` or ``"dense"``)."""
    import proxsuite

    proxqp = proxsuite.proxqp
    dense = spec.variant == "dense"
    # Dense ProxQP takes bounds natively (box_constraints); sparse ProxQP only as rows of C.
    ts = cached_two_sided(qp, bounds_as_rows=not dense)
    p = qp.n_ineq + ts.bounded.size
    C, l, u = derived(qp, f"proxsuite_rows:{dense}", lambda: (
        ts.C[qp.n_eq:], _finite(ts.l[qp.n_eq:]), _finite(ts.u[qp.n_eq:])))
    with stopwatch() as t_setup:
        if dense:
            solver = proxqp.dense.QP(qp.n, qp.n_eq, p, box_constraints=True)
            _configure(solver.settings, proxqp, tolerance, max_iter, warm_start is not None,
                       options)
            Pd, Ad, Cd = derived(qp, "proxsuite_dense", lambda: (
                qp.P.toarray(), qp.A.toarray(), C.toarray()))
            native_call(
                spec.name, solver.init, Pd, qp.q, Ad, qp.b, Cd, l, u,
                _finite(qp.lb), _finite(qp.ub),
            )
        else:
            solver = proxqp.sparse.QP(qp.n, qp.n_eq, p)
            _configure(solver.settings, proxqp, tolerance, max_iter, warm_start is not None,
                       options)
            P, A = derived(qp, "proxsuite_writable", lambda: (_writable(qp.P), _writable(qp.A)))
            native_call(spec.name, solver.init, P, qp.q, A, qp.b, _writable(C), l, u)
    with stopwatch() as t_solve:
        if warm_start is not None:
            y0 = warm_start.y if warm_start.y is not None else np.zeros(qp.n_eq)
            w = ts.stack(None, warm_start.z, warm_start.z_box)[qp.n_eq:]
            if dense:
                # ProxQP 0.8 dense with box constraints diverges to NaN when z is warm-started
                # (it takes only C's multipliers and loses the box's); warm-start x and y only.
                native_call(spec.name, solver.solve, warm_start.x, y0, None)
            else:
                native_call(spec.name, solver.solve, warm_start.x, y0, w)
        else:
            native_call(spec.name, solver.solve)
    claimed, native, parts = _read_results(solver.results, qp, ts, dense)
    solve_time_s, iterations = t_solve[0], solver.results.info.iter
    solution = make_solution(
        qp, backend=spec.name, claimed=claimed, native_status=native, tolerance=tolerance,
        **parts, iterations=iterations, setup_time_s=t_setup[0], solve_time_s=solve_time_s,
    )
    # ProxQP stops on its own scaling of the residuals and of the duality gap, which can leave
    # our gap or complementarity just outside the tier (seen: gap 1.08e-6 at the default tier
    # after PROXQP_SOLVED). Up to two warm-started re-solves at 100x tighter eps each close it;
    # the answer is then re-judged like any other, so a failure stays INACCURATE.
    for _ in range(2):
        if not (claimed is Status.OPTIMAL and solution.status is Status.INACCURATE):
            break
        settings = solver.settings
        for name in ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"):
            setattr(settings, name, getattr(settings, name) / 100)
        settings.initial_guess = proxqp.InitialGuess.WARM_START
        z_warm = None if dense else ts.stack(None, parts["z"], parts["z_box"])[qp.n_eq:]
        with stopwatch() as t_refine:
            native_call(spec.name, solver.solve, parts["x"], parts["y"], z_warm)
        claimed, native, parts = _read_results(solver.results, qp, ts, dense)
        solve_time_s += t_refine[0]
        iterations += solver.results.info.iter
        solution = make_solution(
            qp, backend=spec.name, claimed=claimed, native_status=native, tolerance=tolerance,
            **parts, iterations=iterations, setup_time_s=t_setup[0], solve_time_s=solve_time_s,
        )
    return solution


def _read_results(res: Any, qp: QP, ts: Any, dense: bool) -> tuple[Status, str, dict[str, Any]]:
    """Our status claim, the native status and ``x, y, z, z_box, certificate`` from ProxQP's results."""
    native = res.info.status.name
    claimed = _STATUS.get(native, Status.ERROR)
    has_x = claimed in (Status.OPTIMAL, Status.INACCURATE, Status.MAX_ITER)
    x = y = z = z_box = certificate = None
    if claimed is Status.PRIMAL_INFEASIBLE:
        # ProxQP leaves the Farkas certificate in (y, z).
        zz = np.array(res.z)
        if dense:
            certificate = (np.array(res.y), zz[: qp.n_ineq], zz[qp.n_ineq:])
        else:
            certificate = ts.split(np.concatenate([np.array(res.y), zz]))
    elif claimed is Status.DUAL_INFEASIBLE:
        certificate = np.array(res.x)  # the unbounded direction
    if has_x:
        x = np.array(res.x)
        y = np.array(res.y)
        zz = np.array(res.z)
        if dense:
            z = zz[: qp.n_ineq]
            z_box = zz[qp.n_ineq:]
        else:
            _, z, z_box = ts.split(np.concatenate([y, zz]))
    return claimed, native, {"x": x, "y": y, "z": z, "z_box": z_box, "certificate": certificate}
