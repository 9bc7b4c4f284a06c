"""``solvers.solve``: one entry point over every backend."""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator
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
        time_limit_s: wall-clock budget in seconds. Backends with the ``time_limit``
            capability enforce it natively; for the others (ProxQP, the CasADi plugins) the
            solve runs in a worker process killed at the limit, and the Solution says
            TIME_LIMIT (that path takes no ``warm_start``, ``max_iter`` or ``options``).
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
    native = spec.capabilities.time_limit
    check_supported(qp, spec.name)
    max_iter, options = check_max_iter(max_iter), check_options(options)
    if limit is not None and spec.name != "direct" and not _IN_PROCESS.get():
        # A native limit does not bound everything (OSQP's excludes its setup: a 49 s KKT
        # factorization under time_limit_s=1), and ProxQP or the CasADi plugins have none: the
        # solve runs in a worker process killed at the limit (status TIME_LIMIT), with the
        # native limit passed on where there is one, so every solve is bounded.
        return _solve_in_killable_worker(qp, spec.name, tol, limit, warm, max_iter, options, native)
    if not native:
        limit = None  # in a worker (or compare's own harness) the kill enforces it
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


#: True where solve() must run in this process (inside a solve worker, or in compare's harness,
#: which enforces the limit itself); then a time limit is only the backend's native one.
_IN_PROCESS: contextvars.ContextVar[bool] = contextvars.ContextVar("solvers_in_process", default=False)


@contextlib.contextmanager
def in_process() -> Iterator[None]:
    """Within this block :func:`solve` never starts a worker process for ``time_limit_s``."""
    token = _IN_PROCESS.set(True)
    try:
        yield
    finally:
        _IN_PROCESS.reset(token)


def _solve_in_killable_worker(qp: QP, name: str, tol: Any, limit: float, warm: Any,
                              max_iter: int | None, options: dict[str, Any] | None,
                              native: bool) -> Solution:
    from solvers._internal.timelimit import solve_with_hard_limit

    extras = [k for k, v in (("warm_start", warm), ("max_iter", max_iter), ("options", options)) if v]
    if extras:
        raise InvalidOptionError(
            f"time_limit_s: backend {name!r}: with a time limit the solve runs in a worker process "
            f"killed at the limit (no native time limit{' covers setup' if native else ''}), which does not take "
            f"{', '.join(extras)}; drop {'it' if len(extras) == 1 else 'them'} or time_limit_s",
            field="time_limit_s",
        )
    try:
        answer = solve_with_hard_limit(qp, name, tol, limit, native_limit=native)
    except SolverError:
        raise
    except Exception as err:  # noqa: BLE001 - the worker's failure is named, not a traceback
        raise BackendFailed(name, err) from err
    if answer is None:
        if native:  # no worker here (no fork): the native limit is all there is
            with in_process():
                return solve(qp, name, tolerance=tol, time_limit_s=limit)
        raise InvalidOptionError(
            f"time_limit_s: backend {name!r} has no native time limit and no worker process can be "
            f"started here to enforce one; backends that can: {', '.join(_supporting('time_limit'))}",
            field="time_limit_s",
        )
    from solvers.solution import Status, make_solution

    # The worker's Solution was judged there; it is judged again here from qp (the one rule)
    claimed = Status(answer.status) if answer.status else (Status.OPTIMAL if answer.found else Status.ERROR)
    return make_solution(qp, backend=name, claimed=claimed, native_status=answer.native_status, tolerance=tol,
                         x=answer.x, y=answer.y, z=answer.z, z_box=answer.z_box, iterations=answer.iterations,
                         setup_time_s=answer.setup_time_s, solve_time_s=answer.solve_time_s,
                         info={"time_limit": "enforced by killing a worker process"})
