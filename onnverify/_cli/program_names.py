"""The one registry of program names that ``onnverify solve --program`` and ``onnverify bench
--programs`` read: a canonical name per program (the paper's word), the aliases each accepts
(the paper's abbreviations CPL and CCL among them), and the key of the program in
:mod:`onnverify.benchsets`. Imports nothing heavy, so that ``onnverify --help`` stays fast.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

__all__ = ["PROGRAM_NAMES", "ProgramName", "bench_key", "names_help", "resolve_program"]


@dataclass(frozen=True)
class ProgramName:
    """One program's names.

    Attributes:
        name: the canonical name (``onnverify solve --program NAME``).
        aliases: other accepted spellings.
        bench: its key in :mod:`onnverify.benchsets` (the name its bench rows carry).
        summary: what it is, in a few words.
    """

    name: str
    aliases: tuple[str, ...]
    bench: str
    summary: str


PROGRAM_NAMES: tuple[ProgramName, ...] = (
    ProgramName("projection", ("cpl",), "cpl", "the cycle-constraint projection layer (CPL)"),
    ProgramName("consensus", (), "consensus", "the consensus program of the Hodge penalty"),
    ProgramName("connection", ("ccl",), "ccl", "the connection-consensus layer (CCL)"),
    ProgramName("penalty", ("penalty_l2",), "penalty", "Theorem 5's exact l2 penalty"),
    ProgramName("penalty_l1", (), "penalty_l1", "the exact l1 penalty (a QP with slacks)"),
    ProgramName("hierarchy", (), "hierarchy", "the paper's lexicographic hierarchy"),
)

_BY_SPELLING: dict[str, ProgramName] = {
    spelling: entry for entry in PROGRAM_NAMES for spelling in (entry.name, *entry.aliases)
}


def resolve_program(text: str, *, field: str = "program") -> ProgramName:
    """The :class:`ProgramName` that ``text`` (a canonical name or an alias, any case) names.

    Raises:
        InvalidValueError: an unknown name (the nearest known names suggested).
    """
    entry = _BY_SPELLING.get(str(text).strip().lower())
    if entry is not None:
        return entry
    from onnverify.errors import InvalidValueError

    near = difflib.get_close_matches(str(text).lower(), list(_BY_SPELLING), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(map(repr, near))}?" if near else ""
    raise InvalidValueError(
        f"{field}={text!r}: not a program{hint} (known: {names_help()})", field=field
    )


def bench_key(text: str) -> str:
    """The :mod:`onnverify.benchsets` key of a program name or alias; an unknown name is
    returned unchanged, for the bench set to refuse with its own suggestion."""
    entry = _BY_SPELLING.get(str(text).strip().lower())
    return text if entry is None else entry.bench


def names_help() -> str:
    """Every canonical name with its aliases, for ``--help`` (``projection (cpl), ...``)."""
    return ", ".join(
        entry.name + (f" ({', '.join(entry.aliases)})" if entry.aliases else "")
        for entry in PROGRAM_NAMES
    )
