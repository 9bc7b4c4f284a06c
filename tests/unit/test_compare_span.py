"""What compare() times: the same span for every competitor, problem in to judged answer out
(issue 17: the structured solver's build was left out of its time, inflating its ratios)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import solvers
import solvers._internal.compare_run as compare_run
from onnverify import benchsets
from onnverify.benchsets import BenchSpec, build_benchset
from solvers.comparison import BenchProblem, Comparison, compare


def _key(run) -> tuple:
    # NaN (no reference) compares equal to itself here.
    return tuple("nan" if isinstance(v, float) and v != v else v
                 for v in dataclasses.astuple(run))


def _span(run) -> float:
    return run.build_time_s + run.setup_time_s + run.solve_time_s + run.check_time_s


@pytest.mark.backend("osqp")
@pytest.mark.parametrize("program", ["cpl", "consensus", "ccl"])
def test_the_structured_span_includes_its_build_like_every_backend(program, monkeypatch):
    (problem,) = build_benchset(BenchSpec(programs=(program,), sizes=(30,)))
    calls = []
    real = benchsets._rebuild

    def counting(p):
        calls.append(p.name)
        return real(p)

    problem = dataclasses.replace(problem, build=counting)
    result = compare([problem], backends=["structured", "osqp"], repeats=2, warm_up=False)
    rows = {r.backend: r for r in result.runs}
    assert rows["structured"].success and rows["osqp"].success
    # The program is built from the scene inside each timed run of each competitor.
    assert len(calls) == 2 * 2
    assert rows["structured"].phases == "build+solve+check"
    assert rows["osqp"].phases == "build+setup+solve+check"
    for run in result.runs:
        assert run.phases.split("+")[0] == "build"
        assert run.time_s == _span(run)


def test_every_scene_problem_is_built_inside_the_timing():
    spec = BenchSpec(programs=("cpl", "consensus", "ccl", "penalty", "penalty_l1"), sizes=(30,))
    problems = build_benchset(spec)
    assert problems and all(p.build is benchsets._rebuild for p in problems)
    for p in problems:
        qp, source = p.build(p)
        assert source is not p.source and type(source) is type(p.source)
        if p.qp is None:
            assert qp is None
        else:
            assert qp is not p.qp and (qp.n, qp.n_eq, qp.n_ineq) == (p.qp.n, p.qp.n_eq, p.qp.n_ineq)
            np.testing.assert_array_equal(qp.q, p.qp.q)


def test_a_plain_qp_is_converted_again_in_every_run(monkeypatch):
    """No build: the span is setup + solve + check, and the QP's cached native forms are
    dropped before every repeat (the first run must not pay for the others)."""
    forgotten = []
    real = compare_run.forget
    monkeypatch.setattr(compare_run, "forget", lambda qp: (forgotten.append(qp), real(qp)))
    qp = solvers.QP(np.eye(4), np.ones(4), A=np.ones((1, 4)), b=[1.0])
    result = compare({"q": qp}, backends=["direct"], repeats=3)
    (row,) = result.runs
    assert row.success and row.phases == "setup+solve+check" and row.build_time_s == 0.0
    assert forgotten == [qp, qp, qp]


def test_the_span_round_trips_through_csv_and_old_tables_still_read(tmp_path):
    qp = solvers.QP(np.eye(2), np.ones(2))
    result = compare({"q": qp}, backends=["direct"])
    path = result.to_csv(tmp_path / "runs.csv")
    assert [_key(r) for r in Comparison.from_csv(path).runs] == [_key(r) for r in result.runs]
    # A table written before the span's phases were recorded: their defaults.
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, name in enumerate(header)
            if name not in ("build_time_s", "check_time_s", "phases")]
    old = tmp_path / "old.csv"
    old.write_text("\n".join(",".join(line.split(",")[i] for i in keep) for line in lines) + "\n")
    (run,) = Comparison.from_csv(old).runs
    assert run.phases == "" and run.build_time_s == run.check_time_s == 0.0
    assert run.time_s == run.setup_time_s + run.solve_time_s


def test_build_must_be_callable():
    from solvers.errors import ProblemError

    with pytest.raises(ProblemError, match=r"p.build: expected a callable or None, got int"):
        BenchProblem("p", solvers.QP(np.eye(2), np.ones(2)), build=3)


_SEEN = []


def _counting_runner(problem, tolerance, time_limit_s):
    _SEEN.append(problem.name)
    return solvers.solve(problem.qp, "direct", tolerance=tolerance)


def test_one_untimed_warm_up_per_backend_and_program(monkeypatch):
    """One-time costs (imports, first calls) are paid once per (backend, program) and process,
    outside every timed run and every row."""
    monkeypatch.setattr(compare_run, "_WARMED", set())
    _SEEN.clear()
    qp = solvers.QP(np.eye(3), np.ones(3), A=np.ones((1, 3)), b=[1.0])
    problems = [BenchProblem(f"{kind}{i}", qp, program=kind, runners={"mine": _counting_runner})
                for kind in ("cpl", "ccl") for i in range(2)]
    result = compare(problems, backends=["mine"], repeats=3)
    assert len(result.runs) == 4 and all(r.success for r in result.runs)
    # 3 timed runs per problem, plus one warm-up on the first problem of each program
    assert _SEEN == ["cpl0"] * 4 + ["cpl1"] * 3 + ["ccl0"] * 4 + ["ccl1"] * 3
    _SEEN.clear()
    compare(problems[:1], backends=["mine"], repeats=2)  # this process is warm already
    assert _SEEN == ["cpl0"] * 2
