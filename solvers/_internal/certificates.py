"""Checks of infeasibility certificates, so an infeasibility claim is not taken on trust.

Primal infeasibility (Farkas): multipliers ``(y, z, z_box)`` with ``z >= 0``, ``z_box``
sign-compatible with the finite bounds, ``A'y + G'z + z_box = 0`` and
``b'y + h'z + ub'z_u - lb'z_l < 0`` prove that no ``x`` satisfies the constraints.

Dual infeasibility (unboundedness): a direction ``d`` with ``P d = 0``, ``A d = 0``,
``G d <= 0`` (rows with finite ``h``), ``d >= 0`` where ``lb`` is finite, ``d <= 0`` where
``ub`` is finite, and ``q'd < 0`` proves the cost is unbounded below along ``d`` (given a
feasible point, which the backend's claim implies and which is not re-checked here).

Both are checked after normalizing the certificate to unit infinity norm, with the tests
relative to the data scale; the cost decrease must clearly dominate the equality error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from solvers.problem import QP
from solvers._internal.linalg import dot

__all__ = [
    "find_dual_infeasibility_certificate",
    "find_primal_infeasibility_certificate",
    "is_dual_infeasibility_certificate",
    "is_primal_infeasibility_certificate",
    "judge_infeasibility",
]

CERTIFICATE_TOL = 1e-6


def _inf(v: np.ndarray) -> float:
    return float(np.max(np.abs(v), initial=0.0))


def _mat_scale(M) -> float:
    return float(np.max(np.abs(M.data), initial=0.0))


def is_primal_infeasibility_certificate(
    qp: QP, y: np.ndarray, z: np.ndarray, z_box: np.ndarray, *, tol: float = CERTIFICATE_TOL
) -> bool:
    """Whether ``(y, z, z_box)`` proves ``{Ax = b, Gx <= h, lb <= x <= ub}`` empty."""
    norm = max(_inf(y), _inf(z), _inf(z_box))
    if not np.isfinite(norm) or norm == 0.0:
        return False
    y, z, z_box = y / norm, z / norm, z_box / norm
    h_fin, lb_fin, ub_fin = np.isfinite(qp.h), np.isfinite(qp.lb), np.isfinite(qp.ub)
    z_u, z_l = np.maximum(z_box, 0.0), np.maximum(-z_box, 0.0)
    sign_violation = max(_inf(np.minimum(z, 0.0)), _inf(z[~h_fin]), _inf(z_u[~ub_fin]),
                         _inf(z_l[~lb_fin]))
    scale = max(1.0, _mat_scale(qp.A), _mat_scale(qp.G))
    combo = _inf(qp.A.T @ y + qp.G.T @ z + z_box)
    support = (dot(qp.b, y) + dot(qp.h[h_fin], z[h_fin]) + dot(qp.ub[ub_fin], z_u[ub_fin])
               - dot(qp.lb[lb_fin], z_l[lb_fin]))
    return bool(sign_violation <= tol and combo <= tol * scale and support < -10 * tol * scale)


def is_dual_infeasibility_certificate(qp: QP, d: np.ndarray, *,
                                      tol: float = CERTIFICATE_TOL) -> bool:
    """Whether direction ``d`` proves the cost unbounded below on the feasible set."""
    if np.any(np.isinf(d)):
        # A backend that ran off to infinity: its direction is that of the infinite entries.
        d = np.where(np.isinf(d), np.sign(d), 0.0)
    norm = _inf(d)
    if not np.isfinite(norm) or norm == 0.0:
        return False
    d = d / norm
    h_fin, lb_fin, ub_fin = np.isfinite(qp.h), np.isfinite(qp.lb), np.isfinite(qp.ub)
    p_scale = max(1.0, _mat_scale(qp.P))
    c_scale = max(1.0, _mat_scale(qp.A), _mat_scale(qp.G))
    q_scale = max(1.0, _inf(qp.q))
    curvature = _inf(qp.P @ d)
    eq = _inf(qp.A @ d)
    ineq = _inf(np.maximum((qp.G @ d)[h_fin], 0.0))
    box = max(_inf(np.minimum(d[lb_fin], 0.0)), _inf(np.maximum(d[ub_fin], 0.0)))
    descent = dot(qp.q, d)
    return bool(curvature <= tol * p_scale and max(eq, ineq, box) <= tol * c_scale
                and descent < -10 * tol * q_scale)


def find_dual_infeasibility_certificate(qp: QP) -> np.ndarray | None:
    """A direction ``d`` (``||d||_inf <= 1``) with ``Pd = 0, Ad = 0, Gd <= 0`` and the bound
    signs that minimizes ``q'd``, by an LP (HiGHS through scipy); ``None`` if ``min q'd = 0``.
    """
    from scipy.optimize import linprog

    n = qp.n
    h_fin = np.isfinite(qp.h)
    lo = np.where(np.isfinite(qp.lb), 0.0, -1.0)
    hi = np.where(np.isfinite(qp.ub), 0.0, 1.0)
    A_eq = sp.vstack([qp.P, qp.A], format="csc")
    G = qp.G[np.flatnonzero(h_fin)] if qp.n_ineq else None
    res = linprog(qp.q, A_ub=G if G is not None and G.shape[0] else None,
                  b_ub=np.zeros(G.shape[0]) if G is not None and G.shape[0] else None,
                  A_eq=A_eq, b_eq=np.zeros(A_eq.shape[0]), bounds=np.column_stack([lo, hi]),
                  method="highs")
    if res.status != 0 or res.x is None or not res.fun < 0:
        return None
    return np.asarray(res.x, dtype=float)


def find_primal_infeasibility_certificate(qp: QP) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Farkas multipliers ``(y, z, z_box)`` (each entry in ``[-1, 1]``) minimizing the support
    ``b'y + h'z + ub'z_u - lb'z_l`` subject to ``A'y + G'z + z_box = 0`` and the signs, by an LP;
    ``None`` if that minimum is 0 (no certificate: the constraints are feasible)."""
    from scipy.optimize import linprog

    n, m = qp.n, qp.n_eq
    h_rows = np.flatnonzero(np.isfinite(qp.h))
    ub_idx = np.flatnonzero(np.isfinite(qp.ub))
    lb_idx = np.flatnonzero(np.isfinite(qp.lb))
    p, nu, nl = h_rows.size, ub_idx.size, lb_idx.size
    if m + p + nu + nl == 0:
        return None
    E_u = sp.csc_matrix((np.ones(nu), (ub_idx, np.arange(nu))), shape=(n, nu))
    E_l = sp.csc_matrix((-np.ones(nl), (lb_idx, np.arange(nl))), shape=(n, nl))
    blocks = [qp.A.T, qp.G[h_rows].T if p else sp.csc_matrix((n, 0)), E_u, E_l]
    A_eq = sp.hstack(blocks, format="csc")
    cost = np.concatenate([qp.b, qp.h[h_rows], qp.ub[ub_idx], -qp.lb[lb_idx]])
    bounds = [(-1.0, 1.0)] * m + [(0.0, 1.0)] * (p + nu + nl)
    res = linprog(cost, A_eq=A_eq, b_eq=np.zeros(n), bounds=bounds, method="highs")
    if res.status != 0 or res.x is None or not res.fun < 0:
        return None
    w = np.asarray(res.x, dtype=float)
    y = w[:m]
    z = np.zeros(qp.n_ineq)
    z[h_rows] = w[m:m + p]
    z_box = np.zeros(n)
    z_box[ub_idx] += w[m + p:m + p + nu]
    z_box[lb_idx] -= w[m + p + nu:]
    return y, z, z_box


def _verify(qp: QP, claimed: Any, certificate: Any) -> bool:
    from solvers.solution import Status

    try:
        if claimed is Status.PRIMAL_INFEASIBLE:
            cy, cz, czb = (np.asarray(c, dtype=float).reshape(-1) for c in certificate)
            if (cy.size, cz.size, czb.size) != (qp.n_eq, qp.n_ineq, qp.n):
                return False
            return is_primal_infeasibility_certificate(qp, cy, cz, czb)
        d = np.asarray(certificate, dtype=float).reshape(-1)
        return d.size == qp.n and is_dual_infeasibility_certificate(qp, d)
    except (TypeError, ValueError):  # a malformed certificate is not a certificate
        return False


def judge_infeasibility(qp: QP, claimed: Any, certificate: Any) -> tuple[Any, Any, dict[str, Any]]:
    """The status an infeasibility ``claimed`` earns: ``(status, certificate, info)``.

    The claim stands only with a certificate verified here from the QP data: the backend's,
    or one found by an LP when the backend's is missing or fails. A DUAL_INFEASIBLE claim on
    a QP with ``P`` certified positive definite is refused without looking further.
    """
    from solvers.solution import Status

    info: dict[str, Any] = {}
    verified = None if certificate is None else _verify(qp, claimed, certificate)
    info["certificate_verified"] = verified
    if claimed is Status.DUAL_INFEASIBLE and qp.is_strictly_convex:
        info["reason"] = (
            "DUAL_INFEASIBLE is impossible: P is certified positive definite (a strictly convex "
            "QP is bounded below on its feasible set), so the backend's unboundedness claim is "
            "wrong (ill-conditioning: the minimizer may be very far away)")
        return Status.ERROR, certificate, info
    if verified:
        info["certificate_source"] = "backend"
        return claimed, certificate, info
    found = (find_primal_infeasibility_certificate(qp) if claimed is Status.PRIMAL_INFEASIBLE
             else find_dual_infeasibility_certificate(qp))
    if found is not None and _verify(qp, claimed, found):
        info["certificate_source"] = (
            f"solvers (an LP on the QP data; the backend's certificate was "
            f"{'missing' if certificate is None else 'refused'})")
        return claimed, found, info
    what = "gave no certificate" if certificate is None else "gave a certificate that fails the check"
    info["reason"] = (
        f"the backend claimed {claimed.name} but {what}, and none was found from the QP data "
        "(an LP); the claim is not believed")
    return Status.ERROR, certificate, info
