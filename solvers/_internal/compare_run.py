"""Running and judging one (problem, backend, tier) of a comparison: repeats, medians, the
BLAS thread limit, and the verdict from residuals recomputed from the problem data (the rule
of :mod:`solvers.compare`)."""

from __future__ import annotations

import functools
import math
import statistics
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

import solvers.interface
from solvers._internal.compare_records import Answer, Judgement, Run
from solvers._internal.timelimit import solve_with_hard_limit
from solvers.errors import SolverError, UnsupportedProblem
from solvers.registry import get_backend
from solvers.residuals import compute_residuals
from solvers.solution import Solution, Status
from solvers.tolerance import Tolerance

if TYPE_CHECKING:
    from solvers.compare import BenchProblem

__all__ = ["judge_qp", "run_one"]

# The real solve: a stand-in (benchmarks/bench_harness.py) runs in-process, never in a worker.
_REAL_SOLVE = solvers.interface.solve


def judge_qp(problem: BenchProblem, answer: Answer, tolerance: Tolerance) -> Judgement:
    """KKT residuals of ``answer`` on ``problem.qp`` (:func:`solvers.compute_residuals`)."""
    res = answer.residuals
    if res is None:
        res = compute_residuals(problem.qp, answer.x, answer.y, answer.z, answer.z_box)
    return Judgement(
        primal=res.primal_rel,
        dual=_worst(res.stationarity_rel, res.dual_sign_rel),
        gap=_worst(res.complementarity_rel, res.gap_rel),
        accurate=res.is_accurate(tolerance),
    )


def _worst(a: float, b: float) -> float:
    # max() that propagates NaN (builtin max drops it depending on the order).
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


def _tier_name(tol: Tolerance) -> str:
    return tol.name or f"p{tol.primal:g}/d{tol.dual:g}/g{tol.gap:g}"


def _solve_once(problem: BenchProblem, backend: str, tol: Tolerance,
                time_limit_s: float | None) -> Answer:
    runner = problem.runners.get(backend)
    if runner is not None:
        out = runner(problem, tol, time_limit_s)
        return Answer.from_solution(out) if isinstance(out, Solution) else out
    if problem.qp is None:
        raise UnsupportedProblem(backend, f"program {problem.program!r} (it has no QP form)",
                                 supported_by=sorted(problem.runners))
    if backend not in _registered():
        # A runner that other problems bring (e.g. "structured") but this one does not.
        raise UnsupportedProblem(backend, f"program {problem.program!r}",
                                 supported_by=sorted(problem.runners) or None)
    native = get_backend(backend).capabilities.time_limit
    if (not native and backend != "direct" and time_limit_s is not None
            and solvers.interface.solve is _REAL_SOLVE):
        # No native limit: solved in a worker process killed at the limit (issue 14). Not
        # direct, the reference: one sparse LU, bounded, accepted with a limit by solve().
        answer = solve_with_hard_limit(problem.qp, backend, tol, time_limit_s)
        if answer is not None:
            return answer
    limit = time_limit_s if native else None
    # solvers.solve computed the residuals itself from problem.qp; they are kept. (Looked up
    # on the module at each call, so that benchmarks/bench_harness.py can stand in for it.)
    solution = solvers.interface.solve(problem.qp, backend, tolerance=tol, time_limit_s=limit)
    return Answer.from_solution(solution, keep_residuals=True)


def _error_row(problem: BenchProblem, backend: str, tier: str, err: BaseException) -> Run:
    nan = math.nan
    status = "unsupported" if type(err).__name__ == "UnsupportedProblem" else "error"
    return Run(problem.name, problem.program, problem.edges, backend, tier, status,
               type(err).__name__, False, False, 0.0, 0.0, None, nan, nan, nan, nan, 0.0,
               f"{type(err).__name__}: {err}")


def _median(values: list[float]) -> float:
    return values[0] if len(values) == 1 else statistics.median(values)


def _status(answer: Answer, found: bool, accurate: bool, in_time: bool) -> str:
    # Our own verdict, in the words of solvers.Status: a claim checked against residuals.
    if not in_time:
        return Status.TIME_LIMIT.value
    if not found:
        return answer.status if answer.status not in ("", Status.OPTIMAL.value,
                                                      Status.INACCURATE.value) else "not_found"
    return Status.OPTIMAL.value if accurate else Status.INACCURATE.value


def run_one(task: tuple[BenchProblem, str, Tolerance, int, float, int | None]) -> Run:
    """Run one (problem, backend, tier) ``repeats`` times and judge it; a campaign task.

    Public only so that a process pool or Dask worker can import it.
    """
    problem, backend, tol, repeats, time_limit_s, blas_threads = task
    if blas_threads is None:  # the caller holds the limit (a serial compare): no context to enter
        return _run_repeats(problem, backend, tol, repeats, time_limit_s)
    with _blas_limit(blas_threads):
        return _run_repeats(problem, backend, tol, repeats, time_limit_s)


@contextmanager
def _blas_limit(threads: int | None) -> Iterator[None]:
    # On a loaded machine a multithreaded BLAS spin-waits: a 68x68 eigh took 0.1 s instead of
    # 0.4 ms. Single-threaded BLAS is also what the QP backends themselves use.
    controller = _blas_controller() if threads is not None else None
    if controller is None:
        yield
        return
    with controller.limit(limits=threads, user_api="blas"):
        yield


@functools.lru_cache(maxsize=1)
def _registered() -> frozenset[str]:
    from solvers.registry import all_backends

    return frozenset(all_backends())


@functools.lru_cache(maxsize=1)
def _blas_controller() -> Any:
    # Inspecting the loaded BLAS libraries costs ~0.3 ms; do it once per process, so that a
    # run's harness overhead stays a few microseconds.
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return None
    return ThreadpoolController()


def _run_repeats(problem: BenchProblem, backend: str, tol: Tolerance, repeats: int,
                 time_limit_s: float) -> Run:
    tier = _tier_name(tol)
    walls, setups, solves = [], [], []
    answer = None
    for _ in range(repeats):
        start = time.perf_counter()
        try:
            answer = _solve_once(problem, backend, tol, time_limit_s)
        except SolverError as err:
            return _error_row(problem, backend, tier, err)
        except Exception as err:  # noqa: BLE001 - a competitor's bug is that competitor's failure
            if problem.runners.get(backend) is None:
                raise
            return _error_row(problem, backend, tier, err)
        walls.append(time.perf_counter() - start)
        setups.append(answer.setup_time_s)
        solves.append(answer.solve_time_s)
        if answer.setup_time_s + answer.solve_time_s > time_limit_s:
            break  # a failure already: repeating it only costs more time over the limit
    assert answer is not None
    setup_s, solve_s = _median(setups), _median(solves)
    overhead_s = max(0.0, _median([w - a - b for w, a, b in zip(walls, setups, solves)]))
    nan = math.nan
    primal = dual = gap = err_ref = nan
    accurate = False
    if answer.x is not None:
        # Recomputed here from the problem data: an answer built by anyone is judged the same way.
        judge = judge_qp if problem.qp is not None else problem.judge
        verdict = judge(problem, answer, tol)
        primal, dual, gap, accurate = verdict.primal, verdict.dual, verdict.gap, verdict.accurate
        ref = problem.reference_x  # validated: a read-only float vector of the QP's size
        if ref is not None and ref.size:
            x = np.asarray(answer.x, dtype=float)
            # ndarray methods, not np.max: the harness's own cost per run is part of its budget
            err_ref = float(np.abs(x - ref).max()) / max(1.0, problem.reference_scale)
        elif ref is not None:
            err_ref = 0.0
    found = bool(answer.found and answer.x is not None)
    in_time = setup_s + solve_s <= time_limit_s
    return Run(
        problem=problem.name, program=problem.program, edges=problem.edges, backend=backend,
        tolerance=tier, status=_status(answer, found, accurate, in_time),
        native_status=answer.native_status, found=found, success=bool(found and accurate and in_time),
        setup_time_s=setup_s, solve_time_s=solve_s, iterations=answer.iterations,
        primal_residual=primal, dual_residual=dual, duality_gap=gap, error_vs_reference=err_ref,
        overhead_s=overhead_s,
    )
