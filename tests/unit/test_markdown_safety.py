"""User text in report.md and the bench's summary.md stays literal: no new line, row, tag or link."""

from __future__ import annotations

import re

from hypothesis import given
from hypothesis import strategies as st

from onnverify._internal.markdown import md_code, md_escape


@given(st.text())
def test_escaped_text_is_one_line_with_no_live_markup(text):
    out = md_escape(text)
    assert "\n" not in out and "\r" not in out and "\u2028" not in out
    assert "<" not in out and ">" not in out
    # every pipe, bracket and backtick is preceded by an odd number of backslashes (escaped)
    for match in re.finditer(r"(\\*)([|\[\]`*_#])", out):
        assert len(match.group(1)) % 2 == 1, (text, out)


@given(st.text())
def test_a_code_span_cannot_be_closed_from_inside(text):
    out = md_code(text)
    assert "\n" not in out
    fence = re.match(r"`+", out).group(0)
    inner = out[len(fence):-len(fence)]
    assert out.endswith(fence) and fence not in inner


def test_a_problem_name_cannot_forge_a_bench_row():
    from onnverify._internal.bench_report import render_markdown
    from solvers.comparison import Comparison, Run

    forged = "p\n| cpl | 100 | default | 1 | 0.001 | direct | 1 | 1000.0 | x | 1.0 |"
    nan = float("nan")
    run = Run(problem=forged, program="cpl", edges=100, backend="direct", tolerance="default", status="error",
              native_status="x", found=False, success=False, setup_time_s=0.0, solve_time_s=0.0, iterations=0,
              primal_residual=nan, dual_residual=nan, duality_gap=nan, error_vs_reference=nan, overhead_s=0.0,
              message="boom\n| fake | row |")
    md = render_markdown(Comparison([run]), command="onnverify bench `x`\n# evil")
    assert not any(line.startswith(("| cpl | 100 |", "| fake")) or line == "# evil" for line in md.splitlines())
    assert "| p \\| cpl \\| 100" in md  # the name is shown, literally, in its own cell
