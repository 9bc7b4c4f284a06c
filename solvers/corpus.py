"""Problems with known solutions: the conformance corpus every backend is checked against.

Each known answer is either a closed form or built by *KKT design*: pick ``x*`` and
multipliers with the wanted active set, then set ``q = -(P x* + A'y* + G'z* + z_box*)`` and
the right-hand sides so that ``(x*, y*, z*, z_box*)`` satisfies the KKT conditions exactly;
for a strictly convex problem ``x*`` is then the unique minimizer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from solvers.problem import QP
from solvers.solution import Status

__all__ = ["CorpusProblem", "conformance_corpus", "grid_cycle_qp"]


@dataclass(frozen=True, eq=False)
class CorpusProblem:
    """A QP with its known outcome.

    Attributes:
        name: short identifier.
        qp: the problem.
        expected: OPTIMAL, PRIMAL_INFEASIBLE or DUAL_INFEASIBLE.
        x: the unique minimizer (``None`` unless OPTIMAL).
        objective: the optimal cost (``None`` unless OPTIMAL).
        features: what the problem needs from a backend (capability names:
            ``"inequalities"``, ``"bounds"``, ``"equalities_with_inequalities"``,
            ``"rank_deficient_equalities"``), so a backend
            without one of them must refuse it.
        x_tol: how close ``x`` must be for an OPTIMAL solution at the default tier (looser
            for the ill-conditioned problem, whose ``x`` is sensitive to residuals).
    """

    name: str
    qp: QP
    expected: Status
    x: np.ndarray | None = None
    objective: float | None = None
    features: frozenset[str] = field(default_factory=frozenset)
    x_tol: float = 1e-4


def _features(qp: QP, extra: set[str] | None = None) -> frozenset[str]:
    out = set(extra or ())
    if qp.has_inequalities:
        out.add("inequalities")
    if qp.has_bounds:
        out.add("bounds")
    if qp.has_equalities and qp.has_inequalities:
        out.add("equalities_with_inequalities")
    return frozenset(out)


def _known(name: str, qp: QP, x: np.ndarray, extra: set[str] | None = None,
           x_tol: float = 1e-4) -> CorpusProblem:
    return CorpusProblem(name, qp, Status.OPTIMAL, np.asarray(x, float), qp.objective(x),
                         _features(qp, extra), x_tol)


def conformance_corpus(*, large_n: int = 2000) -> list[CorpusProblem]:
    """The corpus: 13 problems, one per class the issue lists (deterministic data)."""
    rng = np.random.default_rng(20261213)
    out: list[CorpusProblem] = []

    # tiny, n = 1: min x^2/2 s.t. x >= 1 -> x = 1 with z = 1 (written -x <= -1)
    qp = QP([[1.0]], [0.0], G=[[-1.0]], h=[-1.0])
    out.append(_known("tiny_n1", qp, [1.0]))

    # unconstrained: x = -P^{-1} q
    M = rng.standard_normal((5, 5))
    P = M @ M.T + np.eye(5)
    q = rng.standard_normal(5)
    out.append(_known("unconstrained", QP(P, q), np.linalg.solve(P, -q)))

    # equality only: closed form from the dense KKT system
    n, m = 6, 2
    M = rng.standard_normal((n, n))
    P = M @ M.T + 0.5 * np.eye(n)
    q = rng.standard_normal(n)
    A = rng.standard_normal((m, n))
    b = rng.standard_normal(m)
    K = np.block([[P, A.T], [A, np.zeros((m, m))]])
    out.append(_known("equality_only", QP(P, q, A, b),
                      np.linalg.solve(K, np.concatenate([-q, b]))[:n]))

    # bounds only, P = I: x = clip(-q, lb, ub)
    q = np.array([2.0, -2.0, 0.3, -0.4, 5.0, -0.1])
    lb = np.array([-1.0, -1.0, -1.0, -np.inf, 0.0, -1.0])
    ub = np.array([1.0, 1.0, np.inf, 1.0, 1.0, 1.0])
    out.append(_known("bounds_only", QP(np.eye(6), q, lb=lb, ub=ub), np.clip(-q, lb, ub)))

    # inequalities only: projection of c onto {sum x <= 1}
    c = np.array([0.9, 0.6, 0.3, 0.2])
    shift = max(0.0, (c.sum() - 1.0) / c.size)
    out.append(_known("inequalities_only",
                      QP(np.eye(4), -c, G=np.ones((1, 4)), h=[1.0]), c - shift))

    # all mixed, by KKT design: one equality, one active and one inactive inequality,
    # one active lower and one active upper bound
    n = 5
    M = rng.standard_normal((n, n))
    P = M @ M.T + np.eye(n)
    x = np.array([0.0, 1.0, 0.4, -0.3, 0.2])
    A = rng.standard_normal((1, n))
    G = np.array([[1.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 1.0]])
    h = np.array([G[0] @ x, G[1] @ x + 1.0])
    y, z = np.array([0.7]), np.array([1.3, 0.0])
    z_box = np.array([-0.8, 0.5, 0.0, 0.0, 0.0])
    q = -(P @ x + A.T @ y + G.T @ z + z_box)
    lb = np.array([0.0, -2.0, -2.0, -2.0, -2.0])
    ub = np.array([2.0, 1.0, 2.0, 2.0, 2.0])
    out.append(_known("mixed", QP(P, q, A, A @ x, G, h, lb, ub), x))

    # degenerate vertex: min ||x - (2,2)||^2/2 on x0 <= 1, x1 <= 1, x0 + x1 <= 2; three
    # constraints active at x = (1, 1) in dimension 2, multipliers not unique
    out.append(_known("degenerate_vertex",
                      QP(np.eye(2), [-2.0, -2.0], G=[[1, 0], [0, 1], [1, 1]], h=[1, 1, 2]),
                      [1.0, 1.0]))

    # redundant equality rows: the third row is the sum of the first two (b consistent)
    n = 5
    M = rng.standard_normal((n, n))
    P = M @ M.T + np.eye(n)
    q = rng.standard_normal(n)
    A2 = rng.standard_normal((2, n))
    b2 = rng.standard_normal(2)
    K = np.block([[P, A2.T], [A2, np.zeros((2, 2))]])
    x = np.linalg.solve(K, np.concatenate([-q, b2]))[:n]
    A3 = np.vstack([A2, A2.sum(axis=0)])
    out.append(_known("redundant_equalities", QP(P, q, A3, np.append(b2, b2.sum())), x,
                      extra={"rank_deficient_equalities"}))

    # primal infeasible: x0 + x1 = 3 with 0 <= x <= 1
    qp = QP(np.eye(2), [0.0, 0.0], A=[[1.0, 1.0]], b=[3.0], lb=[0.0, 0.0], ub=[1.0, 1.0])
    out.append(CorpusProblem("primal_infeasible", qp, Status.PRIMAL_INFEASIBLE,
                             features=_features(qp)))

    # dual infeasible: min -x0 + x1^2/2 s.t. x1 <= 1 (x0 free, the cost is unbounded below)
    qp = QP(np.diag([0.0, 1.0]), [-1.0, 0.0], G=[[0.0, 1.0]], h=[1.0])
    out.append(CorpusProblem("dual_infeasible", qp, Status.DUAL_INFEASIBLE,
                             features=_features(qp)))

    # ill-conditioned: eigenvalues of P from 1 to 1e-7, one equality (cond(K) ~ 1e7)
    n = 8
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    P = Q @ np.diag(np.logspace(0, -7, n)) @ Q.T
    P = (P + P.T) / 2
    q = Q @ rng.standard_normal(n) * np.logspace(0, -7, n)
    A = np.ones((1, n))
    K = np.block([[P, A.T], [A, np.zeros((1, 1))]])
    x = np.linalg.solve(K, np.concatenate([-q, [1.0]]))[:n]
    out.append(_known("ill_conditioned", QP(P, q, A, [1.0]), x, x_tol=1e-1))

    # sparse, n = large_n: tridiagonal P (a 1-D Laplacian plus I), 10 sparse equality rows
    n, m = large_n, 10
    main = np.full(n, 3.0)
    off = np.full(n - 1, -1.0)
    P = sp.diags([off, main, off], [-1, 0, 1], format="csc")
    A = sp.random(m, n, density=5.0 / n, random_state=7, format="csc") + sp.eye(m, n, format="csc")
    x = rng.standard_normal(n)
    y = rng.standard_normal(m)
    q = -(P @ x + A.T @ y)
    out.append(_known("sparse_large", QP(P, q, A, A @ x), x))

    # a second equality-only problem where P is only PSD but PD on null(A)
    P = np.diag([1.0, 1.0, 0.0])
    A = np.array([[0.0, 0.0, 1.0]])
    out.append(_known("psd_pd_on_nullspace", QP(P, [1.0, -1.0, 0.0], A, [2.0]),
                      [-1.0, 1.0, 2.0]))
    return out


def grid_cycle_qp(n: int, *, n_eq: int | None = None, seed: int = 0,
                  bounds: float | None = None) -> QP:
    """A scene-like sparse equality-constrained QP (the benchmark family).

    ``P = B'B + 0.1 I`` with ``B`` the incidence matrix of a ``w x ceil(n / w)`` grid graph
    (``w = ceil(sqrt n)``), so ``P`` is a graph Laplacian plus a ridge, as in the ONN
    consensus programs; each of the ``n_eq`` (default ``n // 7``) equality rows is a cycle
    constraint ``x_a + x_b - x_c - x_d = b_k`` around a distinct grid face, as ``C x = tau``.
    ``q`` and ``b`` are standard normal. With ``bounds`` the variables are also boxed in
    ``[-bounds, bounds]``.
    """
    rng = np.random.default_rng(seed)
    m = n // 7 if n_eq is None else n_eq
    w = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    col = idx % w
    right = idx[(col < w - 1) & (idx + 1 < n)]
    down = idx[idx + w < n]
    src = np.concatenate([right, down])
    dst = np.concatenate([right + 1, down + w])
    e = np.arange(src.size)
    signs = np.r_[np.ones(src.size), -np.ones(src.size)]
    B = sp.csc_matrix((signs, (np.r_[e, e], np.r_[src, dst])), shape=(src.size, n))
    P = (B.T @ B + 0.1 * sp.eye(n)).tocsc()
    faces = idx[(col < w - 1) & (idx + w + 1 < n)]
    if m > faces.size:
        raise ValueError(f"n_eq={m}: the grid for n={n} has only {faces.size} faces")
    pick = rng.choice(faces, size=m, replace=False)
    rows = np.repeat(np.arange(m), 4)
    cols = np.stack([pick, pick + 1, pick + w + 1, pick + w], axis=1).ravel()
    A = sp.csc_matrix((np.tile([1.0, 1.0, -1.0, -1.0], m), (rows, cols)), shape=(m, n))
    lb = ub = None
    if bounds is not None:
        lb, ub = np.full(n, -bounds), np.full(n, bounds)
    return QP(P, rng.standard_normal(n), A if m else None, rng.standard_normal(m) if m else None,
              lb=lb, ub=ub)
