"""Files of ``onnverify bench --report DIR``: results.csv, summary.md and a self-contained bench.html.

Every time in them is the same span for every backend (:data:`WHAT_IS_TIMED`): from the
problem's input (the scene) to the judged answer, phases build + setup + solve + check.

The HTML page has no external resource (plots are inline base64 PNG, a Content-Security-Policy
forbids network requests) so it can be mailed or attached to a paper review as one file.
"""

from __future__ import annotations

import base64
import io
import math
import platform
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from onnverify._internal.markdown import md_code, md_escape
from solvers.comparison import Comparison, Run, shifted_geometric_mean

STRUCTURED = "structured"

#: The paragraph "what is timed" of summary.md and bench.html (solvers.compare, "What is timed").
WHAT_IS_TIMED = (
    "Every backend, ours included, is timed over the same span, from the problem's input to "
    "the judged answer: **build** (the scene program and its QP built from the scene, in every "
    "run of every competitor), **setup** (the method's own: native data structures, "
    "factorization), **solve**, and **check** (the rest of the call: conversion to the native "
    "form, validation, and the residual check that decides the verdict). "
    "t = build + setup + solve + check; the phases of each run are in results.csv "
    "(build_time_s, setup_time_s, solve_time_s, check_time_s, phases). One-time costs are "
    "not timed: backends are imported first, and each (backend, program) runs once, untimed, "
    "in each process before its first timed run. The harness's own time outside the span "
    "(sending a problem to a worker process) is overhead_s, not counted."
)


def size_bucket(edges: int | None) -> str:
    """``"1e2"`` for 100 edges (nearest power of ten); ``"-"`` without a size."""
    if not edges:
        return "-"
    return f"1e{round(math.log10(edges))}"


def _bucket_order(bucket: str) -> tuple[int, str]:
    return (int(bucket[2:]) if bucket.startswith("1e") else 99, bucket)


def by_size_rows(comparison: Comparison) -> list[dict[str, Any]]:
    """Per (program, size bucket, backend): for each tier the success rate and the shifted
    geometric mean relative to the best backend of that (program, size, tier)."""
    groups: dict[tuple[str, str, str], list[Run]] = defaultdict(list)
    for run in comparison.runs:
        groups[(run.program, size_bucket(run.edges), run.tolerance)].append(run)
    cells: dict[tuple[str, str, str], dict[str, Any]] = defaultdict(dict)
    for (program, bucket, tier), runs in groups.items():
        sub = Comparison(tuple(runs), time_limit_s=comparison.time_limit_s,
                         shift_s=comparison.shift_s)
        for s in sub.summary():
            if all(r.status == "unsupported" for r in runs if r.backend == s.backend):
                continue  # a backend that cannot run this program has no row for it
            cells[(program, bucket, s.backend)][tier] = s
    rows = []
    for program, bucket, backend in sorted(cells, key=lambda k: (k[0], _bucket_order(k[1]), k[2])):
        rows.append({"program": program, "size": bucket, "backend": backend,
                     "tiers": cells[(program, bucket, backend)]})
    return rows


def speedup_rows(comparison: Comparison) -> list[dict[str, Any]]:
    """Per (program, size bucket, tier): the structured solver's time against the fastest
    successful other backend, as the ratio of their mean run times (both must succeed), and the
    worst single problem of the group: the smallest ratio of the fastest other backend's time on
    that problem to ours (a mean over graph families can hide a family where we win by less)."""
    groups: dict[tuple[str, str, str], list[Run]] = defaultdict(list)
    for run in comparison.runs:
        groups[(run.program, size_bucket(run.edges), run.tolerance)].append(run)
    rows = []
    for key in sorted(groups, key=lambda k: (k[0], _bucket_order(k[1]), k[2])):
        runs = groups[key]
        ours = [r for r in runs if r.backend == STRUCTURED]
        if not ours:
            continue
        problems = sorted({r.problem for r in runs})
        others: dict[str, list[float]] = defaultdict(list)
        for r in runs:
            if r.backend != STRUCTURED and r.success:
                others[r.backend].append(r.time_s)
        # Only backends that solved every problem of the group compete on the mean.
        full = {k: float(np.mean(v)) for k, v in others.items() if len(v) == len(problems)}
        ours_ok = [r.time_s for r in ours if r.success]
        best = min(full, key=full.get) if full else None
        ours_mean = float(np.mean(ours_ok)) if len(ours_ok) == len(problems) else math.nan
        worst, worst_problem = _worst_problem(runs)
        rows.append({
            "program": key[0], "size": key[1], "tolerance": key[2], "problems": len(problems),
            "structured_s": ours_mean, "best_other": best or "-",
            "best_other_s": full[best] if best else math.nan,
            "speedup": (full[best] / ours_mean) if best and ours_mean > 0 else math.nan,
            "worst_speedup": worst, "worst_problem": worst_problem,
        })
    return rows


def phase_rows(comparison: Comparison) -> list[dict[str, Any]]:
    """Per (program, size bucket, tier, backend): the mean of each phase of the timed span
    (build, setup, solve, check, in seconds) over the successful runs, and the phases they
    recorded; groups without a success are left out."""
    groups: dict[tuple[str, str, str, str], list[Run]] = defaultdict(list)
    for run in comparison.runs:
        if run.success:
            groups[(run.program, size_bucket(run.edges), run.tolerance, run.backend)].append(run)
    rows = []
    for key in sorted(groups, key=lambda k: (k[0], _bucket_order(k[1]), k[2], k[3])):
        runs = groups[key]
        rows.append({
            "program": key[0], "size": key[1], "tolerance": key[2], "backend": key[3],
            "runs": len(runs),
            **{f"{name}_s": float(np.mean([getattr(r, f"{name}_time_s") for r in runs]))
               for name in ("build", "setup", "solve", "check")},
            "total_s": float(np.mean([r.time_s for r in runs])),
            "phases": ", ".join(sorted({r.phases for r in runs})),
        })
    return rows


def _worst_problem(runs: list[Run]) -> tuple[float, str]:
    """The smallest per-problem ratio (fastest successful other backend / structured) and its
    problem; ``(nan, "-")`` when no problem has both."""
    ours = {r.problem: r.time_s for r in runs if r.backend == STRUCTURED and r.success}
    best: dict[str, float] = {}
    for r in runs:
        if r.backend != STRUCTURED and r.success and r.problem in ours:
            best[r.problem] = min(best.get(r.problem, math.inf), r.time_s)
    ratios = {p: best[p] / ours[p] for p in best if ours[p] > 0}
    if not ratios:
        return math.nan, "-"
    problem = min(ratios, key=lambda p: (ratios[p], p))
    return float(ratios[problem]), problem


def by_size_markdown(comparison: Comparison) -> list[str]:
    """The :func:`by_size_rows` table as Markdown lines, tiers as column pairs."""
    tiers = comparison.tiers
    head = "| program | size | backend | " + " | ".join(
        f"{t} success % | {t} rel. sgm | {t} sgm (s)" for t in tiers) + " |"
    rule = "|:--|:--|:--|" + "--:|--:|--:|" * len(tiers)
    lines = [head, rule]
    for row in by_size_rows(comparison):
        cells = []
        for t in tiers:
            s = row["tiers"].get(t)
            cells.append("- | - | -" if s is None else
                         f"{100 * s.success_rate:.0f} | {s.relative_sgm:.2f} | "
                         f"{s.shifted_geometric_mean_s:.2g}")
        lines.append(f"| {row['program']} | {row['size']} | {row['backend']} | "
                     + " | ".join(cells) + " |")
    return lines


def _fmt(value: float, spec: str) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def render_markdown(comparison: Comparison, *, command: str,
                    skipped: list[tuple[str, str]] = ()) -> str:
    """summary.md: the command, the machine, the overall table, per-size and speedup tables."""
    lines = [
        "# onnverify bench", "",
        f"Command: {md_code(command)}", "",
        f"Machine: {platform.platform()}, Python {platform.python_version()}, "
        f"{len(comparison.runs)} runs.", "",
        "Success = the backend returned a point AND our recomputed residuals meet the tier AND "
        "the timed span finished within the time limit.", "",
        "## What is timed", "", WHAT_IS_TIMED, "",
        "## Summary", "", comparison.to_markdown(),
        "## By program and size", "",
        "Per tier: success rate (%) and the shifted geometric mean of the timed span "
        "relative to the best backend on the same program, size and tier (1.00 = the best; "
        "backends that cannot run a program are left out).", "",
    ]
    lines += by_size_markdown(comparison)
    speed = speedup_rows(comparison)
    if speed:
        lines += [
            "", "## Structured solvers against the fastest other backend", "",
            "Mean timed span (build + setup + solve + check) over the problems of the group; a "
            "backend competes only if "
            "it solved every one of them. \"worst problem\": the smallest ratio, over the "
            "group's problems, of the fastest other successful backend's time to ours.", "",
            "| program | size | tolerance | problems | structured (s) | fastest other | its time (s) "
            "| speedup | worst problem | its speedup |",
            "|:--|:--|:--|--:|--:|:--|--:|--:|:--|--:|",
        ]
        for row in speed:
            e = md_escape
            lines.append(
                f"| {e(row['program'])} | {e(row['size'])} | {e(row['tolerance'])} | {row['problems']} | "
                f"{_fmt(row['structured_s'], '.3g')} | {e(row['best_other'])} | "
                f"{_fmt(row['best_other_s'], '.3g')} | {_fmt(row['speedup'], '.1f')} | "
                f"{e(row['worst_problem'])} | {_fmt(row['worst_speedup'], '.1f')} |"
            )
    phases = phase_rows(comparison)
    if phases:
        lines += [
            "", "## Where the time goes", "",
            "Mean of each phase over the successful runs of the group, in milliseconds; "
            "total = the timed span.", "",
            "| program | size | tolerance | backend | runs | build | setup | solve | check | total "
            "| phases |",
            "|:--|:--|:--|:--|--:|--:|--:|--:|--:|--:|:--|",
        ]
        for row in phases:
            e = md_escape
            cells = " | ".join(f"{1e3 * row[k]:.3g}" for k in ("build_s", "setup_s", "solve_s",
                                                               "check_s", "total_s"))
            lines.append(f"| {e(row['program'])} | {e(row['size'])} | {e(row['tolerance'])} | "
                         f"{e(row['backend'])} | {row['runs']} | {cells} | {e(row['phases'])} |")
    if skipped:
        lines += ["", "## Skipped problems", ""]
        lines += [f"- {md_escape(name)}: {md_escape(reason)}" for name, reason in skipped]
    failures = [r for r in comparison.runs if not r.success]
    if failures:
        lines += ["", "## Failed runs", "", "| problem | backend | tolerance | status | native | message |",
                  "|:--|:--|:--|:--|:--|:--|"]
        for r in failures[:200]:
            e = md_escape
            lines.append(f"| {e(r.problem)} | {e(r.backend)} | {e(r.tolerance)} | {e(r.status)} | "
                         f"{e(r.native_status)} | {e(r.message[:160])} |")
    return "\n".join(lines) + "\n"


def _png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=96, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _style(i: int) -> dict[str, Any]:
    # More backends than one colour cycle: colour and dash pattern together stay distinct.
    import matplotlib.pyplot as plt

    return {"color": plt.get_cmap("tab20")(i % 20), "linestyle": ("-", "--", "-.", ":")[(i // 10) % 4]}


def profile_figure(comparison: Comparison, tier: str) -> str:
    """Dolan-More performance profile at ``tier`` as a base64 PNG."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    profile = comparison.performance_profile(tolerance=tier)
    tau_max = max([taus[-1] for taus, _ in profile.values()] + [2.0]) * 1.5
    for i, (backend, (taus, rho)) in enumerate(profile.items()):
        ax.step(np.append(taus, tau_max), np.append(rho, rho[-1]), where="post", label=backend,
                **_style(i))
    ax.set_xscale("log", base=2)
    ax.set_xlim(1.0, tau_max)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("tau (time / fastest successful backend)")
    ax.set_ylabel("fraction of problems solved within tau")
    ax.set_title(f"Performance profile, tolerance {tier}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return _png(fig)


def size_figure(comparison: Comparison, tier: str) -> str:
    """Setup + solve time against edges (log-log), one panel per program, as a base64 PNG."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    runs = [r for r in comparison.runs if r.tolerance == tier and r.edges]
    programs = sorted({r.program for r in runs}) or ["-"]
    ncols = min(3, len(programs))
    nrows = math.ceil(len(programs) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.4 * ncols, 3.6 * nrows), squeeze=False)
    for ax in axes.flat[len(programs):]:
        ax.set_visible(False)
    for ax, program in zip(axes.flat, programs):
        mine = [r for r in runs if r.program == program]
        for i, backend in enumerate(sorted({r.backend for r in comparison.runs})):
            points = defaultdict(list)
            for r in mine:
                if r.backend == backend and r.success:
                    points[r.edges].append(r.time_s)
            if not points:
                continue
            xs = sorted(points)
            ys = [shifted_geometric_mean(points[x], 1e-12) if len(points[x]) > 1 else points[x][0]
                  for x in xs]
            ax.plot(xs, ys, marker="o", ms=3, label=backend, **_style(i))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("edges")
        ax.set_ylabel("build + setup + solve + check (s)")
        ax.set_title(f"{program} ({tier})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    return _png(fig)


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; img-src data:; style-src 'unsafe-inline'">
<title>onnverify bench</title>
<style>
body { font-family: sans-serif; margin: 2em; max-width: 80em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th:first-child, td:first-child, td.l { text-align: left; }
tr.fail { background: #fee; }
code { background: #f4f4f4; padding: 0.1em 0.3em; }
</style></head><body>
<h1>onnverify bench</h1>
<p>Command: <code>{{ command }}</code></p>
<p>{{ machine }}; {{ n_runs }} runs; time limit {{ time_limit_s }} s; shift {{ shift_s }} s.</p>
<p>Success = the backend returned a point <em>and</em> the residuals recomputed from the QP data
meet the tier <em>and</em> the timed span finished within the time limit. The shifted geometric mean
counts a failure at the time limit and is divided by the best backend of each tier.</p>
<h2>What is timed</h2>
<p>{{ what_is_timed }}</p>
<h2>Summary</h2>
<table><tr><th>tolerance</th><th>backend</th><th>problems</th><th>success %</th><th>flag correct %</th>
<th>sgm (s)</th><th>relative sgm</th><th>worst primal</th><th>worst dual</th><th>worst gap</th>
<th>worst error vs ref</th></tr>
{% for s in summary %}<tr><td class="l">{{ s.tolerance }}</td><td class="l">{{ s.backend }}</td>
<td>{{ s.problems }}</td><td>{{ "%.1f"|format(100 * s.success_rate) }}</td>
<td>{{ "%.1f"|format(100 * s.flag_correct_rate) }}</td><td>{{ "%.3g"|format(s.shifted_geometric_mean_s) }}</td>
<td>{{ "%.3f"|format(s.relative_sgm) }}</td><td>{{ "%.1e"|format(s.worst_primal_residual) }}</td>
<td>{{ "%.1e"|format(s.worst_dual_residual) }}</td><td>{{ "%.1e"|format(s.worst_duality_gap) }}</td>
<td>{{ "%.1e"|format(s.worst_error_vs_reference) }}</td></tr>
{% endfor %}</table>
<h2>By program and size</h2>
<p>Per tier: success rate and the shifted geometric mean relative to the best backend on the same
program, size and tier (1.00 = the best).</p>
<table><tr><th>program</th><th>size</th><th>backend</th>{% for t in tiers %}<th>{{ t }} success %</th>
<th>{{ t }} rel. sgm</th><th>{{ t }} sgm (s)</th>{% endfor %}</tr>
{% for row in by_size %}<tr><td class="l">{{ row.program }}</td><td class="l">{{ row.size }}</td>
<td class="l">{{ row.backend }}</td>{% for t in tiers %}{% set c = row.tiers.get(t) %}{% if c %}
<td>{{ "%.0f"|format(100 * c.success_rate) }}</td><td>{{ "%.2f"|format(c.relative_sgm) }}</td>
<td>{{ "%.2g"|format(c.shifted_geometric_mean_s) }}</td>{% else %}<td>-</td><td>-</td><td>-</td>{% endif %}{% endfor %}</tr>
{% endfor %}</table>
{% if speedups %}<h2>Structured solvers against the fastest other backend</h2>
<table><tr><th>program</th><th>size</th><th>tolerance</th><th>problems</th><th>structured (s)</th>
<th>fastest other</th><th>its time (s)</th><th>speedup</th><th>worst problem</th><th>its speedup</th></tr>
{% for r in speedups %}<tr><td class="l">{{ r.program }}</td><td class="l">{{ r.size }}</td>
<td class="l">{{ r.tolerance }}</td><td>{{ r.problems }}</td><td>{{ r.structured }}</td>
<td class="l">{{ r.best_other }}</td><td>{{ r.best_other_t }}</td><td>{{ r.speedup }}</td>
<td class="l">{{ r.worst_problem }}</td><td>{{ r.worst }}</td></tr>
{% endfor %}</table>{% endif %}
{% for fig in figures %}<h2>{{ fig.title }}</h2>
<img alt="{{ fig.title }}" src="data:image/png;base64,{{ fig.png }}">
{% endfor %}
<h2>Runs</h2>
<table><tr><th>problem</th><th>backend</th><th>tolerance</th><th>status</th><th>native</th>
<th>build (s)</th><th>setup (s)</th><th>solve (s)</th><th>check (s)</th><th>phases</th>
<th>primal</th><th>dual</th><th>error vs ref</th></tr>
{% for r in runs %}<tr{% if not r.success %} class="fail"{% endif %}><td class="l">{{ r.problem }}</td>
<td class="l">{{ r.backend }}</td><td class="l">{{ r.tolerance }}</td><td class="l">{{ r.status }}</td>
<td class="l">{{ r.native_status }}</td><td>{{ "%.3g"|format(r.build_time_s) }}</td>
<td>{{ "%.3g"|format(r.setup_time_s) }}</td><td>{{ "%.3g"|format(r.solve_time_s) }}</td>
<td>{{ "%.3g"|format(r.check_time_s) }}</td><td class="l">{{ r.phases }}</td>
<td>{{ "%.1e"|format(r.primal_residual) }}</td>
<td>{{ "%.1e"|format(r.dual_residual) }}</td><td>{{ "%.1e"|format(r.error_vs_reference) }}</td></tr>
{% endfor %}</table>
</body></html>
"""


def render_html(comparison: Comparison, *, command: str) -> str:
    """bench.html: summary table, performance profile and time-vs-size plots per tier."""
    import jinja2

    figures = []
    for tier in comparison.tiers:
        figures.append({"title": f"Performance profile ({tier})", "png": profile_figure(comparison, tier)})
        if any(r.edges for r in comparison.runs):
            figures.append({"title": f"Time against problem size ({tier})",
                            "png": size_figure(comparison, tier)})
    speedups = [
        {**r, "structured": _fmt(r["structured_s"], ".3g"), "best_other_t": _fmt(r["best_other_s"], ".3g"),
         "speedup": _fmt(r["speedup"], ".1f"), "worst": _fmt(r["worst_speedup"], ".1f")}
        for r in speedup_rows(comparison)
    ]
    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    return env.from_string(_TEMPLATE).render(
        command=command,
        machine=f"{platform.platform()}, Python {platform.python_version()}",
        n_runs=len(comparison.runs), time_limit_s=comparison.time_limit_s,
        shift_s=comparison.shift_s, summary=comparison.summary(), speedups=speedups,
        tiers=comparison.tiers, by_size=by_size_rows(comparison),
        figures=figures, runs=comparison.runs, what_is_timed=WHAT_IS_TIMED.replace("**", ""),
    )


def write_report(comparison: Comparison, directory: str | Path, *, command: str,
                 skipped: list[tuple[str, str]] = ()) -> dict[str, Path]:
    """Write results.csv, summary.md and bench.html into ``directory`` (created if needed)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {
        "csv": comparison.to_csv(directory / "results.csv"),
        "markdown": directory / "summary.md",
        "html": directory / "bench.html",
    }
    paths["markdown"].write_text(render_markdown(comparison, command=command, skipped=skipped))
    paths["html"].write_text(render_html(comparison, command=command))
    return paths
