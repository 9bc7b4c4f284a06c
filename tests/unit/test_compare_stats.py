"""compare's statistics on hand-made results tables with known answers, and the CSV round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from solvers.comparison import Comparison, Run, performance_profile, shifted_geometric_mean
from solvers.errors import InvalidOptionError, ProblemError

NAN = math.nan


def _run(problem, backend, *, t, found, success, tier="default", edges=None, primal=1e-9):
    # Half setup, half solve, so that the statistics must add them.
    return Run(problem, "cpl", edges, backend, tier, "optimal" if success else "inaccurate",
               "solved", found, success, t / 2, t / 2, 3, primal, 2e-9, 3e-9, NAN)


# p1: both succeed; p2: B claims a solution that fails our residual check; p3: A finds nothing.
TABLE = (
    _run("p1", "A", t=1.0, found=True, success=True),
    _run("p1", "B", t=2.0, found=True, success=True, primal=5e-7),
    _run("p2", "A", t=3.0, found=True, success=True),
    _run("p2", "B", t=1.0, found=True, success=False, primal=1e-3),
    _run("p3", "A", t=0.5, found=False, success=False, primal=NAN),
    _run("p3", "B", t=4.0, found=True, success=True),
)


def test_summary_known_answer():
    summary = {s.backend: s for s in Comparison(TABLE, time_limit_s=10.0).summary()}
    # Failures are charged the 10 s limit; shift 10 s: sgm = prod(t + 10)^(1/3) - 10.
    sgm_a = (11.0 * 13.0 * 20.0) ** (1 / 3) - 10.0
    sgm_b = (12.0 * 20.0 * 14.0) ** (1 / 3) - 10.0
    assert summary["A"].shifted_geometric_mean_s == pytest.approx(sgm_a, rel=1e-12)
    assert summary["B"].shifted_geometric_mean_s == pytest.approx(sgm_b, rel=1e-12)
    assert summary["A"].relative_sgm == pytest.approx(1.0)
    assert summary["B"].relative_sgm == pytest.approx(sgm_b / sgm_a, rel=1e-12)
    assert summary["A"].success_rate == pytest.approx(2 / 3)
    assert summary["B"].success_rate == pytest.approx(2 / 3)
    # A's flag was right every time (it said "not found" on p3); B claimed p2 wrongly.
    assert summary["A"].flag_correct_rate == pytest.approx(1.0)
    assert summary["B"].flag_correct_rate == pytest.approx(2 / 3)
    assert summary["B"].worst_primal_residual == pytest.approx(1e-3)
    assert summary["A"].worst_primal_residual == pytest.approx(1e-9)  # NaN (no point) skipped
    assert math.isnan(summary["A"].worst_error_vs_reference)


def test_time_limit_changes_what_a_failure_costs():
    slow = Comparison(TABLE, time_limit_s=100.0).summary()
    fast = Comparison(TABLE, time_limit_s=10.0).summary()
    for s_slow, s_fast in zip(slow, fast):
        assert s_slow.shifted_geometric_mean_s > s_fast.shifted_geometric_mean_s


def test_performance_profile_known_answer():
    profile = performance_profile(TABLE)
    # Best successful times: p1 1.0 (A), p2 3.0 (A), p3 4.0 (B).
    taus_a, rho_a = profile["A"]
    np.testing.assert_allclose(taus_a, [1.0])
    np.testing.assert_allclose(rho_a, [2 / 3])
    taus_b, rho_b = profile["B"]
    np.testing.assert_allclose(taus_b, [1.0, 2.0])
    np.testing.assert_allclose(rho_b, [1 / 3, 2 / 3])


def test_profile_and_summary_separate_tiers():
    table = TABLE + tuple(
        _run(r.problem, r.backend, t=r.time_s, found=True, success=True, tier="high") for r in TABLE
    )
    comparison = Comparison(table)
    assert comparison.tiers == ["default", "high"]
    high = comparison.performance_profile(tolerance="high")
    assert all(rho[-1] == 1.0 for _, rho in high.values())
    with pytest.raises(InvalidOptionError, match=r"several tiers \['default', 'high'\]"):
        comparison.performance_profile()
    with pytest.raises(InvalidOptionError, match=r"tolerance='low': expected one of"):
        comparison.performance_profile(tolerance="low")
    assert [s.tolerance for s in comparison.summary()] == ["default"] * 2 + ["high"] * 2


@given(st.lists(st.floats(0.0, 1e3, allow_nan=False), min_size=1, max_size=20),
       st.floats(1.0, 100.0))
def test_shifted_geometric_mean_lies_between_min_and_max(values, shift):
    value = shifted_geometric_mean(values, shift)
    assert min(values) - 1e-9 * (1 + max(values)) <= value <= max(values) * (1 + 1e-12) + 1e-9


@given(st.floats(0.0, 1e3), st.integers(1, 10))
def test_shifted_geometric_mean_of_a_constant_is_the_constant(value, count):
    assert shifted_geometric_mean([value] * count) == pytest.approx(value, rel=1e-9, abs=1e-9)


@given(st.lists(st.floats(0.0, 1e3), min_size=2, max_size=10))
def test_shifted_geometric_mean_is_at_most_the_arithmetic_mean(values):
    # AM-GM on the shifted values.
    assert shifted_geometric_mean(values) <= np.mean(values) + 1e-9 * (1 + max(values))


@pytest.mark.parametrize(
    ("values", "shift", "match"),
    [([], 10.0, r"at least one value"), ([1.0, -1.0], 10.0, r"finite nonnegative"),
     ([1.0, NAN], 10.0, r"finite nonnegative"), ([1.0], 0.0, r"shift=0.0")],
)
def test_shifted_geometric_mean_bad_input(values, shift, match):
    with pytest.raises(InvalidOptionError, match=match):
        shifted_geometric_mean(values, shift)


def _same(a: Run, b: Run) -> bool:
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, float) and math.isnan(x):
            if not (isinstance(y, float) and math.isnan(y)):
                return False
        elif x != y or type(x) is not type(y):
            return False
    return True


def test_csv_round_trips_exactly(tmp_path):
    rows = TABLE + (
        Run("p4", "qp", 1234, "C", "high", "error", "BackendFailed", False, False, 0.1 / 3,
            1e-300, None, NAN, math.inf, NAN, 0.123456789012345678, 1e-6, "failed: x, \"y\""),
    )
    path = Comparison(rows).to_csv(tmp_path / "results.csv")
    back = Comparison.from_csv(path)
    assert len(back.runs) == len(rows)
    assert all(_same(a, b) for a, b in zip(rows, back.runs))
    header = path.read_text().splitlines()[0].split(",")
    for column in ("problem", "program", "edges", "backend", "tolerance", "status",
                   "native_status", "setup_time_s", "solve_time_s", "primal_residual",
                   "dual_residual", "error_vs_reference"):
        assert column in header


def test_csv_with_missing_columns_or_bad_values_is_rejected(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("problem,backend\np1,A\n")
    with pytest.raises(ProblemError, match=r"missing \['dual_residual'"):
        Comparison.from_csv(bad)
    path = Comparison(TABLE).to_csv(tmp_path / "ok.csv")
    text = path.read_text().splitlines()
    text[2] = text[2].replace(",True,", ",yes,", 1)
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(ProblemError, match=r"line 3: expected True or False, got 'yes'"):
        Comparison.from_csv(path)


def test_markdown_has_one_line_per_backend_and_tier():
    text = Comparison(TABLE).to_markdown()
    assert "| default | A | 3 | 66.7 | 100.0 |" in text
    assert "| default | B | 3 | 66.7 | 66.7 |" in text


@st.composite
def _tables(draw):
    backends = ["A", "B", "C"][: draw(st.integers(1, 3))]
    problems = [f"p{i}" for i in range(draw(st.integers(1, 6)))]
    rows = []
    for p in problems:
        for k in backends:
            success = draw(st.booleans())
            t = draw(st.floats(1e-6, 100.0))
            rows.append(_run(p, k, t=t, found=success or draw(st.booleans()), success=success))
    return tuple(rows)


@given(_tables())
def test_performance_profile_invariants(table):
    profile = performance_profile(table)
    problems = sorted({r.problem for r in table})
    solved = {r.problem for r in table if r.success}
    at_one = 0.0
    for backend, (taus, rho) in profile.items():
        assert taus[0] == 1.0 and np.all(np.diff(taus) > 0)
        assert np.all(np.diff(rho) >= 0) and np.all((0 <= rho) & (rho <= 1))
        mine = [r for r in table if r.backend == backend]
        # As tau grows, every problem the backend solved is counted, and nothing else.
        assert rho[-1] == pytest.approx(sum(r.success for r in mine) / len(problems))
        at_one += rho[0]
    # Each solved problem has a fastest backend, at ratio 1.
    assert at_one * len(problems) >= len(solved) - 1e-9


@given(_tables())
def test_summary_invariants(table):
    summary = Comparison(table).summary()
    assert min(s.relative_sgm for s in summary) == pytest.approx(1.0)
    for s in summary:
        mine = [r for r in table if r.backend == s.backend]
        assert s.success_rate == pytest.approx(np.mean([r.success for r in mine]))
        assert 0.0 <= s.shifted_geometric_mean_s <= 100.0 + 1e-9


def test_subset_filters_rows_and_rejects_unknown_fields():
    comparison = Comparison(TABLE)
    assert [r.problem for r in comparison.subset(backend="B").runs] == ["p1", "p2", "p3"]
    assert comparison.subset(backend="B", problem="p2").runs == (TABLE[3],)
    with pytest.raises(InvalidOptionError, match=r"subset: unknown Run fields \['solver'\]"):
        comparison.subset(solver="A")


def test_speedup_rows_report_the_mean_ratio_and_the_worst_problem():
    from onnverify._internal.bench_report import render_markdown, speedup_rows

    def run(problem, backend, t, success=True):
        return _run(problem, backend, t=t, found=True, success=success, edges=10_000)

    table = (
        # geometric: we take 2, the best other (A) 16 -> 8x; grid: 1 vs 40 (B) -> 40x
        run("cpl/geometric", "structured", 2.0), run("cpl/geometric", "A", 16.0),
        run("cpl/geometric", "B", 30.0),
        run("cpl/grid", "structured", 1.0), run("cpl/grid", "A", 60.0), run("cpl/grid", "B", 40.0),
        # C is faster on grid but failed geometric: it competes per problem, not on the mean
        run("cpl/grid", "C", 20.0), run("cpl/geometric", "C", 1.0, success=False),
    )
    (row,) = speedup_rows(Comparison(table, time_limit_s=100.0))
    # means over both problems: ours 1.5, A 38, B 35 -> B is the fastest full competitor
    assert row["best_other"] == "B"
    assert row["speedup"] == pytest.approx(35.0 / 1.5)
    # per problem: geometric 16/2 = 8 (A), grid 20/1 = 20 (C)
    assert row["worst_problem"] == "cpl/geometric"
    assert row["worst_speedup"] == pytest.approx(8.0)
    md = render_markdown(Comparison(table, time_limit_s=100.0), command="onnverify bench")
    assert "| cpl | 1e4 | default | 2 | 1.5 | B | 35 | 23.3 | cpl/geometric | 8.0 |" in md
