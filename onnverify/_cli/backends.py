"""``onnverify backends``: list the QP backends, the aliases each accepts, whether each is
installed, and what it supports. Every command resolves ``--backend`` through
:func:`solvers.resolve_backend`, so the names listed here are exactly the names accepted."""

from __future__ import annotations

import argparse

_COLUMNS = (
    ("name", "backend"),
    ("installed", "installed"),
    ("inequalities", "inequalities"),
    ("bounds", "bounds"),
    ("warm_start", "warm start"),
    ("sparse", "sparse"),
    ("duals", "duals"),
    ("infeasibility_detection", "infeasibility"),
    ("max_n", "max n"),
    ("aliases", "aliases (also accepted)"),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("backends", help="list QP backends and their capabilities")
    parser.set_defaults(func=run)


def _cell(value: object) -> str:
    if isinstance(value, list):
        return ",".join(map(str, value)) or "-"
    if value is True:
        return "yes"
    if value is False:
        return "no"
    return "-" if value is None else str(value)


def run(args: argparse.Namespace) -> int:
    import solvers

    rows = [[_cell(row[key]) for key, _ in _COLUMNS] for row in solvers.backend_table()]
    header = [title for _, title in _COLUMNS]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip())
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    return 0
