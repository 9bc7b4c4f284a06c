"""Run the reliability corpus and write its tables (see :mod:`benchmarks.reliability`)."""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import shutil
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

if __package__ in (None, ""):  # run as a script: python benchmarks/reliability/run.py
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks.reliability.harness import CLASSES, Case, Outcome, classify, run_case  # noqa: E402

COLUMNS = [("OK", Outcome.OK), ("tracebacks", Outcome.TRACEBACK), ("silent wrong", Outcome.SILENT_WRONG),
           ("lost reports", Outcome.LOST_REPORT), ("hung", Outcome.HUNG), ("noisy", Outcome.NOISY),
           ("unclear", Outcome.UNCLEAR)]


#: The ``--quick`` subset (CI): per class, cheap cases from different families.
QUICK = frozenset({
    "qp/nonconvex/dense-ones/n401/direct", "qp/nonconvex/sparse-tridiag/n2000/osqp", "qp/near-singular/free/osqp",
    "qp/liar/wrong_x", "qp/liar/unbounded_without_certificate", "qp/inconsistent/n401/osqp",
    "inject/scene-name/row-newline",
    "report/SIGKILL/mid_file/over-previous", "report/SIGINT/before_swap/over-previous",
    "report/SIGTERM/between_files/fresh", "report/concurrent/api-2x5", "report/dev-full-link/report.json/plain",
    "report/enospc/mid_file", "report/empty-report-arg/certify", "report/orphan-workers/map_tasks",
    "unbounded/design/delay-1e9/analyze", "unbounded/design/gain-1e12/analyze", "unbounded/state-dim-1e5-float",
    "unbounded/scheduler/banner/map_tasks", "unbounded/time-limit/compare-0.5s",
    "issue/scene-version-true", "issue/solve-json-directory", "issue/certify-unknown-backend-cvxpy:nonsense",
    "issue/scene-nested-100000", "mutate/scene:tabletop/bool/0", "mutate/design:servo_delay/truncate/0",
    "mutate/sequence:tabletop2/baseline", "qp/bad-input/P/complex",
})


def all_cases() -> list[Case]:
    """Every case of the corpus, in a fixed order."""
    from benchmarks.reliability import cases_files, cases_inject, cases_qp, cases_reports, cases_unbounded

    found = [*cases_qp.cases(), *cases_inject.cases(), *cases_reports.cases(), *cases_unbounded.cases(),
             *cases_files.cases()]
    ids = Counter(c.id for c in found)
    dup = [i for i, n in ids.items() if n > 1]
    if dup:
        raise ValueError(f"duplicate case ids: {dup[:5]}")
    missing = QUICK - set(ids)
    if missing:
        raise ValueError(f"QUICK names cases that do not exist: {sorted(missing)}")
    for case in found:
        case.quick = case.id in QUICK
    return found


def _machine() -> str:
    try:
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or "unknown CPU"
    try:
        mem = int(next(line.split()[1] for line in Path("/proc/meminfo").read_text().splitlines()
                       if line.startswith("MemTotal"))) / 2**20
        mem_text = f", {mem:.0f} GiB"
    except (OSError, StopIteration, ValueError):
        mem_text = ""
    return f"{model}, {os.cpu_count()} cores{mem_text}, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def table(records: list[dict]) -> str:
    """The Markdown table: one row per class, one column per outcome."""
    head = "| class | cases | " + " | ".join(name for name, _ in COLUMNS) + " |"
    lines = [head, "|---|" + "---:|" * (len(COLUMNS) + 1)]
    for klass, title in CLASSES.items():
        mine = [r for r in records if r["class"] == klass]
        counts = Counter(r["outcome"] for r in mine)
        lines.append(f"| {title} | {len(mine)} | " + " | ".join(str(counts.get(o.value, 0)) for _, o in COLUMNS) + " |")
    counts = Counter(r["outcome"] for r in records)
    lines.append(f"| **all** | **{len(records)}** | " + " | ".join(f"**{counts.get(o.value, 0)}**" for _, o in COLUMNS) + " |")
    return "\n".join(lines)


def failures_md(records: list[dict]) -> str:
    """Every case that is not OK, with its command and what it printed."""
    bad = [r for r in records if r["outcome"] != "OK"]
    if not bad:
        return "No failing case.\n"
    lines = []
    for r in bad:
        lines += [f"- **{r['id']}** ({r['class']}): **{r['outcome']}**: {r['detail']}",
                  f"  - truth: {r['truth']}", f"  - run: `{r['command']}`"]
        if r.get("output_tail"):
            lines.append("  - output: `" + r["output_tail"].replace("`", "'").replace("\n", " / ")[-600:] + "`")
    return "\n".join(lines) + "\n"


def _command_text(case: Case) -> str:
    if case.argv is not None:
        return "onnverify " + shlex.join(case.argv)
    return "python -c " + shlex.quote(case.code or "")[:600]


def main(argv: list[str] | None = None) -> int:
    """Run the corpus (or ``--quick`` / ``--only``), print the table, write results.json and
    reliability.md to ``--out``; exit 1 if any case is not OK."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.reliability", description=__doc__)
    parser.add_argument("--out", default="reliability-out", help="output directory (results.json, reliability.md)")
    parser.add_argument("--quick", action="store_true", help="a few cases per class (< 60 s)")
    parser.add_argument("--only", nargs="+", metavar="PREFIX", help="only cases whose id starts with one of these")
    parser.add_argument("--class", dest="klass", nargs="+", choices=sorted(CLASSES), help="only these classes")
    parser.add_argument("--jobs", type=int, default=2, help="cases run at once (default 2)")
    parser.add_argument("--list", action="store_true", help="list the cases and exit")
    parser.add_argument("--readme", metavar="FILE", help="also write the proposed README section to FILE")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--keep", action="store_true", help="keep each case's working directory (printed at the end)")
    args = parser.parse_args(argv)
    cases = all_cases()
    if args.quick:
        cases = [c for c in cases if c.quick]
    if args.only:
        cases = [c for c in cases if c.id.startswith(tuple(args.only))]
    if args.klass:
        cases = [c for c in cases if c.klass in args.klass]
    if args.list:
        for c in cases:
            print(f"{c.klass:13s} {c.id}: {c.title}")
        print(f"{len(cases)} cases")
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = Path(tempfile.mkdtemp(prefix="onnverify-reliability-"))
    records: list[dict] = []
    start = time.monotonic()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  disable=args.no_progress, transient=False) as progress, ThreadPoolExecutor(args.jobs) as pool:
        task = progress.add_task("reliability corpus", total=len(cases))
        futures = {pool.submit(run_case, c, base): c for c in cases}
        for fut in as_completed(futures):
            case = futures[fut]
            try:
                run = fut.result()
                outcome, detail = classify(case, run)
                rc, elapsed, tail = run.rc, run.elapsed_s, run.out.strip()[-1500:]
            except Exception as exc:  # noqa: BLE001 - a setup failure is a failed case, not a stopped corpus
                outcome, detail, rc, elapsed, tail = Outcome.UNCLEAR, f"the runner failed: {exc!r}", None, 0.0, ""
            records.append({"id": case.id, "class": case.klass, "title": case.title, "truth": case.truth,
                            "outcome": outcome.value, "detail": detail, "rc": rc, "elapsed_s": round(elapsed, 3),
                            "command": _command_text(case), "output_tail": tail if outcome is not Outcome.OK else ""})
            if outcome is not Outcome.OK:
                progress.console.print(f"[red]{outcome.value}[/red] {case.id}: {detail[:200]}")
            progress.advance(task)
    if args.keep:
        print(f"case directories kept under {base}")
    else:
        shutil.rmtree(base, ignore_errors=True)
    records.sort(key=lambda r: (list(CLASSES).index(r["class"]), r["id"]))
    wall = time.monotonic() - start
    command = "python -m benchmarks.reliability " + shlex.join(argv if argv is not None else sys.argv[1:])
    meta = {"command": command, "machine": _machine(), "wall_s": round(wall, 1), "jobs": args.jobs,
            "quick": args.quick, "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    (out / "results.json").write_text(json.dumps({"meta": meta, "cases": records}, indent=1))
    md = (f"# Reliability corpus\n\n{table(records)}\n\n{len(records)} cases in {wall:.0f} s on {meta['machine']} "
          f"({args.jobs} at a time); command: `{command}`\n\n## Cases that are not OK\n\n{failures_md(records)}")
    (out / "reliability.md").write_text(md)
    if args.readme:
        from benchmarks.reliability.readme import section

        Path(args.readme).write_text(section(table(records), meta, records))
    print(table(records))
    print(f"{len(records)} cases in {wall:.0f} s; results in {out}/results.json, {out}/reliability.md")
    return 0 if all(r["outcome"] == "OK" for r in records) else 1


if __name__ == "__main__":
    sys.exit(main())
