"""Hypothesis strategies for random quadratic programs (:class:`solvers.QP`).

Every strategy builds its data from a drawn seed and drawn sizes, so examples shrink
towards small problems. Feasible problems with a known minimizer are built by KKT design:
pick ``x*``, an active set and multipliers of the right sign, then choose ``q`` and the
right-hand sides so that the KKT conditions hold exactly; with ``P`` positive definite
``x*`` is the unique minimizer.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from solvers.problem import QP

__all__ = ["equality_constrained_qps", "feasible_mixed_qps", "strongly_convex_qps"]


def _pd_matrix(rng: np.random.Generator, n: int, cond: float) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    eig = np.logspace(0.0, -np.log10(cond), n) if n > 1 else np.ones(1)
    P = Q @ np.diag(eig) @ Q.T
    return (P + P.T) / 2


@st.composite
def strongly_convex_qps(draw, *, min_n: int = 1, max_n: int = 8, max_cond: float = 1e3) -> QP:
    """Unconstrained strongly convex QPs ``min 1/2 x'Px + q'x`` with ``cond(P) <= max_cond``.

    ``min_n``/``max_n`` bound the number of variables ``n``; ``max_cond`` bounds the spectral
    condition number of ``P`` (eigenvalues spread log-uniformly in ``[1, cond]``).
    """
    n = draw(st.integers(min_n, max_n))
    seed = draw(st.integers(0, 2**32 - 1))
    cond = draw(st.floats(1.0, max_cond))
    rng = np.random.default_rng(seed)
    return QP(_pd_matrix(rng, n, cond), rng.standard_normal(n))


@st.composite
def equality_constrained_qps(draw, *, min_n: int = 1, max_n: int = 8,
                             max_cond: float = 1e3) -> QP:
    """``min 1/2 x'Px + q'x  s.t.  Ax = b`` with ``P`` PD and ``A`` of full row rank
    (``0 <= m < n`` rows, generic Gaussian entries).

    ``min_n``/``max_n`` bound the number of variables ``n``; ``max_cond`` bounds the condition
    number of ``P``.
    """
    n = draw(st.integers(max(min_n, 1), max_n))
    m = draw(st.integers(0, n - 1))
    seed = draw(st.integers(0, 2**32 - 1))
    cond = draw(st.floats(1.0, max_cond))
    rng = np.random.default_rng(seed)
    P = _pd_matrix(rng, n, cond)
    q = rng.standard_normal(n)
    if m == 0:
        return QP(P, q)
    return QP(P, q, rng.standard_normal((m, n)), rng.standard_normal(m))


@st.composite
def feasible_mixed_qps(draw, *, min_n: int = 1, max_n: int = 8, max_cond: float = 1e2,
                       with_solution: bool = False):
    """Feasible strictly convex QPs with equalities, inequalities and bounds, by KKT design.

    Returns a :class:`solvers.QP`, or ``(qp, x_star)`` with ``with_solution=True``. Active
    constraints carry multipliers in ``[0.1, 2]`` (strict complementarity), inactive ones
    have slack in ``[0.1, 2]``, so ``x_star`` is well separated from degeneracy.
    ``min_n``/``max_n`` bound the number of variables; ``max_cond`` bounds the condition
    number of ``P``.
    """
    n = draw(st.integers(max(min_n, 1), max_n))
    m = draw(st.integers(0, max(0, n - 1)))
    p = draw(st.integers(0, 4))
    seed = draw(st.integers(0, 2**32 - 1))
    cond = draw(st.floats(1.0, max_cond))
    rng = np.random.default_rng(seed)
    P = _pd_matrix(rng, n, cond)
    x = rng.standard_normal(n)
    A = rng.standard_normal((m, n))
    y = rng.standard_normal(m)
    G = rng.standard_normal((p, n))
    g_active = rng.random(p) < 0.5
    z = np.where(g_active, rng.uniform(0.1, 2.0, p), 0.0)
    h = G @ x + np.where(g_active, 0.0, rng.uniform(0.1, 2.0, p))
    # bounds: per variable one of none / lower active / upper active / inactive box
    kind = rng.integers(0, 4, n)
    lb = np.where(kind == 1, x, np.where(kind == 3, x - rng.uniform(0.1, 2.0, n), -np.inf))
    ub = np.where(kind == 2, x, np.where(kind == 3, x + rng.uniform(0.1, 2.0, n), np.inf))
    z_box = np.where(kind == 1, -rng.uniform(0.1, 2.0, n),
                     np.where(kind == 2, rng.uniform(0.1, 2.0, n), 0.0))
    q = -(P @ x + A.T @ y + G.T @ z + z_box)
    qp = QP(P, q, A if m else None, A @ x if m else None, G if p else None,
            h if p else None, lb, ub)
    return (qp, x) if with_solution else qp
