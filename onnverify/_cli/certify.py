"""``onnverify certify SCENE.json [--design DESIGN.json] --report DIR``: every claim that applies
to a user's scene and loop design, certified; ``--list-claims`` lists the registered claims."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "certify",
        help="certify every applicable claim of the paper on your scene (and loop design)",
        description="Check every claim of the ONN+ORTSF paper that applies to SCENE (and DESIGN), "
        "and write a JSON, Markdown and HTML report.",
    )
    parser.add_argument("scene", nargs="?", metavar="SCENE.json", help="scene file (onnverify-scene JSON)")
    parser.add_argument("--design", metavar="DESIGN.json", help="loop design file (ORTSF)")
    parser.add_argument("--claims", nargs="+", metavar="ID", help="only these claim ids (default: all that apply)")
    parser.add_argument("--list-claims", action="store_true", help="list the registered claims and exit")
    parser.add_argument(
        "--explain",
        action="store_true",
        help="add the explainability trace E(S) = (A, R) of the scene (the paper's ontology rules) to the report",
    )
    from onnverify._cli.certificate_common import add_common_options, add_parallel_options

    add_common_options(parser)
    add_parallel_options(parser)
    from onnverify._cli.certificate_common import time_limit
    from certificates._internal.tasks import DEFAULT_TIME_LIMIT_S

    parser.add_argument(
        "--time-limit-s", type=time_limit, default=DEFAULT_TIME_LIMIT_S, metavar="S",
        help=f"stop a claim still running after S seconds and report it INCONCLUSIVE, naming the limit and the "
        f"scene's size (default: {DEFAULT_TIME_LIMIT_S:g}: a claim not done in minutes on a laptop has gone "
        "super-linear on this scene; 0: no limit). With --max-memory-gb, each of the claims running at once may allocate GB/workers; a claim "
        "estimated above that is INCONCLUSIVE up front, one that grows past it is stopped",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from onnverify._cli import certificate_common as common

    if args.list_claims:
        return common.print_claims()
    if args.scene is None and args.design is None:
        from certificates.errors import CertificateError

        raise CertificateError("give SCENE.json and/or --design DESIGN.json (or --list-claims)", field="scene")
    common.check_backend(args.backend)
    from certificates.certification import certify

    cset = certify(
        args.scene,
        design=args.design,
        claims=args.claims,
        backend=args.backend,
        tolerance=args.tolerance,
        max_workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        time_limit_s=args.time_limit_s or None,
        max_memory_gb=args.max_memory_gb,
    )
    if args.explain:
        if args.scene is None:
            from certificates.errors import CertificateError

            raise CertificateError("--explain needs SCENE.json (the trace is of the scene)", field="scene")
        from onnverify.explain import explain
        from onnverify.ontology import apply_rules
        from onnverify.scene import Scene

        cset = cset.with_explanation(explain(apply_rules(Scene.from_file(args.scene))))
    return common.finish(cset, args)
