"""``onnverify example NAME [--out PATH]``: write a bundled example scene (or loop design) file,
so that a user without a clone of the repository has something to start from."""

from __future__ import annotations

import argparse


def _examples() -> dict[str, object]:
    from importlib import resources

    root = resources.files("onnverify") / "data"
    found: dict[str, object] = {}
    for sub in ("scenes", "designs"):
        folder = root / sub
        if not folder.is_dir():
            continue
        for entry in sorted(folder.iterdir(), key=lambda p: p.name):
            if entry.name.endswith(".json"):
                found[entry.name[:-5]] = entry
    return found


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "example", help="write a bundled example scene or design file",
        description="Write a bundled example file (scenes: tabletop, sensor_network; and any "
        "bundled loop designs). Without --out the file goes to ./NAME.json.",
    )
    parser.add_argument("name", nargs="?", default=None, help="example name; omit to list them")
    parser.add_argument("--out", default=None, help="where to write it (default ./NAME.json; '-' for stdout)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from onnverify.errors import InvalidValueError

    examples = _examples()
    if args.name is None:
        for name in examples:
            print(name)
        return 0
    if args.name not in examples:
        import difflib

        near = difflib.get_close_matches(args.name, list(examples), n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise InvalidValueError(
            f"example {args.name!r} is not bundled{hint} Available: {', '.join(examples)}",
            field="name",
        )
    text = examples[args.name].read_text(encoding="utf-8")
    if args.out == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.out) if args.out else Path(f"{args.name}.json")
    if out.is_dir():
        out = out / f"{args.name}.json"
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    return 0
