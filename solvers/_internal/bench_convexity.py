"""What the convexity check of ``solvers.QP`` costs: ``python -m solvers._internal.bench_convexity``.

Times ``QP(P, q)`` (median of 7) on dense and sparse matrices at n = 200, 2000, 20000 and
prints the route taken. Run it with ``OPENBLAS_NUM_THREADS=1`` on a quiet machine; to compare
with an older ``solvers``, put that tree first on ``PYTHONPATH``.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp


def _median_ms(fn, repeat: int = 7) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3


def _grid_laplacian(n: int) -> sp.csc_matrix:
    k = int(round(np.sqrt(n)))
    T = sp.diags([-np.ones(k - 1), 2 * np.ones(k), -np.ones(k - 1)], [-1, 0, 1])
    return sp.kronsum(T, T, format="csc")


def cases() -> dict[str, object]:
    rng = np.random.default_rng(0)
    out: dict[str, object] = {}
    M = rng.standard_normal((200, 200))
    out["dense M M'/n, n=200"] = M @ M.T / 200
    for n in (200, 2000, 20000):
        L = _grid_laplacian(n)
        m = L.shape[0]
        out[f"grid Laplacian, n={m}"] = L
        out[f"biharmonic L^2, n={m}"] = (L @ L).tocsc()
        out[f"grid Laplacian - 0.9 lambda_min I, n={m}"] = (
            L - 0.9 * 2 * (2 - 2 * np.cos(np.pi / (np.sqrt(m) + 1))) * sp.eye(m)).tocsc()
        B = sp.random(n, n, density=3 / n, random_state=1, format="csc")
        out[f"B'B + 1e-3 I (random B), n={n}"] = (B.T @ B + 1e-3 * sp.eye(n)).tocsc()
    return out


def main() -> None:
    import solvers
    from solvers import QP

    print(f"solvers from {solvers.__file__}")
    for name, P in cases().items():
        n = P.shape[0]
        q = np.ones(n)
        qp = QP(P, q)
        convexity = getattr(qp, "convexity", None)
        route = "-" if convexity is None else (
            f"{convexity.method}{'' if convexity.certified else ' (not certified)'}")
        print(f"{name:44s} QP() {_median_ms(lambda: QP(P, q)):9.2f} ms   {route}")


if __name__ == "__main__":
    main()
