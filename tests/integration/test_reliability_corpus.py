"""The quick subset of the reliability corpus (``python -m benchmarks.reliability --quick``):
every class has cases, and none ends in a traceback, a silent wrong result, a lost report, a hang,
console noise or an unclear message. The full corpus (the README's table) runs on demand."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("reliability")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "benchmarks.reliability", "--quick", "--no-progress", "--out", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert (out / "results.json").exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


def test_every_class_has_cases(quick):
    from benchmarks.reliability.harness import CLASSES

    counts = Counter(c["class"] for c in quick["cases"])
    assert set(counts) == set(CLASSES) and min(counts.values()) >= 3, counts


@pytest.mark.parametrize("outcome", ["TRACEBACK", "SILENT_WRONG", "LOST_REPORT", "HUNG", "NOISY", "UNCLEAR"])
def test_no_case_fails(quick, outcome):
    bad = [f"{c['id']}: {c['detail']} (run: {c['command'][:200]})" for c in quick["cases"] if c["outcome"] == outcome]
    assert not bad, "\n".join(bad)


def test_the_checkers_can_fail():
    """A checker that cannot fail tests nothing: each outcome is reachable from a hand-made run."""
    from benchmarks.reliability import checks
    from benchmarks.reliability.harness import Case, Outcome, Run, classify

    def run(**kw) -> Run:
        base = dict(rc=0, stdout="", stderr="", elapsed_s=0.1, timed_out=False, work=ROOT, result=None)
        return Run(**{**base, **kw})

    case = Case(id="x", klass="tracebacks", title="x", truth="x", check=checks.named_error("P"), code="pass")
    ours = {"ok": False, "type": "NotConvexError", "module": "solvers.errors", "ours": True, "field": "P",
            "message": "P: not convex", "bases": ["NotConvexError", "ProblemError"]}
    assert classify(case, run(result=ours))[0] is Outcome.OK
    assert classify(case, run(result={**ours, "field": None, "message": "not convex"}))[0] is Outcome.UNCLEAR
    assert classify(case, run(result={"ok": True, "value": {"status": "optimal"}}))[0] is Outcome.SILENT_WRONG
    assert classify(case, run(result={**ours, "ours": False, "type": "KeyError"}))[0] is Outcome.TRACEBACK
    assert classify(case, run(stderr="Traceback (most recent call last):\n  x\nValueError: y"))[0] is Outcome.TRACEBACK
    assert classify(case, run(timed_out=True))[0] is Outcome.HUNG
    assert classify(case, run(result=ours, stderr="x.py:3: RuntimeWarning: divide by zero"))[0] is Outcome.NOISY
    cli = Case(id="y", klass="tracebacks", title="y", truth="y", check=checks.cli_error("--json"), argv=["solve"])
    assert classify(cli, run(rc=2, stderr="onnverify solve: error: --json: is a directory"))[0] is Outcome.OK
    assert classify(cli, run(rc=0))[0] is Outcome.SILENT_WRONG
    assert classify(cli, run(rc=1, stderr="error: x"))[0] is Outcome.UNCLEAR


def test_a_mixed_report_is_a_lost_report(tmp_path):
    from benchmarks.reliability.checks import report_state

    target = tmp_path / "report"
    target.mkdir()
    (target / "report.json").write_text(json.dumps({"provenance": {"run_id": "aaa"}}))
    (target / "report.md").write_text("run id: aaa")
    (target / "report.html").write_text("run id: bbb</html>")
    assert report_state(target) == ("broken", "report.html is not of run aaa (a mixed set)")
    (target / "report.html").write_text("run id: aaa</html>")
    assert report_state(target) == ("complete", "aaa")
    (target / "report.md").unlink()
    assert report_state(target)[0] == "broken"


def test_the_injection_checker_sees_forged_markup_and_not_literal_text():
    from benchmarks.reliability.cases_inject import _md_problem, _selftest

    _selftest()
    assert _md_problem("| tabletop | x | T9.fake | **HOLDS** |")  # unescaped pipes forge cells
    assert not _md_problem("| tabletop \\| T9.fake \\| **HOLDS** |")
