"""``onnverify backends``: list the QP backends, the aliases each accepts, whether each is
installed, where each comes from (built-in, or the distribution of a plug-in of entry-point
group ``onnverify.backends``), and what it supports. Every command resolves ``--backend``
through :func:`solvers.resolve_backend`, so the names listed here are exactly the names
accepted; refused plug-ins are listed after the table with the reason."""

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
    ("source", "source"),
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
    from solvers._internal.plugins import GROUP, refused_plugins

    refused = refused_plugins()
    if refused:
        print(f"\nrefused plug-ins (entry-point group {GROUP!r}; not usable):")
        for plugin in refused:
            print(f"  {plugin.name}: entry point {plugin.entry_point!r} of "
                  f"{plugin.distribution}: {plugin.reason}")
    return 0
