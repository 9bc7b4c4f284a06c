"""compare() on real backends: rows, success from recomputed residuals, and bad input."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import solvers
from solvers.comparison import BenchProblem, Comparison, compare
from solvers.errors import BackendNotInstalled, InvalidOptionError, ProblemError, UnknownBackend
from solvers.solution import Solution, Status


def _equality_qp(seed: int, n: int = 12, m: int = 4) -> solvers.QP:
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    return solvers.QP(M @ M.T + np.eye(n), rng.standard_normal(n), rng.standard_normal((m, n)),
                      rng.standard_normal(m))


def _inequality_qp(seed: int, n: int = 8) -> solvers.QP:
    rng = np.random.default_rng(seed)
    return solvers.QP(np.eye(n), rng.standard_normal(n), G=np.ones((1, n)), h=[0.5])


def _lying_runner(problem, tolerance, time_limit_s):
    # Claims OPTIMAL for a point that violates A x = b: compare must not believe it.
    x = np.zeros(problem.qp.n)
    return Solution(problem.qp, x, np.zeros(problem.qp.n_eq), np.zeros(0), np.zeros(problem.qp.n),
                    Status.OPTIMAL, "solved", "liar", 1, 0.0, 1e-6, None, tolerance, {})


def _honest_runner(problem, tolerance, time_limit_s):
    return solvers.solve(problem.qp, "direct", tolerance=tolerance)


@pytest.mark.backend("osqp")
def test_rows_cover_problems_backends_and_tiers():
    problems = {"a": _equality_qp(0), "b": _equality_qp(1)}
    result = compare(problems, backends=["direct", "osqp"], tolerance=["low", "high"], repeats=2)
    keys = [(r.problem, r.backend, r.tolerance) for r in result.runs]
    assert keys == [(p, k, t) for p in "ab" for k in ("direct", "osqp") for t in ("low", "high")]
    direct = [r for r in result.runs if r.backend == "direct"]
    assert all(r.success and r.found and r.primal_residual < 1e-12 for r in direct)
    assert all(r.setup_time_s > 0 and r.overhead_s >= 0 for r in result.runs)


def test_success_is_decided_by_our_residuals_not_the_flag():
    qp = _equality_qp(2)
    reference = solvers.solve(qp, "direct", tolerance="high").x
    problem = BenchProblem("p", qp, program="cpl", edges=7, reference_x=reference,
                           runners={"liar": _lying_runner, "honest": _honest_runner})
    result = compare([problem], backends=["liar", "honest"], tolerance="default")
    liar, honest = result.runs
    assert liar.found and not liar.success
    assert liar.primal_residual > 1e-3 and liar.error_vs_reference > 1e-3
    assert honest.success and honest.error_vs_reference < 1e-10
    assert (liar.program, liar.edges) == ("cpl", 7)
    summary = {s.backend: s for s in result.summary()}
    assert summary["liar"].flag_correct_rate == 0.0
    assert summary["honest"].relative_sgm == pytest.approx(1.0)
    assert summary["liar"].relative_sgm > 1.0


def test_unsupported_problem_is_a_failed_row_not_a_crash():
    result = compare([_inequality_qp(0)], backends=["direct"])
    (row,) = result.runs
    assert row.status == "unsupported" and not row.success and not row.found
    assert "inequality" in row.message


def test_over_the_time_limit_is_a_failure():
    result = compare([_equality_qp(3, n=200, m=50)], backends=["direct"], time_limit_s=1e-9)
    (row,) = result.runs
    assert row.found and not row.success and row.status == "time_limit"


def test_default_backends_are_the_installed_ones_plus_runners():
    from solvers.comparison import default_backends

    problem = BenchProblem("q", _inequality_qp(1), runners={"honest": _honest_runner,
                                                            "osqp": _honest_runner})
    chosen = default_backends([problem])
    assert chosen == solvers.available_backends() + ["honest"]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"backends": ["osqpp"]}, UnknownBackend, r"backend='osqpp' is not a known backend; did you mean 'osqp'"),
        ({"backends": ["honets"]}, UnknownBackend, r"did you mean 'honest'"),
        ({"tolerance": "medium"}, InvalidOptionError, r"tolerance='medium': expected one of \['default', 'high', 'low'\]"),
        ({"tolerance": []}, InvalidOptionError, r"tolerance: expected at least one tier"),
        ({"repeats": 0}, InvalidOptionError, r"repeats=0: expected a positive integer"),
        ({"time_limit_s": -1.0}, InvalidOptionError, r"time_limit_s=-1.0"),
        ({"time_limit_s": float("inf")}, InvalidOptionError, r"time_limit_s=inf"),
        ({"backends": ["direct", "direct"]}, InvalidOptionError, r"expected distinct names"),
        ({"backends": []}, InvalidOptionError, r"expected at least one backend"),
    ],
)
def test_bad_arguments(kwargs, error, match):
    problem = BenchProblem("p", _equality_qp(0), runners={"honest": _honest_runner})
    with pytest.raises(error, match=match):
        compare([problem], **{"backends": ["direct"], **kwargs})


@pytest.mark.parametrize(
    ("problems", "match"),
    [
        ([], r"problems: expected at least one problem"),
        (["not a qp"], r"problems\[0\]: expected a solvers.QP or a BenchProblem, got str"),
        ([BenchProblem("x", _equality_qp(0)), BenchProblem("x", _equality_qp(1))],
         r"names must be unique, repeated: \['x'\]"),
    ],
)
def test_bad_problems(problems, match):
    with pytest.raises(ProblemError, match=match):
        compare(problems, backends=["direct"])


def test_bad_bench_problem_fields():
    with pytest.raises(ProblemError, match=r"p.reference_x: expected 12 finite values, got shape \(3,\)"):
        BenchProblem("p", _equality_qp(0), reference_x=[1.0, 2.0, 3.0])
    with pytest.raises(ProblemError, match=r"p.qp: expected a solvers.QP, got dict"):
        BenchProblem("p", {})


def test_backend_not_installed_names_the_pip_command(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "osqp" else real(name, *a))
    with pytest.raises(BackendNotInstalled, match=r"pip install osqp"):
        compare([_equality_qp(0)], backends=["osqp"])


def test_comparison_rejects_a_bad_time_limit():
    with pytest.raises(InvalidOptionError, match=r"time_limit_s=0"):
        Comparison((), time_limit_s=0)


_CALLS = []


def _slow_runner(problem, tolerance, time_limit_s):
    _CALLS.append(1)
    solution = solvers.solve(problem.qp, "direct", tolerance=tolerance)
    return Solution(**{**vars(solution), "solve_time_s": 5.0})


def test_a_run_over_the_limit_is_not_repeated():
    _CALLS.clear()
    problem = BenchProblem("p", _equality_qp(4), runners={"slow": _slow_runner})
    (row,) = compare([problem], backends=["slow"], repeats=5, time_limit_s=1.0,
                     warm_up=False).runs
    assert len(_CALLS) == 1
    assert row.status == "time_limit" and row.found and not row.success
