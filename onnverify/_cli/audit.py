"""``onnverify audit --report DIR``: every registered claim certified on its canonical input
(the paper's own numbers where it gives some); every claim id appears in the report."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "audit",
        help="certify every claim of the paper on its canonical input",
        description="Certify each registered claim on the paper's own numeric example (or a canonical "
        "input) and write a JSON, Markdown and HTML report.",
    )
    parser.add_argument("--claims", nargs="+", metavar="ID", help="only these claim ids (default: all)")
    from certificates._internal.cli import add_common_options, add_parallel_options

    add_common_options(parser)
    add_parallel_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from certificates._internal import cli as common

    common.check_backend(args.backend)
    from certificates.audit import audit

    cset = audit(
        claims=args.claims,
        backend=args.backend,
        tolerance=args.tolerance,
        max_workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    return common.finish(cset, args)
