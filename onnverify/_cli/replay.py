"""``onnverify replay CERT.json``: recompute a certificate from its serialized input and say
whether the verdict and the numbers come back the same.

``CERT.json`` is one certificate's JSON (``Certificate.to_dict()``), or a ``report.json``
(``onnverify.report/1``), in which case every certificate in it is replayed (``--claim`` picks
some), and for an audit the REFUTED witnesses of its statement-level findings too.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

#: Relative agreement asked of the replayed measured/bound numbers (they are recomputed, and a
#: different BLAS may round differently; the verdict and rigor must be identical).
REPLAY_RTOL = 1e-6


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay",
        help="recompute certificates from their serialized inputs and compare",
        description="Replay a certificate JSON or every certificate of a report.json (and the REFUTED witnesses "
        "of an audit's findings); exit 1 if a verdict, rigor or number does not come back the same.",
    )
    parser.add_argument("path", metavar="CERT.json", help="a certificate's JSON or a report.json")
    parser.add_argument("--claims", nargs="+", metavar="ID", help="only these claim ids")
    from onnverify._cli.certificate_common import add_common_options

    add_common_options(parser)
    parser.set_defaults(func=run)


def _load(path: str) -> list[tuple[str, dict[str, Any]]]:
    from certificates.errors import ReplayError, ReportError
    from certificates.report import read_report

    try:
        # inputs stored once in the report's table, by digest, read back inline (digests checked)
        data = read_report(path)
    except ReportError as err:
        raise ReplayError(str(err), field=err.field or "path") from err
    if "certificates" in data:
        out = [("certificate", c) for c in data.get("certificates") or []]
        out += [("finding witness", f["witness"]) for f in data.get("findings") or []
                if isinstance(f, dict) and f.get("witness_from") == "search" and f.get("witness")]
        return out
    if "claim" in data and "input" in data:
        return [("certificate", data)]
    raise ReplayError(f"path={path!r}: neither a certificate (claim, input) nor a report (certificates)", field="path")


def _same_number(a: Any, b: Any) -> bool:
    if a is None or b is None or isinstance(a, str) or isinstance(b, str):
        return a == b
    a, b = float(a), float(b)
    if not (math.isfinite(a) and math.isfinite(b)):
        return a == b
    return abs(a - b) <= REPLAY_RTOL * max(1.0, abs(a), abs(b))


def run(args: argparse.Namespace) -> int:
    from rich.table import Table
    from rich.text import Text

    from onnverify._cli import certificate_common as common
    from certificates.registry import replay
    from certificates.report import as_certificate_set, fmt_number

    entries = _load(args.path)
    if args.claims:
        entries = [(k, c) for k, c in entries if c.get("claim") in set(args.claims)]
    table = Table(title=f"replay of {args.path}")
    for column in ("claim", "what", "verdict then", "verdict now", "measured then", "measured now", "same"):
        table.add_column(column)
    replayed, differ = [], []
    for what, data in entries:
        if (data.get("input") or {}).get("data") is None:
            table.add_row(Text(str(data.get("claim"))), Text(what), Text(str(data.get("verdict"))), Text("-"),
                          Text("-"), Text("-"), Text("no input to replay"))
            continue
        cert = replay(data)
        replayed.append(cert)
        same = (cert.verdict.value == data.get("verdict") and cert.rigor.value == data.get("rigor")
                and _same_number(data.get("measured"), cert.to_dict()["measured"])
                and _same_number(data.get("bound"), cert.to_dict()["bound"]))
        if not same:
            differ.append(cert.claim)
        table.add_row(Text(cert.claim), Text(what), Text(str(data.get("verdict"))), Text(cert.verdict.value),
                      Text(fmt_number(data.get("measured"))), Text(fmt_number(cert.measured)),
                      Text("yes" if same else "NO", style="bold green" if same else "bold red"))
    console = common._console()
    console.print(table)
    if args.report is not None and replayed:
        from certificates.report import write_report

        paths = write_report(as_certificate_set(replayed, kind="replay"), args.report, force=args.force)
        console.print(Text("report: " + ", ".join(str(p) for p in paths.values())))
    if differ:
        print(f"onnverify replay: {len(differ)} certificate(s) did not replay the same: {', '.join(differ)}", file=sys.stderr)
        return common.EXIT_FAILED_CLAIMS
    failing = as_certificate_set(replayed, kind="replay").failing(args.fail_on) if replayed else ()
    return common.EXIT_FAILED_CLAIMS if failing else 0
