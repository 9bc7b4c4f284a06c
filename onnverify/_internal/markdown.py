"""User text made literal in Markdown (report.md, bench summary.md).

A scene or problem name, a unit or a reason is user text: it must never add a table row, a
heading, a link or raw HTML to a report. :func:`md_escape` backslash-escapes Markdown markup,
turns HTML characters into entities and newlines into spaces (a newline could start a new block,
such as a forged ``| T9.fake | HOLDS |`` row), and escapes the table pipe everywhere.
"""

from __future__ import annotations

from typing import Any

__all__ = ["md_code", "md_escape"]

_MD_SPECIAL = str.maketrans(
    {
        "\\": "\\\\",
        "`": "\\`",
        "*": "\\*",
        "_": "\\_",
        "[": "\\[",
        "]": "\\]",
        "#": "\\#",
        "|": "\\|",
        "<": "&lt;",
        ">": "&gt;",
        "&": "&amp;",
        "\r": " ",
        "\n": " ",
        "\u2028": " ",
        "\u2029": " ",
    }
)


def md_escape(text: Any, *, cell: bool = False) -> str:
    """``text`` as literal, single-line Markdown (safe in a paragraph, a list item or a table
    cell; ``cell`` is accepted for callers that mark table cells, the escaping is the same)."""
    return str(text).translate(_MD_SPECIAL)


def md_code(text: Any) -> str:
    """``text`` as an inline code span that no backtick in it can close (one line)."""
    flat = " ".join(str(text).split())
    longest, run = 0, 0
    for ch in flat:
        run = run + 1 if ch == "`" else 0
        longest = max(longest, run)
    fence = "`" * (longest + 1)
    pad = " " if flat.startswith("`") or flat.endswith("`") else ""
    return f"{fence}{pad}{flat}{pad}{fence}"
