"""``onnverify backends``: list the QP backends, whether each is installed, and what it supports."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("backends", help="list QP backends and their capabilities")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import solvers

    for info in solvers.backend_table():
        print(info)
    return 0
