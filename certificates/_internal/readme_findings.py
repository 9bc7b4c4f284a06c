"""The README's findings table, generated from an audit's ``report.json`` (never written by hand).

``python -m certificates._internal.readme_findings REPORT_JSON README.md`` rewrites the block
between ``<!-- findings:begin -->`` and ``<!-- findings:end -->``; with ``--check`` it only
compares and exits 1 when the README differs from what the audit says. The integration tests
run the audit and fail when the two differ, so the table cannot drift from the code.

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
    summary = report.get("findings_summary") or {}
    provenance = report.get("provenance") or {}
    counts = ", ".join(f"{n} {v}" for v, n in summary.items())
    readings = sum(1 for f in findings if f.get("reading_of"))
    line = (f"{len(findings)} claim ids ({len(findings) - readings} statements of the paper, {readings} named readings): "
            f"{counts}; search budget {provenance.get('search_examples')} examples per claim, seed "
            f"{provenance.get('search_seed')}.")
    return "\n".join([*rows, "", line])


def replace_block(readme: str, table: str) -> str:
    """``readme`` with the text between the markers replaced by ``table``."""
    start, end = readme.find(BEGIN), readme.find(END)
    if start < 0 or end < start:
        raise ValueError(f"README: markers {BEGIN!r} ... {END!r} not found")
    return readme[: start + len(BEGIN)] + "\n" + table + "\n" + readme[end:]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", help="report.json of an onnverify audit")
    parser.add_argument("readme", help="README.md to update")
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when they differ")
    args = parser.parse_args(argv)
    report = json.loads(Path(args.report).read_text(encoding="utf-8"))
    readme_path = Path(args.readme)
    old = readme_path.read_text(encoding="utf-8")
    new = replace_block(old, findings_table(report))
    if args.check:
        if new != old:
            print("README findings table differs from the audit; regenerate it with "
                  "python -m certificates._internal.readme_findings REPORT_JSON README.md", file=sys.stderr)
            return 1
        return 0
    readme_path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
