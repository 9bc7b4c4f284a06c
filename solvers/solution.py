"""The result of one solve: the point, its multipliers, and residuals we computed ourselves."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from solvers.errors import BackendFailed, NotOptimal, SolverError
from solvers.problem import QP
from solvers.residuals import Residuals, compute_residuals
from solvers.tolerance import Tolerance, ToleranceLike, resolve_tolerance

__all__ = ["NotAccurate", "ResidualsLike", "SolveResult", "Solution", "Status", "judge", "make_solution"]


class Status(enum.Enum):
    """Outcome of a solve, decided by :mod:`solvers` (never copied from a backend's flag).

    OPTIMAL: the recomputed residuals meet the requested tolerance.
    INACCURATE: the backend claims a solution but the residuals miss the tolerance.
    PRIMAL_INFEASIBLE / DUAL_INFEASIBLE: an infeasibility certificate verified from the QP
    data (the problem has no feasible point / the cost is unbounded below): the backend's
    own, or one :mod:`solvers` computes when the backend's is missing or fails the check.
    MAX_ITER / TIME_LIMIT: the backend stopped on its budget (residuals still reported).
    ERROR: anything else, including a native status we do not know.
    """

    OPTIMAL = "optimal"
    INACCURATE = "inaccurate"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    ERROR = "error"


@runtime_checkable
class ResidualsLike(Protocol):
    """What every result's ``residuals`` offers: :class:`solvers.Residuals` for a QP, and
    ``onnverify.programs.ProgramResiduals`` for a program (the same ten QP residuals as
    attributes where the program is judged on its QP, plus its own, such as the exact
    penalty's ``subgradient_rel``)."""

    def is_accurate(self, tolerance: ToleranceLike = "default") -> bool:
        """Whether every residual that has a bound meets ``tolerance``."""

    def worst(self, tolerance: ToleranceLike = "default") -> tuple[str, float]:
        """The residual furthest above its bound, ``(name, residual / bound)``."""

    def summary(self) -> str:
        """One line of the relative residuals."""


@runtime_checkable
class SolveResult(Protocol):
    """The one result protocol of :class:`Solution` (a QP) and ``onnverify.ProgramResult``
    (a program): the same names with the same types.

    Attributes:
        backend: the backend name (``"structured"`` for a program's own method).
        status: a :class:`Status`, decided from residuals we recomputed.
        accurate: ``status is Status.OPTIMAL``: a point whose recomputed residuals meet
            ``tolerance``.
        x: the primal point, or ``None`` without one.
        residuals: a :class:`ResidualsLike`, or ``None`` without a point.
        tolerance: the :class:`Tolerance` judged against.
        solve_time_s: seconds spent solving.

    ``check_accurate()`` returns the result when accurate and raises :class:`NotAccurate`
    otherwise, so that a failed solve cannot pass unnoticed.
    """

    backend: str
    status: Status
    x: np.ndarray | None
    residuals: ResidualsLike | None
    tolerance: Tolerance
    solve_time_s: float

    @property
    def accurate(self) -> bool:
        """Whether the status is OPTIMAL."""

    def check_accurate(self) -> Any:
        """Return the result if accurate, else raise :class:`NotAccurate`."""


class NotAccurate(NotOptimal):
    """``check_accurate()`` found a result (a :class:`Solution` or an
    ``onnverify.ProgramResult``) that is not accurate: no point, or residuals above the
    tolerance. The analogue of pink's ``NoSolutionFound``; a :class:`NotOptimal`, so an
    ``except NotOptimal`` catches it. Carries ``result`` (and ``solution``, the same object)."""

    def __init__(self, result: Any) -> None:
        res = result.residuals
        tol = result.tolerance
        if res is None or (hasattr(res, "__len__") and len(res) == 0):
            detail = "no primal point"
        else:
            name, ratio = res.worst(tol)
            detail = f"worst residual {name} at {ratio:.3g} x its bound; {res.summary()}"
        tier = tol.name or f"primal {tol.primal:g}, dual {tol.dual:g}, gap {tol.gap:g}"
        native = getattr(result, "native_status", None)
        native_text = "" if native is None else f" (native {native!r})"
        SolverError.__init__(
            self,
            f"backend {result.backend!r}: status {result.status.name}{native_text} at tolerance "
            f"{tier}: {detail}",
            field="status",
        )
        self.result = result
        self.solution = result


@dataclass(frozen=True, eq=False)
class Solution:
    """A backend's answer to ``qp``, judged by residuals computed from the QP data.

    Attributes:
        qp: the problem this solves.
        x: primal point, or ``None`` when the backend returned none (infeasible, error).
        y: equality multipliers (length ``qp.n_eq``).
        z: inequality multipliers, ``>= 0`` at a KKT point (length ``qp.n_ineq``).
        z_box: bound multipliers: negative at an active lower bound, positive at an active
            upper bound (length ``qp.n``).
        status: :class:`Status` decided from the residuals and the native status.
        native_status: the backend's own status, verbatim.
        backend: the backend name (``"osqp"``, ``"casadi:qpoases"``...).
        iterations: iterations the backend reports (``None`` if it reports none).
        setup_time_s: time to build and factorize, in seconds.
        solve_time_s: time of the solve proper, in seconds.
        residuals: :class:`Residuals` of ``(x, y, z, z_box)``; present whenever ``x`` is.
        tolerance: the tolerance the status was judged against.
        info: backend-specific extras (never used to judge the status); after
            :func:`solvers.solve`, ``info["certificate_verified"]`` and ``info["reason"]``
            say how an infeasibility claim was judged.
        certificate: the infeasibility certificate behind PRIMAL_/DUAL_INFEASIBLE
            (``(y, z, z_box)`` or a direction ``d``), as returned by the backend; ``None``
            when there is none.

    Sign convention: ``P x + q + A'y + G'z + z_box = 0``.
    """

    qp: QP
    x: np.ndarray | None
    y: np.ndarray | None
    z: np.ndarray | None
    z_box: np.ndarray | None
    status: Status
    native_status: Any
    backend: str
    iterations: int | None
    setup_time_s: float
    solve_time_s: float
    residuals: Residuals | None
    tolerance: Tolerance
    info: dict[str, Any]
    certificate: Any = None

    @property
    def objective(self) -> float | None:
        """``1/2 x'Px + q'x`` at ``x``, or ``None`` without ``x``."""
        return None if self.x is None else self.qp.objective(self.x)

    @property
    def is_optimal(self) -> bool:
        """Whether ``status`` is OPTIMAL."""
        return self.status is Status.OPTIMAL

    def is_accurate(self, tolerance: ToleranceLike | None = None) -> bool:
        """Whether ``x`` exists and the residuals meet ``tolerance`` (default: the solve's)."""
        if self.residuals is None:
            return False
        return self.residuals.is_accurate(self.tolerance if tolerance is None else tolerance)

    @property
    def accurate(self) -> bool:
        """Whether ``status`` is OPTIMAL: a point whose recomputed residuals meet ``tolerance``
        (the same flag as ``ProgramResult.accurate``)."""
        return self.status is Status.OPTIMAL

    def check_accurate(self) -> Solution:
        """Return ``self`` if accurate, else raise :class:`NotAccurate` naming the worst residual."""
        if self.status is not Status.OPTIMAL:
            raise NotAccurate(self)
        return self

    def check_optimal(self) -> Solution:
        """Return ``self`` if OPTIMAL, else raise :class:`solvers.errors.NotOptimal`."""
        if self.status is not Status.OPTIMAL:
            raise NotOptimal(self)
        return self

    def __repr__(self) -> str:
        res = "none" if self.residuals is None else self.residuals.summary()
        return (
            f"Solution(backend={self.backend!r}, status={self.status.name}, "
            f"native_status={self.native_status!r}, iterations={self.iterations}, "
            f"setup_time_s={self.setup_time_s:.3g}, solve_time_s={self.solve_time_s:.3g}, "
            f"residuals: {res})"
        )

    def _repr_html_(self) -> str:
        """Status, objective, times and the relative residuals against the tolerance, as a table."""
        from solvers._internal.display import solution_html

        return solution_html(self)

    def _repr_markdown_(self) -> str:
        from solvers._internal.display import solution_markdown

        return solution_markdown(self)


def _vector(value: Any, length: int, name: str, backend: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (length,):
        raise BackendFailed(
            backend, ValueError(f"{name}: backend returned length {arr.size}, expected {length}")
        )
    arr.setflags(write=False)
    return arr


def make_solution(
    qp: QP,
    *,
    backend: str,
    claimed: Status,
    native_status: Any,
    tolerance: ToleranceLike,
    x: Any = None,
    y: Any = None,
    z: Any = None,
    z_box: Any = None,
    iterations: int | None = None,
    setup_time_s: float = 0.0,
    solve_time_s: float = 0.0,
    info: dict[str, Any] | None = None,
    certificate: Any = None,
) -> Solution:
    """Build a :class:`Solution`, computing residuals and deciding the status.

    ``claimed`` is the backend's native status mapped onto :class:`Status`. A claim of
    OPTIMAL (or INACCURATE, for "solved inaccurate") becomes OPTIMAL only if the residuals
    meet ``tolerance`` and INACCURATE otherwise; a claim with no ``x`` becomes ERROR unless
    it is an infeasibility. Missing multiplier vectors are taken as zero.

    ``certificate`` backs an infeasibility claim: ``(y, z, z_box)`` for PRIMAL_INFEASIBLE,
    a direction ``d`` for DUAL_INFEASIBLE. The claim stands only with a certificate verified
    from the QP data: the backend's, or, when it gives none or its one fails the check, one
    computed here from the data (a small LP, :mod:`solvers._internal.certificates`). A
    DUAL_INFEASIBLE claim on a QP whose ``P`` is certified positive definite is refused
    outright (a strictly convex QP is bounded below on a nonempty feasible set). A refused
    claim becomes ERROR with ``info["reason"]``; ``info["certificate_verified"]`` says
    whether the backend's certificate passed (``None``: it gave none).
    """
    tol = resolve_tolerance(tolerance)
    info = dict(info or {})
    xv = _vector(x, qp.n, "x", backend)
    residuals = None
    yv = zv = zbv = None
    if xv is not None:
        yv = _vector(y, qp.n_eq, "y", backend)
        zv = _vector(z, qp.n_ineq, "z", backend)
        zbv = _vector(z_box, qp.n, "z_box", backend)
        yv = _readonly_zeros(qp.n_eq) if yv is None else yv
        zv = _readonly_zeros(qp.n_ineq) if zv is None else zv
        zbv = _readonly_zeros(qp.n) if zbv is None else zbv
        residuals = compute_residuals(qp, xv, yv, zv, zbv)
    status = claimed
    if claimed in (Status.OPTIMAL, Status.INACCURATE):
        if residuals is None:
            status = Status.ERROR
            info["reason"] = f"the backend claimed {claimed.name} without a primal point"
        elif residuals.is_accurate(tol):
            status = Status.OPTIMAL
        else:
            status = Status.INACCURATE
    elif claimed in (Status.PRIMAL_INFEASIBLE, Status.DUAL_INFEASIBLE):
        from solvers._internal.certificates import judge_infeasibility

        status, certificate, verdict = judge_infeasibility(qp, claimed, certificate)
        if verdict.get("certificate_source") == "backend" and "certificate_source" in info:
            verdict.pop("certificate_source")  # re-judged: keep who first supplied it
        info.update(verdict)
    elif claimed not in (Status.MAX_ITER, Status.TIME_LIMIT, Status.ERROR):
        status = Status.ERROR
        info["reason"] = f"unknown status {claimed!r}"
    return Solution(
        qp=qp,
        x=xv,
        y=yv,
        z=zv,
        z_box=zbv,
        status=status,
        native_status=native_status,
        backend=backend,
        iterations=None if iterations is None else int(iterations),
        setup_time_s=float(setup_time_s),
        solve_time_s=float(solve_time_s),
        residuals=residuals,
        tolerance=tol,
        info=info,
        certificate=certificate,
    )


def judge(solution: Any, qp: QP, *, backend: str, tolerance: ToleranceLike) -> Solution:
    """Re-judge a backend's ``solution`` from the data of ``qp``, trusting nothing it holds.

    The residuals are recomputed from ``(x, y, z, z_box)``, the status is decided again from
    the backend's claim (``solution.status``) at ``tolerance``, and an infeasibility claim is
    verified again (see :func:`make_solution`). A solution for another QP, from another
    backend name, or not a :class:`Solution` at all is an ERROR (or ``BackendFailed``).
    """
    if not isinstance(solution, Solution):
        raise BackendFailed(backend, TypeError(
            f"solve_qp returned {type(solution).__name__}, expected a solvers.Solution"))
    info = dict(solution.info)
    claimed = solution.status if isinstance(solution.status, Status) else Status.ERROR
    if solution.qp is not qp:
        claimed = Status.ERROR
        info["reason"] = "the backend returned a Solution of another QP"
    elif solution.backend != backend:
        claimed = Status.ERROR
        info["reason"] = f"the backend returned a Solution labelled {solution.backend!r}"
    info.pop("certificate_verified", None)  # decided again below, never carried over
    if claimed is Status.OPTIMAL or claimed is Status.INACCURATE:
        info.pop("reason", None)
    return make_solution(
        qp, backend=backend, claimed=claimed, native_status=solution.native_status,
        tolerance=tolerance, x=solution.x, y=solution.y, z=solution.z, z_box=solution.z_box,
        iterations=solution.iterations, setup_time_s=solution.setup_time_s,
        solve_time_s=solution.solve_time_s, info=info, certificate=solution.certificate,
    )


def _readonly_zeros(k: int) -> np.ndarray:
    arr = np.zeros(k)
    arr.setflags(write=False)
    return arr
