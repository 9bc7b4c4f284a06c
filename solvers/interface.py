"""``solvers.solve``: one entry point over every backend."""

from __future__ import annotations

from typing import Any

from solvers.errors import BackendFailed, InvalidOptionError, ProblemError, SolverError, UnsupportedProblem
from solvers.problem import QP
from solvers.registry import all_backends, get_backend, load_backend
from solvers.solution import Solution, judge
from solvers.tolerance import ToleranceLike, resolve_tolerance
from solvers._internal.options import (
    check_max_iter,
    check_options,
    check_time_limit,
    check_warm_start,
)

__all__ = ["solve"]


def _supporting(flag: str) -> list[str]:
    return [n for n in all_backends() if getattr(get_backend(n).capabilities, flag)]


def check_supported(qp: QP, name: str) -> None:
    """Raise :class:`UnsupportedProblem` if backend ``name`` cannot handle the class of ``qp``."""
    caps = get_backend(name).capabilities
    if qp.has_inequalities and not caps.inequalities:
        raise UnsupportedProblem(name, "inequality constraints G x <= h",
                                 supported_by=_supporting("inequalities"))
    if qp.has_bounds and not caps.bounds:
        raise UnsupportedProblem(name, "bounds lb <= x <= ub", supported_by=_supporting("bounds"))
    if qp.has_equalities and qp.has_inequalities and not caps.equalities_with_inequalities:
        raise UnsupportedProblem(
            name, "equality and inequality rows in one problem",
            supported_by=_supporting("equalities_with_inequalities"),
        )
    if caps.max_n is not None and qp.n > caps.max_n:
        raise UnsupportedProblem(
            name, f"problems with n = {qp.n} > {caps.max_n} variables (its cost grows like n^3)",
            supported_by=[n for n in all_backends() if get_backend(n).capabilities.max_n is None],
        )


def solve(
    qp: QP,
    backend: str = "direct",
    *,
    tolerance: ToleranceLike = "default",
    warm_start: Any = None,
    max_iter: int | None = None,
    time_limit_s: float | None = None,
    options: dict[str, Any] | None = None,
) -> Solution:
    """Solve ``min 1/2 x'Px + q'x  s.t.  Ax = b, Gx <= h, lb <= x <= ub`` with ``backend``.

    Args:
        qp: the problem.
        backend: a name from :func:`solvers.available_backends` (``"direct"``, ``"osqp"``,
            ``"proxsuite"``, ``"proxsuite:dense"``, ``"cvxpy"``, ``"cvxpy:osqp"``,
            ``"casadi:<plugin>"``...).
        tolerance: ``"low"`` (1e-3), ``"default"`` (1e-6), ``"high"`` (1e-9) or a
            :class:`solvers.Tolerance`; mapped to the backend's native options, and the
            status is OPTIMAL only if our recomputed residuals meet it.
        warm_start: a previous :class:`Solution` or a primal guess (backends with the
            ``warm_start`` capability only).
        max_iter: iteration budget (ignored by ``direct``, which does not iterate).
        time_limit_s: wall-clock budget in seconds (backends with ``time_limit`` only).
        options: native options passed verbatim, overriding ours.

    Returns:
        A :class:`Solution` re-judged here from ``qp`` whatever the backend returned: its
        residuals recomputed, OPTIMAL only if they meet ``tolerance``, PRIMAL_/DUAL_INFEASIBLE
        only with a certificate verified from the data (see :func:`solvers.solution.judge`).

    Raises:
        UnknownBackend, BackendNotInstalled: the lookup failed.
        UnsupportedProblem: the backend cannot handle this problem class.
        InvalidOptionError: a bad keyword value.
        BackendFailed: the backend's own code raised (chained).
        SingularKKTError: ``direct`` met a singular KKT matrix.
    """
    if not isinstance(qp, QP):
        raise ProblemError(f"qp: expected a solvers.QP, got {type(qp).__name__}", field="qp")
    spec, module = load_backend(backend)
    tol = resolve_tolerance(tolerance)
    warm = check_warm_start(warm_start, qp.n, qp.n_eq, qp.n_ineq)
    if warm is not None and not spec.capabilities.warm_start:
        raise InvalidOptionError(
            f"warm_start: backend {spec.name!r} does not use a warm start; pass warm_start=None",
            field="warm_start",
        )
    limit = check_time_limit(time_limit_s)
    if limit is not None and not spec.capabilities.time_limit and spec.name != "direct":
        raise InvalidOptionError(
            f"time_limit_s: backend {spec.name!r} cannot enforce a time limit; backends that "
            f"can: {', '.join(_supporting('time_limit'))}",
            field="time_limit_s",
        )
    check_supported(qp, spec.name)
    max_iter, options = check_max_iter(max_iter), check_options(options)
    try:
        answer = module.solve_qp(qp, spec, tolerance=tol, warm_start=warm, max_iter=max_iter,
                                 time_limit_s=limit, options=options)
    except SolverError:
        raise
    except Exception as err:  # noqa: BLE001 - a bug in any backend module (or plug-in) is named, not a traceback
        raise BackendFailed(spec.name, err) from err
    # The one place every answer is judged: whatever the backend module computed or claimed,
    # the residuals are recomputed from qp and the status decided again (solution.judge).
    return judge(answer, qp, backend=spec.name, tolerance=tol)
