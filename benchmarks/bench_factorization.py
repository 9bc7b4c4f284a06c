"""QDLDL against CHOLMOD on grounded graph Laplacians: the rule of ``spd_factor`` (issue 17).

Timed, per graph and size, through ``onnverify._internal.program_factor.spd_factor`` with the
method forced (so the wrappers and CHOLMOD's lower-triangle copy are inside the time), on the
upper triangle ``U`` of the grounded weighted Laplacian ``B1r' W B1r`` (node 0 grounded,
weights uniform in ``[0.5, 2]``) that ``grounded_laplacian_upper`` builds:

* ``factor+solve``: ``spd_factor(U, upper=True, method=...)`` and one solve (a cold CPL);
* ``re-solve``: one more solve with that factor (a prepared program's frame);
* ``re-solve x16``: one solve of 16 right-hand sides at once (a batch of frames).

Graphs: random geometric graphs in the unit square (``geometric_edges`` of
``bench_scale_core.py``: mean degree about 10, small separators) and Barabasi-Albert scale-free
graphs (``networkx.barabasi_albert_graph(m / 5, 5)``: hubs, the factor fills in badly).
Rounds alternate between the methods; the medians are of process CPU time (single-threaded BLAS:
the CPU time is the work, which the other processes of a shared machine do not inflate as they
do wall time), and the ratios ``cholmod / qdldl`` come from the same run. A method whose factor+solve, extrapolated in log-log from the last two
sizes, would take more than ``--budget-s`` at the next size is not run there (QDLDL needs 166 s
for a scale-free graph at 1e5 edges), and a graph family stops when its factor would exceed
``--max-factor-entries`` (5e7 entries, 0.4 GB; a scale-free factor has 2.4e7 at 1e5 edges and
grows about as the square of the size). ``--variants`` adds CHOLMOD's modes (simplicial / supernodal / auto) and orderings
(AMD / METIS / default = AMD, then METIS when AMD fills in badly), raw ``cholesky`` calls,
against the configuration ``spd_factor`` uses.

BLAS is single-threaded (``OPENBLAS_NUM_THREADS=1``, as in the other benchmarks); CHOLMOD's
supernodal mode calls the system BLAS that libcholmod links (printed in the header).

Run:  python benchmarks/bench_factorization.py [--sizes 1000 10000 100000 1000000]
          [--graphs geometric scale_free] [--variants] [--json OUT]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_scale_core import geometric_edges  # noqa: E402

from onnverify._internal import program_factor  # noqa: E402
from onnverify._internal.program_factor import grounded_laplacian_upper, spd_factor  # noqa: E402

METHODS = ("qdldl", "cholmod")
DEFAULT_SIZES = (1000, 3000, 5000, 10000, 20000, 30000, 100000, 300000, 1000000)


def scale_free_edges(m_target: int, seed: int) -> np.ndarray:
    """Edges of a Barabasi-Albert graph with about ``m_target`` edges (5 per new node)."""
    import networkx as nx

    g = nx.barabasi_albert_graph(max(m_target // 5, 6), 5, seed=seed)
    return np.asarray(list(g.edges()), dtype=np.int64)


def grounded_upper(edges: np.ndarray, seed: int) -> sp.csc_array:
    """Upper triangle of the weighted Laplacian with node 0 grounded."""
    n = int(edges.max()) + 1
    keep_index = np.arange(n, dtype=np.int64) - 1
    w = np.random.default_rng(seed).uniform(0.5, 2.0, len(edges))
    return grounded_laplacian_upper(edges, keep_index, w)


def _timed(fn) -> tuple[float, object]:
    """``(CPU seconds of this process, fn())``: on a shared machine the CPU time of a
    single-threaded computation is what the load does not change (wall time would count the
    time the scheduler gives other processes)."""
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def _reps(first_s: float) -> int:
    """Rounds for a cell whose first run took ``first_s``: about 2 s of work, 3 to 25 rounds
    (1 above 5 s)."""
    if first_s > 5.0:
        return 1
    return int(min(25, max(3, 2.0 / max(first_s, 1e-6))))


def measure(U: sp.csc_array, methods: tuple[str, ...], seed: int) -> dict:
    """Medians (seconds) of factor+solve, re-solve and re-solve x16 per method, rounds
    alternating between the methods; the relative residual of each method's solution."""
    n = U.shape[0]
    L = sp.csr_array(U + sp.triu(U, k=1).T)
    rng = np.random.default_rng(seed)
    b = rng.standard_normal(n)
    B = rng.standard_normal((n, 16))
    out: dict = {m: {"factor_solve": [], "resolve": [], "resolve16": []} for m in methods}
    factors = {}
    first = {}
    for m in methods:  # warm-up round, also sizing the number of rounds
        t, (f, x) = _timed(lambda m=m: (lambda f: (f, f.solve(b)))(spd_factor(U, upper=True, method=m)))
        assert f.method == m, (f.method, m)
        first[m] = t
        factors[m] = f
        out[m]["relres"] = float(np.linalg.norm(L @ x - b) / np.linalg.norm(b))
    reps = _reps(max(first.values()))
    for _ in range(reps):
        for m in methods:
            t, _x = _timed(lambda m=m: spd_factor(U, upper=True, method=m).solve(b))
            out[m]["factor_solve"].append(t)
    for m in methods:
        f = factors[m]
        t1, _ = _timed(lambda: f.solve(b))
        inner = int(min(200, max(3, 0.2 / max(t1, 1e-7))))
        for _ in range(inner):
            out[m]["resolve"].append(_timed(lambda: f.solve(b))[0])
        for _ in range(max(3, inner // 8)):
            out[m]["resolve16"].append(_timed(lambda: f.solve(B))[0])
    for m in methods:
        for key in ("factor_solve", "resolve", "resolve16"):
            out[m][key] = statistics.median(out[m][key])
    out["rounds"] = reps
    return out


def variants(U: sp.csc_array, seed: int) -> dict:
    """Raw ``sksparse.cholmod.cholesky`` + solve per (mode, ordering), medians in seconds."""
    from sksparse.cholmod import cholesky

    lower = sp.csc_array(U.T)
    b = np.random.default_rng(seed).standard_normal(U.shape[0])
    configs = [(mode, order) for mode in ("simplicial", "supernodal", "auto")
               for order in ("amd", "default")] + [("auto", "metis")]
    times: dict = {c: [] for c in configs}
    first = max(_timed(lambda c=c: cholesky(lower, mode=c[0], ordering_method=c[1])(b))[0]
                for c in configs)
    for _ in range(_reps(first * len(configs) / 3)):
        for c in configs:
            times[c].append(_timed(lambda c=c: cholesky(lower, mode=c[0], ordering_method=c[1])(b))[0])
    return {f"{mode}/{order}": statistics.median(t) for (mode, order), t in times.items()}


def _predicted(rows: list[dict], graph: str, method: str | None, key: str, m_next: float) -> float:
    """``key`` (a method's time, or ``nnz_L`` when ``method`` is None) extrapolated to
    ``m_next`` edges by the slope (at least 1) of the last two sizes in log-log."""
    pts = [(r["edges"], r[key] if method is None else r[method][key]) for r in rows
           if r["graph"] == graph and (method is None or method in r)]
    if not pts:
        return 0.0
    (m1, y1), (m0, y0) = pts[-1], (pts[-2] if len(pts) > 1 else (pts[-1][0] / 2, pts[-1][1] / 2))
    slope = max(1.0, np.log(y1 / y0) / np.log(m1 / m0)) if y0 > 0 and m1 > m0 else 1.0
    return float(y1 * (m_next / m1) ** slope)


def _blas() -> str:
    """The ``libblas.so.3`` that libcholmod loaded (netlib's reference BLAS unless an
    optimized one, e.g. Debian's libopenblas0, provides it)."""
    import sksparse.cholmod  # noqa: F401

    try:
        maps = Path("/proc/self/maps").read_text().split()
    except OSError:
        return "unknown"
    libs = sorted({os.path.realpath(x) for x in maps if "libblas.so" in x or "libopenblas" in x})
    return ", ".join(libs) or "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES), help="edges")
    ap.add_argument("--graphs", nargs="+", default=["geometric", "scale_free"],
                    choices=["geometric", "scale_free"])
    ap.add_argument("--budget-s", type=float, default=20.0,
                    help="a method slower than this at one size is not run at larger ones")
    ap.add_argument("--max-factor-entries", type=float, default=5e7,
                    help="stop a graph family when its factor would exceed this (extrapolated)")
    ap.add_argument("--variants", action="store_true", help="also time CHOLMOD's modes/orderings")
    ap.add_argument("--variants-from", type=int, default=10000, help="... from this many edges on")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    if program_factor._cholmod_module() is None:
        sys.exit("scikit-sparse is not installed: apt-get install libsuitesparse-dev && "
                 "pip install '.[cholmod]'")
    import importlib.metadata

    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, "
          f"qdldl {importlib.metadata.version('qdldl')}, "
          f"scikit-sparse {importlib.metadata.version('scikit-sparse')}, system BLAS {_blas()}; "
          f"spd_factor's CHOLMOD: mode={program_factor._CHOLMOD_MODE}, "
          f"ordering={program_factor._CHOLMOD_ORDERING}")
    print("| graph | edges | unknowns | nnz(L) | rounds | qdldl factor+solve CPU ms | "
          "cholmod/qdldl factor+solve | re-solve | re-solve x16 | rel. residual q / c |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for graph in args.graphs:
        skip: set[str] = set()
        sizes = sorted(args.sizes)
        for i, m in enumerate(sizes):
            edges = (geometric_edges if graph == "geometric" else scale_free_edges)(m, args.seed)
            U = grounded_upper(edges, args.seed)
            methods = tuple(x for x in METHODS if x not in skip)
            if not methods:
                break
            res = measure(U, methods, args.seed)
            from sksparse.cholmod import cholesky

            nnz_l = cholesky(sp.csc_array(U.T), mode=program_factor._CHOLMOD_MODE,
                             ordering_method=program_factor._CHOLMOD_ORDERING).L().nnz
            row = {"graph": graph, "edges": int(len(edges)), "unknowns": int(U.shape[0]),
                   "nnz_L": int(nnz_l), "rounds": res.pop("rounds"), **res}
            rows.append(row)
            q, c = res.get("qdldl"), res["cholmod"] if "cholmod" in res else None

            def ratio(key: str) -> str:
                return f"{c[key] / q[key]:.2f}" if q is not None and c is not None else "-"

            qfs = f"{q['factor_solve'] * 1e3:.2f}" if q is not None else (
                f"not run (> {args.budget_s:g} s at a smaller size); cholmod "
                f"{c['factor_solve'] * 1e3:.0f}")
            relres = " / ".join(f"{res[x]['relres']:.0e}" if x in res else "-" for x in METHODS)
            print(f"| {graph} | {len(edges)} | {U.shape[0]} | {nnz_l} | {row['rounds']} | {qfs} | "
                  f"{ratio('factor_solve')} | {ratio('resolve')} | {ratio('resolve16')} | {relres} |",
                  flush=True)
            if args.variants and len(edges) >= args.variants_from:
                row["variants"] = v = variants(U, args.seed)
                ref = f"{program_factor._CHOLMOD_MODE}/{program_factor._CHOLMOD_ORDERING}"
                print("  variants / spd_factor's: "
                      + ", ".join(f"{k} {v[k] / v[ref]:.2f}" for k in v), flush=True)
            m_next = sizes[i + 1] if i + 1 < len(sizes) else 2 * m
            for x in methods:
                if _predicted(rows, graph, x, "factor_solve", m_next) > args.budget_s:
                    skip.add(x)
            if _predicted(rows, graph, None, "nnz_L", m_next) > args.max_factor_entries:
                break
    if args.variants:
        print("\nCHOLMOD variants, factor+solve relative to spd_factor's "
              f"{program_factor._CHOLMOD_MODE}/{program_factor._CHOLMOD_ORDERING} (raw cholesky):")
        keys = next((list(r["variants"]) for r in rows if "variants" in r), [])
        print("| graph | edges | " + " | ".join(keys) + " |")
        print("|---|---|" + "---|" * len(keys))
        ref = f"{program_factor._CHOLMOD_MODE}/{program_factor._CHOLMOD_ORDERING}"
        for row in rows:
            if "variants" in row:
                v = row["variants"]
                print(f"| {row['graph']} | {row['edges']} | "
                      + " | ".join(f"{v[k] / v[ref]:.2f}" for k in keys) + " |")
    # the rule: the smallest size from which CHOLMOD is faster at every larger measured size
    print()
    for graph in args.graphs:
        both = [r for r in rows if r["graph"] == graph and "qdldl" in r and "cholmod" in r]
        faster = [r["cholmod"]["factor_solve"] < r["qdldl"]["factor_solve"] for r in both]
        start = next((i for i in range(len(both)) if all(faster[i:])), None)
        if start is None:
            print(f"{graph}: CHOLMOD is not faster at the largest size measured")
        else:
            print(f"{graph}: CHOLMOD faster from {both[start]['unknowns']} unknowns on "
                  f"({both[start]['edges']} edges); spd_factor's CHOLMOD_MIN_UNKNOWNS = "
                  f"{program_factor.CHOLMOD_MIN_UNKNOWNS}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
