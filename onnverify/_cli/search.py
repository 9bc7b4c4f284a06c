"""``onnverify search CLAIM_ID [--max-examples N] [--seed S] --report DIR``: a hypothesis-driven
search for a counterexample to one claim, deterministic for a seed."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "search",
        help="search for a counterexample to one claim",
        description="Generate inputs for CLAIM_ID with hypothesis, steer toward the largest violation, "
        "and shrink a counterexample to the simplest one; the same seed gives the same answer.",
    )
    parser.add_argument("claim_id", metavar="CLAIM_ID", help="a claim id (onnverify certify --list-claims)")
    parser.add_argument("--max-examples", type=int, default=200, metavar="N", help="inputs to generate (default 200)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the search (default 0)")
    parser.add_argument("--no-target", action="store_true", help="do not steer generation toward the violation")
    from onnverify._cli.certificate_common import add_common_options

    add_common_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from onnverify._cli import certificate_common as common

    common.check_backend(args.backend)
    from dataclasses import replace

    from certificates.report import as_certificate_set
    from certificates.counterexamples import search

    cert = search(
        args.claim_id,
        max_examples=args.max_examples,
        seed=args.seed,
        target=not args.no_target,
        backend=args.backend,
        tolerance=args.tolerance,
        progress=not args.no_progress,
    )
    info = cert.artifacts.get("search", {})
    cset = replace(
        as_certificate_set(cert, kind="search"),
        provenance={"claim": args.claim_id, "seed": args.seed, "max_examples": args.max_examples,
                    "backend": args.backend, "tolerance": args.tolerance},
        elapsed_s=float(info.get("elapsed_s", cert.elapsed_s)),
    )
    if info.get("found_counterexample"):
        found = (f"counterexample found at input {info.get('examples_tried')}, shrunk to the simplest "
                 f"({info.get('evaluations')} inputs certified in all)")
    else:
        found = f"no counterexample in {info.get('evaluations')} inputs; the smallest slack is shown"
    print(f"{found} (seed {args.seed}): {cert.verdict.value}, {cert.reason}")
    return common.finish(cset, args)
