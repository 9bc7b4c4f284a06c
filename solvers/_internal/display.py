"""Notebook forms (``_repr_html_``, ``_repr_markdown_``) of a :class:`solvers.Solution` and a
:class:`solvers.Comparison`.

Backend names, native statuses and reasons come from plug-ins and backends: every cell is
escaped (HTML by :func:`html.escape` with quotes, Markdown by :func:`md_cell`), so no name can
add a tag or a table row. ``solvers`` imports nothing from ``onnverify``, hence the small
Markdown escape here.
"""

from __future__ import annotations

import html
import math
from typing import Any

__all__ = ["comparison_html", "comparison_repr", "md_cell", "solution_html", "solution_markdown"]

_STATUS_STYLE = {
    "OPTIMAL": "background:#d9f2d9;color:#14521b",
    "INACCURATE": "background:#fff3cd;color:#6b4e00",
    "PRIMAL_INFEASIBLE": "background:#e2e3f5;color:#26285c",
    "DUAL_INFEASIBLE": "background:#e2e3f5;color:#26285c",
}
_FAILED_STYLE = "background:#f8d7da;color:#721c24"
_MD = str.maketrans({"\\": "\\\\", "|": "\\|", "`": "\\`", "*": "\\*", "_": "\\_", "[": "\\[", "]": "\\]",
                     "<": "&lt;", ">": "&gt;", "&": "&amp;", "\n": " ", "\r": " "})


def md_cell(text: Any) -> str:
    """``text`` as a literal one-line Markdown table cell."""
    return str(text).translate(_MD)


def _esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _num(value: Any, fmt: str = ".3g") -> str:
    if value is None:
        return "-"
    v = float(value)
    return format(v, fmt) if math.isfinite(v) else str(v)


def _solution_rows(sol: Any) -> list[tuple[str, str]]:
    tol = sol.tolerance
    rows = [
        ("backend", sol.backend),
        ("status", sol.status.name),
        ("native status", str(sol.native_status)),
        ("objective", _num(sol.objective, ".10g")),
        ("iterations", "-" if sol.iterations is None else str(sol.iterations)),
        ("setup / solve [s]", f"{_num(sol.setup_time_s)} / {_num(sol.solve_time_s)}"),
        ("tolerance", f"{tol.name or 'custom'} (primal {tol.primal:.0e}, dual {tol.dual:.0e}, gap {tol.gap:.0e})"),
    ]
    r = sol.residuals
    if r is None:
        rows.append(("residuals", "none (no primal point)"))
    else:
        bound = {"primal": tol.primal, "stationarity": tol.dual, "dual sign": tol.dual, "complementarity": tol.gap, "gap": tol.gap}
        value = {"primal": r.primal_rel, "stationarity": r.stationarity_rel, "dual sign": r.dual_sign_rel,
                 "complementarity": r.complementarity_rel, "gap": r.gap_rel}
        for name, v in value.items():
            mark = "ok" if v <= bound[name] else "above bound"
            rows.append((f"{name} (rel.)", f"{v:.2e} ({mark})"))
    reason = sol.info.get("reason") if isinstance(sol.info, dict) else None
    if reason:
        rows.append(("reason", " ".join(str(reason).split())))
    return rows


def solution_html(sol: Any) -> str:
    """A two-column table: backend, status (coloured), objective, iterations, times and the
    five relative residuals against the solve's tolerance."""
    out = ['<table class="solvers-solution" style="border-collapse:collapse">']
    for key, value in _solution_rows(sol):
        css = "padding:1px 6px"
        if key == "status":
            css += ";font-weight:bold;" + _STATUS_STYLE.get(value, _FAILED_STYLE)
        out.append(f'<tr><th style="text-align:left;padding:1px 6px">{_esc(key)}</th><td style="{css}">{_esc(value)}</td></tr>')
    out.append("</table>")
    return "".join(out)


def solution_markdown(sol: Any) -> str:
    """The same table in Markdown."""
    lines = ["| field | value |", "|:--|:--|"]
    lines += [f"| {md_cell(k)} | {md_cell(v)} |" for k, v in _solution_rows(sol)]
    return "\n".join(lines) + "\n"


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def comparison_repr(cmp: Any) -> str:
    """``Comparison(12 runs: 3 problems x 2 backends x 2 tiers, 11 succeeded; fastest per tier: ...)``."""
    runs = cmp.runs
    problems = len({r.problem for r in runs})
    ok = sum(1 for r in runs if r.success)
    head = (f"Comparison({_count(len(runs), 'run')}: {_count(problems, 'problem')} x "
            f"{_count(len(cmp.backends), 'backend')} x {_count(len(cmp.tiers), 'tier')}, {ok} succeeded")
    if not runs:
        return head + ")"
    best = []
    for s in cmp.summary():
        if s.relative_sgm == 1.0:
            best.append(f"{s.tolerance} {s.backend} ({s.shifted_geometric_mean_s:.3g} s)")
    return head + (f"; fastest per tier: {', '.join(best)}" if best else "") + ")"


def comparison_html(cmp: Any) -> str:
    """The per (tier, backend) summary as an HTML table (the fastest of each tier in bold)."""
    head = ("tolerance", "backend", "problems", "success %", "flag correct %", "sgm [s]", "relative sgm",
            "worst primal", "worst dual", "worst gap", "worst error vs ref")
    out = ['<table class="solvers-comparison" style="border-collapse:collapse">',
           f'<caption style="text-align:left">{_esc(comparison_repr(cmp))}</caption>',
           "<thead><tr>" + "".join(f'<th style="padding:1px 6px">{h}</th>' for h in head) + "</tr></thead><tbody>"]
    for s in cmp.summary():
        cells = (s.tolerance, s.backend, s.problems, f"{100 * s.success_rate:.1f}", f"{100 * s.flag_correct_rate:.1f}",
                 f"{s.shifted_geometric_mean_s:.3g}", f"{s.relative_sgm:.4f}", f"{s.worst_primal_residual:.1e}",
                 f"{s.worst_dual_residual:.1e}", f"{s.worst_duality_gap:.1e}", f"{s.worst_error_vs_reference:.1e}")
        weight = ";font-weight:bold" if s.relative_sgm == 1.0 else ""
        style = ";" + _FAILED_STYLE if s.success_rate < 1.0 else ""
        tds = [f'<td style="padding:1px 6px{weight}{style if i == 3 else ""}">{_esc(c)}</td>' for i, c in enumerate(cells)]
        out.append("<tr>" + "".join(tds) + "</tr>")
    failed = [r for r in cmp.runs if not r.success]
    out.append("</tbody></table>")
    if failed:
        out.append("<details><summary>" + _esc(f"{len(failed)} failed runs") + "</summary><ul>")
        for r in failed[:50]:
            why = " ".join(str(r.message).split()) or r.status
            out.append(f"<li>{_esc(f'{r.problem} / {r.backend} / {r.tolerance}: {r.status}: {why}')}</li>")
        out.append("</ul></details>")
    return "".join(out)
