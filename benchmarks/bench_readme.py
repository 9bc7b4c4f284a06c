"""The README's "Measured" tables of ``onnverify bench``, merged from one or more report
directories (not collected by pytest).

Run the bench (see the README section "Comparing backends on your own scenes"), then::

    python benchmarks/bench_readme.py small/ large/ > measured.md

Prints, from every DIR/results.csv given, three Markdown tables: success rate and relative
shifted geometric mean of the timed span per (program, size, backend); the structured solvers
against the fastest other backend; and where the time goes (each phase of the span) for the
structured solvers and the fastest other backend of each group. The runs of all directories
are pooled (each (program, size) group should come from one directory, so that its ratios are
measured in the same run).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from onnverify._internal.bench_report import (  # noqa: E402
    by_size_markdown,
    phase_rows,
    speedup_rows,
)
from solvers.comparison import Comparison  # noqa: E402


def _fmt(value: float, spec: str) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs="+", help="report directories of onnverify bench")
    parser.add_argument("--time-limit-s", type=float, default=10.0, dest="time_limit_s")
    args = parser.parse_args(argv)
    runs = []
    for directory in args.reports:
        runs.extend(Comparison.from_csv(Path(directory) / "results.csv",
                                        time_limit_s=args.time_limit_s).runs)
    comparison = Comparison(tuple(runs), time_limit_s=args.time_limit_s)
    print("\n".join(by_size_markdown(comparison)))
    print()
    print("| program | edges | tier | problems | structured (s) | fastest other (mean) | its time (s) "
          "| speedup (means) | worst problem | its speedup |")
    print("|:--|:--|:--|--:|--:|:--|--:|--:|:--|--:|")
    speed = [r for r in speedup_rows(comparison) if not math.isnan(r["structured_s"])]
    for r in speed:
        worst = r["worst_problem"].split("/", 1)[-1]
        print(f"| {r['program']} | {r['size']} | {r['tolerance']} | {r['problems']} | "
              f"{_fmt(r['structured_s'], '.3g')} | {r['best_other']} | "
              f"{_fmt(r['best_other_s'], '.3g')} | {_fmt(r['speedup'], '.1f')} | {worst} | "
              f"{_fmt(r['worst_speedup'], '.1f')} |")
    print()
    fastest = {(r["program"], r["size"], r["tolerance"]): r["best_other"] for r in speed}
    print("| program | edges | tier | backend | build (ms) | setup (ms) | solve (ms) | check (ms) "
          "| total (ms) |")
    print("|:--|:--|:--|:--|--:|--:|--:|--:|--:|")
    for row in phase_rows(comparison):
        key = (row["program"], row["size"], row["tolerance"])
        if key in fastest and row["backend"] in ("structured", fastest[key]):
            cells = " | ".join(f"{1e3 * row[k]:.3g}" for k in ("build_s", "setup_s", "solve_s",
                                                               "check_s", "total_s"))
            print(f"| {row['program']} | {row['size']} | {row['tolerance']} | {row['backend']} "
                  f"| {cells} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
