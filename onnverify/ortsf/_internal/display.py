"""Short repr and notebook forms of a :class:`onnverify.ortsf.LoopAnalysis`.

The repr is one line (stability at the delay, the smallest phase margin and its crossover, the
delay margin, the gain margin). ``_repr_html_`` is a margins table beside a Bode thumbnail of
``L(jw) = L0(jw) e^{-jw dt}`` (magnitude in dB and unwrapped phase, with the gain crossovers
and the -180 deg line marked), drawn by matplotlib into an inline SVG. matplotlib is imported
inside :func:`bode_svg` only, and without pyplot (a ``Figure`` with no global state), so
neither ``import onnverify.ortsf`` nor a repr pays for it; without matplotlib the table comes
alone. The design name is user text and is escaped.
"""

from __future__ import annotations

import html
import io
import math
import re
from typing import Any

import numpy as np

__all__ = ["bode_svg", "loop_html", "loop_markdown", "loop_repr"]


def _g(value: Any, unit: str = "", fmt: str = ".4g") -> str:
    if value is None:
        return "n/a"
    v = float(value)
    text = format(v, fmt) if math.isfinite(v) else ("inf" if v > 0 else str(v))
    return f"{text} {unit}".rstrip()


def _gain_margin_text(a: Any) -> str:
    if a.gain_margin is None:
        return "n/a"
    return "inf" if math.isinf(a.gain_margin) else f"{20 * math.log10(a.gain_margin):.3g} dB ({a.gain_margin:.4g}x)"


def loop_repr(a: Any) -> str:
    """``LoopAnalysis('servo', delay 0.1 s: stable; PM 31.5 deg at 1.25 rad/s; delay margin 0.54 s; GM 12 dB)``."""
    name = f"{a.design.name!r}, " if a.design.name else ""
    state = "stable" if a.stable else "UNSTABLE"
    parts = [f"delay {_g(a.delay_s, 's')}: {state}"]
    if not a.stable_at_zero_delay:
        parts.append("unstable at zero delay")
    elif a.gain_crossovers_rad_s:
        i = int(np.argmin(a.phase_margins_deg))
        parts.append(f"PM {a.phase_margins_deg[i]:.4g} deg at {a.gain_crossovers_rad_s[i]:.4g} rad/s")
    else:
        parts.append("no gain crossover")
    if a.delay_margin_s is not None:
        parts.append(f"delay margin {_g(a.delay_margin_s, 's')}")
    if a.gain_margin is not None:
        parts.append(f"GM {_gain_margin_text(a).split(' (')[0]}")
    return f"LoopAnalysis({name}{'; '.join(parts)})"


def _rows(a: Any) -> list[tuple[str, str]]:
    crossings = ", ".join(f"{w:.4g}" for w in a.gain_crossovers_rad_s) or "none"
    return [
        ("design", a.design.name or "(unnamed)"),
        ("delay", _g(a.delay_s, "s")),
        ("stable at this delay", "yes" if a.stable else "NO"),
        ("stable at zero delay", "yes" if a.stable_at_zero_delay else "NO"),
        ("gain crossovers", f"{crossings} rad/s"),
        ("phase margins at zero delay", ", ".join(f"{p:.4g}" for p in a.design_phase_margins_deg) + " deg" if a.design_phase_margins_deg else "n/a"),
        ("phase margins at this delay", ", ".join(f"{p:.4g}" for p in a.phase_margins_deg) + " deg" if a.phase_margins_deg else "n/a"),
        ("delay margin (exact)", _g(a.delay_margin_s, "s")),
        ("critical frequency", _g(a.critical_frequency_rad_s, "rad/s")),
        ("gain margin (upward)", _gain_margin_text(a)),
        ("gain margin (downward)", _g(a.lower_gain_margin, "x")),
        ("open-loop RHP poles / integrators", f"{a.open_loop_rhp_poles} / {a.open_loop_integrators}"),
    ]


def _frequency_range(a: Any) -> tuple[float, float]:
    marks = [w for w in (*a.gain_crossovers_rad_s, a.gain_margin_frequency_rad_s or 0.0) if w and math.isfinite(w) and w > 0]
    if not marks:
        poles = [abs(p) for p in a.closed_loop_poles_zero_delay if abs(p) > 0 and math.isfinite(abs(p))]
        marks = poles or [1.0]
    return min(marks) / 30.0, max(marks) * 30.0


def bode_svg(a: Any, *, width_in: float = 3.6, height_in: float = 2.6) -> str | None:
    """A Bode thumbnail of ``L(jw)`` at ``a.delay_s`` as inline SVG text, or ``None`` without matplotlib."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return None
    lo, hi = _frequency_range(a)
    w = np.logspace(math.log10(lo), math.log10(hi), 400)
    with np.errstate(all="ignore"):
        L = a.design.frequency_response(w, delay_s=a.delay_s)
        mag_db = 20 * np.log10(np.abs(L))
        phase = np.degrees(np.unwrap(np.angle(L)))
    if a.gain_crossovers_rad_s and a.phase_margins_deg and np.all(np.isfinite(phase)):
        # the unwrapped phase is defined up to 360 k: anchor it so that at the first gain
        # crossover it reads PM_1(dt) - 180, the analysis's continuous phase (eq:phase_margin)
        at_wc = float(np.interp(math.log(a.gain_crossovers_rad_s[0]), np.log(w), phase))
        phase = phase - 360.0 * round((at_wc - (a.phase_margins_deg[0] - 180.0)) / 360.0)
    fig = Figure(figsize=(width_in, height_in), dpi=72)
    ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
    ax_mag.semilogx(w, mag_db, lw=1.2, color="#1f77b4")
    ax_mag.axhline(0.0, color="0.6", lw=0.6)
    ax_mag.set_ylabel("|L| [dB]", fontsize=7)
    ax_ph.semilogx(w, phase, lw=1.2, color="#d62728")
    ax_ph.axhline(-180.0, color="0.6", lw=0.6)
    ax_ph.set_ylabel("arg L [deg]", fontsize=7)
    ax_ph.set_xlabel("omega [rad/s]", fontsize=7)
    finite = phase[np.isfinite(phase)]
    if finite.size:
        ax_ph.set_ylim(max(float(finite.min()), -720.0) - 10.0, float(finite.max()) + 10.0)
    for wc in a.gain_crossovers_rad_s:
        for ax in (ax_mag, ax_ph):
            ax.axvline(wc, color="0.3", lw=0.6, ls=":")
    for ax in (ax_mag, ax_ph):
        ax.tick_params(labelsize=6)
        ax.grid(True, which="major", lw=0.3)
    fig.tight_layout(pad=0.3)
    buf = io.StringIO()
    with _svg_text_as_text():
        fig.savefig(buf, format="svg", metadata={"Date": None})
    svg = buf.getvalue()
    return svg[svg.find("<svg"):]  # drop the XML prolog and DOCTYPE: the SVG is inlined in HTML


class _svg_text_as_text:
    """Temporarily write SVG text as ``<text>`` (a few kB) instead of glyph paths (tens of kB)."""

    def __enter__(self) -> None:
        import matplotlib

        self._rc = matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "onnverify"})
        self._rc.__enter__()

    def __exit__(self, *exc: Any) -> None:
        self._rc.__exit__(*exc)


def loop_html(a: Any) -> str:
    """The margins table (escaped) beside the Bode thumbnail."""
    esc = lambda s: html.escape(str(s), quote=True)  # noqa: E731
    state = "background:#d9f2d9;color:#14521b" if a.stable else "background:#f8d7da;color:#721c24"
    rows = []
    for key, value in _rows(a):
        css = "padding:1px 6px" + (f";font-weight:bold;{state}" if key == "stable at this delay" else "")
        rows.append(f'<tr><th style="text-align:left;padding:1px 6px">{esc(key)}</th><td style="{css}">{esc(value)}</td></tr>')
    table = '<table class="onnverify-loop" style="border-collapse:collapse">' + "".join(rows) + "</table>"
    svg = bode_svg(a)
    if svg is None:
        return table
    svg = re.sub(r"<!--.*?-->", "", svg, flags=re.S)
    return (
        '<div style="display:flex;gap:12px;align-items:flex-start">'
        f"<div>{table}</div><div title=\"Bode plot of L(jw) at the analysed delay\">{svg}</div></div>"
    )


def loop_markdown(a: Any) -> str:
    """The margins table in Markdown (no thumbnail)."""
    from onnverify._internal.markdown import md_escape

    lines = ["| quantity | value |", "|:--|:--|"]
    lines += [f"| {md_escape(k)} | {md_escape(v)} |" for k, v in _rows(a)]
    return "\n".join(lines) + "\n"
