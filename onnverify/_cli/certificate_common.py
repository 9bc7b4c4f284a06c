"""What ``onnverify certify``, ``search`` and ``audit`` share: options, the summary table,
writing the report, and the ``--fail-on`` exit code."""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["add_common_options", "add_parallel_options", "check_backend", "finish", "print_claims", "time_limit"]

#: Exit code when ``--fail-on`` is triggered (2 is taken by errors, see onnverify.cli).
EXIT_FAILED_CLAIMS = 1


def _memory_budget(text: str) -> float:
    """``--max-memory-gb``: parsed, and set for every loader of this process and its workers."""
    import os

    try:
        gb = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of GB, got {text!r}") from None
    if not gb > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number of GB, got {text!r}")
    os.environ["ONNVERIFY_MAX_MEMORY_GB"] = repr(gb)
    return gb


def time_limit(text: str) -> float:
    """``--time-limit-s``: a non-negative number of seconds (0: no limit)."""
    import math

    try:
        seconds = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(seconds) and seconds >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds >= 0, got {text!r}")
    return seconds


def add_common_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--report", metavar="DIR", help="write DIR/report.json, report.md and report.html")
    parser.add_argument(
        "--fail-on",
        choices=("refuted", "inconclusive"),
        default=None,
        help="exit with code 1 if a certificate is REFUTED (refuted) or REFUTED/INCONCLUSIVE (inconclusive)",
    )
    parser.add_argument("--backend", default="direct", help="QP backend the claims solve with (default: direct)")
    parser.add_argument(
        "--tolerance", choices=("low", "default", "high"), default="default", help="accuracy tier (default: default)"
    )
    parser.add_argument("--no-progress", action="store_true", help="do not draw progress bars")
    parser.add_argument("--max-memory-gb", type=_memory_budget, default=None, metavar="GB",
                        help="memory budget in GiB: inputs and claims estimated to need more are refused by name, "
                        "and a claim of certify that grows past its share is stopped (default: "
                        "ONNVERIFY_MAX_MEMORY_GB or half the machine's memory, so that a run leaves the rest usable)")
    parser.add_argument("--force", action="store_true",
                        help="let --report replace a directory that holds files other than an onnverify report")


def add_parallel_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers", type=int, default=None, metavar="N", help="processes to run claims on (default: all cores; 1: serial)"
    )
    parser.add_argument("--scheduler", default=None, metavar="ADDR", help="run on a Dask scheduler tcp://HOST:PORT")


def check_backend(name: str) -> str:
    """Refuse an unknown backend before any work (a typo would make every verdict INCONCLUSIVE);
    the canonical name from :func:`solvers.resolve_backend`, the resolver every command shares."""
    from certificates.errors import CertificateError
    from solvers.errors import UnknownBackend
    from solvers.registry import resolve_backend

    if name == "structured":
        return name
    try:
        return resolve_backend(name)
    except UnknownBackend as err:
        raise CertificateError(f"--backend={name!r}: {err} (or 'structured')", field="backend") from err


def _console() -> Any:
    from rich.console import Console

    console = Console(highlight=False, soft_wrap=False)
    if not console.is_terminal:  # a log file: do not squeeze ids, numbers and reasons into 80 columns
        console = Console(highlight=False, soft_wrap=False, width=200)
    return console


def _summary_table(cset: Any, width: int | None = None) -> Any:
    from rich.measure import Measurement
    from rich.table import Table
    from rich.text import Text

    from certificates._internal.display import shorten
    from certificates.report import fmt_number

    styles = {"HOLDS": "bold green", "REFUTED": "bold red", "ASSUMPTIONS_UNMET": "bold yellow", "INCONCLUSIVE": "bold"}

    def build(reason_chars: int | None) -> Any:
        table = Table(title=f"onnverify {cset.kind}: {len(cset)} certificates (each verdict on its own input)")
        for column in ("claim", "verdict on this input", "rigor", "measured", "bound", "slack", "units"):
            table.add_column(column, justify="right" if column in ("measured", "bound", "slack") else "left",
                             max_width=16 if column == "units" else None)
        if reason_chars is not None:
            table.add_column("reason", no_wrap=True, max_width=reason_chars)
        for cert in cset.certificates:
            # Text(...) so that user-supplied ids and units are never read as rich markup.
            cells = [
                Text(cert.claim),
                Text(cert.verdict.value, style=styles[cert.verdict.value]),
                Text(cert.rigor.value),
                Text(fmt_number(cert.measured)),
                Text(fmt_number(cert.bound)),
                Text(fmt_number(cert.slack)),
                Text(cert.units),
            ]
            if reason_chars is not None:
                cells.append(Text(shorten(cert.reason, reason_chars)))
            table.add_row(*cells)
        return table

    # the reason column (why each verdict; the report has it in full) takes the width the other
    # columns leave, at least 24 characters, one line per certificate
    if width is None:
        return build(72)
    from rich.console import Console

    rest = Measurement.get(Console(width=10_000), Console(width=10_000).options, build(None)).maximum
    return build(max(24, min(100, width - rest - 3)))


def _findings_table(cset: Any) -> Any:
    from rich.table import Table
    from rich.text import Text

    from certificates.report import FINDING_COLUMNS, finding_row

    styles = {"REFUTED": "bold red", "NOT REFUTED": "bold", "PROVED": "bold blue"}
    table = Table(title=f"the paper's statements: {len(cset.findings)} findings (never HOLDS: NOT REFUTED is not proof)")
    for column in FINDING_COLUMNS:
        table.add_column(column)
    for f in cset.findings:
        cells = finding_row(f)
        table.add_row(Text(cells[0]), Text(cells[1], style=styles[cells[1]]), *(Text(c) for c in cells[2:]))
    return table


def finish(cset: Any, args: argparse.Namespace) -> int:
    """Print the summary, write the report if asked, and return the exit code for ``--fail-on``."""
    from rich.text import Text

    from certificates.report import write_report_set

    console = _console()
    console.print(_summary_table(cset, console.width))
    console.print(Text(", ".join(f"{n} {v}" for v, n in cset.summary.items()) + f" in {cset.elapsed_s:.1f} s"
                       + (" (verdicts on each certificate's own input)" if cset.findings else "")))
    if cset.findings:
        console.print(_findings_table(cset))
        console.print(Text("statements: " + ", ".join(f"{n} {v}" for v, n in cset.findings_summary.items())))
    if args.report is not None:
        paths, replaced = write_report_set(cset, args.report, max_workers=getattr(args, "workers", None),
                                           force=getattr(args, "force", False))
        console.print(Text("report: " + ", ".join(str(p) for p in paths.values())
                           + (f" (replaced the previous report, run {replaced})" if replaced else "")))
    failing = cset.failing(args.fail_on)
    if failing:
        names = ", ".join(f"{c.claim} ({c.verdict.value})" for c in failing)
        print(f"onnverify {cset.kind}: --fail-on {args.fail_on}: {names}", file=sys.stderr)
        return EXIT_FAILED_CLAIMS
    return 0


def print_claims() -> int:
    """``--list-claims``: every registered claim with its source and input kind."""
    from rich.table import Table
    from rich.text import Text

    from certificates.registry import claims

    table = Table(title="registered claims")
    for column in ("id", "source", "input", "for all", "statement"):
        table.add_column(column)
    for c in claims():
        statement = c.statement if len(c.statement) <= 90 else c.statement[:87] + "..."
        table.add_row(Text(c.id), Text(c.source), Text(c.input_kind), Text("yes" if c.for_all else ""), Text(statement))
    _console().print(table)
    return 0
