"""Learn CPL edge weights so that the projection of noisy observations matches the ground truth.

A scene sequence on one graph (:class:`onnverify.SceneSequence`): the true edge signal ``x_k``
moves smoothly in time and satisfies the cycle constraints ``C x_k = tau_k``; each edge's sensor
adds noise of its own level ``sigma_e`` (a few edges are much noisier). The CPL layer
``x = argmin 1/2 ||x - x_hat||_W^2 s.t. C x = tau`` removes the part of the noise that breaks
the constraints; *how* it spreads the correction depends on ``W``. We learn ``w = exp(theta)`` by
gradient descent on the mean squared error to the truth over the training frames, the gradient
coming from the layer's exact derivative (one factorization per step for the whole batch of
frames: the weights are shared). The best linear unbiased weights are ``1/sigma_e^2``; the learned
weights approach them (up to scale, which CPL ignores), and the test error falls.

Run: python examples/learn_edge_weights.py [--framework torch|jax] [--steps 100] [--out curve.png]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import onnverify as ov
import onnverify.diff as od


def make_sequence(*, n_nodes: int = 12, n_chords: int = 10, n_frames: int = 40, seed: int = 0):
    """A scene sequence on one graph, the true signals and the per-edge noise levels."""
    rng = np.random.default_rng(seed)
    edges = [(i, i + 1) for i in range(n_nodes - 1)]
    while len(edges) < n_nodes - 1 + n_chords:
        i, j = sorted(rng.choice(n_nodes, 2, replace=False).tolist())
        if (i, j) not in edges:
            edges.append((i, j))
    m = len(edges)
    ids = tuple(f"n{i}" for i in range(n_nodes))
    base = ov.Scene(node_ids=ids, edges=np.array(edges))
    sigma = np.where(rng.random(m) < 0.3, 1.0, 0.1)  # 30% of the sensors are ten times noisier
    times = np.arange(n_frames) * 0.1
    phase, freq = rng.uniform(0, 2 * np.pi, m), rng.uniform(0.2, 1.0, m)
    truth = np.sin(2 * np.pi * freq * times[:, None] + phase)  # (K, m), smooth in time
    observed = truth + sigma * rng.normal(size=truth.shape)
    scenes = [base.with_(x_hat=observed[k]).replace_tau(base.C @ truth[k]) for k in range(n_frames)]
    return ov.SceneSequence(scenes=tuple(scenes), times_s=tuple(times)), truth, sigma


def _train_torch(scene, X, T, truth, split: int, steps: int, lr: float):
    import torch

    from onnverify.layers.torch import Projection

    layer = Projection(scene)
    theta = torch.zeros(scene.n_edges, dtype=torch.float64, requires_grad=True)
    X, T, truth = (torch.from_numpy(a) for a in (X, T, truth))
    opt = torch.optim.Adam([theta], lr=lr)
    train, test = [], []
    for _ in range(steps):
        opt.zero_grad()
        loss = torch.mean((layer(X[:split], torch.exp(theta), T[:split]) - truth[:split]) ** 2)
        loss.backward()
        opt.step()
        train.append(loss.item())
        with torch.no_grad():
            test.append(float(torch.mean((layer(X[split:], torch.exp(theta), T[split:]) - truth[split:]) ** 2)))
    return np.exp(theta.detach().numpy()), train, test


def _train_jax(scene, X, T, truth, split: int, steps: int, lr: float):
    import jax
    import jax.numpy as jnp

    from onnverify.layers.jax import projection

    f = projection(scene)

    def loss(theta, x, t, y):
        return jnp.mean((f(x, jnp.exp(theta), t) - y) ** 2)

    value_grad = jax.jit(jax.value_and_grad(loss))
    test_loss = jax.jit(loss)
    theta = jnp.zeros(scene.n_edges)
    m, v = jnp.zeros_like(theta), jnp.zeros_like(theta)
    train, test = [], []
    for k in range(1, steps + 1):  # Adam, written out (no optimizer library needed)
        val, g = value_grad(theta, X[:split], T[:split], truth[:split])
        m, v = 0.9 * m + 0.1 * g, 0.999 * v + 0.001 * g * g
        theta = theta - lr * (m / (1 - 0.9**k)) / (jnp.sqrt(v / (1 - 0.999**k)) + 1e-8)
        train.append(float(val))
        test.append(float(test_loss(theta, X[split:], T[split:], truth[split:])))
    return np.exp(np.asarray(theta)), train, test


def run(*, framework: str = "torch", steps: int = 100, lr: float = 0.1, n_frames: int = 40, seed: int = 0,
        out: str | Path | None = "learn_edge_weights.png") -> dict:
    """Train and return the curves, the learned weights and the reference errors."""
    seq, truth, sigma = make_sequence(n_frames=n_frames, seed=seed)
    scene = seq.scenes[0]
    X = np.stack([s.x_hat for s in seq.scenes])
    T = np.stack([s.tau for s in seq.scenes])
    split = (3 * n_frames) // 4
    t0 = time.perf_counter()
    trainer = {"torch": _train_torch, "jax": _train_jax}[framework]
    w, train, test = trainer(scene, X, T, truth, split, steps, lr)
    elapsed = time.perf_counter() - t0
    layer = od.projection(scene)  # the numpy core, to score the weights

    def mse(weights):
        return float(np.mean((layer.forward(X[split:], weights, T[split:]).x - truth[split:]) ** 2))

    result = {
        "train_loss": train, "test_loss": test, "weights": w / np.exp(np.mean(np.log(w))),
        "sigma": sigma, "test_mse_unit_weights": mse(np.ones(scene.n_edges)),
        "test_mse_learned": mse(w), "test_mse_inverse_variance": mse(1.0 / sigma**2),
        "test_mse_raw": float(np.mean((X[split:] - truth[split:]) ** 2)), "seconds": elapsed,
    }
    if out is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
        a.semilogy(train, label="train")
        a.semilogy(test, label="test")
        a.axhline(result["test_mse_inverse_variance"], ls="--", c="k", label="test, W = 1/sigma^2")
        a.set_xlabel("step")
        a.set_ylabel("mean squared error to the truth")
        a.legend()
        a.set_title(f"CPL edge weights learned with {framework}")
        b.loglog(1.0 / sigma**2 / np.exp(np.mean(np.log(1.0 / sigma**2))), result["weights"], "o")
        b.set_xlabel("1/sigma^2 (normalized)")
        b.set_ylabel("learned weight (normalized)")
        fig.tight_layout()
        fig.savefig(out, dpi=110)
        plt.close(fig)
        result["figure"] = str(out)
    return result


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--framework", choices=("torch", "jax"), default="torch")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--lr", type=float, default=0.1)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--out", default="learn_edge_weights.png")
    args = parser.parse_args(argv)
    r = run(framework=args.framework, steps=args.steps, lr=args.lr, n_frames=args.frames, out=args.out)
    print(f"train loss {r['train_loss'][0]:.4g} -> {r['train_loss'][-1]:.4g} in {args.steps} steps ({r['seconds']:.1f} s)")
    print(f"test MSE: raw observations {r['test_mse_raw']:.4g}, CPL with W = I {r['test_mse_unit_weights']:.4g}, "
          f"learned W {r['test_mse_learned']:.4g}, W = 1/sigma^2 {r['test_mse_inverse_variance']:.4g}")
    noisy = r["sigma"] > 0.5
    print(f"mean learned weight: noisy sensors {r['weights'][noisy].mean():.3g}, precise sensors {r['weights'][~noisy].mean():.3g}")
    if "figure" in r:
        print("loss curve:", r["figure"])
    return r


if __name__ == "__main__":
    main()
