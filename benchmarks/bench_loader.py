"""Scene files at scale: time and peak memory of ``read_scene`` streaming against in memory, and of
``write_scene`` against the dict-then-``json.dumps`` writer it replaced (issue 17).

Run from the repository root::

    python benchmarks/bench_loader.py                      # 10^4, 10^5, 10^6 edges
    python benchmarks/bench_loader.py --edges 1e4 1e5 --repeat 3
    python benchmarks/bench_loader.py --markdown           # the table of docs/formats.md

The scenes are ``bench_certify_scale.geometric_scene(edges)`` (random geometric graphs, n = m/3
nodes, 3-d states, offsets, fundamental-cycle tau) written once by ``write_scene``. Every
measurement runs in a fresh child process and reports its wall time and peak RSS
(``ru_maxrss``, imports included: the "import only" row is that floor); sizes are alternated
round by round so machine load hits the two readers alike, and the table gives medians and the
ratios streaming / in-memory measured in the same run. The in-memory writer needs about 3.5 GB
at 10^6 edges, so it is run up to ``--max-dict-writer-edges`` (default 5e5) only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")

_CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, {bench!r})
task, path, edges = sys.argv[1], sys.argv[2], int(sys.argv[3])
from onnverify.scene_io import read_scene, scene_to_dict, write_scene
extra = {{}}
if task.startswith("write"):
    from bench_certify_scale import geometric_scene
    scene = geometric_scene(edges)
    extra["before_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
start = time.perf_counter()
if task == "read-stream":
    scene = read_scene(path, stream=True)
elif task == "read-memory":
    scene = read_scene(path, stream=False)
elif task == "write-stream":
    write_scene(scene, path)
elif task == "write-dict":
    with open(path, "w", encoding="utf-8") as f:
        f.write(json.dumps(scene_to_dict(scene), indent=2) + "\n")
seconds = time.perf_counter() - start
if task.startswith("read"):
    extra["edges"] = scene.n_edges
print(json.dumps(dict(seconds=seconds, peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, **extra)))
"""


def child(task: str, path: str, edges: int) -> dict:
    """Run one measurement in a fresh interpreter; its JSON line."""
    code = _CHILD.format(bench=os.path.join(ROOT, "benchmarks"))
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code, task, path, str(edges)], capture_output=True, text=True,
                         env=env, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def import_floor_mb() -> float:
    code = ("import resource, onnverify.scene_io, onnverify._internal.jsonstream, ijson; "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return float(out.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edges", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    parser.add_argument("--repeat", type=int, default=1, help="rounds (default 1; medians over rounds)")
    parser.add_argument("--max-dict-writer-edges", type=float, default=5e5)
    parser.add_argument("--markdown", action="store_true", help="print the table only")
    args = parser.parse_args()
    sizes = [int(e) for e in args.edges]
    rows: dict[int, dict[str, list[dict]]] = {m: {} for m in sizes}
    with tempfile.TemporaryDirectory() as tmp:
        files = {m: os.path.join(tmp, f"scene_{m}.json") for m in sizes}
        for m in sizes:
            rows[m]["write-stream"] = [child("write-stream", files[m], m)]
            rows[m]["bytes"] = os.path.getsize(files[m])
        for _ in range(args.repeat):
            for m in sizes:
                for task in ("read-stream", "read-memory"):
                    rows[m].setdefault(task, []).append(child(task, files[m], m))
                if m <= args.max_dict_writer_edges:
                    rows[m].setdefault("write-dict", []).append(child("write-dict", files[m] + ".dict", m))
                    if len(rows[m]["write-stream"]) < len(rows[m]["write-dict"]):
                        rows[m]["write-stream"].append(child("write-stream", files[m], m))
    floor = import_floor_mb()

    def med(m: int, task: str, key: str) -> float | None:
        runs = rows[m].get(task)
        return statistics.median(r[key] for r in runs) if runs else None

    lines = [
        "| edges | file MB | read in memory: s, peak MB | read streaming: s, peak MB"
        " | streaming / in memory: time, memory | write (dict + json.dumps): s, peak MB"
        " | write_scene (streaming): s, peak MB | streaming / dict: time, memory |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m in sizes:
        edges = rows[m]["read-stream"][0]["edges"]
        rs, rm = (med(m, "read-stream", "seconds"), med(m, "read-stream", "peak_mb")), (
            med(m, "read-memory", "seconds"), med(m, "read-memory", "peak_mb"))
        ws, wd = ([med(m, task, key) for key in ("seconds", "peak_mb", "before_mb")]
                  for task in ("write-stream", "write-dict"))
        # memory ratios over what the operation adds to the process (import floor / built scene)
        read_mem = (rs[1] - floor) / max(rm[1] - floor, 1e-9)
        dict_cells = ("(not run: > 3 GB)", "")
        if wd[0] is not None:
            write_mem = (ws[1] - ws[2]) / max(wd[1] - wd[2], 1e-9)
            dict_cells = (f"{wd[0]:.2f} s, {wd[1]:.0f} MB", f"{ws[0] / wd[0]:.2f}x, {write_mem:.2f}x")
        lines.append(
            f"| {edges:,} | {rows[m]['bytes'] / 1e6:.1f} | {rm[0]:.2f} s, {rm[1]:.0f} MB"
            f" | {rs[0]:.2f} s, {rs[1]:.0f} MB | {rs[0] / rm[0]:.2f}x, {read_mem:.2f}x | {dict_cells[0]}"
            f" | {ws[0]:.2f} s, {ws[1]:.0f} MB | {dict_cells[1]} |"
        )
    note = (f"Peak RSS includes the interpreter and imports ({floor:.0f} MB) and, for the writers, the scene "
            "being written; the memory ratios are over what the read or the write adds to that. "
            f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, {args.repeat} round(s), medians.")
    if not args.markdown:
        print(__doc__.splitlines()[0])
    print("\n".join(lines))
    print()
    print(note)


if __name__ == "__main__":
    main()
