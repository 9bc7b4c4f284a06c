"""The per-frame path (issue 17): a prepared CPL re-solve against PIQP's and OSQP's own warm
vector-update paths, and against our cold structured solve, on the same QP.

The CPL ``min 1/2 ||x - x_hat||_W^2  s.t.  C x = tau`` is re-solved for ``--frames`` frames in
which the observations ``x_hat`` and the cycle targets ``tau`` change and the graph, ``C`` and
``W`` do not. Per frame, interleaved (so that load changes hit every contender alike):

* ``prepared``: ``prepare_projection(scene)`` once (its time reported apart), then
  ``prepared.solve(x_hat, tau)`` (residuals recomputed inside the timing);
* ``piqp``: ``piqp.SparseSolver`` set up once, then ``update(c=-W x_hat, b=tau)`` + ``solve()``
  (PIQP's vector update: no new symbolic analysis; its interior-point iterations still refactor
  their own regularized KKT matrix);
* ``osqp``: ``osqp.OSQP`` set up once (warm starting on, polishing on), then
  ``update(q=-W x_hat, l=tau, u=tau)`` + ``solve()`` (ADMM on the cached KKT factor, warm
  started from the previous frame);
* ``cold``: ``build_projection(scene_k).solve()`` on a scene with that frame's data (the scene
  is built outside the timing).

Every answer is judged by the same residuals (those of :func:`solvers.compute_residuals`:
relative primal, stationarity and duality gap, infinity norms) against the ``default`` tier
(1e-6); PIQP and OSQP get ``eps_abs = eps_rel = 1e-7`` (the tier / 10, as ``solvers`` sets them).
Reported: median wall time per frame and the ratios against ``prepared``, measured in one run.

Run:  python benchmarks/bench_per_frame.py --sizes 1000 10000 100000 --frames 20
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

EPS = 1e-7  # the default tier (1e-6) / 10, as solvers.backends.{piqp_,osqp_} set it


def _judge(prepared, x, y, x_hat, tau) -> tuple[bool, float]:
    """``(accurate, worst relative residual)`` of ``(x, y)`` for this frame, by our residuals."""
    from onnverify.programs import ProgramResiduals

    if x is None or y is None or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        return False, float("nan")
    values = prepared._residuals(np.asarray(x)[None], np.asarray(y)[None], tau[None], x_hat[None])[0]
    res = ProgramResiduals(values)
    worst = max(values[k] for k in ("primal_rel", "stationarity_rel", "gap_rel"))
    return bool(res.is_accurate("default")), float(worst)


def _cross_check(scene, prepared, x, y, x_hat, tau) -> None:
    """Our per-frame residuals agree with :func:`solvers.compute_residuals` on the frame's QP."""
    from solvers import QP, compute_residuals

    w = np.asarray(prepared.weights)
    qp = QP(P=sp.diags_array(w).tocsc(), q=-(w * x_hat), A=scene.C, b=tau)
    ref = compute_residuals(qp, x, y)
    mine = prepared._residuals(x[None], y[None], tau[None], x_hat[None])[0]
    for key in ("primal_rel", "stationarity_rel", "gap_rel"):
        a, b = mine[key], float(getattr(ref, key))
        assert abs(a - b) <= 1e-12 + 1e-6 * abs(b), (key, a, b)


def run_size(edges: int, frames: int, seed: int) -> dict:
    import osqp
    import piqp

    from onnverify.benchsets import generate_scene
    from onnverify.programs import build_projection, prepare_projection

    scene = generate_scene("geometric", edges, seed=seed)
    m, q = scene.n_edges, scene.C.shape[0]
    w = np.asarray(scene.edge_weights, dtype=float)
    rng = np.random.default_rng(seed + 1)
    X = np.asarray(scene.x_hat)[None, :] + 0.05 * rng.standard_normal((frames, m))
    T = np.asarray(scene.tau)[None, :] + 0.01 * rng.standard_normal((frames, q))

    t0 = time.perf_counter()
    prepared = prepare_projection(scene)
    prepare_s = time.perf_counter() - t0

    P_upper = sp.triu(sp.diags_array(w), format="csc")
    A = sp.csc_array(scene.C)
    t0 = time.perf_counter()
    pq = piqp.SparseSolver()
    for key, value in {"verbose": False, "eps_abs": EPS, "eps_rel": EPS, "check_duality_gap": True,
                       "eps_duality_gap_abs": EPS, "eps_duality_gap_rel": EPS,
                       "max_iter": 500}.items():
        setattr(pq.settings, key, value)
    pq.setup(P_upper, -(w * scene.x_hat), A, np.asarray(scene.tau, dtype=float))
    pq.solve()
    piqp_setup_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    os_ = osqp.OSQP()
    tau0 = np.asarray(scene.tau, dtype=float)
    os_.setup(P=sp.csc_matrix(P_upper), q=-(w * scene.x_hat), A=sp.csc_matrix(A), l=tau0, u=tau0,
              eps_abs=EPS, eps_rel=EPS, polishing=True, polish_refine_iter=10, warm_starting=True,
              max_iter=20000, verbose=False)
    os_.solve()
    osqp_setup_s = time.perf_counter() - t0

    # scenes for the cold solves, built outside the timing
    cold_scenes = [scene.with_(x_hat=X[k], tau=T[k]) for k in range(frames)]
    times = {"prepared": [], "piqp": [], "osqp": [], "cold": []}
    acc = {key: [] for key in times}
    worst = {key: [] for key in times}
    iters = {"piqp": [], "osqp": []}
    for k in range(frames):
        x_hat, tau = X[k], T[k]
        c = -(w * x_hat)

        t0 = time.perf_counter()
        r = prepared.solve(x_hat, tau)
        times["prepared"].append(time.perf_counter() - t0)
        ok, wr = _judge(prepared, r.x, r.multipliers, x_hat, tau)
        assert ok == r.accurate
        if k == 0:
            _cross_check(scene, prepared, r.x, r.multipliers, x_hat, tau)

        t0 = time.perf_counter()
        pq.update(c=c, b=tau)
        pq.solve()
        times["piqp"].append(time.perf_counter() - t0)
        res = pq.result
        iters["piqp"].append(int(res.info.iter))
        x_p, y_p = np.array(res.x), np.array(res.y)
        ok_p, wr_p = _judge(prepared, x_p, y_p, x_hat, tau)

        t0 = time.perf_counter()
        os_.update(q=c, l=tau, u=tau)
        out = os_.solve()
        times["osqp"].append(time.perf_counter() - t0)
        iters["osqp"].append(int(out.info.iter))
        ok_o, wr_o = _judge(prepared, out.x, out.y, x_hat, tau)

        t0 = time.perf_counter()
        cold = build_projection(cold_scenes[k]).solve()
        times["cold"].append(time.perf_counter() - t0)
        ok_c, wr_c = _judge(prepared, cold.x, cold.multipliers, x_hat, tau)

        for key, a, b in (("prepared", ok, wr), ("piqp", ok_p, wr_p), ("osqp", ok_o, wr_o),
                          ("cold", ok_c, wr_c)):
            acc[key].append(a)
            worst[key].append(b)

    batch_times = []
    for _ in range(3):  # the whole batch at once, median of three
        t0 = time.perf_counter()
        batch = prepared.solve(X, T)
        batch_times.append((time.perf_counter() - t0) / frames)
    batch_s = statistics.median(batch_times)
    med = {key: statistics.median(v) for key, v in times.items()}
    return {
        "edges": m, "nodes": scene.n_nodes, "constraints": q, "frames": frames,
        "prepare_s": prepare_s, "piqp_setup_s": piqp_setup_s, "osqp_setup_s": osqp_setup_s,
        "median_frame_s": med, "batched_frame_s": batch_s,
        "batch_accurate": int(batch.accurate.sum()),
        "ratio_vs_prepared": {key: med[key] / med["prepared"] for key in ("piqp", "osqp", "cold")},
        "accurate": {key: int(sum(v)) for key, v in acc.items()},
        "worst_rel_residual": {key: float(np.nanmax(v)) if not np.all(np.isnan(v)) else float("nan")
                               for key, v in worst.items()},
        "median_iterations": {key: statistics.median(v) for key, v in iters.items()},
        "route": prepared.route, "factorization": prepared.factorization,
    }


def table(rows: list[dict]) -> str:
    """The Markdown table of the results."""
    out = [
        "| edges | prepared / frame | batched / frame | PIQP update / frame | OSQP warm / frame "
        "| cold structured | PIQP / prepared | OSQP / prepared | cold / prepared | accurate (ours, PIQP, OSQP, cold) "
        "| worst rel. residual (ours, PIQP, OSQP) | iterations (PIQP, OSQP) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---|",
    ]
    for r in rows:
        t, ra, a, wr, it = (r["median_frame_s"], r["ratio_vs_prepared"], r["accurate"],
                            r["worst_rel_residual"], r["median_iterations"])
        f = r["frames"]
        out.append(
            f"| {r['edges']:,} | {1e3 * t['prepared']:.3g} ms | {1e3 * r['batched_frame_s']:.3g} ms "
            f"| {1e3 * t['piqp']:.3g} ms | {1e3 * t['osqp']:.3g} ms | {1e3 * t['cold']:.3g} ms "
            f"| {ra['piqp']:.1f}x | {ra['osqp']:.1f}x | {ra['cold']:.1f}x "
            f"| {a['prepared']}/{f}, {a['piqp']}/{f}, {a['osqp']}/{f}, {a['cold']}/{f} "
            f"| {wr['prepared']:.1e}, {wr['piqp']:.1e}, {wr['osqp']:.1e} "
            f"| {it['piqp']:g}, {it['osqp']:g} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the raw results here")
    args = parser.parse_args(argv)
    rows = []
    for edges in args.sizes:
        row = run_size(edges, args.frames, args.seed)
        rows.append(row)
        print(json.dumps(row), flush=True)
    import osqp
    import piqp

    print()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"single-threaded BLAS; piqp {piqp.__version__}, osqp {osqp.__version__}; "
          f"median of {args.frames} frames; prepare time (once) per size: "
          + ", ".join(f"{r['edges']:,}: {1e3 * r['prepare_s']:.3g} ms" for r in rows))
    print(table(rows))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
