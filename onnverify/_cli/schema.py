"""``onnverify schema KIND [--out FILE]``: print (or write) the JSON Schema of a file format, so
that an editor can check a scene, design, map or sequence file while it is written, and a
program can check a ``report.json`` it reads.

The schemas are Draft 2020-12 and self-contained (a sequence carries the scene schema it uses).
A file that meets its schema can still be refused by the loader for what a schema cannot say
(a state of the wrong length for ``state_dim``, an edge to an unknown node id); the loader's
message then names the JSON path too.
"""

from __future__ import annotations

import argparse

_KINDS = ("scene", "design", "semantic_map", "sequence", "report")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "schema", help="print the JSON Schema of a file format (scene, design, semantic_map, sequence, report)",
        description="Print the JSON Schema (Draft 2020-12) of one of the library's file formats: "
        "scene, design, semantic_map, sequence (scene files of the sequence included) or report "
        "(report.json as certify and audit write it). Point your editor at the written file "
        "(VS Code: the json.schemas setting) to have files checked while you write them.",
    )
    parser.add_argument("kind", choices=_KINDS, metavar="KIND", help=f"file format: {', '.join(_KINDS)}")
    parser.add_argument("--out", default=None, metavar="FILE", help="write the schema to FILE instead of printing it")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    from onnverify._internal.schema import schema_for
    from onnverify.errors import OutputPathError

    text = json.dumps(schema_for(args.kind), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    if not args.out:
        raise OutputPathError("--out: expected a file path, got an empty string", field="out", path=args.out)
    if out.is_dir():
        raise OutputPathError(f"--out {args.out}: is a directory; give a file path such as "
                              f"{out / f'{args.kind}.schema.json'}", field="out", path=args.out)
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as err:
        raise OutputPathError(f"--out {args.out}: cannot write the schema ({err.strerror or err})",
                              field="out", path=args.out) from err
    print(f"wrote {out}")
    return 0
