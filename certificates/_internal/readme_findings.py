"""The paper's findings table (docs/findings.md) and its one-line summary (README.md), generated
from an audit's ``report.json`` (never written by hand).

``python -m certificates._internal.readme_findings REPORT_JSON docs/findings.md README.md``
rewrites, in each file, the block between ``<!-- findings:begin -->`` and
``<!-- findings:end -->`` (the table and its summary line) and the block between
``<!-- findings-summary:begin -->`` and ``<!-- findings-summary:end -->`` (the summary line
alone); a file must hold at least one of them. With ``--check`` it only compares and exits 1
when a file differs from what the audit says. The integration tests run the audit and fail
when they differ, so neither the table nor the README's summary can drift from the code.

The table holds no run-dependent numbers (times, evaluation counts): only what the audit
decided, per claim: the statement-level finding, its scope (the paper's statement or a named
reading, and what that reading relaxes), where the witness came from, whether it meets every
literal assumption, and what a constant-dependent verdict depends on.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

BEGIN = "<!-- findings:begin -->"
END = "<!-- findings:end -->"
SUMMARY_BEGIN = "<!-- findings-summary:begin -->"
SUMMARY_END = "<!-- findings-summary:end -->"

COLUMNS = ["claim", "paper", "finding on the statement", "scope", "witness", "literal assumptions met",
           "constants (what the verdict depends on)", "verdict on the canonical input"]


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _constants(constants: Sequence[Mapping[str, Any]]) -> str:
    parts = []
    for c in constants:
        if c.get("source") == "quantified":
            parts.append(f"{c['name']}: {c.get('verdict_as_function') or 'quantified'}")
        else:
            parts.append(f"{c['name']} ({c.get('source')})")
    return "; ".join(parts) or "-"


def findings_table(report: Mapping[str, Any]) -> str:
    """The Markdown table (with its summary line) of an audit report's findings."""
    findings = report.get("findings") or []
    if report.get("kind") != "audit" or not findings:
        raise ValueError("report: expected the report.json of an audit, with findings")
    certs = {c["claim"]: c for c in report.get("certificates", [])}
    rows = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for f in findings:
        cert = certs.get(f["claim"], {})
        scope = "paper" if f.get("reading_of") is None else f"reading of `{f['reading_of']}`"
        if f.get("relaxes"):
            scope += f" (relaxes {', '.join(f['relaxes'])})"
        witness = {"canonical": "canonical input", "search": "seeded search"}.get(f.get("witness_from") or "", "-")
        kept = [a for a in f.get("assumptions") or [] if a["name"] not in (f.get("relaxes") or [])]
        met = {True: "yes", False: "no", None: "not all checked"}[f.get("literal_assumptions_met")] if kept else "- (none kept)"
        verdict = f["verdict"]
        shown = f"**{verdict}**" if verdict != "NOT REFUTED" else verdict
        canonical = f"{cert.get('verdict', '?')} ({cert.get('rigor', '?')})"
        rows.append("| " + " | ".join(_cell(x) for x in (
            f"`{f['claim']}`", cert.get("source", ""), shown, scope, witness, met,
            _constants(f.get("constants") or []), canonical)) + " |")
    return "\n".join([*rows, "", findings_summary(report)])


def findings_summary(report: Mapping[str, Any]) -> str:
    """The one-line count of an audit report's findings: claim ids, statements of the paper and
    named readings, the count per finding, and the search budget and seed."""
    findings = report.get("findings") or []
    if report.get("kind") != "audit" or not findings:
        raise ValueError("report: expected the report.json of an audit, with findings")
    summary = report.get("findings_summary") or {}
    provenance = report.get("provenance") or {}
    counts = ", ".join(f"{n} {v}" for v, n in summary.items())
    readings = sum(1 for f in findings if f.get("reading_of"))
    return (f"{len(findings)} claim ids ({len(findings) - readings} statements of the paper, {readings} named readings): "
            f"{counts}; search budget {provenance.get('search_examples')} examples per claim, seed "
            f"{provenance.get('search_seed')}.")


def replace_block(readme: str, table: str, *, begin: str = BEGIN, end: str = END) -> str:
    """``readme`` with the text between the markers ``begin`` and ``end`` replaced by ``table``."""
    start, stop = readme.find(begin), readme.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"markers {begin!r} ... {end!r} not found")
    return readme[: start + len(begin)] + "\n" + table + "\n" + readme[stop:]


def update(text: str, report: Mapping[str, Any]) -> str:
    """``text`` with every findings block it holds (the table, the summary line) regenerated
    from ``report``; a text with neither block raises ``ValueError``."""
    found = False
    if BEGIN in text:
        text, found = replace_block(text, findings_table(report)), True
    if SUMMARY_BEGIN in text:
        text, found = replace_block(text, findings_summary(report), begin=SUMMARY_BEGIN, end=SUMMARY_END), True
    if not found:
        raise ValueError(f"no findings markers ({BEGIN!r} or {SUMMARY_BEGIN!r}) found")
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", help="report.json of an onnverify audit")
    parser.add_argument("files", nargs="+", help="Markdown files to update (docs/findings.md, README.md)")
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when a file differs")
    args = parser.parse_args(argv)
    report = json.loads(Path(args.report).read_text(encoding="utf-8"))
    status = 0
    for name in args.files:
        path = Path(name)
        old = path.read_text(encoding="utf-8")
        try:
            new = update(old, report)
        except ValueError as err:
            print(f"{name}: {err}", file=sys.stderr)
            return 2
        if args.check:
            if new != old:
                print(f"{name}: the findings differ from the audit; regenerate them with python -m "
                      "certificates._internal.readme_findings REPORT_JSON docs/findings.md README.md", file=sys.stderr)
                status = 1
        else:
            path.write_text(new, encoding="utf-8")
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
