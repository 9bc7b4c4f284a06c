"""The ``clarabel`` backend: Clarabel (interior point for conic programs) called directly,
without CVXPY's modelling layer.

The QP becomes Clarabel's cone program ``min 1/2 x'Px + q'x  s.t.  Mx + s = r, s in K`` with
the rows ``M = [A; G; I_u; -I_l]``, ``r = [b; h; ub; -lb]`` over the cone ``K = {0}^p x R_+^m``
(the zero cone for ``A x = b``, the nonnegative cone for ``G x <= h`` and the finite bounds;
rows with an infinite right-hand side are left out). Clarabel's stationarity is
``Px + q + M'w = 0`` with ``w`` in the dual cone, so ``y`` and ``z`` are its blocks and
``z_box = w_u - w_l`` (scattered back onto the bounded coordinates): the same signs as ours.

Tolerance mapping (as for ``cvxpy``, which calls the same solver): ``tol_gap_abs = tol_gap_rel =
tol_feas = tightest / 10`` and ``tol_ktratio`` likewise; ``time_limit_s`` is Clarabel's own
``time_limit``. Infeasibility: on PrimalInfeasible Clarabel's ``w`` is a Farkas certificate
(``M'w = 0``, ``r'w < 0``), on DualInfeasible its ``x`` is the direction; both are verified
from the QP data before the claim stands (:func:`solvers.solution.make_solution`). The
"Almost" statuses are claims at a reduced accuracy: a solution is re-judged by our residuals
(usually INACCURATE), an infeasibility still needs its certificate to pass.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance
from solvers._internal.cache import derived
from solvers._internal.native import native_call
from solvers._internal.options import WarmStart
from solvers._internal.timing import stopwatch

__all__ = ["cone_form", "native_settings", "solve_qp"]

_STATUS = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.INACCURATE,
    "PrimalInfeasible": Status.PRIMAL_INFEASIBLE,
    "AlmostPrimalInfeasible": Status.PRIMAL_INFEASIBLE,
    "DualInfeasible": Status.DUAL_INFEASIBLE,
    "AlmostDualInfeasible": Status.DUAL_INFEASIBLE,
    "MaxIterations": Status.MAX_ITER,
    "MaxTime": Status.TIME_LIMIT,
    # NumericalError, InsufficientProgress, Unsolved, CallbackTerminated: ERROR (the default)
}


class ConeForm(NamedTuple):
    """The QP as Clarabel's cone program (see the module docstring).

    Attributes:
        P_upper: upper triangle of ``P`` (CSC).
        M: the constraint rows ``[A; G_finite; I_u; -I_l]`` (CSC).
        r: their right-hand sides.
        ineq_rows: indices of the rows of ``G`` kept (finite ``h``).
        upper, lower: the coordinates with a finite upper / lower bound.
    """

    P_upper: Any
    M: Any
    r: np.ndarray
    ineq_rows: np.ndarray
    upper: np.ndarray
    lower: np.ndarray


def cone_form(qp: QP) -> ConeForm:
    """Clarabel's data for ``qp`` (computed once per QP object and cached)."""
    return derived(qp, "clarabel_cone", lambda: _cone_form(qp))


def _cone_form(qp: QP) -> ConeForm:
    import scipy.sparse as sp

    rows = np.flatnonzero(np.isfinite(qp.h))
    upper = np.flatnonzero(np.isfinite(qp.ub))
    lower = np.flatnonzero(np.isfinite(qp.lb))
    eye = sp.identity(qp.n, format="csr")
    M = sp.vstack([qp.A, qp.G[rows], eye[upper], -eye[lower]], format="csc")
    r = np.concatenate([qp.b, qp.h[rows], qp.ub[upper], -qp.lb[lower]])
    return ConeForm(sp.triu(qp.P, format="csc"), M, r, rows, upper, lower)


def native_settings(tolerance: Tolerance, max_iter: int | None,
                    time_limit_s: float | None) -> dict[str, Any]:
    """Clarabel settings that aim at ``tolerance`` (before the user's ``options=`` override)."""
    eps = tolerance.tightest / 10
    settings: dict[str, Any] = {"verbose": False, "tol_gap_abs": eps, "tol_gap_rel": eps,
                                "tol_feas": eps, "tol_ktratio": max(eps, 1e-12)}
    if max_iter is not None:
        settings["max_iter"] = max_iter
    if time_limit_s is not None:
        settings["time_limit"] = float(time_limit_s)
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
    """Solve ``qp`` with Clarabel's ``DefaultSolver``; see :func:`solvers.solve`."""
    import clarabel

    from solvers.errors import InvalidOptionError

    form = cone_form(qp)
    settings = clarabel.DefaultSettings()
    for key, value in {**native_settings(tolerance, max_iter, time_limit_s), **options}.items():
        if not hasattr(settings, key):
            raise InvalidOptionError(f"options[{key!r}]: not a Clarabel setting", field="options")
        setattr(settings, key, value)
    n_ineq = form.M.shape[0] - qp.n_eq
    cones = [c for c, size in ((clarabel.ZeroConeT(qp.n_eq), qp.n_eq),
                               (clarabel.NonnegativeConeT(n_ineq), n_ineq)) if size]
    with stopwatch() as t_setup:
        solver = native_call(spec.name, clarabel.DefaultSolver, form.P_upper, qp.q, form.M,
                             form.r, cones, settings)
    with stopwatch() as t_solve:
        result = native_call(spec.name, solver.solve)
    native = str(result.status)
    claimed = _STATUS.get(native, Status.ERROR)
    x = y = z = z_box = certificate = None
    if claimed in (Status.OPTIMAL, Status.INACCURATE, Status.MAX_ITER, Status.TIME_LIMIT):
        x = np.array(result.x)
        y, z, z_box = _multipliers(qp, form, np.array(result.z))
    elif claimed is Status.PRIMAL_INFEASIBLE:
        certificate = _multipliers(qp, form, np.array(result.z))
    elif claimed is Status.DUAL_INFEASIBLE:
        certificate = np.array(result.x)
    return make_solution(
        qp, backend=spec.name, claimed=claimed, native_status=native, tolerance=tolerance,
        x=x, y=y, z=z, z_box=z_box, certificate=certificate, iterations=int(result.iterations),
        setup_time_s=t_setup[0], solve_time_s=t_solve[0],
        info={"native_solve_time_s": float(result.solve_time)},
    )


def _multipliers(qp: QP, form: ConeForm, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(y, z, z_box)`` in our signs from Clarabel's dual ``w`` over the rows of ``M``."""
    p, k, nu = qp.n_eq, form.ineq_rows.size, form.upper.size
    y = w[:p]
    z = np.zeros(qp.n_ineq)
    z[form.ineq_rows] = w[p:p + k]
    z_box = np.zeros(qp.n)
    z_box[form.upper] += w[p + k:p + k + nu]
    z_box[form.lower] -= w[p + k + nu:]
    return y, z, z_box
