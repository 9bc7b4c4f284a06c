"""Benchmark of onnverify.ortsf: exact loop analysis, phase-margin maps, the integrated loop.

Run from the repository root::

    python benchmarks/bench_ortsf.py            # full (about 1-2 minutes on 2 cores)
    python benchmarks/bench_ortsf.py --quick    # smaller sizes

Each timing is reported with a reference measured in the same run:
``analyze_loop`` against python-control's ``stability_margins`` (which does less: no exact
delay, one crossover), the integrated loop against one ``solve(build_projection(scene))``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import control as ct  # noqa: E402
import networkx as nx  # noqa: E402
import numpy as np  # noqa: E402

from onnverify.ortsf import LoopDesign, analyze_loop  # noqa: E402
from onnverify.ortsf.analysis import closed_loop_poles  # noqa: E402


def random_designs(n: int, seed: int = 0) -> list[LoopDesign]:
    rng = np.random.default_rng(seed)
    out: list[LoopDesign] = []
    while len(out) < n:
        order = int(rng.integers(1, 6))
        den = np.ones(1)
        for _ in range(order):
            den = np.polymul(den, [1.0, rng.uniform(0.2, 10.0)])
        if rng.random() < 0.5:
            den = np.polymul(den, [1.0, 0.0])
        plant = ct.tf([float(den[-1]) if den[-1] else 1.0], den)
        kp, td = rng.uniform(0.3, 3.0), rng.uniform(0.05, 1.0)
        ctrl = ct.tf([kp * td, kp], [td / 10, 1.0])
        d = LoopDesign(plant, ctrl, delay_s=float(rng.uniform(0.0, 0.2)))
        if d.order <= 6 and np.all(closed_loop_poles(d).real < -1e-6):
            out.append(d)
    return out


def bench_analysis(n: int) -> None:
    designs = random_designs(n)
    fresh = [LoopDesign.from_dict(d.to_dict()) for d in designs]  # no cached core
    t_ours, t_ref = [], []
    for d in fresh:
        t0 = time.perf_counter()
        analyze_loop(d)
        t_ours.append(time.perf_counter() - t0)
        sys_ = d.open_loop()
        t0 = time.perf_counter()
        ct.stability_margins(sys_)
        t_ref.append(time.perf_counter() - t0)
    med, ref = statistics.median(t_ours), statistics.median(t_ref)
    print(f"analyze_loop (order <= 6, {n} designs): median {med * 1e3:.2f} ms, p90 {np.percentile(t_ours, 90) * 1e3:.2f} ms; "
          f"control.stability_margins median {ref * 1e3:.2f} ms (ratio {med / ref:.2f})")


def bench_map(size: int, workers: int) -> None:
    from onnverify.ortsf.maps import phase_margin_map

    d = LoopDesign.from_file("examples/designs/servo_delay.json")
    delays = np.linspace(0.0, 0.12, size)
    values = np.linspace(4.0, 30.0, size)
    for method in ("direct", "ortsf"):
        t0 = time.perf_counter()
        m = phase_margin_map(d, delays_s=delays, values=values, method=method, max_workers=workers)
        el = time.perf_counter() - t0
        print(f"phase_margin_map {method} {size}x{size} on {workers} worker(s): {el:.1f} s "
              f"({el / size / size * 1e3:.2f} ms per cell), safe cells {int(m.safe.sum())}/{m.safe.size}")
    t0 = time.perf_counter()
    m = phase_margin_map(d, delays_s=delays[: max(2, size // 10)], values=values[: max(2, size // 10)], method="smith", max_workers=workers)
    el = time.perf_counter() - t0
    print(f"phase_margin_map smith {m.stable.shape[0]}x{m.stable.shape[1]}: {el:.1f} s ({el / m.stable.size * 1e3:.1f} ms per cell, numerical)")


def bench_integrated(frames: int) -> None:
    from onnverify.ortsf.integrated import IntegratedLoop, run_integrated
    from onnverify.programs import build_projection, solve
    from onnverify.scene import Scene

    g = nx.connected_watts_strogatz_graph(50, 4, 0.3, seed=1)
    rng = np.random.default_rng(0)
    for u in g:
        g.nodes[u]["state"] = rng.normal(size=4)
    for e in g.edges:
        g.edges[e]["signal"] = float(rng.normal())
    scene = Scene.from_networkx(g)
    scenes = [scene.replace_states(scene.states + 0.001 * k).replace_signal(scene.x_hat + 0.001 * k) for k in range(frames)]
    design = LoopDesign.from_file("examples/designs/servo_delay.json")
    run = run_integrated(IntegratedLoop(design, 0.01), scenes)
    ref = []
    for s in scenes[:20]:
        t0 = time.perf_counter()
        solve(build_projection(s), backend="structured")
        ref.append(time.perf_counter() - t0)
    med = run.latency_median_s
    print(f"integrated loop, 50-node scene ({scene.n_edges} edges), {frames} frames: median {med * 1e3:.3f} ms, "
          f"p99 {run.latency_p99_s * 1e3:.3f} ms per frame (first frame builds the program: "
          f"{run.latency_s[0] * 1e3:.1f} ms); one build_projection+solve(structured) per frame: "
          f"{statistics.median(ref) * 1e3:.2f} ms (ratio {med / statistics.median(ref):.3f}); "
          f"max ||Cx - tau|| {run.max_constraint_residual:.1e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    bench_analysis(50 if args.quick else 300)
    bench_map(30 if args.quick else 100, args.workers)
    bench_integrated(200 if args.quick else 2000)


if __name__ == "__main__":
    main()
