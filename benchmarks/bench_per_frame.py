"""The per-frame path (issue 17): a prepared CPL (and consensus) re-solve against PIQP's and
OSQP's own warm vector-update paths, and against our cold structured solve, on the same QP.

The program ``min 1/2 x'Px - (W x_hat)'x  s.t.  C x = tau`` (CPL: ``P = W``; consensus:
``P = W + L1``) is re-solved for ``--frames`` frames in which the observations ``x_hat`` and the
cycle targets ``tau`` change and the graph, ``C`` and ``W`` do not. Every contender is timed over
the same span, data in, judged solution out:

* ``prepared``: ``prepare_projection(scene)`` / ``prepare_consensus(scene)`` once (its time
  reported apart), then ``prepared.solve(x_hat, tau)``, which recomputes the frame's residuals;
  the table names the frame's kernel (``compiled``: the optional C module; ``fused``: the same
  steps in numpy calls; ``stepwise``);
* ``numpy``: the same, prepared with ``ONNVERIFY_KERNELS=numpy`` (the compiled kernels off),
  reported as its ratio to ``prepared``;
* ``piqp``: ``piqp.SparseSolver`` set up once, then ``c = -W x_hat``, ``update(c=c, b=tau)``,
  ``solve()`` (PIQP's vector update: no new symbolic analysis; its interior-point iteration
  refactors its own regularized KKT matrix), then its ``(x, y)`` judged;
* ``osqp``: ``osqp.OSQP`` set up once (warm starting and polishing on), then
  ``update(q=c, l=tau, u=tau)``, ``solve()`` (ADMM on the cached KKT factor, warm started from
  the previous frame), then its ``(x, y)`` judged;
* ``cold``: ``build_projection(scene_k).solve()`` (or ``build_consensus``) on a scene carrying
  that frame's data (the scene is built outside the timing; the solve judges itself).

The judgement is the same for all: the residuals of :func:`solvers.compute_residuals` (relative
primal, stationarity, duality gap; infinity norms) recomputed from the frame's data by the
prepared object's kernel (``FrameKernel.judge``; cross-checked against ``compute_residuals`` on
the first frame), against the ``default`` tier (1e-6).

PIQP and OSQP at their best: single-threaded; each is calibrated on three frames (not timed)
over a small grid of its accuracy settings (PIQP ``eps`` in {1e-5, 1e-7} with
``preconditioner_reuse_on_update``; OSQP ``eps`` in {1e-3, 1e-5, 1e-7} x ``check_termination``
in {5, 25}, polished), and the fastest setting whose three answers pass our 1e-6 tier is timed.

Timing: ``--rounds`` rounds; in each, every contender runs all frames back to back (its own warm
caches, as in a control loop that calls one solver), in an order rotated per round; reported is
the median over all its frames of the process CPU time (``time.process_time``: on a shared,
loaded machine wall time also counts the waits of a preempted process, which hit a 0.6 ms frame
far more often than a 40 us one), the wall-time ratio beside it, and ratios against
``prepared`` from the same run; then, per round, the same frames once more back to back with no
timer between them (one ``process_time`` pair per block: a per-frame timer costs every frame
one ~0.6 us system call, a few percent of a 30 us frame and nothing of a 0.3 ms one), reported
as the median over rounds of the mean ("CPU back to back"). The ``arithmetic floor`` is the
least time of the frame's unavoidable arithmetic alone (for the fused CPL frame its two compiled
products and the zeroing of their output; otherwise one triangular-solve pair of the kept factor
and the three sparse products), measured on the same frames: what a frame would cost with no
Python at all around it.

Run:  python benchmarks/bench_per_frame.py --sizes 1000 10000 100000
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

TIER = 1e-6  # the "default" tolerance every answer is judged against
PIQP_GRID = [{"eps": 1e-5}, {"eps": 1e-7}]
OSQP_GRID = [{"eps": e, "check_termination": c} for e in (1e-3, 1e-5, 1e-7) for c in (5, 25)]
CALIBRATION_FRAMES = 3


def _accurate(values: dict) -> bool:
    return all(values[k] <= TIER for k in ("primal_rel", "stationarity_rel", "gap_rel"))


def _worst(values: dict) -> float:
    return max(values[k] for k in ("primal_rel", "stationarity_rel", "gap_rel"))


class _Judge:
    """The residuals of a candidate ``(x, y)`` for the frame ``(x_hat, tau)``, by the prepared
    object's kernel (the computation ``prepared.solve`` does for its own answers)."""

    def __init__(self, prepared) -> None:
        self.prepared = prepared
        self.kernel = prepared._kernel

    def __call__(self, x, y, x_hat, tau) -> dict:
        if x is None or y is None:
            return {"primal_rel": float("nan"), "stationarity_rel": float("nan"),
                    "gap_rel": float("nan")}
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.kernel is not None:
            return self.kernel.judge(x, y, x_hat, tau)
        return self.prepared._residuals_one(x, y, tau, x_hat)


def _cross_check(prepared, judge, x, y, x_hat, tau) -> None:
    """The kernel's residuals agree with :func:`solvers.compute_residuals` on the frame's QP."""
    from solvers import QP, compute_residuals

    qp = QP(P=sp.csc_array(prepared.P), q=-(prepared.weights * x_hat), A=prepared.scene.C, b=tau)
    ref = compute_residuals(qp, x, y)
    mine = judge(x, y, x_hat, tau)
    for key in ("primal_rel", "stationarity_rel", "gap_rel"):
        a, b = mine[key], float(getattr(ref, key))
        assert abs(a - b) <= 1e-13 + 1e-6 * abs(b), (key, a, b)


class _Piqp:
    name = "piqp"

    def __init__(self, P, A, w, x_hat0, tau0) -> None:
        self.P_upper = sp.triu(P, format="csc")
        self.A, self.w, self.x_hat0, self.tau0 = sp.csc_array(A), w, x_hat0, tau0

    def setup(self, config: dict) -> None:
        import piqp

        self.solver = s = piqp.SparseSolver()
        eps = config["eps"]
        for key, value in {"verbose": False, "eps_abs": eps, "eps_rel": eps,
                           "check_duality_gap": True, "eps_duality_gap_abs": eps,
                           "eps_duality_gap_rel": eps, "max_iter": 500, "num_threads": 1,
                           "preconditioner_reuse_on_update": True}.items():
            setattr(s.settings, key, value)
        s.setup(self.P_upper, -(self.w * self.x_hat0), self.A, self.tau0)
        s.solve()

    def frame(self, x_hat, tau):
        s = self.solver
        s.update(c=-(self.w * x_hat), b=tau)
        s.solve()
        r = s.result
        return r.x, r.y, int(r.info.iter)


class _Osqp:
    name = "osqp"

    def __init__(self, P, A, w, x_hat0, tau0) -> None:
        self.P_upper = sp.csc_matrix(sp.triu(P, format="csc"))
        self.A, self.w, self.x_hat0, self.tau0 = sp.csc_matrix(A), w, x_hat0, tau0

    def setup(self, config: dict) -> None:
        import osqp

        self.solver = s = osqp.OSQP()
        eps = config["eps"]
        s.setup(P=self.P_upper, q=-(self.w * self.x_hat0), A=self.A, l=self.tau0, u=self.tau0,
                eps_abs=eps, eps_rel=eps, polishing=True, polish_refine_iter=10,
                warm_starting=True, check_termination=config["check_termination"],
                max_iter=20000, verbose=False)
        s.solve()

    def frame(self, x_hat, tau):
        s = self.solver
        s.update(q=-(self.w * x_hat), l=tau, u=tau)
        out = s.solve()
        return out.x, out.y, int(out.info.iter)


def _calibrate(contender, grid, judge, X, T, passes: int) -> dict:
    """The fastest setting of ``grid`` whose answers on the calibration frames all pass."""
    best = None
    for config in grid:
        contender.setup(config)
        ok = True
        elapsed = float("inf")
        for _ in range(passes):  # the least of the passes (CPU time): load does not pick
            c0 = time.process_time()
            for k in range(CALIBRATION_FRAMES):
                x, y, _ = contender.frame(X[k], T[k])
                ok &= _accurate(judge(x, y, X[k], T[k]))
            elapsed = min(elapsed, time.process_time() - c0)
        if ok and (best is None or elapsed < best[0]):
            best = (elapsed, config)
    config = best[1] if best is not None else grid[-1]
    contender.setup(config)
    return config


def _floor_s(prepared, x_hat, tau) -> float:
    """Least time of a frame's unavoidable arithmetic: for a fused kernel its two compiled
    products (the factor's triangular solves, ``x``, ``C'y``, ``Cx``) and the zeroing of their
    output; otherwise the kept factor's triangular solves and the three sparse products, with
    nothing around them."""
    kernel = prepared._kernel
    if kernel is None:
        return float("nan")
    from onnverify._internal.frame_kernel import _csr_matvec, _matvec

    best = float("inf")
    if kernel.fused:
        kernel.frame(x_hat, tau)  # this thread's work buffer, holding the frame's a and tau
        ws, fused = kernel._local.fws, kernel._fused
        for _ in range(50):
            t0 = time.perf_counter()
            ws.out.fill(0.0)
            _csr_matvec(*fused.args, ws.buf, ws.out_solve)
            _csr_matvec(*fused.check_args, ws.buf, ws.out_check)
            best = min(best, time.perf_counter() - t0)
        return best
    v_rhs = np.concatenate([tau, prepared.weights * x_hat])
    rhs = np.zeros(kernel.k)
    x = np.zeros(kernel.m)
    xy = np.concatenate([x_hat, np.zeros(kernel.q)])
    out = np.zeros(kernel.m + kernel.q)
    for _ in range(50):
        t0 = time.perf_counter()
        _matvec(*kernel.rhs_op.args, v_rhs, rhs)
        phi = kernel.solve(rhs)
        _matvec(*kernel.Z.args, phi, x)
        _matvec(*kernel.check_op.args, xy, out)
        best = min(best, time.perf_counter() - t0)
    return best


def run_size(edges: int, frames: int, rounds: int, seed: int, program: str) -> dict:
    from onnverify.benchsets import generate_scene
    from onnverify.programs import (
        build_consensus,
        build_projection,
        prepare_consensus,
        prepare_projection,
    )

    prepare, build = ((prepare_projection, build_projection) if program == "projection"
                      else (prepare_consensus, build_consensus))
    scene = generate_scene("geometric", edges, seed=seed)
    m, q = scene.n_edges, scene.C.shape[0]
    w = np.asarray(scene.edge_weights, dtype=float)
    rng = np.random.default_rng(seed + 1)
    X = np.asarray(scene.x_hat)[None, :] + 0.05 * rng.standard_normal((frames, m))
    T = np.asarray(scene.tau)[None, :] + 0.01 * rng.standard_normal((frames, q))
    Xc = rng.standard_normal((CALIBRATION_FRAMES, m)) * 0.05 + np.asarray(scene.x_hat)
    Tc = rng.standard_normal((CALIBRATION_FRAMES, q)) * 0.01 + np.asarray(scene.tau)

    t0 = time.perf_counter()
    prepared = prepare(scene)
    prepare_s = time.perf_counter() - t0
    # the same program with the compiled kernels switched off (the numpy calls of the frame),
    # timed beside it: what the optional C module buys, in the same run
    from onnverify._internal.compiled import KERNELS_ENV

    old = os.environ.get(KERNELS_ENV)
    os.environ[KERNELS_ENV] = "numpy"
    try:
        prepared_numpy = prepare(scene)
    finally:
        os.environ.pop(KERNELS_ENV, None)
        if old is not None:
            os.environ[KERNELS_ENV] = old
    judge = _Judge(prepared)
    P = sp.csc_array(prepared.P)
    x_hat0, tau0 = np.asarray(scene.x_hat, dtype=float), np.asarray(scene.tau, dtype=float)

    competitors = {}
    configs = {}
    for cls, grid in ((_Piqp, PIQP_GRID), (_Osqp, OSQP_GRID)):
        c = cls(P, scene.C, w, x_hat0, tau0)
        configs[c.name] = _calibrate(c, grid, judge, Xc, Tc, 3 if m < 20000 else 1)
        competitors[c.name] = c

    first = prepared.solve(X[0], T[0])
    _cross_check(prepared, judge, first.x, first.multipliers, X[0], T[0])
    cold_scenes = [scene.with_(x_hat=X[k], tau=T[k]) for k in range(frames)]

    def run_prepared(k):
        r = prepared.solve(X[k], T[k])
        return r.accurate, _worst(r.residuals), None

    def run_prepared_numpy(k):
        r = prepared_numpy.solve(X[k], T[k])
        return r.accurate, _worst(r.residuals), None

    def make_run(c):
        def run(k):
            x, y, iters = c.frame(X[k], T[k])
            values = judge(x, y, X[k], T[k])
            return _accurate(values), _worst(values), iters
        return run

    def run_cold(k):
        r = build(cold_scenes[k]).solve()
        return r.accurate, _worst(r.residuals), None

    runs = {"prepared": run_prepared, "numpy": run_prepared_numpy,
            "piqp": make_run(competitors["piqp"]), "osqp": make_run(competitors["osqp"]),
            "cold": run_cold}
    names = list(runs)
    times = {key: [] for key in names}
    cpu = {key: [] for key in names}
    acc = {key: [] for key in names}
    worst = {key: [] for key in names}
    iters = {"piqp": [], "osqp": []}
    for rnd in range(rounds):
        order = names[rnd % len(names):] + names[: rnd % len(names)]
        for key in order:
            fn = runs[key]
            for k in range(frames):
                c0 = time.process_time()
                t0 = time.perf_counter()
                ok, wr, it = fn(k)
                times[key].append(time.perf_counter() - t0)
                cpu[key].append(time.process_time() - c0)
                acc[key].append(bool(ok))
                worst[key].append(float(wr))
                if it is not None:
                    iters[key].append(it)

    # the same frames back to back with no timer between them (a control loop's view: the
    # per-frame timers above cost each frame one process_time call, ~0.6 us, which is a few
    # percent of a 30 us frame and nothing of a 0.3 ms one); median over rounds of the mean
    block = {key: [] for key in names}
    for rnd in range(rounds):
        order = names[rnd % len(names):] + names[: rnd % len(names)]
        for key in order:
            fn = runs[key]
            c0 = time.process_time()
            for k in range(frames):
                fn(k)
            block[key].append((time.process_time() - c0) / frames)

    batch_times = []
    for _ in range(3):  # the whole batch at once, median of three (CPU time, as the frames)
        c0 = time.process_time()
        batch = prepared.solve(X, T)
        batch_times.append((time.process_time() - c0) / frames)
    floor_s = min(_floor_s(prepared, X[k], T[k]) for k in range(min(frames, 5)))
    med = {key: statistics.median(v) for key, v in times.items()}
    med_cpu = {key: statistics.median(v) for key, v in cpu.items()}
    return {
        "program": program, "edges": m, "nodes": scene.n_nodes, "constraints": q,
        "frames": frames, "rounds": rounds, "prepare_s": prepare_s,
        "median_frame_s": med, "min_frame_s": {key: min(v) for key, v in times.items()},
        "batched_frame_s": statistics.median(batch_times),
        "batch_accurate": int(batch.accurate.sum()),
        "arithmetic_floor_s": floor_s,
        "median_cpu_s": med_cpu,
        "block_cpu_s": {key: statistics.median(v) for key, v in block.items()},
        "block_cpu_ratio_vs_prepared": {
            key: statistics.median(block[key]) / statistics.median(block["prepared"])
            for key in ("numpy", "piqp", "osqp", "cold")},
        "ratio_vs_prepared": {key: med[key] / med["prepared"]
                              for key in ("numpy", "piqp", "osqp", "cold")},
        "cpu_ratio_vs_prepared": {key: med_cpu[key] / med_cpu["prepared"]
                                  for key in ("numpy", "piqp", "osqp", "cold")},
        "accurate": {key: int(sum(v)) for key, v in acc.items()},
        "judged": {key: len(v) for key, v in acc.items()},
        "worst_rel_residual": {key: float(np.nanmax(v)) if not np.all(np.isnan(v)) else float("nan")
                               for key, v in worst.items()},
        "median_iterations": {key: statistics.median(v) for key, v in iters.items()},
        "settings": configs,
        "route": prepared.route, "factorization": prepared.factorization,
        "frame_kernel": prepared._details["frame_kernel"],
        "frame_kernel_numpy": prepared_numpy._details["frame_kernel"],
    }


def table(rows: list[dict]) -> str:
    """The Markdown table of the results."""
    out = [
        "| program | edges | prepared / frame (kernel) | numpy kernels / prepared (CPU; back to back) "
        "| arithmetic floor (least) | batched / frame | PIQP update "
        "| OSQP warm | cold structured | PIQP / prepared (CPU; wall; CPU back to back) "
        "| OSQP / prepared (CPU; wall; CPU back to back) "
        "| cold / prepared (CPU) | accurate (ours, PIQP, OSQP, cold) "
        "| worst rel. residual (ours, PIQP, OSQP) | PIQP, OSQP settings (iterations) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---|",
    ]

    def ms(v: float) -> str:
        return f"{1e3 * v:,.0f} ms" if v >= 1.0 else f"{1e3 * v:.3g} ms"

    for r in rows:
        t, ra, a, wr, it, n = (r["median_cpu_s"], r["ratio_vs_prepared"], r["accurate"],
                               r["worst_rel_residual"], r["median_iterations"], r["judged"])
        rc, rb = r["cpu_ratio_vs_prepared"], r["block_cpu_ratio_vs_prepared"]
        s = r["settings"]
        out.append(
            f"| {r['program']} | {r['edges']:,} | {ms(t['prepared'])} ({r['frame_kernel']}) "
            f"| {rc['numpy']:.2f}x; {rb['numpy']:.2f}x ({r['frame_kernel_numpy']}) "
            f"| {ms(r['arithmetic_floor_s'])} "
            f"| {ms(r['batched_frame_s'])} | {ms(t['piqp'])} | {ms(t['osqp'])} | {ms(t['cold'])} "
            f"| {rc['piqp']:.1f}x; {ra['piqp']:.1f}x; {rb['piqp']:.1f}x "
            f"| {rc['osqp']:.1f}x; {ra['osqp']:.1f}x; {rb['osqp']:.1f}x "
            f"| {rc['cold']:.1f}x "
            f"| {a['prepared']}/{n['prepared']}, {a['piqp']}/{n['piqp']}, {a['osqp']}/{n['osqp']}, "
            f"{a['cold']}/{n['cold']} "
            f"| {wr['prepared']:.1e}, {wr['piqp']:.1e}, {wr['osqp']:.1e} "
            f"| eps {s['piqp']['eps']:g} ({it['piqp']:g}); eps {s['osqp']['eps']:g}, check every "
            f"{s['osqp']['check_termination']} ({it['osqp']:g}) |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    parser.add_argument("--programs", nargs="+", default=["projection", "consensus"],
                        choices=["projection", "consensus"])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=None,
                        help="rounds of back-to-back frames per contender (default 5 below "
                             "2e4 edges, else 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the raw results here")
    args = parser.parse_args(argv)
    rows = []
    for edges in args.sizes:
        for program in args.programs:
            rounds = args.rounds or (5 if edges < 20000 else 1)
            row = run_size(edges, args.frames, rounds, args.seed, program)
            rows.append(row)
            print(json.dumps(row), flush=True)
    import osqp
    import piqp

    print()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {load:.1f} at the end; single-threaded BLAS; piqp {piqp.__version__}, "
          f"osqp {osqp.__version__}; median of frames x rounds per contender; prepare time "
          "(once): " + ", ".join(f"{r['program']} {r['edges']:,}: {1e3 * r['prepare_s']:.3g} ms"
                                 for r in rows))
    print(table(rows))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
