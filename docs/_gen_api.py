"""Write the API reference pages (docs/api/*.md) from the public modules of the three packages.

    python docs/_gen_api.py

A public module is one whose dotted path has no part starting with ``_``. Each page lists the
package's docstring, then one mkdocstrings block per public module, so a renamed or added module
changes the pages the next time this runs; ``tests/meta/test_docs.py`` fails when a public
module is missing from them.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("onnverify", "solvers", "certificates")
#: objects whose docstrings the Google parser cannot read (an "Attributes" section written as
#: prose, not a list, crashes griffe): rendered with the Sphinx parser, which reads it as text
PLAIN_DOCSTRINGS = ("certificates.core.Assumption",)


def public_modules(package: str, root: Path = ROOT) -> list[str]:
    """Dotted names of the public modules of ``package`` (its subpackages included), sorted, read
    from the file tree without importing anything."""
    base = root / package
    names = []
    for path in sorted(base.rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith("_") for p in parts) or "__pycache__" in rel.parts:
            continue
        names.append(".".join(parts))
    return sorted(set(names))


def page(package: str) -> str:
    """The Markdown of ``docs/api/<package>.md``."""
    lines = [f"# `{package}` API reference", "",
             "Generated from the docstrings by mkdocstrings (`python docs/_gen_api.py` rewrites the list of",
             "modules). Names starting with `_` are private and not listed.", ""]
    for name in public_modules(package):
        lines.append(f"::: {name}")
        lines.append("    options:")
        lines.append("      heading_level: 2")
        if name == package:
            lines.append("      members: false")
        plain = [o for o in PLAIN_DOCSTRINGS if o.rpartition(".")[0] == name]
        if plain:
            lines.append('      filters: ["!^_", ' + ", ".join(f'"!^{o.rpartition(".")[2]}$"' for o in plain) + "]")
        lines.append("")
        for obj in plain:
            lines += [f"::: {obj}", "    options:", "      heading_level: 3", "      docstring_style: sphinx", ""]
    return "\n".join(lines)


def main() -> int:
    out = ROOT / "docs" / "api"
    out.mkdir(parents=True, exist_ok=True)
    for package in PACKAGES:
        (out / f"{package}.md").write_text(page(package), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
