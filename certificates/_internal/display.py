"""Short reprs and notebook tables (``_repr_html_``, ``_repr_markdown_``) of certificates.

A certificate's dataclass repr printed every assumption, quantity and solve record (5,446
characters for one, 14,364 for a pair). The repr here is one line per certificate: claim id,
verdict, rigor, slack and the reason cut to :data:`REASON_CHARS` characters. The HTML and
Markdown forms are verdict tables with the reason in full. Claim ids, reasons, units and
provenance are user or claim text: HTML is escaped with :func:`html.escape` (quotes included)
and Markdown with :func:`onnverify._internal.markdown.md_escape`, so no name can add a tag, a
link or a table row.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from typing import Any

from onnverify._internal.markdown import md_escape

__all__ = [
    "REASON_CHARS",
    "certificate_repr",
    "certificates_html",
    "certificates_markdown",
    "set_repr",
    "shorten",
]

REASON_CHARS = 72  # the reason's length in a repr line
SET_REPR_LINES = 8  # certificates listed one per line in a set's repr; the rest are counted

_VERDICT_STYLE = {
    "HOLDS": "background:#d9f2d9;color:#14521b",
    "REFUTED": "background:#f8d7da;color:#721c24",
    "INCONCLUSIVE": "background:#fff3cd;color:#6b4e00",
    "ASSUMPTIONS_UNMET": "background:#e9ecef;color:#383d41",
}


def shorten(text: Any, limit: int = REASON_CHARS) -> str:
    """``text`` on one line, cut at a word boundary to at most ``limit`` characters (``...`` marks a cut)."""
    flat = " ".join(str(text).split())
    if len(flat) <= limit:
        return flat
    cut = flat[: limit - 3]
    space = cut.rfind(" ")
    if space > limit // 2:
        cut = cut[:space]
    return cut.rstrip(" ,;:") + "..."


def _num(value: Any) -> str:
    if value is None:
        return "-"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return f"{v:.4g}" if math.isfinite(v) else str(v)


def _slack_text(cert: Any) -> str:
    if cert.slack is None:
        return ""
    unit = f" [{cert.units}]" if cert.units else ""
    return f", slack {_num(cert.slack)}{unit}"


def certificate_repr(cert: Any) -> str:
    """``Certificate(T1 HOLDS exact, slack 0.25 [units]: '<reason, shortened>')``: one line."""
    return f"Certificate({cert.claim} {cert.verdict.value} {cert.rigor.value}{_slack_text(cert)}: {shorten(cert.reason)!r})"


def set_repr(cset: Any) -> str:
    """A header with the counts by verdict, then one short line per certificate (the first
    :data:`SET_REPR_LINES`; the rest are counted)."""
    counts = ", ".join(f"{n} {v}" for v, n in cset.summary.items() if n)
    n = len(cset.certificates)
    head = f"CertificateSet({cset.kind}: {n} certificate{'' if n == 1 else 's'}"
    head += f" ({counts})" if counts else ""
    if cset.not_applicable:
        head += f", {len(cset.not_applicable)} not applicable"
    lines = [head + ")"]
    for cert in cset.certificates[:SET_REPR_LINES]:
        lines.append(f"  {cert.claim} {cert.verdict.value} {cert.rigor.value}{_slack_text(cert)}: {shorten(cert.reason, 60)}")
    extra = len(cset.certificates) - SET_REPR_LINES
    if extra > 0:
        lines.append(f"  ... and {extra} more (iterate the set or call .certificate(claim_id))")
    return "\n".join(lines)


_COLUMNS = ("claim", "verdict", "rigor", "bound", "measured", "slack", "units", "reason")


def _row(cert: Any) -> list[str]:
    return [
        cert.claim,
        cert.verdict.value,
        cert.rigor.value,
        _num(cert.bound),
        _num(cert.measured),
        _num(cert.slack),
        cert.units or "",
        " ".join(str(cert.reason).split()),
    ]


def certificates_html(certs: Sequence[Any], *, caption: str = "", footer: Iterable[str] = ()) -> str:
    """A verdict table of ``certs`` (one row each, the reason in full), every cell escaped."""
    esc = lambda s: html.escape(str(s), quote=True)  # noqa: E731
    footer = list(footer)
    out = ['<table class="onnverify-certificates" style="border-collapse:collapse">']
    if caption:
        out.append(f'<caption style="text-align:left;font-weight:bold">{esc(caption)}</caption>')
    out.append("<thead><tr>" + "".join(f'<th style="text-align:left;padding:2px 6px">{c}</th>' for c in _COLUMNS) + "</tr></thead>")
    out.append("<tbody>")
    for cert in certs:
        cells = _row(cert)
        style = _VERDICT_STYLE.get(cert.verdict.value, "")
        tds = []
        for name, text in zip(_COLUMNS, cells):
            css = "padding:2px 6px;vertical-align:top"
            if name == "verdict":
                css += ";" + style + ";font-weight:bold"
            if name in ("bound", "measured", "slack"):
                css += ";text-align:right;font-family:monospace"
            tds.append(f'<td style="{css}">{esc(text)}</td>')
        out.append("<tr>" + "".join(tds) + "</tr>")
    out.append("</tbody></table>")
    notes = [f"<div>{esc(line)}</div>" for line in footer]
    return "".join(out) + "".join(notes)


def certificates_markdown(certs: Sequence[Any], *, caption: str = "", footer: Iterable[str] = ()) -> str:
    """The same verdict table in Markdown (cells escaped by ``md_escape``)."""
    footer = list(footer)
    lines = [f"**{md_escape(caption)}**", ""] if caption else []
    lines.append("| " + " | ".join(_COLUMNS) + " |")
    lines.append("|:--|:--|:--|--:|--:|--:|:--|:--|")
    for cert in certs:
        lines.append("| " + " | ".join(md_escape(c) for c in _row(cert)) + " |")
    lines.extend(["", *(md_escape(f) for f in footer)] if footer else [])
    return "\n".join(lines) + "\n"
