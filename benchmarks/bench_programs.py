"""Benchmark of the ONN programs on random geometric scene graphs.

Measures, in one process and one run (so ratios compare like with like):

* CPL ``min 1/2||x - x_hat||_W^2 s.t. Cx = tau`` with ``C`` the fundamental cycles (which span
  the cycle space): our structured solve (one grounded graph-Laplacian factorization + solve,
  then residuals recomputed from the QP) against every generic QP backend on the same QP, and
  against a bare reference: one sparse LU factorization + solve of the grounded weighted graph
  Laplacian alone (``scipy.sparse.linalg.splu``, the same ordering).
* CCL with ``d = 3`` rotations: our gauge-anchored KKT solve (factorization + solve + residuals)
  against one bare sparse LU factorization of its KKT matrix.

Run:  python benchmarks/bench_programs.py --sizes 1000 10000 100000
Times are medians over ``--repeats`` runs (wall clock, seconds).
"""

from __future__ import annotations

import os

# Single-threaded BLAS: on a shared machine, threaded BLAS calls spin and make small dense
# operations the slowest part of a solve; ratios then measure the load, not the method.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import onnverify as ov  # noqa: E402
import solvers  # noqa: E402
from onnverify.scene import Scene  # noqa: E402


def geometric_scene(m_target: int, *, seed: int = 0, d: int | None = None) -> Scene:
    """A random geometric graph in the unit square with about ``m_target`` edges (mean degree
    10), restricted to its largest component, with a random signal and ``tau``."""
    rng = np.random.default_rng(seed)
    n = max(20, int(m_target / 4.75))  # about 5 edges per node after boundary losses
    radius = np.sqrt(10.0 / (np.pi * n))
    pts = rng.random((n, 2))
    pairs = np.array(sorted(cKDTree(pts).query_pairs(radius)), dtype=np.int64)
    adj = sp.coo_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = sp.csgraph.connected_components(adj, directed=False)
    big = np.argmax(np.bincount(labels))
    keep = np.flatnonzero(labels == big)
    remap = -np.ones(n, dtype=np.int64)
    remap[keep] = np.arange(keep.size)
    pairs = remap[pairs]
    pairs = pairs[(pairs >= 0).all(axis=1)]
    m = pairs.shape[0]
    kw = {}
    if d is not None:
        from scipy.spatial.transform import Rotation

        R = Rotation.random(keep.size, random_state=seed).as_matrix()
        kw = dict(transforms=R[pairs[:, 0]] @ np.transpose(R[pairs[:, 1]], (0, 2, 1)),
                  offsets=rng.normal(scale=0.1, size=(m, d)), states=rng.normal(size=(keep.size, d)))
    scene = Scene(node_ids=tuple(map(str, range(keep.size))), edges=pairs, x_hat=rng.normal(size=m),
                  edge_weights=rng.uniform(0.5, 2.0, m), name=f"rgg-{m}", **kw)
    return scene.replace_tau(rng.normal(size=scene.n_constraints))


def median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def laplacian_reference(scene: Scene):
    keep = np.setdiff1d(np.arange(scene.n_nodes), scene.forest.roots)
    B = sp.csc_array(scene.B1[:, keep])

    def run():
        L = sp.csc_array(B.T @ (sp.diags_array(scene.edge_weights) @ B))
        # the best SuperLU options for an SPD matrix (see onnverify/_internal/program_factor.py)
        lu = spla.splu(L, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        return lu.solve(B.T @ (scene.edge_weights * scene.x_hat))

    return run


def _child(conn, program, backend, x_ref, repeats):
    try:
        t, r = median_time(lambda: ov.solve(program, backend=backend), repeats)
        err = float(np.abs(r.x - x_ref).max()) if r.x is not None else float("nan")
        conn.send((t, f"{'accurate' if r.accurate else 'INACCURATE'}, |x - x_structured| = {err:.1e}"))
    except Exception as exc:  # noqa: BLE001 - a benchmark reports failures, it does not stop
        conn.send((None, f"failed: {type(exc).__name__}: {str(exc)[:80]}"))


def _timed_in_child(program, backend, x_ref, budget_s, repeats):
    """Solve in a forked child so that a backend far over budget can be stopped."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, program, backend, x_ref, repeats))
    proc.start()
    if parent.poll(budget_s * repeats):
        out = parent.recv()
        proc.join()
        return out
    proc.terminate()
    proc.join()
    return None, f"stopped after {budget_s * repeats:.0f} s (over the {budget_s:.0f} s budget)"


def bench_cpl(sizes, backends, repeats, budget_s):
    rows = []
    slow: set[str] = set()
    for m_target in sizes:
        scene = geometric_scene(m_target, seed=m_target)
        t_build, program = median_time(lambda: ov.build_projection(scene), 1)
        # ours and the bare reference are cheap: always the full number of repeats (the
        # machine's load varies); generic backends get fewer at large sizes.
        reps = repeats if scene.n_edges <= 20000 else max(1, repeats // 3)
        t_ref, _ = median_time(laplacian_reference(scene), repeats)
        t_ours, ours = median_time(lambda: ov.solve(program, backend="structured"), repeats)
        assert ours.accurate, ours.residuals
        generic = {}
        for b in backends:
            if b in slow:
                generic[b] = (None, "skipped: over budget at a smaller size")
                continue
            t, note = _timed_in_child(program, b, ours.x, budget_s, reps)
            generic[b] = (t, note)
            print(f"  m={scene.n_edges} {b}: {'-' if t is None else f'{t:.4g} s'} {note}", flush=True)
            if t is None or t > budget_s:
                slow.add(b)
        accurate_times = [t for (t, note) in generic.values() if t is not None and note.startswith("accurate")]
        fastest = min(accurate_times) if accurate_times else float("nan")
        rows.append(dict(m=scene.n_edges, n=scene.n_nodes, q=scene.n_constraints, nnz_C=scene.C.nnz,
                         build=t_build, ours=t_ours, ref=t_ref, generic=generic, fastest=fastest))
        print(f"[cpl] m={scene.n_edges}: ours {t_ours:.4f}s, laplacian {t_ref:.4f}s, fastest generic {fastest:.4f}s", flush=True)
    return rows


def bench_ccl(m_target, repeats):
    scene = geometric_scene(m_target, seed=7, d=3)
    program = ov.build_connection(scene)
    K = program.kkt_matrix()

    def factor_only():
        return spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                         options={"SymmetricMode": True})

    t_fac, _ = median_time(factor_only, repeats)
    t_ours, r = median_time(lambda: ov.solve(program, backend="structured"), repeats)
    t_direct, rd = median_time(lambda: ov.solve(program, backend="direct"), repeats)
    assert r.accurate
    return dict(m=scene.n_edges, n=scene.n_nodes, unknowns=K.shape[0], factor=t_fac, ours=t_ours,
                direct=t_direct, direct_ok=rd.accurate)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--backends", nargs="+", default=["direct", "osqp", "proxsuite", "cvxpy"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--budget-s", type=float, default=60.0,
                    help="a backend slower than this at one size is skipped at larger sizes")
    ap.add_argument("--ccl-edges", type=int, default=10000)
    args = ap.parse_args()
    rows = bench_cpl(args.sizes, args.backends, args.repeats, args.budget_s)
    print("\n### CPL projection (C = fundamental cycles, spans the cycle space)\n")
    head = "| m | n | q | nnz(C) | structured [s] | Laplacian factor+solve [s] | ratio to Laplacian | " + \
        " | ".join(f"{b} [s]" for b in args.backends) + " | fastest generic / structured |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for r in rows:
        cells = []
        for b in args.backends:
            t, note = r["generic"][b]
            cells.append("n/a" if t is None else (f"{t:.4g}" + ("" if note.startswith("accurate") else " (inaccurate)")))
        print(f"| {r['m']} | {r['n']} | {r['q']} | {r['nnz_C']} | {r['ours']:.4g} | {r['ref']:.4g} | "
              f"{r['ours'] / r['ref']:.2f} | " + " | ".join(cells) + f" | {r['fastest'] / r['ours']:.1f}x |")
    print("\nnotes:")
    for r in rows:
        for b in args.backends:
            print(f"  m={r['m']} {b}: {r['generic'][b][1]}")
    c = bench_ccl(args.ccl_edges, args.repeats)
    print("\n### CCL (d = 3, rotations), gauge-anchored KKT\n")
    print("| m | n | KKT size | structured solve [s] | one splu of the KKT matrix [s] | ratio | direct backend [s] |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {c['m']} | {c['n']} | {c['unknowns']} | {c['ours']:.4g} | {c['factor']:.4g} | "
          f"{c['ours'] / c['factor']:.2f} | {c['direct']:.4g} |")


if __name__ == "__main__":
    main()
