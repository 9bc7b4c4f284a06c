"""``certify`` at the scale of a scene graph: per claim wall time, peak memory and fitted exponents,
under a memory budget, and one large scene that must still end with a complete report.

    python benchmarks/bench_certify_scale.py [--sizes 100 300 1000 3000] [--big-edges 1000000]
        [--max-memory-gb 2] [--workers 2] [--time-limit-s 120] [--json OUT.json]

Each size runs in a subprocess of its own (so one size's memory does not inflate the next):
a random geometric scene of about that many edges (points uniform in the unit square, joined
within a radius chosen for the edge count, largest component kept; states, weights and
signals drawn as in :func:`onnverify.benchsets.generate_scene`, built with scipy's KD-tree so
that the large scene is cheap to make), then ``certify`` with ``--workers`` processes under
``--max-memory-gb`` and ``--time-limit-s``, then the report written to a temporary directory.
For every claim the table gives the verdict, the wall time and the peak private memory of its
process at each size, the cost model's estimate, and the log-log slope of time and memory
against edges over the sizes where the claim ran to the end. The large scene (run once) must
finish with every registered claim in the report (a verdict, INCONCLUSIVE with the budget
named, or not applicable) and the whole run under the budget: the peak RSS of the parent and of
its children is printed beside it (the parent's also when certify returned and when the report
was written, before the bench reads report.json back to check it). Times on a shared machine are noisy: compare exponents and
ratios, not seconds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def geometric_scene(edges: int, seed: int = 0):
    """A connected random geometric scene with about ``edges`` edges (n = edges / 3 nodes)."""
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from onnverify.scene import Scene

    rng = np.random.default_rng((seed, edges))
    n = max(5, edges // 3)
    points = rng.random((n, 2))
    radius = math.sqrt(2.0 * edges / (math.pi * n * n))
    for _ in range(4):
        pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
        graph = coo_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, labels = connected_components(graph, directed=False)
        keep = labels == np.bincount(labels).argmax()
        inside = keep[pairs[:, 0]] & keep[pairs[:, 1]]
        if abs(int(inside.sum()) - edges) <= 0.05 * edges:
            break
        radius *= math.sqrt(edges / max(int(inside.sum()), 1))
    index = np.cumsum(keep) - 1
    E = index[pairs[inside]].astype(np.int64)
    n_kept, m = int(keep.sum()), E.shape[0]
    base = Scene(node_ids=tuple(f"n{i}" for i in range(n_kept)), edges=E, name="probe")
    q = base.C.shape[0]
    return Scene(node_ids=base.node_ids, edges=E, states=rng.standard_normal((n_kept, 3)),
                 edge_weights=rng.uniform(0.5, 2.0, m), x_hat=rng.standard_normal(m),
                 tau=0.1 * rng.standard_normal(q), offsets=0.1 * rng.standard_normal((m, 3)),
                 name=f"geometric-{m}")


def one(edges: int, args: argparse.Namespace) -> dict:
    """Build the scene, certify it and write the report (run in a subprocess)."""
    from certificates.certification import certify
    from certificates.registry import claims
    from certificates.report import write_report_set

    start = time.perf_counter()
    scene = geometric_scene(edges)
    build_s = time.perf_counter() - start
    start = time.perf_counter()
    cset = certify(scene, max_workers=args.workers, progress=False, max_memory_gb=args.max_memory_gb,
                   time_limit_s=args.time_limit_s)
    certify_s = time.perf_counter() - start
    peak_certify_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    peak_written_mb = report_mb = None
    written, error = False, None
    with tempfile.TemporaryDirectory() as tmp:
        try:
            paths, _ = write_report_set(cset, Path(tmp) / "report", max_workers=1)
            peak_written_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
            report_mb = Path(paths["json"]).stat().st_size / 1e6
            report = json.loads(Path(paths["json"]).read_text())
            reported = {c["claim"] for c in report["certificates"]} | set(report["not_applicable"])
            written = reported == {c.id for c in claims()}
        except Exception as err:  # noqa: BLE001 - recorded: the bench checks that it never happens
            error = f"{type(err).__name__}: {err}"
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {
        "edges": scene.n_edges, "nodes": scene.n_nodes, "cycles": scene.n_constraints,
        "build_s": build_s, "certify_s": certify_s, "report_complete": written, "report_error": error,
        "parent_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        # the parent's peak once certify returned, and once the report was written (before the
        # bench reads report.json back to check it: what `onnverify certify --report` costs)
        "parent_peak_rss_mb_certify": peak_certify_mb, "parent_peak_rss_mb_written": peak_written_mb,
        "report_json_mb": report_mb,
        "largest_child_peak_rss_mb": children,
        "summary": cset.summary, "not_applicable": list(cset.not_applicable),
        "claims": {c.claim: {"verdict": c.verdict.value, "reason": c.reason[:300], **(c.cost or {})} for c in cset},
    }


def _run_size(edges: int, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, __file__, "--one", str(edges), "--max-memory-gb", str(args.max_memory_gb),
           "--workers", str(args.workers), "--time-limit-s", str(args.time_limit_s)]
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        done = subprocess.run([*cmd, "--json", out.name], cwd=ROOT, capture_output=True, text=True, check=False,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
        if done.returncode != 0:
            return {"edges": edges, "failed": done.returncode, "stderr": done.stderr[-2000:]}
        return json.loads(Path(out.name).read_text())


def _slope(xs: list[float], ys: list[float]) -> float | None:
    pts = [(math.log(x), math.log(y)) for x, y in zip(xs, ys) if x and y and y > 0]
    if len(pts) < 2:
        return None
    a, b = np.array(pts).T
    return float(np.polyfit(a, b, 1)[0]) if np.ptp(a) > 0 else None


def _parent_mb(run: dict) -> str:
    """The parent's peak RSS, with (where measured) its peak when certify returned and when the
    report was written, before the bench read report.json back."""
    certify_mb, written_mb = run.get("parent_peak_rss_mb_certify"), run.get("parent_peak_rss_mb_written")
    text = f"{run['parent_peak_rss_mb']:.0f}"
    if certify_mb is not None and written_mb is not None:
        text += f" (certify {certify_mb:.0f}, written {written_mb:.0f}; report.json {run.get('report_json_mb') or 0:.3g} MB)"
    return text


def table(runs: list[dict]) -> str:
    ok = [r for r in runs if "claims" in r]
    ids = sorted({cid for r in ok for cid in r["claims"]})
    # exponents of CPU time where every size has it (a loaded machine inflates wall time, not CPU)
    use_cpu = all(c.get("cpu_s") is not None for r in ok for c in r["claims"].values() if not c.get("stopped"))
    head = ["claim"] + [f"{r['edges']} e: wall s (cpu s) / MB" for r in ok] + [
        f"{'cpu' if use_cpu else 'wall'} time exp", "mem exp"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cid in ids:
        cells, xs, ts, ms = [cid], [], [], []
        for r in ok:
            c = r["claims"].get(cid)
            if c is None:
                cells.append("n/a")
                continue
            stopped = c.get("stopped")
            mark = {"estimate": "refused", "time": "time limit", "memory": "memory limit", "died": "died"}.get(stopped)
            if mark:
                cells.append(mark + (f" ({c['estimate']['memory_mb']:.0f} MB est.)" if stopped == "estimate" else ""))
                continue
            cpu = c.get("cpu_s")
            cells.append(f"{c['wall_s']:.2f}" + ("" if cpu is None else f" ({cpu:.2f})")
                         + f" / {c.get('peak_private_mb') or 0:.0f}")
            xs.append(r["edges"])
            ts.append(cpu if cpu is not None and use_cpu else c["wall_s"])
            ms.append(max(c.get("peak_private_mb") or 0.0, 1.0))
        t_exp, m_exp = _slope(xs, ts), _slope(xs, ms)
        cells += ["-" if t_exp is None else f"{t_exp:.2f}", "-" if m_exp is None else f"{m_exp:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| edges | nodes | cycles | build s | certify s | parent peak MB | largest claim process MB | "
              "report complete | verdicts |", "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        if "claims" not in r:
            lines.append(f"| {r['edges']} | FAILED ({r['failed']}) | | | | | | no | {r['stderr'][-200:]!r} |")
            continue
        verdicts = ", ".join(f"{n} {v}" for v, n in r["summary"].items() if n)
        lines.append(f"| {r['edges']} | {r['nodes']} | {r['cycles']} | {r['build_s']:.1f} | {r['certify_s']:.1f} | "
                     f"{_parent_mb(r)} | {r['largest_child_peak_rss_mb']:.0f} | "
                     f"{'yes' if r['report_complete'] else 'NO ' + str(r['report_error'])} | "
                     f"{verdicts}; {len(r['not_applicable'])} not applicable |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[100, 300, 1000, 3000])
    parser.add_argument("--big-edges", type=int, default=1_000_000, help="the large scene's edges (0: skip)")
    parser.add_argument("--max-memory-gb", type=float, default=2.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--time-limit-s", type=float, default=120.0)
    parser.add_argument("--json", default=None, help="write the raw results here")
    parser.add_argument("--table", default=None, metavar="RUNS.json", help="only print the table of a --json file")
    parser.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:
        Path(args.json).write_text(json.dumps(one(args.one, args)))
        return
    if args.table is not None:
        print(table(json.loads(Path(args.table).read_text())))
        return
    runs = []
    for edges in [*args.sizes, *([args.big_edges] if args.big_edges else [])]:
        start = time.perf_counter()
        runs.append(_run_size(edges, args))
        print(f"{edges} edges done in {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
        if args.json:  # after each size: a long run keeps what it measured
            Path(args.json).write_text(json.dumps(runs, indent=1))
    print(f"certify, --workers {args.workers} --max-memory-gb {args.max_memory_gb:g} --time-limit-s "
          f"{args.time_limit_s:g}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    print(table(runs))


if __name__ == "__main__":
    main()
