"""compare() records a competitor's failure as one row and goes on (issue 17).

Any exception, and any malformed answer (an empty bound-multiplier vector, a vector of the
wrong size, a NaN time, something that is not a Solution or an Answer), from one backend on
one problem is one failed row with the reason; every other row, the summary, the Markdown
table and the performance profile are computed as if that backend had simply failed there.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import solvers
import solvers._internal.compare_run as compare_run
from solvers import registry
from solvers.comparison import Answer, BenchProblem, compare
from solvers.registry import BackendSpec, Capabilities
from solvers.solution import Solution, Status


def _qp() -> solvers.QP:
    """Bounds, one inequality and one equality: every multiplier block is non-empty."""
    return solvers.QP(np.eye(3), [1.0, -2.0, 0.5], A=[[1.0, 1.0, 1.0]], b=[0.3],
                      G=[[1.0, 0.0, -1.0]], h=[0.2], lb=-np.ones(3), ub=np.ones(3))


def _good(problem, tolerance, time_limit_s):
    return solvers.solve(problem.qp, "osqp", tolerance=tolerance)


def _with(**changes):
    """A runner whose answer is the good one with ``changes`` (a malformed field)."""
    def runner(problem, tolerance, time_limit_s):
        return dataclasses.replace(Answer.from_solution(_good(problem, tolerance, None)),
                                   **changes)
    return runner


def _empty_z_box(problem, tolerance, time_limit_s):
    s = _good(problem, tolerance, time_limit_s)
    return Solution(problem.qp, s.x, s.y, s.z, np.zeros(0), Status.OPTIMAL, "solved", "empty",
                    1, 0.0, 1e-6, None, tolerance, {})


def _raises(problem, tolerance, time_limit_s):
    return {}["missing"]


MALFORMED = {
    "empty_z_box": (_empty_z_box, r"malformed answer: z_box: expected shape \(3,\) or None, got shape \(0,\)"),
    "short_x": (_with(x=np.zeros(2)), r"malformed answer: x: expected shape \(3,\)"),
    "matrix_y": (_with(y=np.zeros((1, 1))), r"malformed answer: y: expected shape \(1,\)"),
    "text_z": (_with(z=["a"]), r"malformed answer: z: expected a real vector"),
    "nan_time": (_with(solve_time_s=math.nan), r"malformed answer: solve_time_s: expected finite"),
    "negative_time": (_with(setup_time_s=-1.0), r"malformed answer: setup_time_s: expected finite"),
    "text_time": (_with(setup_time_s="fast"), r"malformed answer: setup_time_s: expected seconds"),
    "none": (lambda p, t, s: None, r"malformed answer: \w+ returned NoneType, expected a solvers"),
    "dict": (lambda p, t, s: {"x": [0, 0, 0]}, r"returned dict, expected a solvers.Solution"),
    "raises": (_raises, r"KeyError: 'missing' \(at test_compare_failures.py:\d+ in _raises\)"),
}


def _check_rest_is_intact(result, bad: str) -> None:
    rows = {r.backend: r for r in result.runs}
    assert set(rows) == {bad, "good", "direct"}
    assert rows["good"].success and rows["direct"].status == "unsupported"
    summary = {s.backend: s for s in result.summary()}
    assert summary[bad].success_rate == 0.0 and summary["good"].relative_sgm == pytest.approx(1.0)
    assert bad in result.to_markdown()
    taus, rho = result.performance_profile()[bad]
    assert list(rho) == [0.0]


@pytest.mark.backend("osqp")
@pytest.mark.parametrize("kind", sorted(MALFORMED))
def test_a_malformed_answer_is_one_failed_row(kind):
    runner, match = MALFORMED[kind]
    problem = BenchProblem("p", _qp(), runners={kind: runner, "good": _good})
    result = compare([problem], backends=[kind, "good", "direct"], repeats=2)
    (row,) = [r for r in result.runs if r.backend == kind]
    assert row.status == "error" and not row.found and not row.success
    assert re.search(match, row.message), row.message
    _check_rest_is_intact(result, kind)


_CAPS = dict(inequalities=True, bounds=True, warm_start=False, sparse=True, duals=True,
             infeasibility_detection=False, rank_deficient_equalities=True, time_limit=True)


@pytest.fixture
def fake_backends(monkeypatch):
    """Registered backends that run in-process (a native time limit): ``fake:empty`` returns
    an empty bound-multiplier vector (which solvers.solve's own judge cannot read),
    ``fake:crash`` raises a plain RuntimeError from its native code."""
    module = types.ModuleType("_onnverify_failing_backends")

    def solve_qp(qp, spec, *, tolerance, warm_start, max_iter, time_limit_s, options):
        if spec.variant == "crash":
            raise RuntimeError("segfault averted")
        s = solvers.solve(qp, "osqp", tolerance=tolerance)
        return Solution(qp, s.x, s.y, s.z, np.zeros(0), Status.OPTIMAL, "solved", spec.name, 1,
                        0.0, 1e-6, None, tolerance, {})

    module.solve_qp = solve_qp
    monkeypatch.setitem(sys.modules, module.__name__, module)
    for variant in ("empty", "crash"):
        name = f"fake:{variant}"
        spec = BackendSpec(name, module.__name__, None, None, variant, Capabilities(**_CAPS),
                           f"failing test backend {variant}")
        monkeypatch.setitem(registry._REGISTRY, name, spec)
    compare_run._registered.cache_clear()
    yield
    compare_run._registered.cache_clear()


@pytest.mark.backend("osqp")
def test_a_registered_backend_failing_is_recorded_and_the_comparison_goes_on(fake_backends):
    problems = {"a": _qp(), "b": _qp()}
    result = compare(problems, backends=["fake:empty", "fake:crash", "osqp"],
                     tolerance=["low", "default"])
    assert len(result.runs) == 2 * 3 * 2
    for run in result.runs:
        if run.backend == "osqp":
            assert run.success
            continue
        assert run.status == "error" and not run.success
    empty = [r for r in result.runs if r.backend == "fake:empty"]
    # solvers.solve's judge refuses it (BackendFailed) or the residuals cannot read it
    assert all("z_box" in r.message or "broadcast" in r.message for r in empty)
    crash = [r for r in result.runs if r.backend == "fake:crash"]
    assert all("RuntimeError" in r.message and "segfault averted" in r.message for r in crash)


def _failing_build(problem):
    raise MemoryError("the scene did not fit")


def _wrong_build(problem):
    return solvers.QP(np.eye(2), np.ones(2)), None


@pytest.mark.backend("osqp")
@pytest.mark.parametrize(("build", "match"), [
    (_failing_build, r"^MemoryError: the scene did not fit \(at"),
    (_wrong_build, r"malformed answer: p.build: expected a solvers.QP of sizes \(3, 1, 1\) "
                   r"\(n, n_eq, n_ineq\), got \(2, 0, 0\)"),
    (lambda problem: problem.qp, r"malformed answer: p.build: expected a \(qp, source\) pair"),
])
def test_a_failing_build_fails_each_competitor_once(build, match):
    problem = BenchProblem("p", _qp(), runners={"good": _good}, build=build)
    result = compare([problem], backends=["good", "osqp"])
    assert [r.backend for r in result.runs] == ["good", "osqp"]
    for run in result.runs:
        assert run.status == "error" and re.search(match, run.message), run.message


_FIELDS = {
    "x": st.sampled_from([None, np.zeros(0), np.zeros(3), np.zeros(4), np.full(3, np.nan)]),
    "y": st.sampled_from([None, np.zeros(0), np.zeros(1), np.zeros((1, 1))]),
    "z": st.sampled_from([None, np.zeros(0), np.zeros(1), "z"]),
    "z_box": st.sampled_from([None, np.zeros(0), np.zeros(3)]),
    "setup_time_s": st.sampled_from([0.0, 1e-3, -0.5, math.inf, math.nan, None]),
    "solve_time_s": st.sampled_from([0.0, 2e-3, math.nan]),
    "found": st.sampled_from([True, False, "yes"]),
    "iterations": st.sampled_from([None, 3, 2.5]),
}


@settings(max_examples=30)
@given(changes=st.fixed_dictionaries({}, optional=_FIELDS))
def test_no_answer_crashes_the_comparison(changes):
    """Whatever a runner answers, compare returns one row per (problem, competitor), the
    statistics are computed, and a success is only ever a well-formed, accurate answer."""
    def runner(problem, tolerance, time_limit_s):
        x = np.array([-0.3, 1.0, -0.4])
        return dataclasses.replace(Answer(x=x, found=True, native_status="made up",
                                          setup_time_s=0.0, solve_time_s=0.0), **changes)

    problem = BenchProblem("p", _qp(), runners={"any": runner})
    result = compare([problem], backends=["any", "direct"])
    assert [r.backend for r in result.runs] == ["any", "direct"]
    (row, _) = result.runs
    result.summary()
    result.to_markdown()
    if row.status == "error":
        assert row.message.startswith("malformed answer: ") and not row.success
    else:
        assert math.isfinite(row.time_s) and row.time_s >= 0
        assert not row.success  # the made-up point is not the minimizer
