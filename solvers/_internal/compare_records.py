"""The rows of a backend comparison: a competitor's :class:`Answer`, its :class:`Judgement`
and the :class:`Run` row (re-exported by :mod:`solvers.comparison`, which documents them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.residuals import Residuals
from solvers.solution import Solution, Status

__all__ = ["Answer", "Judgement", "Run"]


@dataclass(frozen=True, eq=False)
class Answer:
    """What a runner returns (a runner on a QP may return a :class:`solvers.Solution` instead).

    Attributes:
        x: the point, or ``None``.
        found: the runner's own claim that ``x`` solves the problem; never used to judge
            success, only to measure how often the claim was right.
        native_status: the method's own status text.
        setup_time_s, solve_time_s: the method's own times, in seconds.
        iterations: iterations, if any.
        y, z, z_box: multipliers (equalities, inequalities, bounds), if any.
        status: why nothing was found (a :class:`solvers.Status` value such as
            ``"max_iter"``), empty when unknown.
        residuals: residuals :func:`solvers.solve` already computed from the QP data, kept
            to save recomputing them (never a runner's own).
        check_time_s: seconds of the call outside the method's own setup and solve (our
            conversion to the native form, validation, the residual check), when measured
            where the solve ran (a worker process); ``None``: the harness measures it.
    """

    x: np.ndarray | None
    found: bool
    native_status: str
    setup_time_s: float
    solve_time_s: float
    iterations: int | None = None
    y: np.ndarray | None = None
    z: np.ndarray | None = None
    z_box: np.ndarray | None = None
    status: str = ""
    residuals: Residuals | None = None
    check_time_s: float | None = None

    @classmethod
    def from_solution(cls, solution: Solution, *, keep_residuals: bool = False) -> Answer:
        """The answer a :class:`solvers.Solution` gives (found = the backend claimed a solution).

        ``keep_residuals`` keeps the residuals :func:`solvers.solve` computed from the QP data
        (saving a recomputation); never for a Solution built by a runner, whose residuals
        could say anything.
        """
        return cls(
            residuals=solution.residuals if keep_residuals else None,
            x=solution.x, found=solution.status in _CLAIMS_FOUND and solution.x is not None,
            native_status=str(solution.native_status), setup_time_s=solution.setup_time_s,
            solve_time_s=solution.solve_time_s, iterations=solution.iterations, y=solution.y,
            z=solution.z, z_box=solution.z_box, status=solution.status.value,
        )


@dataclass(frozen=True)
class Judgement:
    """Relative residuals of an answer, recomputed from the problem data, and the verdict.

    Attributes:
        primal: relative primal infeasibility.
        dual: relative stationarity / dual-sign residual (NaN where it does not apply).
        gap: relative complementarity / duality gap (NaN where it does not apply).
        accurate: whether the answer meets the tolerance tier.
    """

    primal: float
    dual: float
    gap: float
    accurate: bool


# Statuses by which a backend claims to have found a solution (INACCURATE is a claim of
# "solved" whose residuals we found outside the tier).
_CLAIMS_FOUND = frozenset({Status.OPTIMAL, Status.INACCURATE})


@dataclass(frozen=True)
class Run:
    """One row: a backend on a problem at a tolerance tier (times are medians over repeats).

    Attributes:
        problem, program, edges: the problem's name, program kind and scene size.
        backend, tolerance: the backend (or runner) name and the tier name.
        status: our verdict (``optimal``, ``inaccurate``, ``time_limit``, ``unsupported``,
            ``error``, or why nothing was found); native_status: the backend's own.
        found: the backend's own claim of a solution; success: ours (found, residuals within
            the tier, the timed span :attr:`time_s` within the time limit).
        setup_time_s, solve_time_s: the backend's own setup (native data structures,
            factorization) and solve times in seconds; iterations: its count.
        primal_residual, dual_residual, duality_gap: relative infinity norms (primal
            infeasibility; worst of stationarity and dual sign; worst of complementarity and
            gap), NaN without a point.
        error_vs_reference: ``||x - x_ref||_inf / max(1, ||x_ref||_inf)``, NaN without one.
        overhead_s: the harness's own time outside the timed span (sending a problem to a
            worker process, copying answers).
        message: the error of a failed run.
        build_time_s: building the problem from its input for this run (``BenchProblem.build``:
            the scene program and its QP, for every competitor alike), 0 without a build.
        check_time_s: the rest of the call to the backend or runner outside its own setup and
            solve (our conversion to its native form, validation, and the residual check that
            decides the verdict).
        phases: the phases summed in :attr:`time_s`, in order, joined by ``+``
            (``"build+setup+solve+check"``).
    """

    problem: str
    program: str
    edges: int | None
    backend: str
    tolerance: str
    status: str
    native_status: str
    found: bool
    success: bool
    setup_time_s: float
    solve_time_s: float
    iterations: int | None
    primal_residual: float
    dual_residual: float
    duality_gap: float
    error_vs_reference: float
    overhead_s: float = 0.0
    message: str = ""
    build_time_s: float = 0.0
    check_time_s: float = 0.0
    phases: str = ""

    @property
    def time_s(self) -> float:
        """The timed span, problem in to judged answer out, the same for every backend:
        ``build_time_s + setup_time_s + solve_time_s + check_time_s``."""
        return self.build_time_s + self.setup_time_s + self.solve_time_s + self.check_time_s
