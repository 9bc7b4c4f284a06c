"""Scene construction, the structured CPL and QP construction at scale, before and after (issue 17).

Each measurement runs in a fresh child process, alternately on the current tree and on a
baseline tree (``--baseline DIR``: a source tree of an older commit, e.g. made with
``git archive <commit> | tar -x -C DIR``), so the before/after ratios come from one run on the
same machine under the same load. Without ``--baseline`` only the current tree is timed.

Timed, per size (random geometric graph in the unit square, mean degree about 10, largest
component; the edge list is generated once per size, outside the timing):

* ``cycles``: ``cochains.spanning_forest`` + ``cochains.fundamental_cycles`` (the default ``C``);
* ``scene``: ``Scene(node_ids, edges, x_hat, edge_weights)`` and its ``C`` (what a user pays);
* ``cpl``: ``build_projection(scene)`` + ``solve(..., backend="structured")`` (residuals
  recomputed from the QP included), on a scene built beforehand;
* ``laplacian``: one factorization + solve of the scene's grounded weighted Laplacian with the
  best factorization available: QDLDL and, when ``sksparse.cholmod`` imports, CHOLMOD (its
  automatic mode and its simplicial one) are all timed and the fastest is the reference (the
  table names it), the reference the issue's goals are stated against: ``lap f+s`` with the
  matrix given, ``lap a+f+s`` with its assembly ``B1r' W B1r`` included;
* ``piqp``: PIQP cold on the same CPL QP (the one ``build_projection`` makes), in a child of
  its own under an address-space limit (``--piqp-memory-gb``): the span is the QP's data in
  PIQP's form (``triu(P)``, ``C`` as CSC), ``setup`` and ``solve``; its answer is then judged
  by ``solvers.compute_residuals`` on the QP at the same tier as the CPL (``default``), outside
  the span (which favours PIQP). Settings: PIQP's defaults except ``verbose=False`` and the
  tolerances :func:`solvers.backends.piqp_.native_settings` maps the tier to
  (``eps_abs = eps_rel = eps_duality_gap_abs = eps_duality_gap_rel = 1e-7``,
  ``check_duality_gap=True``, ``max_iter=500``);
* ``qp200``: ``solvers.QP(P, q, A, b)`` at n = 200 (sparse ``P = M M' + 0.01 I``) against one
  native OSQP setup + solve of the same problem.

Run:  python benchmarks/bench_scale_core.py --baseline /tmp/base --sizes 10000 100000 1000000
      python benchmarks/bench_scale_core.py --cold-factorizations --sizes 1000 3000 5000 10000 ...
      (the rule of the structured CPL's cold factor+solve: QDLDL against CHOLMOD's simplicial and
      automatic modes on geometric and grid graphs, this tree only)
      python benchmarks/bench_scale_core.py --kept-factorizations --sizes 10000 40000 200000
      (the CHOLMOD mode of a factor kept across frames: factor once, then single re-solves)
Medians over ``--repeats`` alternating rounds (one round above 2e5 edges, where a child holds
about 2 GB); seconds on the clock ``--clock`` picks (wall by default). Single-threaded BLAS.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve()
CURRENT = HERE.parents[1]


def geometric_edges(m_target: int, seed: int) -> np.ndarray:
    """Edges of a random geometric graph with about ``m_target`` edges (largest component)."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    n = max(20, int(m_target / 4.75))
    pts = rng.random((n, 2))
    pairs = cKDTree(pts).query_pairs(np.sqrt(10.0 / (np.pi * n)), output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].astype(np.int64)
    adj = sp.coo_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = sp.csgraph.connected_components(adj, directed=False)
    keep = np.flatnonzero(labels == np.argmax(np.bincount(labels)))
    remap = -np.ones(n, dtype=np.int64)
    remap[keep] = np.arange(keep.size)
    pairs = remap[pairs]
    return pairs[(pairs >= 0).all(axis=1)]


#: the clock of every timing: wall (``time.perf_counter``) or this process's CPU time
#: (``time.process_time``, ``--clock cpu``: on a machine shared with other jobs, where the wall
#: clock measures the queue; everything timed here is single-threaded, PIQP included, whose
#: CPU/wall ratio the table prints)
CLOCK = time.perf_counter


def _median(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = CLOCK()
        fn()
        times.append(CLOCK() - t0)
    return statistics.median(times)


def child(task: dict) -> dict:
    """Run one measurement in this process (imports from whatever tree is first on sys.path)."""
    global CLOCK
    import onnverify as ov
    from onnverify import cochains
    from onnverify.scene import Scene

    CLOCK = time.process_time if task.get("clock") == "cpu" else time.perf_counter
    out: dict = {"tree": str(Path(ov.__file__).resolve().parents[1])}
    reps = task["repeats"]
    if task["what"] == "qp200":
        import osqp
        import scipy.sparse as sp
        import solvers

        rng = np.random.default_rng(0)
        n = 200
        M = sp.random(n, n, density=0.02, random_state=1, data_rvs=rng.standard_normal)
        P = sp.csc_matrix(M @ M.T + 0.01 * sp.eye(n))
        q = rng.standard_normal(n)
        A = sp.csc_matrix(sp.random(n // 2, n, density=0.05, random_state=2))
        b = rng.standard_normal(n // 2)
        out["qp_build"] = _median(lambda: solvers.QP(P=P, q=q, A=A, b=b), reps)

        def native():
            s = osqp.OSQP()
            s.setup(P=sp.triu(P, format="csc"), q=q, A=A, l=b, u=b, verbose=False)
            s.solve()

        out["osqp_native"] = _median(native, reps)
        return out
    # warm-up on a 6 x 6 grid: imports and first-call costs stay out of the timings
    k = 6
    grid = np.array([(i * k + j, i * k + j + 1) for i in range(k) for j in range(k - 1)]
                    + [(i * k + j, (i + 1) * k + j) for i in range(k - 1) for j in range(k)])
    warm = Scene(node_ids=tuple(map(str, range(k * k))), edges=grid, x_hat=np.ones(len(grid)), name="warm-up")
    ov.solve(ov.build_projection(warm), backend="structured")
    # and on a 33 x 33 grid (1,089 unknowns): the CPL's one factor+solve takes CHOLMOD from 1,000
    # unknowns, whose import and first call the 6 x 6 grid (QDLDL) does not warm
    k2 = 33
    grid2 = np.array([(i * k2 + j, i * k2 + j + 1) for i in range(k2) for j in range(k2 - 1)]
                     + [(i * k2 + j, (i + 1) * k2 + j) for i in range(k2 - 1) for j in range(k2)])
    warm2 = Scene(node_ids=tuple(map(str, range(k2 * k2))), edges=grid2, x_hat=np.ones(len(grid2)),
                  name="warm-up, CHOLMOD size")
    ov.solve(ov.build_projection(warm2), backend="structured")
    data = np.load(task["edges"])
    E, x_hat, w = data["edges"], data["x_hat"], data["w"]
    n = int(E.max()) + 1
    ids = tuple(map(str, range(n)))
    out["m"], out["n"] = int(E.shape[0]), n

    def cycles():
        f = cochains.spanning_forest(E, n)
        return cochains.fundamental_cycles(E, n, f)

    def build():
        s = Scene(node_ids=ids, edges=E, x_hat=x_hat, edge_weights=w, name="bench")
        s.C
        return s

    if task["what"] == "piqp":
        scene = build()
        scene.forest, scene.B1  # noqa: B018 - as for the CPL
        piqp_cold(warm, {})  # PIQP's first-call costs stay out too
        if reps <= 1:
            return piqp_cold(scene, out)
        # PIQP and the CPL alternately in this child, so their ratio comes from the same moments
        # (a single PIQP sample moved the 1e4 ratio between 6x and 12x on this shared machine)
        ratios, piqps, cpls = [], [], []
        for _ in range(reps):
            piqps.append(piqp_cold(scene, dict(out)))
            c0 = CLOCK()
            r = ov.solve(ov.build_projection(scene), backend="structured")
            cpls.append(CLOCK() - c0)
            assert r.accurate, r.residuals
            ratios.append(piqps[-1]["piqp"] / cpls[-1])
        out.update(piqps[int(np.argsort([x["piqp"] for x in piqps])[len(piqps) // 2])])
        out["piqp"] = statistics.median(x["piqp"] for x in piqps)
        out["piqp_over_cpl_interleaved"] = statistics.median(ratios)
        out["piqp_over_cpl_interleaved_range"] = [min(ratios), max(ratios)]
        return out
    out["cycles"] = _median(cycles, reps)
    out["nnz_C"] = int(cycles()[0].nnz)
    out["scene"] = _median(build, reps)
    scene = build()
    scene.forest, scene.B1  # noqa: B018 - cached, as for any scene in use

    def cpl():
        r = ov.solve(ov.build_projection(scene), backend="structured")
        assert r.accurate, r.residuals
        return r

    out["cpl"] = _median(cpl, reps)
    import scipy.sparse as sp

    roots = scene.forest.roots
    kept = np.ones(n, dtype=bool)
    kept[roots] = False
    B = sp.csc_array(scene.B1[:, np.flatnonzero(kept)])
    def assemble():  # a csc_matrix: scikit-sparse converts anything else (with a warning)
        return sp.csc_matrix(B.T @ (sp.diags_array(w) @ B)), B.T @ (w * x_hat)

    # the reference is the faster of the factorizations available, each measured here (QDLDL is
    # faster than CHOLMOD below a few thousand unknowns, benchmarks/bench_factorization.py)
    L, rhs = assemble()
    # each reference is the fastest factorization for its own span: the bare factor+solve and the
    # one with the assembly may be won by different factorizations (CHOLMOD reads one triangle,
    # and this scipy assembly hands it the full matrix)
    best_fs = best_afs = None
    for name, factor_solve in factorizations():
        fs = _median(lambda: factor_solve(L, rhs), reps)
        afs = _median(lambda: factor_solve(*assemble()), reps)
        out[f"laplacian_fs_{name}"], out[f"laplacian_{name}"] = fs, afs
        if best_fs is None or fs < best_fs[1]:
            best_fs = (name, fs)
        if best_afs is None or afs < best_afs[1]:
            best_afs = (name, afs)
    out["factorization"], out["laplacian_fs"] = best_fs
    out["factorization_afs"], out["laplacian"] = best_afs
    return out


def factorizations():
    """``[(name, factor_solve(L, rhs))]``: QDLDL, and CHOLMOD when scikit-sparse imports, in its
    automatic mode and in its simplicial one (what the structured CPL takes on graphs with small
    separators, ``onnverify._internal.program_factor.CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS``)."""
    import qdldl

    out = [("qdldl", lambda L, rhs: qdldl.Solver(L).solve(rhs))]
    try:
        from sksparse import cholmod
    except ImportError:
        return out
    return out + [("cholmod", lambda L, rhs: cholmod.cholesky(L).solve_A(rhs)),
                  ("cholmod_simplicial",
                   lambda L, rhs: cholmod.cholesky(L, mode="simplicial").solve_A(rhs))]


def grid_edges(m_target: int) -> np.ndarray:
    """Edges of a square grid graph with about ``m_target`` edges."""
    k = int(np.sqrt(m_target / 2)) + 1
    idx = np.arange(k * k).reshape(k, k)
    return np.vstack([np.column_stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()]),
                      np.column_stack([idx[:-1].ravel(), idx[1:].ravel()])]).astype(np.int64)


def _factorization_cases(sizes: list[int]):
    """``(family, m, E, n, w, keep_index)`` for the factorization rules: geometric and grid graphs
    of ``m`` edges, node 0 grounded, weights uniform in [0.5, 2]."""
    for family in ("geometric", "grid"):
        for m in sizes:
            E = geometric_edges(m, seed=m) if family == "geometric" else grid_edges(m)
            n = int(E.max()) + 1
            yield (family, m, E, n, np.random.default_rng(m).uniform(0.5, 2.0, len(E)),
                   np.arange(n, dtype=np.int64) - 1)


def cold_factorizations(sizes: list[int], max_rounds: int) -> None:
    """The rule of ``choose_factorization(..., cold=True)`` and ``CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS``:
    the grounded Laplacian (node 0 grounded, weights uniform in [0.5, 2]) assembled and factored
    once + one solve, as the structured CPL does: QDLDL on ``grounded_laplacian_upper``, CHOLMOD
    (simplicial and automatic mode) on ``grounded_laplacian_lower``, rounds alternating, medians
    of process CPU time, ratios to QDLDL from the same run."""
    from onnverify._internal.program_factor import (
        grounded_laplacian_lower,
        grounded_laplacian_upper,
        spd_factor,
    )

    print("| graph | edges | unknowns | rounds | QDLDL a+f+s CPU ms | CHOLMOD simplicial / QDLDL | "
          "CHOLMOD auto / QDLDL |")
    print("|---|---|---|---|---|---|---|")
    for family, m, E, n, w, ki in _factorization_cases(sizes):
        b = np.ones(n - 1)
        runs = {
            "qdldl": lambda: spd_factor(grounded_laplacian_upper(E, ki, w), upper=True,
                                        method="qdldl").solve(b),
            "simplicial": lambda: spd_factor(grounded_laplacian_lower(E, ki, w), lower=True,
                                             method="cholmod", cholmod_mode="simplicial").solve(b),
            "auto": lambda: spd_factor(grounded_laplacian_lower(E, ki, w), lower=True,
                                       method="cholmod", cholmod_mode="auto").solve(b),
        }
        first = 0.0
        for fn in runs.values():
            t0 = time.process_time()
            fn()
            first = max(first, time.process_time() - t0)
        rounds = int(min(max_rounds, max(3, 2.0 / max(first, 1e-6))))
        times: dict[str, list[float]] = {k: [] for k in runs}
        for _ in range(rounds):
            for k, fn in runs.items():
                t0 = time.process_time()
                fn()
                times[k].append(time.process_time() - t0)
        med = {k: statistics.median(v) for k, v in times.items()}
        print(f"| {family} | {len(E)} | {n - 1} | {rounds} | {1e3 * med['qdldl']:.3g} | "
              f"{med['simplicial'] / med['qdldl']:.2f} | {med['auto'] / med['qdldl']:.2f} |",
              flush=True)


def kept_factorizations(sizes: list[int], max_rounds: int, solves: int = 21) -> None:
    """The CHOLMOD mode of a factor kept across frames (a prepared program's, :meth:`AffineSet.
    _laplacian_factor` without ``cold``): the grounded Laplacian as in :func:`cold_factorizations`
    factored once (``factor``) and then re-solved (``solve``: the median of ``solves``
    single-right-hand-side solves with the kept factor, what each frame pays), QDLDL against
    CHOLMOD simplicial and automatic, rounds alternating, medians of process CPU time, ratios to
    QDLDL from the same run."""
    from onnverify._internal.program_factor import (
        grounded_laplacian_lower,
        grounded_laplacian_upper,
        spd_factor,
    )

    print("| graph | edges | unknowns | rounds | QDLDL factor / solve CPU ms | CHOLMOD simplicial / QDLDL "
          "(factor; solve) | CHOLMOD auto / QDLDL (factor; solve) |")
    print("|---|---|---|---|---|---|---|")
    for family, m, E, n, w, ki in _factorization_cases(sizes):
        b = np.random.default_rng(m + 1).standard_normal(n - 1)
        U, Lo = grounded_laplacian_upper(E, ki, w), grounded_laplacian_lower(E, ki, w)
        makers = {
            "qdldl": lambda: spd_factor(U, upper=True, method="qdldl"),
            "simplicial": lambda: spd_factor(Lo, lower=True, method="cholmod", cholmod_mode="simplicial"),
            "auto": lambda: spd_factor(Lo, lower=True, method="cholmod", cholmod_mode="auto"),
        }
        t0 = time.process_time()
        makers["qdldl"]()
        rounds = int(min(max_rounds, max(3, 1.0 / max(time.process_time() - t0, 1e-6))))
        factor: dict[str, list[float]] = {k: [] for k in makers}
        solve: dict[str, list[float]] = {k: [] for k in makers}
        for _ in range(rounds):
            for k, make in makers.items():
                t0 = time.process_time()
                f = make()
                factor[k].append(time.process_time() - t0)
                each = []
                for _ in range(solves):
                    t0 = time.process_time()
                    f.solve(b)
                    each.append(time.process_time() - t0)
                solve[k].append(statistics.median(each))
        fm = {k: statistics.median(v) for k, v in factor.items()}
        sm = {k: statistics.median(v) for k, v in solve.items()}
        print(f"| {family} | {len(E)} | {n - 1} | {rounds} | {1e3 * fm['qdldl']:.3g} / {1e3 * sm['qdldl']:.3g} | "
              f"{fm['simplicial'] / fm['qdldl']:.2f}; {sm['simplicial'] / sm['qdldl']:.2f} | "
              f"{fm['auto'] / fm['qdldl']:.2f}; {sm['auto'] / sm['qdldl']:.2f} |", flush=True)


def piqp_cold(scene, out: dict) -> dict:
    """PIQP setup + solve on the CPL QP of ``scene`` (span and settings: the module docstring)."""
    import piqp
    import scipy.sparse as sp

    import onnverify as ov
    from solvers import compute_residuals
    from solvers.backends.piqp_ import native_settings
    from solvers.tolerance import resolve_tolerance

    tol = resolve_tolerance("default")
    qp = ov.build_projection(scene).qp
    P, q, C, b = qp.P, np.asarray(qp.q), scene.C, np.asarray(qp.b)
    t0, c0 = time.perf_counter(), time.process_time()
    solver = piqp.SparseSolver()
    for key, value in native_settings(tol, None).items():
        setattr(solver.settings, key, value)
    solver.setup(sp.csc_matrix(sp.triu(P, format="csc")), q, sp.csc_matrix(C.tocsc()), b)
    status = solver.solve()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out["piqp"] = cpu if CLOCK is time.process_time else wall
    out["piqp_cpu_per_wall"] = cpu / wall
    res = compute_residuals(qp, np.asarray(solver.result.x), np.asarray(solver.result.y))
    out["piqp_status"] = str(status)
    out["piqp_accurate"] = bool(res.is_accurate(tol))
    out["piqp_worst"] = res.worst(tol)[0]
    return out


def run_child(tree: Path, task: dict, memory_gb: float | None = None,
              timeout_s: float | None = None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, str(HERE), "--child", json.dumps(task)]

    def limit() -> None:
        import resource

        cap = int(memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    try:
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tempfile.gettempdir(),
                             preexec_fn=limit if memory_gb else None, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"failed": f"no answer within {timeout_s:g} s"}
    if res.returncode != 0:
        if memory_gb:  # the limited PIQP child: recorded as a failed run, not a crash
            return {"failed": f"exit {res.returncode} under a {memory_gb:g} GB address-space limit: "
                              + (res.stderr.strip().splitlines() or ["?"])[-1][:120]}
        raise RuntimeError(f"child failed on {tree}: {res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 100000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", type=Path, default=None, help="source tree of the 'before' commit")
    ap.add_argument("--piqp-memory-gb", type=float, default=3.0,
                    help="address-space limit of the PIQP child (default 3 GB)")
    ap.add_argument("--piqp-timeout-s", type=float, default=900.0,
                    help="wall-clock limit of the PIQP child (default 900 s)")
    ap.add_argument("--no-piqp", action="store_true", help="skip the PIQP column")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall clock (default) or the child's CPU time (a loaded machine)")
    ap.add_argument("--cold-factorizations", action="store_true",
                    help="only the cold factor+solve rule (QDLDL against CHOLMOD's modes on "
                         "geometric and grid graphs of --sizes edges, this tree)")
    ap.add_argument("--kept-factorizations", action="store_true",
                    help="only the kept factor's CHOLMOD mode (factor once, then single re-solves: "
                         "QDLDL against CHOLMOD's modes on geometric and grid graphs, this tree)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(json.loads(args.child))))
        return
    if args.cold_factorizations:
        cold_factorizations(args.sizes, max(3, args.repeats))
        return
    if args.kept_factorizations:
        kept_factorizations(args.sizes, max(3, args.repeats))
        return
    trees = [("after", CURRENT)] + ([("before", args.baseline.resolve())] if args.baseline else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for m in args.sizes:
            E = geometric_edges(m, seed=m)
            rng = np.random.default_rng(m)
            path = os.path.join(tmp, f"edges_{m}.npz")
            np.savez(path, edges=E, x_hat=rng.normal(size=len(E)), w=rng.uniform(0.5, 2.0, len(E)))
            # before and after alternate, one child each per round, so that a change of the
            # machine's load over the run hits both alike; medians over the rounds
            rounds = args.repeats if m <= 200_000 else 1
            samples: dict[str, list[dict]] = {name: [] for name, _ in trees}
            for _ in range(rounds):
                for name, tree in trees:
                    samples[name].append(run_child(tree, {"what": "scene", "edges": path, "repeats": 1,
                                                                 "clock": args.clock}))
            res = {name: {k: (statistics.median(x[k] for x in runs) if isinstance(runs[0][k], float) else runs[0][k])
                          for k in runs[0]} for name, runs in samples.items()}
            if not args.no_piqp:  # once per size, on the current tree (PIQP does not change)
                res["after"]["piqp_run"] = run_child(CURRENT, {"what": "piqp", "edges": path,
                                                               "repeats": args.repeats if m <= 200_000 else 1,
                                                               "clock": args.clock},
                                                     memory_gb=args.piqp_memory_gb,
                                                     timeout_s=args.piqp_timeout_s)
            rows.append(res)
            print(f"m={res['after']['m']}: " + "; ".join(
                f"{k} " + ", ".join(f"{q}={res[k][q]:.4g}s" for q in ("cycles", "scene", "cpl", "laplacian",
                                                                        "laplacian_fs"))
                for k in res) + f"; piqp {res['after'].get('piqp_run')}", flush=True)
        qp_runs: dict[str, list[dict]] = {name: [] for name, _ in trees}
        for _ in range(3):
            for name, tree in trees:
                qp_runs[name].append(run_child(tree, {"what": "qp200", "repeats": 100, "clock": args.clock}))
        qp = {name: {k: statistics.median(x[k] for x in runs) for k in ("qp_build", "osqp_native")}
              for name, runs in qp_runs.items()}
    fact = rows[0]["after"]["factorization"] if rows else "?"
    fact_afs = rows[0]["after"].get("factorization_afs", fact) if rows else "?"
    names = {f"{k}={r[k].get('factorization')}/{r[k].get('factorization_afs')}" for r in rows for k in r}
    print(f"\nClock: {args.clock}. Laplacian references, each the fastest factorization timed for its span "
          f"(f+s/a+f+s, per size and tree: {', '.join(sorted(names))}): f+s = factor + solve of the assembled "
          "grounded Laplacian, a+f+s = with its assembly B1r' W B1r")
    print("\n| m | n | nnz(C) | tree | cycles [s] | scene build [s] | CPL build+solve [s] | "
          f"{fact} f+s [s] | {fact_afs} a+f+s [s] | PIQP cold [s] | scene / f+s | scene / a+f+s | "
          "CPL / f+s | CPL / a+f+s | PIQP / CPL |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for res in rows:
        for name, r in res.items():
            pq = r.get("piqp_run") or {}
            if "piqp" in pq:
                piqp_t = (f"{pq['piqp']:.4g} (cpu/wall {pq['piqp_cpu_per_wall']:.2f})"
                          + ("" if pq["piqp_accurate"] else f" (inaccurate: {pq['piqp_worst']})"))
                piqp_ratio = f"{pq['piqp'] / r['cpl']:.1f}"
                if "piqp_over_cpl_interleaved" in pq:
                    lo, hi = pq["piqp_over_cpl_interleaved_range"]
                    piqp_ratio += f" (interleaved {pq['piqp_over_cpl_interleaved']:.1f}, {lo:.1f}-{hi:.1f})"
            else:
                piqp_t, piqp_ratio = (pq.get("failed", "-") if pq else "-"), "-"
            print(f"| {r['m']} | {r['n']} | {r['nnz_C']} | {name} | {r['cycles']:.4g} | {r['scene']:.4g} | "
                  f"{r['cpl']:.4g} | {r['laplacian_fs']:.4g} | {r['laplacian']:.4g} | {piqp_t} | "
                  f"{r['scene'] / r['laplacian_fs']:.2f} | {r['scene'] / r['laplacian']:.2f} | "
                  f"{r['cpl'] / r['laplacian_fs']:.2f} | {r['cpl'] / r['laplacian']:.2f} | {piqp_ratio} |")
        if "before" in res:
            b, a = res["before"], res["after"]
            print(f"| {a['m']} | | | before/after | {b['cycles'] / a['cycles']:.2f}x | "
                  f"{b['scene'] / a['scene']:.2f}x | {b['cpl'] / a['cpl']:.2f}x | | | | | | | | |")
    print("\n| tree | QP(P, q, A, b) at n = 200 [ms] | native OSQP setup+solve [ms] | QP build / OSQP |")
    print("|---|---|---|---|")
    for name, r in qp.items():
        print(f"| {name} | {1e3 * r['qp_build']:.3g} | {1e3 * r['osqp_native']:.3g} | "
              f"{r['qp_build'] / r['osqp_native']:.2f} |")


if __name__ == "__main__":
    main()
