"""Benchmark of onnverify.topology at 10^5 edges: Forman-Ricci and H0+H1 diagrams of the bare graph.

Run from the repository root::

    python benchmarks/bench_topology.py [--nodes 20000] [--edges 100000] [--repeat 7]

Reports medians and ratios against references measured in the same run:

* ``forman_ricci`` against GraphRicciCurvature's ``FormanRicci(method="1d")`` (the same formula,
  eq:forman_ricci). GraphRicciCurvature pins an old scipy, so it lives in its own environment:
  the script uses it from this interpreter if importable, else from the Python named by
  ``--grc-python`` / ``$ONNVERIFY_GRC_PYTHON`` (default ``/tmp/grc-venv/bin/python``); without it
  the comparison is skipped with a note. Its values are also compared with ours.
* ``diagrams(method="union_find")`` against ``diagrams(method="gudhi")`` (both from plain arrays,
  construction included; the outputs are checked equal).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from onnverify.topology import diagrams, forman_ricci, ph_distance  # noqa: E402

_GRC_SCRIPT = r"""
import json, math, sys, time
import numpy as np, networkx as nx
from GraphRicciCurvature.FormanRicci import FormanRicci
data = np.load(sys.argv[1])
edges, we, wv = data["edges"], data["we"], data["wv"]
G = nx.Graph()
G.add_nodes_from((int(i), {"weight": float(w)}) for i, w in enumerate(wv))
G.add_edges_from((int(a), int(b), {"weight": float(w)}) for (a, b), w in zip(edges, we))
frc = FormanRicci(G, method="1d")
t = time.perf_counter()
frc.compute_ricci_curvature()
dt = time.perf_counter() - t
vals = [frc.G[int(a)][int(b)]["formanCurvature"] for a, b in edges]
np.save(sys.argv[2], np.array(vals))
print(json.dumps({"seconds": dt}))
"""


def median_time(fn, repeat: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def random_graph(n: int, m: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tree = np.column_stack([rng.integers(0, np.arange(1, n)), np.arange(1, n)])  # connected
    keys = set((tree[:, 0] * n + tree[:, 1]).tolist())
    while len(keys) < m:
        a, b = rng.integers(0, n, (2, 2 * (m - len(keys))))
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        for k in (lo * n + hi)[lo != hi].tolist():
            keys.add(k)
            if len(keys) == m:
                break
    k = np.array(sorted(keys))
    return np.column_stack([k // n, k % n])


def grc_python(arg: str | None) -> str | None:
    try:
        import GraphRicciCurvature  # noqa: F401

        return sys.executable
    except ImportError:
        pass
    cand = arg or os.environ.get("ONNVERIFY_GRC_PYTHON") or "/tmp/grc-venv/bin/python"
    if Path(cand).exists():
        ok = subprocess.run([cand, "-c", "import GraphRicciCurvature.FormanRicci"], capture_output=True)
        if ok.returncode == 0:
            return cand
    return None


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--nodes", type=int, default=20_000)
    p.add_argument("--edges", type=int, default=100_000)
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--grc-python", default=None)
    p.add_argument("--hera", action="store_true", help="also time gudhi.hera on the H0 diagrams (slow: ~1 min)")
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    edges = random_graph(args.nodes, args.edges, args.seed)
    we = rng.uniform(0.5, 2.0, len(edges))
    wv = rng.uniform(0.5, 2.0, args.nodes)
    f = rng.random(len(edges))
    n = args.nodes
    rows = []

    t_fr = median_time(lambda: forman_ricci(edges, we, wv, n_nodes=n), args.repeat)
    rows.append(("forman_ricci (weighted, validation included)", t_fr, None))
    py = grc_python(args.grc_python)
    note = ""
    if py is None:
        note = "GraphRicciCurvature not found: comparison skipped (install it with --no-deps in a separate venv)"
    else:
        with tempfile.TemporaryDirectory() as tmp:
            np.savez(Path(tmp) / "g.npz", edges=edges, we=we, wv=wv)
            out = subprocess.run([py, "-c", _GRC_SCRIPT, str(Path(tmp) / "g.npz"), str(Path(tmp) / "v.npy")],
                                 capture_output=True, text=True, check=True)
            t_grc = json.loads(out.stdout.strip().splitlines()[-1])["seconds"]
            diff = float(np.abs(np.load(Path(tmp) / "v.npy") - forman_ricci(edges, we, wv, n_nodes=n)).max())
        rows.append(('GraphRicciCurvature FormanRicci(method="1d") (one run)', t_grc, t_grc / t_fr))
        note = f"max |ours - GraphRicciCurvature| = {diff:.2e}"

    t_uf = median_time(lambda: diagrams(edges, f, n, method="union_find"), args.repeat)
    t_gd = median_time(lambda: diagrams(edges, f, n, method="gudhi"), args.repeat)
    a, b = diagrams(edges, f, n, method="union_find"), diagrams(edges, f, n, method="gudhi")
    equal = all(np.array_equal(x, y) for x, y in zip(a, b))
    rows.append(("diagrams H0+H1, union-find (from arrays)", t_uf, None))
    rows.append(("diagrams H0+H1, gudhi SimplexTree (from arrays)", t_gd, t_gd / t_uf))
    t_uf_min = median_time(lambda: diagrams(edges, f, n, method="union_find", convention="min_incident"), args.repeat)
    rows.append(('diagrams H0+H1, union-find, convention="min_incident"', t_uf_min, None))

    g = np.abs(f + 0.01 * rng.standard_normal(len(f)))
    da, db = diagrams(edges, f, n), diagrams(edges, g, n)
    t_ph = median_time(lambda: ph_distance(da, db), max(1, args.repeat // 2))
    rows.append(("ph_distance H0+H1 (line algorithm for H0, sorted births for infinite bars)", t_ph, None))
    if args.hera:
        from gudhi.hera import bottleneck_distance

        fa, fb = (d[0][np.isfinite(d[0][:, 1])] for d in (da, db))
        t = time.perf_counter()
        bottleneck_distance(fa, fb, delta=0)
        t_hera = time.perf_counter() - t
        rows.append((f"gudhi.hera.bottleneck_distance on H0 ({len(fa)} points, one run)", t_hera, t_hera / t_ph))

    print(f"graph: {n} nodes, {len(edges)} edges; median of {args.repeat} runs; cores: {os.cpu_count()}")
    print()
    print("| computation | time (ms) | reference / ours |")
    print("|---|---:|---:|")
    for name, t, ratio in rows:
        print(f"| {name} | {t * 1e3:.1f} | {'' if ratio is None else f'{ratio:.1f}x'} |")
    print()
    print(f"union-find diagrams equal gudhi's: {equal}. {note}")
    return 0 if equal else 1


if __name__ == "__main__":
    raise SystemExit(main())
