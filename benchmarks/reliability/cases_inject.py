"""Markdown and HTML injection through user text (scene names, design metadata, node labels, bench
scene names): the report must show the text literally, never as a new table row, heading, link or
tag (issue 14: a scene name could add a row ``| T9.fake | HOLDS |`` that renders as a verdict)."""

from __future__ import annotations

import json
import re

from benchmarks.reliability.harness import ROOT, Case, Outcome, Run

TABLETOP = ROOT / "examples/scenes/tabletop.json"
SERVO = ROOT / "examples/designs/servo_delay.json"

PAYLOADS = {
    "row-newline": "x\n| T9.fake | **HOLDS** | exact |",
    "row-crlf": "x\r\n| T9.fake | **HOLDS** | exact |",
    "row-cr": "x\r| T9.fake | **HOLDS** | exact |",
    "row-ls": "x\u2028| T9.fake | **HOLDS** | exact |",
    "pipes": "a | T9.fake | **HOLDS**",
    "heading": "x\n# evil",
    "script": "<script>alert(1)</script>",
    "img": "<img src=x onerror=alert(1)>",
    "link": "[click](javascript:alert(1))",
    "fence": "x\n```\n| T9.fake | **HOLDS** |\n```",
    "html-comment": "x <!-- hidden --> y",
    "backticks": "`` | T9.fake | ``",
}

_ROW = re.compile(r"^\s*\|?\s*T9\.fake\s*\|", re.M)
_CELLS = re.compile(r"(?<!\\)\|\s*T9\.fake\s*\|")  # unescaped pipes around the name: forged cells


_SPAN = re.compile(r"(`+)(?!`)(.+?)(?<!`)\1(?!`)")
_FENCE = re.compile(r"^ {0,3}(`{3,}|~{3,})")


def _md_problem(text: str) -> str | None:
    """The first live markup forged from the payloads in ``text`` (CommonMark line endings; code
    fences and code spans are literal, so skipped)."""
    fence: str | None = None
    for line in re.split(r"\r\n|\r|\n", text):
        opening = _FENCE.match(line)
        if fence is not None:
            if opening and opening.group(1)[0] == fence[0] and len(opening.group(1)) >= len(fence) \
                    and not line.strip().strip(fence[0]):
                fence = None
            continue
        if opening:
            fence = opening.group(1)
            continue
        line = _SPAN.sub("", line)
        if _ROW.match(line):
            return f"a forged table row: {line[:80]!r}"
        if _CELLS.search(line):
            return f"forged table cells: {line[:80]!r}"
        if line.strip() == "# evil":
            return "a forged heading"
        if "](javascript:" in line and "\\]" not in line and "\\[" not in line:
            return f"a live link: {line[:80]!r}"
        if "<script>" in line or "<img src=x" in line or "<!-- hidden" in line:
            return f"raw HTML in Markdown: {line[:80]!r}"
    return None


def _holds_string(data: object, text: str) -> bool:
    if isinstance(data, str):
        return data == text
    if isinstance(data, dict):
        return any(_holds_string(v, text) for v in data.values())
    if isinstance(data, list):
        return any(_holds_string(v, text) for v in data)
    return False


def _html_problem(text: str) -> str | None:
    for bad in ("<script>alert(1)", "<img src=x onerror", "<!-- hidden -->", 'href="javascript:'):
        if bad in text:
            return f"live HTML {bad!r} in the page"
    return None


def _report_check(md: str, html: str, *, json_name: str | None = None, expect: str | None = None):
    def check(run: Run) -> tuple[Outcome, str]:
        if run.rc not in (0, 1):
            if run.rc == 2 and "error:" in run.stderr:  # refusing the text outright is also safe
                return Outcome.OK, run.stderr.strip().splitlines()[-1][:160]
            return Outcome.UNCLEAR, f"exit {run.rc}: {run.stderr[-300:]!r}"
        try:
            md_text = (run.work / md).read_text(encoding="utf-8")
            html_text = (run.work / html).read_text(encoding="utf-8")
        except OSError as err:
            return Outcome.LOST_REPORT, f"no report: {err}"
        problem = _md_problem(md_text) or _html_problem(html_text)
        if problem:
            return Outcome.SILENT_WRONG, problem
        if json_name and expect is not None:
            data = json.loads((run.work / json_name).read_text())
            if not _holds_string(data, expect):
                return Outcome.SILENT_WRONG, "the JSON report does not keep the text as given"
        return Outcome.OK, "shown literally"

    return check


def cases() -> list[Case]:
    """This module's cases."""
    out = []
    scene = json.loads(TABLETOP.read_text())
    design = json.loads(SERVO.read_text())
    for name, text in PAYLOADS.items():
        out.append(Case(
            id=f"inject/scene-name/{name}", klass="silent_wrong", title=f"scene name with {name} markup, certify report",
            truth="report.md and report.html show the name literally (no row, heading, link or tag)",
            check=_report_check("rep/report.md", "rep/report.html", json_name="rep/report.json", expect=text),
            argv=["certify", "s.json", "--claims", "FR.unit_weights", "--no-progress", "--workers", "1", "--report", "{work}/rep"],
            files={"s.json": json.dumps({**scene, "name": text})}, timeout_s=90))
    for name in ("row-newline", "script", "heading", "row-cr"):
        doc = {**design, "name": PAYLOADS[name], "metadata": {**design.get("metadata", {}), "description": PAYLOADS[name]}}
        out.append(Case(
            id=f"inject/design/{name}", klass="silent_wrong", title=f"design name and description with {name} markup",
            truth="shown literally in report.md and report.html",
            check=_report_check("rep/report.md", "rep/report.html"),
            argv=["certify", "--design", "d.json", "--claims", "ORTSF.causal", "--no-progress", "--workers", "1",
                  "--report", "{work}/rep"], files={"d.json": json.dumps(doc)}, timeout_s=90))
        labelled = json.loads(json.dumps(scene))
        labelled["nodes"][0]["label"] = PAYLOADS[name]
        out.append(Case(
            id=f"inject/node-label-explain/{name}", klass="silent_wrong", title=f"node label with {name} markup, --explain",
            truth="shown literally in report.md and report.html", check=_report_check("rep/report.md", "rep/report.html"),
            argv=["certify", "s.json", "--claims", "FR.unit_weights", "--explain", "--no-progress", "--workers", "1",
                  "--report", "{work}/rep"], files={"s.json": json.dumps(labelled)}, timeout_s=90))
        out.append(Case(
            id=f"inject/bench-scene-name/{name}", klass="silent_wrong", title=f"bench on a scene named with {name} markup",
            truth="summary.md and bench.html show the name literally",
            check=_report_check("bench/summary.md", "bench/bench.html"),
            argv=["bench", "--scenes", "s.json", "--no-generated", "--backends", "direct", "--programs", "cpl",
                  "--repeats", "1", "--workers", "1", "--report", "{work}/bench"],
            files={"s.json": json.dumps({**scene, "name": PAYLOADS[name]})}, timeout_s=120))
    return out


def _selftest() -> None:  # the checker catches what it must (used by the integration test)
    assert _md_problem("a\n| T9.fake | HOLDS |") and _md_problem("a\r| T9.fake |") and not _md_problem("a \\| T9.fake \\|")
    assert not _md_problem("```json\n{\"name\": \"x\\n| T9.fake | HOLDS |\"}\n```") and not _md_problem("`<script>`")
    assert _md_problem("```\nx\n```\n| T9.fake | HOLDS |")
    assert _html_problem("<script>alert(1)</script>") and not _html_problem("&lt;script&gt;alert(1)")

