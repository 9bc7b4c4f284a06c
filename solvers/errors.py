"""Exceptions raised by :mod:`solvers`.

One root, :class:`SolverError`. Leaves also subclass the matching builtin
(``ProblemError`` is a ``ValueError``) so that ``except ValueError`` keeps working for
callers who do not know this package. Every exception carries the offending values as
attributes and builds its message from them: which field, what was expected, what was
found, and where possible how to fix it.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "BackendFailed",
    "BackendNotInstalled",
    "BoundsError",
    "InvalidOptionError",
    "MissingDataError",
    "NonFiniteError",
    "NotConvexError",
    "NotOptimal",
    "NotSymmetricError",
    "ProblemError",
    "SchedulerError",
    "ShapeError",
    "SingularKKTError",
    "SolverError",
    "TaskFailedError",
    "UnknownBackend",
    "UnsupportedProblem",
]


class SolverError(Exception):
    """Root of every exception raised on purpose by :mod:`solvers`."""

    def __init__(self, message: str, *, field: str | None = None, **details: Any) -> None:
        super().__init__(message)
        self.field = field
        self.details = details


class ProblemError(SolverError, ValueError):
    """The QP data are malformed; ``field`` names the offending argument (``"P"``, ``"lb"``...)."""


class ShapeError(ProblemError):
    """An array of the QP has the wrong shape for the others."""


class NonFiniteError(ProblemError):
    """An array of the QP holds NaN, or an infinity where none is allowed."""


class NotSymmetricError(ProblemError):
    """``P`` is not symmetric."""


class NotConvexError(ProblemError):
    """``P`` is not positive semidefinite: ``direction`` is a unit vector ``d`` with
    ``d'Pd <= rayleigh_quotient < 0`` (a certified upper bound, rounding errors included), so
    the smallest eigenvalue of ``P`` is at most ``rayleigh_quotient`` and the cost is not convex
    along ``d``."""

    def __init__(self, message: str, *, field: str | None = "P", direction: Any = None,
                 rayleigh_quotient: float | None = None) -> None:
        super().__init__(message, field=field)
        self.direction = direction
        self.rayleigh_quotient = rayleigh_quotient


class BoundsError(ProblemError):
    """``lb > ub`` for some variable, or a bound is infinite on the wrong side."""


class MissingDataError(ProblemError):
    """One half of a constraint pair is given without the other (``A`` without ``b``...)."""


class InvalidOptionError(SolverError, ValueError):
    """A solve option (``tolerance=``, ``max_iter=``, ``warm_start=``, ``options=``) is invalid."""


class UnsupportedProblem(SolverError, ValueError):
    """The chosen backend cannot handle this class of problem (see its capability flags)."""

    def __init__(self, backend: str, feature: str, *, supported_by: list[str] | None = None) -> None:
        hint = f"; backends that can: {', '.join(supported_by)}" if supported_by else ""
        super().__init__(
            f"backend {backend!r} does not support {feature}{hint}",
            field="backend",
            backend=backend,
            feature=feature,
        )
        self.backend = backend
        self.feature = feature
        self.supported_by = supported_by or []


class SingularKKTError(SolverError, ArithmeticError):
    """The KKT matrix ``[[P, A'], [A, 0]]`` of an equality-constrained QP is singular.

    ``reason`` is ``"rank_deficient_A"`` (then ``dependent_rows`` lists rows of ``A`` that are
    linear combinations of the others), ``"P_not_pd_on_nullspace"`` (then ``direction`` is a
    unit vector ``d`` with ``A d = 0`` and ``d'Pd`` about 0), or ``"undiagnosed"`` (the problem
    was too large for the dense diagnosis). ``condition_estimate`` is the 1-norm condition
    estimate that triggered the error.
    """

    def __init__(
        self,
        reason: str,
        *,
        condition_estimate: float,
        dependent_rows: list[int] | None = None,
        direction: Any = None,
        curvature: float | None = None,
    ) -> None:
        if reason == "rank_deficient_A":
            what = (
                f"A is rank-deficient: rows {dependent_rows} are linear combinations of the "
                "other rows; remove them (and check that b is consistent) or use an iterative "
                "backend such as 'osqp'"
            )
        elif reason == "P_not_pd_on_nullspace":
            what = (
                "P is not positive definite on the null space of A: a direction d with A d = 0 "
                f"has d'Pd = {curvature:.3g}, so the minimizer is not unique (or the problem is "
                "unbounded); add equalities or regularize P"
            )
        else:
            what = "the problem is too large for the dense diagnosis of which part is singular"
        super().__init__(
            f"KKT matrix is singular (condition estimate {condition_estimate:.3g}): {what}",
            field="A" if reason == "rank_deficient_A" else "P",
            reason=reason,
        )
        self.reason = reason
        self.condition_estimate = condition_estimate
        self.dependent_rows = dependent_rows or []
        self.direction = direction
        self.curvature = curvature


class UnknownBackend(SolverError, LookupError):
    """No backend of that name is registered; the message suggests the nearest names."""

    def __init__(self, name: str, known: list[str], suggestions: list[str]) -> None:
        hint = f"; did you mean {' or '.join(repr(s) for s in suggestions)}?" if suggestions else ""
        super().__init__(
            f"backend={name!r} is not a known backend{hint} (known: {', '.join(known)})",
            field="backend",
        )
        self.name = name
        self.known = known
        self.suggestions = suggestions


class BackendNotInstalled(SolverError, ImportError):
    """The backend is known but its Python package is not importable."""

    def __init__(self, name: str, package: str, installed: list[str]) -> None:
        super().__init__(
            f"backend {name!r} needs the package {package!r}, which is not installed; "
            f"install it with `pip install {package}` (installed backends: {', '.join(installed)})",
            field="backend",
        )
        self.name = name
        self.package = package
        self.installed = installed


class BackendFailed(SolverError, RuntimeError):
    """The backend's own code raised; the native exception is chained as ``__cause__``."""

    def __init__(self, name: str, error: BaseException) -> None:
        super().__init__(f"backend {name!r} failed: {type(error).__name__}: {error}", field="backend")
        self.name = name
        self.error = error


class NotOptimal(SolverError, RuntimeError):
    """``Solution.check_optimal()`` found a solution whose status is not OPTIMAL.

    Carries ``solution`` (and through it the QP) for inspection.
    """

    def __init__(self, solution: Any) -> None:
        res = solution.residuals
        detail = "" if res is None else f"; residuals: {res.summary()}"
        super().__init__(
            f"backend {solution.backend!r} returned status {solution.status.name} "
            f"(native {solution.native_status!r}){detail}",
            field="status",
        )
        self.solution = solution


class SchedulerError(SolverError, ConnectionError):
    """A Dask scheduler address (``scheduler=`` of :func:`solvers.compare`) is malformed or cannot
    be reached within the timeout; ``details['address']`` is the address tried and
    ``details['timeout_s']`` the wait. :class:`onnverify.errors.SchedulerError` subclasses it."""


class TaskFailedError(SolverError, RuntimeError):
    """One task of a batch run on a pool or on Dask raised.

    ``index`` is the task's position in the input, ``item`` the input itself, and the task's
    own exception is chained as ``__cause__`` (and kept as ``error``).
    :class:`onnverify.errors.TaskFailedError` (from :func:`onnverify.campaign.map_tasks`)
    subclasses it.
    """

    def __init__(self, index: int, item: Any, error: BaseException) -> None:
        # reprlib, not repr(): a task can hold a whole scene, and its full repr on the error path
        # costs more memory than the campaign did
        import reprlib

        short = reprlib.Repr()
        short.maxstring = short.maxother = 120
        short.maxlist = short.maxtuple = short.maxdict = short.maxset = 6
        short.maxlevel = 3
        text = short.repr(item)
        if len(text) > 200:
            text = text[:197] + "..."
        super().__init__(
            f"task {index} (item={text}) failed: {type(error).__name__}: {error}",
            field="items",
            index=index,
        )
        self.index = index
        self.item = item
        self.error = error

    def __reduce__(self) -> tuple[Any, ...]:
        # Tasks run in other processes; rebuild from the constructor's own arguments.
        return (type(self), (self.index, self.item, self.error))
