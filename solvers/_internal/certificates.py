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

import numpy as np

from solvers.problem import QP
from solvers._internal.linalg import dot

__all__ = ["is_dual_infeasibility_certificate", "is_primal_infeasibility_certificate"]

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
