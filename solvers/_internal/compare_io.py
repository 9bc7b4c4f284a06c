"""CSV and Markdown I/O of a backend comparison: the summary table and one CSV line per
:class:`solvers.comparison.Run` (read back exactly)."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import asdict, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from solvers._internal.compare_records import Run
from solvers.errors import ProblemError

if TYPE_CHECKING:
    from solvers.comparison import Comparison

__all__ = ["markdown_table", "read_runs", "write_csv"]


def markdown_table(comparison: Comparison) -> str:
    """The summary of ``comparison`` as a Markdown table (success and flag-correct rates in
    percent)."""
    lines = [
        "Shifted geometric mean of the timed span, build + setup + solve + check (shift "
        f"{comparison.shift_s:g} s, "
        f"failures at the time limit {comparison.time_limit_s:g} s), relative to the best "
        "backend of each tier.",
        "",
        "| tolerance | backend | problems | success % | flag correct % | sgm (s) | relative sgm "
        "| worst primal | worst dual | worst gap | worst error vs ref |",
        "|:--|:--|--:|--:|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for s in comparison.summary():
        lines.append(
            f"| {s.tolerance} | {s.backend} | {s.problems} | {100 * s.success_rate:.1f} | "
            f"{100 * s.flag_correct_rate:.1f} | {s.shifted_geometric_mean_s:.3g} | "
            f"{s.relative_sgm:.4f} | {s.worst_primal_residual:.1e} | "
            f"{s.worst_dual_residual:.1e} | {s.worst_duality_gap:.1e} | "
            f"{s.worst_error_vs_reference:.1e} |"
        )
    return "\n".join(lines) + "\n"


def write_csv(comparison: Comparison, path: str | Path) -> Path:
    """Write one line per :class:`Run` of ``comparison`` (header = the Run field names);
    returns the path."""
    path = Path(path)
    names = [f.name for f in fields(Run)]
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=names)
        writer.writeheader()
        for run in comparison.runs:
            row = asdict(run)
            row["edges"] = "" if run.edges is None else run.edges
            row["iterations"] = "" if run.iterations is None else run.iterations
            for key in ("setup_time_s", "solve_time_s", "primal_residual", "dual_residual",
                        "duality_gap", "error_vs_reference", "overhead_s", "build_time_s",
                        "check_time_s"):
                row[key] = repr(float(row[key]))
            writer.writerow(row)
    return path


def read_runs(path: str | Path) -> tuple[Run, ...]:
    """The runs of a table written by :func:`write_csv` (floats round-trip exactly).

    The columns added later (``build_time_s``, ``check_time_s``, ``phases``) may be missing
    from an older table; they read as their defaults (such a run's span was setup + solve).
    """
    path = Path(path)
    names = [f.name for f in fields(Run) if f.name not in _LATER]
    runs = []
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        missing = sorted(set(names) - set(reader.fieldnames or []))
        if missing:
            raise ProblemError(
                f"{path}: expected the columns {names}, missing {missing}", field="columns"
            )
        for line, row in enumerate(reader, start=2):
            try:
                runs.append(_run_from_row(row))
            except (TypeError, ValueError) as err:
                raise ProblemError(f"{path}, line {line}: {err}", field="row") from err
    return tuple(runs)


# Columns added after the first tables were written: optional on reading.
_LATER = frozenset({"build_time_s", "check_time_s", "phases"})


def _parse_bool(text: str) -> bool:
    if text in ("True", "False"):
        return text == "True"
    raise ValueError(f"expected True or False, got {text!r}")


def _run_from_row(row: Mapping[str, str]) -> Run:
    kwargs: dict[str, Any] = {}
    for f in fields(Run):
        text = row.get(f.name)
        if text is None and f.name in _LATER:
            continue
        if f.name in ("edges", "iterations"):
            kwargs[f.name] = None if text == "" else int(text)
        elif f.name in ("found", "success"):
            kwargs[f.name] = _parse_bool(text)
        elif f.name.endswith("_s") or f.name in ("primal_residual", "dual_residual",
                                                  "duality_gap", "error_vs_reference"):
            kwargs[f.name] = float(text)
        else:
            kwargs[f.name] = text
    return Run(**kwargs)
