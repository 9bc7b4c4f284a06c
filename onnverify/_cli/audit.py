"""``onnverify audit --report DIR``: every registered claim certified on its canonical input
(the paper's own numbers where it gives some), then judged as a statement (REFUTED, NOT REFUTED
after a seeded search, or PROVED); every claim id appears in the report."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "audit",
        help="judge every claim of the paper: its canonical input, then a seeded counterexample search",
        description="Certify each registered claim on the paper's own numeric example (or a canonical "
        "input), search for a counterexample where that does not decide the statement, and write a JSON, "
        "Markdown and HTML report with one statement-level finding per claim (REFUTED, NOT REFUTED, PROVED).",
    )
    parser.add_argument("--claims", nargs="+", metavar="ID", help="only these claim ids (default: all)")
    from certificates.auditing import DEFAULT_SEARCH_EXAMPLES, DEFAULT_SEARCH_SEED

    parser.add_argument("--search-examples", type=int, default=DEFAULT_SEARCH_EXAMPLES, metavar="N",
                        help="counterexample search budget per claim where the canonical input does not decide "
                        f"the statement (default: {DEFAULT_SEARCH_EXAMPLES}; 0: no search)")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEARCH_SEED, help=f"search seed (default: {DEFAULT_SEARCH_SEED})")
    from onnverify._cli.certificate_common import add_common_options, add_parallel_options

    add_common_options(parser)
    add_parallel_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from onnverify._cli import certificate_common as common

    common.check_backend(args.backend)
    from certificates.auditing import audit

    cset = audit(
        claims=args.claims,
        backend=args.backend,
        tolerance=args.tolerance,
        search_examples=args.search_examples,
        seed=args.seed,
        max_workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    return common.finish(cset, args)
