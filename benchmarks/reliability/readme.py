"""The proposed README "Reliability" section, built from a corpus run."""

from __future__ import annotations

from collections import Counter
from typing import Any

from benchmarks.reliability.harness import CLASSES

COVERS = {
    "silent_wrong": "non-convex QPs (P with a negative eigenvalue, dense and sparse, n = 10, 401, 2000) on every "
                    "backend; P = diag(1e-10, 1) (positive definite, so never DUAL_INFEASIBLE); rank-deficient and "
                    "inconsistent equalities and inconsistent inequalities at n = 10, 401, 2000, judged against the "
                    "closed form; twelve kinds of lying backend (wrong x with good-looking residuals, NaN or short x, a "
                    "replaced status, a loose tolerance, another QP, an unverified infeasibility claim, ...), the "
                    "records certificates keep of them, and five claims certified through one; Markdown and HTML "
                    "injection (new lines, pipes, tags, links, fences) in scene names, design text, node labels and "
                    "bench scene names, which must stay literal in report.md, report.html, summary.md and bench.html",
    "lost_data": "SIGKILL, SIGTERM and SIGINT at six stages of a report write (rendering, before the temporary "
                 "directory, between two files, mid-file, before and after the swap), with and without a previous "
                 "report, through the API and `certify`; `certify` killed from outside at fixed delays; 2 to 4 "
                 "concurrent writers (API and CLI); a report directory holding a link to `/dev/full`; ENOSPC at "
                 "each stage; `report.json` a directory; `--report \"\"`; data nested 500 deep; a user's files "
                 "in the target; pool workers of a SIGKILLed parent",
    "unbounded": "delays of 1e9 and 1e300 s, gains of 1e12 and 1e300; `state_dim` 1e5; scenes of 10^5 and 10^6 "
                 "nodes under a small `--max-memory-gb`; a silent and a banner-sending TCP server (not Dask) and "
                 "malformed addresses for `--scheduler`; a backend that never returns under `compare`'s time "
                 "limit; `time_limit_s` on backends without a native one",
    "tracebacks": "every bundled scene, design, map and a sequence mutated with a fixed seed (19 operators: a bool "
                  "or string for a number, 400-digit integers, NaN, nesting 100 deep, unknown node ids, truncation, "
                  "invalid UTF-8, duplicate keys, ...); the issue's own inputs (nesting 100000 deep, `\"version\": "
                  "true`, string metadata, single-node scenes, `solve --json` to bad paths, overflowing signals, "
                  "unknown backends and aliases); the QP API with NaN, inf, wrong shapes, complex and mistyped data; "
                  "every backend on the bundled examples, which must print no warning and no solver log",
}


def section(table: str, meta: dict[str, Any], records: list[dict[str, Any]]) -> str:
    """Markdown for the README: what each class covers, the table, the command and the machine."""
    counts = Counter(r["class"] for r in records)
    lines = ["## Reliability", "",
             "A bad-input and fault corpus of our own (`benchmarks/reliability/`) runs each case in a fresh process "
             "under a time limit and judges it against the truth the case carries: **OK** (a correct result, or a "
             "named error from `onnverify.errors`, `solvers.errors` or `certificates.errors` that names the field; "
             "exit 2 for CLI usage errors), **traceback** (a traceback on the console, or an exception outside "
             "those hierarchies), **silent wrong** (exit 0, HOLDS, OPTIMAL or a load where the truth says "
             "otherwise), **lost report** (after the fault the report directory is neither the previous complete "
             "set nor one complete new set with one run id, or the results of a failed write are not saved), "
             "**hung** (past its limit), **noisy** (a warning or a solver's log on the console), **unclear** (a "
             "named error that does not name the field, or the wrong exit code).", ""]
    for klass, title in CLASSES.items():
        lines.append(f"- **{title}** ({counts.get(klass, 0)} cases): {COVERS[klass]}.")
    lines += ["", table, "",
              f"Measured {meta['date_utc']} on {meta['machine']}, {meta['jobs']} cases at a time, "
              f"{meta['wall_s']:.0f} s. Reproduce with", "", "```bash", meta["command"].replace(" --readme /tmp/readme/D.md", ""),
              "```", "",
              "`--quick` runs a few cases per class (under a minute; CI runs it in "
              "`tests/integration/test_reliability_corpus.py`); `--list` prints every case, `--only PREFIX` runs "
              "some; `results.json` has each case's truth, outcome, command and output.", ""]
    return "\n".join(lines)
