"""Running and judging one (problem, backend, tier) of a comparison: repeats, medians, the
BLAS thread limit, and the verdict from residuals recomputed from the problem data (the rule
of :mod:`solvers.comparison`)."""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import statistics
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

import solvers.interface
from solvers._internal.cache import forget
from solvers._internal.compare_records import Answer, Judgement, Run
from solvers._internal.timelimit import solve_with_hard_limit
from solvers._internal.timing import PHASES
from solvers.errors import SolverError, UnsupportedProblem
from solvers.problem import QP
from solvers.registry import get_backend
from solvers.residuals import compute_residuals
from solvers.solution import Solution, Status
from solvers.tolerance import Tolerance

if TYPE_CHECKING:
    from solvers.comparison import BenchProblem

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
                time_limit_s: float) -> tuple[Answer, BenchProblem, float, float]:
    """One timed run: ``(answer, the problem it answered, build seconds, check seconds)``.

    The span is the same for every competitor: the problem built from its input when it has a
    ``build`` (phase build), the backend's or runner's call (its own setup and solve, plus the
    rest of the call: conversion, validation, residuals; phase check). Without a build the
    QP's cached native forms are dropped first, so that every repeat converts it again.
    """
    view, build_s = problem, 0.0
    if problem.build is not None:
        start = time.perf_counter()
        built = problem.build(problem)
        build_s = time.perf_counter() - start
        view = _built_view(problem, built)
    elif problem.qp is not None:
        forget(problem.qp)
    if build_s >= time_limit_s:
        return (Answer(x=None, found=False, native_status="", setup_time_s=0.0,
                       solve_time_s=0.0, status=Status.TIME_LIMIT.value), view, build_s, 0.0)
    start = time.perf_counter()
    out = _call(view, backend, tol, time_limit_s - build_s)
    call_s = time.perf_counter() - start
    answer = _checked_answer(out, view, backend)
    if answer.check_time_s is not None:
        check_s = answer.check_time_s
    else:
        check_s = max(0.0, call_s - answer.setup_time_s - answer.solve_time_s)
    return answer, view, build_s, check_s


def _call(problem: BenchProblem, backend: str, tol: Tolerance, time_limit_s: float) -> Any:
    runner = problem.runners.get(backend)
    if runner is not None:
        return runner(problem, tol, time_limit_s)
    if problem.qp is None:
        raise UnsupportedProblem(backend, f"program {problem.program!r} (it has no QP form)",
                                 supported_by=sorted(problem.runners))
    if backend not in _registered():
        # A runner that other problems bring (e.g. "structured") but this one does not.
        raise UnsupportedProblem(backend, f"program {problem.program!r}",
                                 supported_by=sorted(problem.runners) or None)
    native = get_backend(backend).capabilities.time_limit
    if backend != "direct" and solvers.interface.solve is _REAL_SOLVE:
        # Solved in a worker process killed at the limit (issue 14): no native limit (ProxQP,
        # CasADi) or one that leaves the setup out (OSQP's KKT factorization ran 70-350 s under a
        # 10 s limit); the native limit is passed on where there is one. Not direct, the
        # reference. The worker times its own phases, so the pipe is outside the span.
        answer = solve_with_hard_limit(problem.qp, backend, tol, time_limit_s, native_limit=native)
        if answer is not None:
            return answer
    limit = time_limit_s if native else None
    # solvers.solve computed the residuals itself from problem.qp; they are kept. (Looked up
    # on the module at each call, so that benchmarks/bench_harness.py can stand in for it.)
    with solvers.interface.in_process():  # this harness enforces the limit itself
        solution = solvers.interface.solve(problem.qp, backend, tolerance=tol, time_limit_s=limit)
    return Answer.from_solution(solution, keep_residuals=True)


def _built_view(problem: BenchProblem, built: Any) -> BenchProblem:
    """``problem`` with the ``(qp, source)`` its build returned (a shallow copy: the
    reference, runners and judge stay shared)."""
    if not (isinstance(built, tuple) and len(built) == 2):
        raise _MalformedAnswer(f"{problem.name}.build: expected a (qp, source) pair, got "
                               f"{type(built).__name__}")
    qp, source = built
    if (qp is None) != (problem.qp is None) or (
            qp is not None and (not isinstance(qp, QP) or _sizes(qp) != _sizes(problem.qp))):
        want = "None" if problem.qp is None else f"a solvers.QP of sizes {_sizes(problem.qp)}"
        got = _sizes(qp) if isinstance(qp, QP) else type(qp).__name__
        raise _MalformedAnswer(f"{problem.name}.build: expected {want} (n, n_eq, n_ineq), "
                               f"got {got}")
    view = copy.copy(problem)
    object.__setattr__(view, "qp", qp)
    object.__setattr__(view, "source", source)
    return view


def _sizes(qp: QP) -> tuple[int, int, int]:
    return (qp.n, qp.n_eq, qp.n_ineq)


class _MalformedAnswer(ValueError):
    """A competitor answered something the harness cannot judge (recorded, never raised)."""


def _seconds(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise _MalformedAnswer(f"{name}: expected seconds as a number, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value >= 0):
        raise _MalformedAnswer(f"{name}: expected finite nonnegative seconds, got {value!r}")
    return value


def _vector(value: Any, name: str, size: int | None) -> np.ndarray | None:
    if value is None:
        return None
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise _MalformedAnswer(f"{name}: expected a real vector, got {type(value).__name__}: "
                               f"{err}") from err
    if v.ndim != 1 or (size is not None and v.shape != (size,)):
        want = f"shape ({size},)" if size is not None else "a 1-D vector"
        raise _MalformedAnswer(f"{name}: expected {want} or None, got shape {v.shape}")
    return v


def _checked_answer(out: Any, problem: BenchProblem, backend: str) -> Answer:
    """``out`` as an :class:`Answer` whose fields the judge can read, or
    :class:`_MalformedAnswer` naming the field (a Solution of the wrong size, an empty
    multiplier vector, a NaN time...)."""
    if isinstance(out, Solution):
        out = Answer.from_solution(out)
    if not isinstance(out, Answer):
        raise _MalformedAnswer(f"{backend} returned {type(out).__name__}, expected a "
                               "solvers.Solution or a solvers.comparison.Answer")
    qp = problem.qp
    n = None if qp is None else qp.n
    vectors = {
        "x": _vector(out.x, "x", n),
        "y": _vector(out.y, "y", None if qp is None else qp.n_eq),
        "z": _vector(out.z, "z", None if qp is None else qp.n_ineq),
        "z_box": _vector(out.z_box, "z_box", n),
    }
    times = {name: _seconds(getattr(out, name), name) for name in ("setup_time_s", "solve_time_s")}
    if out.check_time_s is not None:
        times["check_time_s"] = _seconds(out.check_time_s, "check_time_s")
    if not isinstance(out.found, (bool, np.bool_)):
        raise _MalformedAnswer(f"found: expected a bool, got {out.found!r}")
    if out.iterations is not None and (isinstance(out.iterations, bool)
                                       or not isinstance(out.iterations, (int, np.integer))):
        raise _MalformedAnswer(f"iterations: expected an integer or None, got {out.iterations!r}")
    return dataclasses.replace(out, found=bool(out.found), native_status=str(out.native_status),
                               status=str(out.status), **vectors, **times)


def _error_row(problem: BenchProblem, backend: str, tier: str, err: BaseException) -> Run:
    nan = math.nan
    if type(err).__name__ == "UnsupportedProblem":  # also one rebuilt from a worker's reply
        status, message = "unsupported", f"{type(err).__name__}: {err}"
    elif isinstance(err, _MalformedAnswer):
        status, message = "error", f"malformed answer: {err}"
    else:
        status, message = "error", f"{type(err).__name__}: {err}{_where(err)}"
    return Run(problem.name, problem.program, problem.edges, backend, tier, status,
               type(err).__name__, False, False, 0.0, 0.0, None, nan, nan, nan, nan, 0.0, message)


def _where(err: BaseException) -> str:
    # The innermost frame of an unexpected exception: where a competitor's bug is.
    if isinstance(err, SolverError) or err.__traceback__ is None:
        return ""
    frame = traceback.extract_tb(err.__traceback__)[-1]
    return f" (at {frame.filename.rsplit('/', 1)[-1]}:{frame.lineno} in {frame.name})"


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


def run_one(task: tuple[Any, ...]) -> Run:
    """Run one (problem, backend, tier) ``repeats`` times and judge it; a campaign task
    ``(problem, backend, tolerance, repeats, time_limit_s, blas_threads[, warm_up])``.

    Public only so that a process pool or Dask worker can import it.
    """
    problem, backend, tol, repeats, time_limit_s, blas_threads = task[:6]
    warm_up = bool(task[6]) if len(task) > 6 else False
    if blas_threads is None:  # the caller holds the limit (a serial compare): no context to enter
        return _run_repeats(problem, backend, tol, repeats, time_limit_s, warm_up)
    with _blas_limit(blas_threads):
        return _run_repeats(problem, backend, tol, repeats, time_limit_s, warm_up)


# (backend, program) pairs already run once, untimed, in this process.
_WARMED: set[tuple[str, str]] = set()


def _warm_up(problem: BenchProblem, backend: str, tol: Tolerance, time_limit_s: float) -> None:
    """One untimed run of ``backend`` on ``problem`` if none of its program ran yet in this
    process: the one-time costs (imports, first-call initialization; cvxpy's first solve took
    21 s on a loaded machine, a first structured consensus solve 30 ms against 1.2 ms) are no
    solve. Whatever it raises is ignored here: the timed runs record it."""
    key = (backend, problem.program)
    if key in _WARMED:
        return
    _WARMED.add(key)
    try:
        answer, view, _, _ = _solve_once(problem, backend, tol, time_limit_s)
        if answer.x is not None:
            (judge_qp if view.qp is not None else problem.judge)(view, answer, tol)
    except Exception:  # noqa: BLE001, S110 - the timed runs record any failure
        pass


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
                 time_limit_s: float, warm_up: bool = False) -> Run:
    tier = _tier_name(tol)
    if warm_up:
        _warm_up(problem, backend, tol, time_limit_s)
    walls, builds, setups, solves, checks = [], [], [], [], []
    answer = verdict = None
    for _ in range(repeats):
        start = time.perf_counter()
        try:
            answer, view, build_s, check_s = _solve_once(problem, backend, tol, time_limit_s)
            verdict = None
            if answer.x is not None:
                # Recomputed here from the problem data: an answer built by anyone is judged
                # the same way; part of the span (phase check).
                judge_start = time.perf_counter()
                judge = judge_qp if view.qp is not None else problem.judge
                verdict = judge(view, answer, tol)
                check_s += time.perf_counter() - judge_start
        except Exception as err:  # noqa: BLE001 - one competitor's failure, recorded; never a crash
            return _error_row(problem, backend, tier, err)
        walls.append(time.perf_counter() - start)
        builds.append(build_s)
        setups.append(answer.setup_time_s)
        solves.append(answer.solve_time_s)
        checks.append(check_s)
        if build_s + answer.setup_time_s + answer.solve_time_s + check_s > time_limit_s:
            break  # a failure already: repeating it only costs more time over the limit
    assert answer is not None
    build_s, setup_s, solve_s, check_s = (_median(v) for v in (builds, setups, solves, checks))
    overhead_s = max(0.0, _median([w - a - b - c - d for w, a, b, c, d
                                   in zip(walls, builds, setups, solves, checks)]))
    nan = math.nan
    primal = dual = gap = err_ref = nan
    accurate = False
    if verdict is not None:
        primal, dual, gap, accurate = verdict.primal, verdict.dual, verdict.gap, verdict.accurate
        ref = problem.reference_x  # validated: a read-only float vector of the QP's size
        if ref is not None and ref.size:
            x = np.asarray(answer.x, dtype=float)
            if x.shape != ref.shape:  # a problem without a QP: the judge did not see the size
                bad = _MalformedAnswer(f"x: expected shape {ref.shape}, got {x.shape}")
                return _error_row(problem, backend, tier, bad)
            # ndarray methods, not np.max: the harness's own cost per run is part of its budget
            err_ref = float(np.abs(x - ref).max()) / max(1.0, problem.reference_scale)
        elif ref is not None:
            err_ref = 0.0
    found = bool(answer.found and answer.x is not None)
    in_time = build_s + setup_s + solve_s + check_s <= time_limit_s
    phases = [name for name, value in zip(PHASES, (build_s, setup_s, solve_s, check_s))
              if name in ("solve", "check") or value > 0 or (name == "build" and problem.build)]
    return Run(
        problem=problem.name, program=problem.program, edges=problem.edges, backend=backend,
        tolerance=tier, status=_status(answer, found, accurate, in_time),
        native_status=answer.native_status, found=found, success=bool(found and accurate and in_time),
        setup_time_s=setup_s, solve_time_s=solve_s, iterations=answer.iterations,
        primal_residual=primal, dual_residual=dual, duality_gap=gap, error_vs_reference=err_ref,
        overhead_s=overhead_s, build_time_s=build_s, check_time_s=check_s,
        phases="+".join(phases),
    )
