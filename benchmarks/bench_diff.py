"""Benchmark of the differentiable CPL layer (issue 16): backward against forward, and cvxpylayers.

Measures, in one process and one run (so ratios compare like with like), on random geometric
scene graphs (``bench_programs.geometric_scene``, mean degree 10, ``C`` the fundamental cycles):

* ``onnverify.diff.projection``: the forward solve ``layer.forward(x_hat, w, tau)`` (one
  factorization of the structured system, one solve, KKT residuals recomputed), the backward
  pass ``state.vjp(g)`` on that state (one more solve with the same factor) and ``state.jvp``;
  goal: backward <= 1.5x forward.
* The adapters around it: ``torch`` forward + ``backward()`` and ``jax.grad`` (jitted; JAX's
  backward re-runs the forward solve, see :mod:`onnverify.layers.jax`) against the bare core's
  forward + vjp.
* cvxpylayers (``cvxpylayers.torch.CvxpyLayer``, SCS + diffcp) on the same CPL as a DPP problem in
  ``s = sqrt(w)``, ``v = s x_hat``: forward + backward against ours (goal >= 10x), with the
  largest difference of the gradients (cvxpylayers is accurate only to its solver's tolerance).
  Its one-off canonicalization (building the layer) is reported apart and not in the ratio.

Run:  python benchmarks/bench_diff.py --sizes 1000 10000 100000 --cvxpylayers-sizes 1000 10000
Times are medians over ``--repeats`` runs (wall clock, seconds); cvxpylayers runs ``--cvx-repeats``.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import onnverify.diff as od  # noqa: E402
from bench_programs import geometric_scene  # noqa: E402
from bench_programs import median_time as _median_time  # noqa: E402


def median_time(fn, repeats: int):
    """Median wall time of ``fn`` after one untimed warm-up call (first-call costs excluded)."""
    fn()
    return _median_time(fn, repeats)


def bench_core(scene, repeats: int) -> dict:
    layer = od.projection(scene)
    xh, w, t = scene.x_hat, scene.edge_weights, scene.tau
    g = np.random.default_rng(1).normal(size=scene.n_edges)
    t_fwd, state = median_time(lambda: layer.forward(xh, w, t), repeats)
    t_bwd, _ = median_time(lambda: state.vjp(g), repeats)
    t_jvp, _ = median_time(lambda: state.jvp(g, None, None), repeats)
    t_stateless, _ = median_time(lambda: layer.vjp(xh, w, t, g), repeats)
    return {"forward": t_fwd, "vjp": t_bwd, "jvp": t_jvp, "forward+vjp": t_stateless}


def bench_torch(scene, repeats: int) -> float | None:
    try:
        import torch

        from onnverify.layers.torch import Projection
    except ImportError:
        return None
    P = Projection(scene)
    g = torch.from_numpy(np.random.default_rng(1).normal(size=scene.n_edges))
    xh, t = torch.tensor(scene.x_hat), torch.tensor(scene.tau)

    def run():
        w = torch.tensor(scene.edge_weights, requires_grad=True)
        (P(xh, w, t) @ g).backward()
        return w.grad

    return median_time(run, repeats)[0]


def bench_jax(scene, repeats: int) -> float | None:
    try:
        import jax
        import jax.numpy as jnp

        from onnverify.layers.jax import projection
    except ImportError:
        return None
    f = projection(scene)
    g = jnp.asarray(np.random.default_rng(1).normal(size=scene.n_edges))
    grad = jax.jit(jax.grad(lambda w, a, c: f(a, w, c) @ g))
    args = (jnp.asarray(scene.edge_weights), jnp.asarray(scene.x_hat), jnp.asarray(scene.tau))
    grad(*args).block_until_ready()  # compile outside the timing
    return median_time(lambda: grad(*args).block_until_ready(), repeats)[0]


def bench_cvxpylayers(scene, repeats: int, eps: float) -> dict | None:
    try:
        import cvxpy as cp
        import torch
        from cvxpylayers.torch import CvxpyLayer
    except ImportError as err:
        return {"error": f"not importable: {err}"}
    m, q = scene.n_edges, scene.n_constraints
    t0 = time.perf_counter()
    x = cp.Variable(m)
    s, v, tau = cp.Parameter(m, pos=True), cp.Parameter(m), cp.Parameter(q)
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(cp.multiply(s, x) - v)), [scene.C @ x == tau])
    layer = CvxpyLayer(prob, parameters=[s, v, tau], variables=[x])
    t_build = time.perf_counter() - t0
    g = np.random.default_rng(1).normal(size=m)
    sw = np.sqrt(scene.edge_weights)

    def run():
        s_ = torch.tensor(sw, requires_grad=True)
        v_ = torch.tensor(sw * scene.x_hat, requires_grad=True)
        t_ = torch.tensor(scene.tau, requires_grad=True)
        (sol,) = layer(s_, v_, t_, solver_args={"eps": eps, "max_iters": 100_000})
        (sol @ torch.from_numpy(g)).backward()
        return s_.grad.numpy(), v_.grad.numpy(), t_.grad.numpy()

    t_run, theirs = _median_time(run, repeats)  # no warm-up: each run is seconds
    # ours in the same variables: w = s^2, x_hat = v/s
    gx, gw, gt = od.projection(scene).vjp(scene.x_hat, scene.edge_weights, scene.tau, g)
    ours = (gx * (-scene.x_hat / sw) + gw * 2 * sw, gx / sw, gt)
    diff = max(float(np.abs(a - b).max() / (1 + np.abs(a).max())) for a, b in zip(ours, theirs))
    return {"build": t_build, "forward+backward": t_run, "grad_rel_diff": diff}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    parser.add_argument("--cvxpylayers-sizes", type=int, nargs="*", default=[1000, 10000])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cvx-repeats", type=int, default=1)
    parser.add_argument("--cvx-eps", type=float, default=1e-8)
    args = parser.parse_args(argv)
    sys.stdout.reconfigure(line_buffering=True)  # each row as it is measured (cvxpylayers runs minutes)

    print("CPL layer (onnverify.diff.projection): medians in seconds; ratios against our forward solve")
    print(f"{'edges':>8} {'forward':>10} {'vjp':>10} {'vjp/fwd':>8} {'jvp/fwd':>8} {'(fwd+vjp)/fwd':>14} "
          f"{'torch/core':>11} {'jax/core':>9}")
    for size in args.sizes:
        scene = geometric_scene(size, seed=0)
        c = bench_core(scene, args.repeats)
        tt, tj = bench_torch(scene, args.repeats), bench_jax(scene, args.repeats)
        core_pair = c["forward"] + c["vjp"]
        fmt = lambda v: "n/a" if v is None else f"{v / core_pair:.2f}"  # noqa: E731
        print(f"{scene.n_edges:>8} {c['forward']:>10.4g} {c['vjp']:>10.4g} {c['vjp'] / c['forward']:>8.2f} "
              f"{c['jvp'] / c['forward']:>8.2f} {c['forward+vjp'] / c['forward']:>14.2f} {fmt(tt):>11} {fmt(tj):>9}")
    if args.cvxpylayers_sizes:
        print("\ncvxpylayers (torch, SCS + diffcp) against ours, forward + backward, same CPL, same run")
        print(f"{'edges':>8} {'ours':>10} {'cvxpylayers':>12} {'speedup':>8} {'build':>8} {'grad rel diff':>14}")
    for size in args.cvxpylayers_sizes:
        scene = geometric_scene(size, seed=0)
        c = bench_core(scene, args.repeats)
        r = bench_cvxpylayers(scene, args.cvx_repeats, args.cvx_eps)
        if r is None or "error" in r:
            print(f"{scene.n_edges:>8} cvxpylayers {r['error'] if r else 'unavailable'}")
            continue
        ours = c["forward"] + c["vjp"]
        print(f"{scene.n_edges:>8} {ours:>10.4g} {r['forward+backward']:>12.4g} {r['forward+backward'] / ours:>8.1f} "
              f"{r['build']:>8.3g} {r['grad_rel_diff']:>14.2e}")


if __name__ == "__main__":
    main()
