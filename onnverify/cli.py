"""The ``onnverify`` command line: a thin layer that parses, calls the public API, renders.

Each subcommand lives in its own module under :mod:`onnverify._cli` and exposes
``register(subparsers) -> None``; the module sets ``func`` on its parser with
``set_defaults(func=...)``. A handler returns the process exit code.
Heavy imports happen inside handlers so that ``onnverify --help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from onnverify._version import __version__

# Order is the order in ``onnverify --help``.
_SUBCOMMANDS = ("certify", "search", "audit", "replay", "solve", "bench", "example", "backends", "schema")


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every installed subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="onnverify",
        description="Certify the ONN+ORTSF paper's claims on your own scenes and loop designs.",
    )
    parser.add_argument("--version", action="version", version=f"onnverify {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _SUBCOMMANDS:
        module_name = f"onnverify._cli.{name}"
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name != module_name:
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # noqa: BLE001 - the CLI turns our own errors into messages
        from onnverify.errors import OnnverifyError

        root_errors: tuple[type[BaseException], ...] = (OnnverifyError,)
        try:
            from solvers.errors import SolverError

            root_errors += (SolverError,)
        except ImportError:
            pass
        try:
            from certificates.errors import CertificateError

            root_errors += (CertificateError,)
        except ImportError:
            pass
        if isinstance(err, root_errors):
            print(f"onnverify {args.command}: error: {err}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
