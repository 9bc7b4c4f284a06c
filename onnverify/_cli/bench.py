"""``onnverify bench``: compare QP backends (and our structured solvers) on scene programs.

Writes DIR/results.csv (one row per run), DIR/summary.md and a self-contained DIR/bench.html
(summary table, performance profile, time against size). The default run (the CPL,
consensus, CCL, exact l2 penalty and l1 penalty programs of one 100-edge scene, every
installed backend) takes seconds; larger sweeps on demand (--sizes 100 1000 10000), on a
process pool by default or on a Dask cluster with --scheduler tcp://HOST:PORT.

Every backend, the structured solvers included, is timed over the same span: the program and
its QP built from the scene, the method's setup and solve, and our residual check (summary.md,
"What is timed").
"""

from __future__ import annotations

import argparse
import shlex
import sys


def _split(values: list[str] | None) -> list[str] | None:
    # Accept both "--programs cpl ccl" and "--programs cpl,ccl".
    if values is None:
        return None
    return [v for value in values for v in value.split(",") if v]


# Kept in step with onnverify.benchsets (checked by tests/integration/test_cli_bench.py);
# not imported here so that `onnverify --help` does not import numpy.
PROGRAMS = ("cpl", "consensus", "ccl", "penalty", "penalty_l1", "hierarchy")
DEFAULT_PROGRAMS = ("cpl", "consensus", "ccl", "penalty", "penalty_l1")
GRAPH_KINDS = ("geometric", "grid", "scale_free")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bench",
        help="compare QP backends on scene programs (results.csv, summary.md, bench.html)",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    from onnverify._cli.program_names import names_help

    parser.add_argument("--programs", nargs="+", metavar="PROGRAM",
                        help=f"programs, by the names of `onnverify solve --program`: "
                             f"{names_help()} (rows carry the bench keys {', '.join(PROGRAMS)}; "
                             f"default: {' '.join(DEFAULT_PROGRAMS)})")
    parser.add_argument("--sizes", nargs="+", metavar="EDGES",
                        help="edge counts of the generated scenes (default: 100)")
    parser.add_argument("--graphs", nargs="+", metavar="KIND",
                        help=f"generated graph families, from {', '.join(GRAPH_KINDS)} "
                             "(default: geometric)")
    parser.add_argument("--scenes", nargs="+", metavar="FILE", default=[],
                        help="your own JSON scene files, benchmarked on every program")
    parser.add_argument("--no-generated", action="store_true",
                        help="only the --scenes files, no generated scenes")
    parser.add_argument("--backends", nargs="+", metavar="NAME",
                        help="backends (see `onnverify backends`) and 'structured' "
                             "(default: every installed backend, plus 'structured'; a backend "
                             "that cannot run a program gets an 'unsupported' row)")
    parser.add_argument("--tolerance", nargs="+", metavar="TIER", default=["default"],
                        help="tolerance tiers: low, default, high, or positive numbers such as "
                             "1e-7, read as onnverify.solve reads them (default: default)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per row; medians (default 3)")
    parser.add_argument("--time-limit-s", type=float, default=10.0, dest="time_limit_s",
                        help="a run whose timed span (build + setup + solve + check) is longer "
                             "is a failure, charged this time (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated scenes")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: the CPU cores; 1 = serial, "
                             "cleanest timings)")
    parser.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                        help="run on the Dask cluster of this scheduler")
    parser.add_argument("--connect-timeout-s", type=float, default=10.0, dest="connect_timeout_s",
                        help="how long to wait for --scheduler (default 10)")
    parser.add_argument("--report", required=True, metavar="DIR", help="output directory")
    parser.set_defaults(func=run)


def _parse_sizes(values: list[str] | None) -> tuple[int, ...]:
    from onnverify.errors import InvalidValueError

    sizes = []
    for text in _split(values) or ["100"]:
        try:
            number = float(text)
        except ValueError as err:
            raise InvalidValueError(
                f"--sizes: expected edge counts such as 100 or 1e4, got {text!r}", field="sizes"
            ) from err
        if not number.is_integer():
            raise InvalidValueError(f"--sizes: expected an integer edge count, got {text!r}",
                                    field="sizes")
        sizes.append(int(number))
    return tuple(sizes)


def _command(args: argparse.Namespace, spec, tiers: list[str]) -> str:
    """The command line that reproduces this run (every default spelled out)."""
    parts = ["onnverify", "bench", "--programs", *spec.programs]
    if spec.sizes:
        parts += ["--sizes", *map(str, spec.sizes), "--graphs", *spec.graphs]
    else:
        parts.append("--no-generated")
    if spec.scenes:
        parts += ["--scenes", *spec.scenes]
    if args.backends:
        parts += ["--backends", *_split(args.backends)]
    parts += ["--tolerance", *tiers, "--repeats", str(args.repeats),
              "--time-limit-s", f"{args.time_limit_s:g}", "--seed", str(args.seed)]
    if args.workers is not None:
        parts += ["--workers", str(args.workers)]
    if args.scheduler:
        parts += ["--scheduler", args.scheduler]
    parts += ["--report", str(args.report)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    from onnverify._cli.program_names import bench_key
    from onnverify._internal.bench_report import write_report
    from onnverify.benchsets import DEFAULT_PROGRAMS, BenchSpec, build_benchset
    from solvers.comparison import compare
    from solvers.tolerance import resolve_tolerance

    tiers = _split(args.tolerance)
    for tier in tiers:  # a bad tier fails before any scene is built
        resolve_tolerance(tier)
    spec = BenchSpec(
        programs=tuple(bench_key(p) for p in (_split(args.programs) or DEFAULT_PROGRAMS)),
        sizes=() if args.no_generated else _parse_sizes(args.sizes),
        graphs=() if args.no_generated else tuple(_split(args.graphs) or ["geometric"]),
        scenes=tuple(args.scenes),
        seed=args.seed,
    )
    skipped: list[tuple[str, str]] = []
    problems = build_benchset(spec, skipped=skipped)
    for name, reason in skipped:
        print(f"onnverify bench: skipped {name}: {reason}", file=sys.stderr)
    if not problems:
        from onnverify.errors import InvalidValueError

        raise InvalidValueError("bench: every problem was skipped (see above); pick smaller "
                                "--sizes or other --programs", field="programs")
    comparison = compare(
        problems,
        backends=_split(args.backends),
        tolerance=tiers,
        repeats=args.repeats,
        time_limit_s=args.time_limit_s,
        max_workers=args.workers,
        scheduler=args.scheduler,
        progress="bench",
        connect_timeout_s=args.connect_timeout_s,
    )
    paths = write_report(comparison, args.report, command=_command(args, spec, tiers),
                         skipped=skipped)
    print(comparison.to_markdown())
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0
