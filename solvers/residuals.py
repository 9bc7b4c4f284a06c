"""KKT residuals of a candidate solution, computed from the QP data alone.

With multipliers ``y`` (equalities), ``z >= 0`` (inequalities) and ``z_box`` (bounds,
``z_box = z_u - z_l`` with ``z_u, z_l >= 0``) the KKT conditions of
``min 1/2 x'Px + q'x  s.t.  Ax = b, Gx <= h, lb <= x <= ub`` are, in the one sign convention
of this package,

* primal feasibility: ``Ax = b``, ``Gx <= h``, ``lb <= x <= ub``;
* stationarity: ``Px + q + A'y + G'z + z_box = 0``;
* dual sign: ``z >= 0``; ``z_box_i <= 0`` allowed only where ``lb_i`` is finite (an active
  lower bound), ``z_box_i >= 0`` only where ``ub_i`` is finite;
* complementarity: ``z_i (h - Gx)_i = 0``, ``z_u,i (ub - x)_i = 0``, ``z_l,i (x - lb)_i = 0``;
* duality gap: primal cost minus the Lagrangian dual value,
  ``gap = x'Px + q'x + b'y + h'z + ub'z_u - lb'z_l``.

Every residual is an infinity norm, reported absolute and relative: the relative value
divides by ``max(1, scale)`` where ``scale`` is the largest norm of the terms that make up
the residual (as OSQP and qpbenchmark do), so a tolerance is relative for large data and
absolute for small data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from solvers.errors import ProblemError
from solvers.problem import QP
from solvers._internal.linalg import dot
from solvers.tolerance import Tolerance, ToleranceLike, resolve_tolerance

__all__ = ["Residuals", "compute_residuals"]


def _inf(v: np.ndarray) -> float:
    # max(max v, -min v): no temporary |v|; .max()/.min() propagate NaN, which then fails every
    # tolerance (np.maximum keeps it)
    # (+ 0.0: a norm of zeros is +0.0, never the -0.0 that -min can give)
    return float(np.maximum(v.max(), -v.min())) + 0.0 if v.size else 0.0


def _max(*values: float) -> float:
    # builtin max() drops a NaN depending on argument order; np.max propagates it.
    return float(np.max(np.array(values, dtype=float)))


@dataclass(frozen=True)
class Residuals:
    """Absolute and relative KKT residuals (infinity norms) of one candidate solution.

    ``*_abs`` are the raw norms, ``*_rel`` divide them by ``max(1, data scale)``.

    Attributes:
        primal_abs, primal_rel: primal infeasibility ``max(||Ax - b||, ||(Gx - h)_+||,
            ||(lb - x)_+||, ||(x - ub)_+||)``.
        stationarity_abs, stationarity_rel: ``||Px + q + A'y + G'z + z_box||`` (the one sign
            convention of every backend).
        dual_sign_abs, dual_sign_rel: how far ``z`` is from ``z >= 0`` and ``z_box`` from its
            sign pattern (``<= 0`` only where ``lb`` is finite, ``>= 0`` only where ``ub`` is).
        complementarity_abs, complementarity_rel: ``max |z_i (Gx - h)_i|`` and the same for the
            bounds.
        gap_abs, gap_rel: the duality gap, primal cost minus the Lagrangian dual value (above).
    """

    primal_abs: float
    primal_rel: float
    stationarity_abs: float
    stationarity_rel: float
    dual_sign_abs: float
    dual_sign_rel: float
    complementarity_abs: float
    complementarity_rel: float
    gap_abs: float
    gap_rel: float

    def is_accurate(self, tolerance: ToleranceLike = "default") -> bool:
        """Whether every relative residual meets ``tolerance`` (a tier name or Tolerance).

        Primal feasibility against ``tolerance.primal``; stationarity and dual sign against
        ``tolerance.dual``; complementarity and gap against ``tolerance.gap``. NaN fails.
        """
        tol = resolve_tolerance(tolerance)
        return bool(
            self.primal_rel <= tol.primal
            and self.stationarity_rel <= tol.dual
            and self.dual_sign_rel <= tol.dual
            and self.complementarity_rel <= tol.gap
            and self.gap_rel <= tol.gap
        )

    def worst(self, tolerance: ToleranceLike = "default") -> tuple[str, float]:
        """The residual furthest above its bound, as ``(name, ratio residual/bound)``."""
        tol = resolve_tolerance(tolerance)
        ratios = {
            "primal": self.primal_rel / tol.primal,
            "stationarity": self.stationarity_rel / tol.dual,
            "dual_sign": self.dual_sign_rel / tol.dual,
            "complementarity": self.complementarity_rel / tol.gap,
            "gap": self.gap_rel / tol.gap,
        }
        name = max(ratios, key=lambda k: (np.nan_to_num(ratios[k], nan=np.inf)))
        return name, ratios[name]

    def summary(self) -> str:
        """One line with the five relative residuals."""
        return (
            f"primal={self.primal_rel:.2e} stationarity={self.stationarity_rel:.2e} "
            f"dual_sign={self.dual_sign_rel:.2e} complementarity={self.complementarity_rel:.2e} "
            f"gap={self.gap_rel:.2e}"
        )


def _point(v: Any, n: int, name: str) -> np.ndarray:
    """``v`` as a float vector of length ``n``, or a ProblemError naming ``name`` (complex,
    non-numeric or wrongly sized input is never cast or broadcast silently)."""
    try:
        arr = np.asarray(v)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: expected a real vector of length {n}, got {type(v).__name__} ({err})",
                           field=name) from None
    if arr.dtype.kind not in "fiu":
        what = "complex values" if arr.dtype.kind == "c" else f"dtype {arr.dtype}"
        raise ProblemError(f"{name}: expected a real vector of length {n}, got {what}", field=name)
    arr = arr.astype(float, copy=False).reshape(-1)
    if arr.size != n:
        raise ProblemError(f"{name}: expected a real vector of length {n}, got {arr.size} entries", field=name)
    return arr


def compute_residuals(
    qp: QP,
    x: np.ndarray,
    y: np.ndarray | None = None,
    z: np.ndarray | None = None,
    z_box: np.ndarray | None = None,
) -> Residuals:
    """Compute the KKT residuals of ``(x, y, z, z_box)`` for ``qp`` from scratch.

    Missing multipliers count as zero (so a backend without duals fails stationarity
    unless the problem is unconstrained at ``x``). Non-finite entries give NaN or inf
    residuals, which fail every tolerance.
    """
    x = _point(x, qp.n, "x")
    y = np.zeros(qp.n_eq) if y is None else _point(y, qp.n_eq, "y")
    z = np.zeros(qp.n_ineq) if z is None else _point(z, qp.n_ineq, "z")
    # without z_box (the equality-only programs) its zero terms are constants, not passes over n
    box = None if z_box is None else _point(z_box, qp.n, "z_box")
    with np.errstate(invalid="ignore", over="ignore"):
        Px = qp.P @ x
        s = Px + qp.q
        if box is not None:
            s += box
        box_inf = 0.0 if box is None else _inf(box)
        stat_terms = [_inf(Px), _inf(qp.q), box_inf]
        primal = [0.0]
        primal_terms = [_inf(x)]
        sign = [0.0]
        comp = [0.0]
        gap_terms = [dot(x, Px), dot(qp.q, x)]

        if qp.n_eq:
            # A as the QP holds it (a frozen CSR stays CSR): A x and A' y (its transpose is a
            # view) are one pass over the entries each, and nothing is converted or copied
            Am = qp._rows("A")
            Ax = Am @ x
            ATy = Am.T @ y
            s += ATy
            stat_terms.append(_inf(ATy))
            primal.append(_inf(Ax - qp.b))
            primal_terms += [_inf(Ax), _inf(qp.b)]
            gap_terms.append(dot(qp.b, y))

        if qp.n_ineq:
            Gm = qp._rows("G")
            Gx = Gm @ x
            GTz = Gm.T @ z
            s += GTz
            stat_terms.append(_inf(GTz))
            h_fin = np.isfinite(qp.h)
            primal.append(_inf(np.maximum(Gx - qp.h, 0.0)))
            primal_terms += [_inf(Gx[h_fin]), _inf(qp.h[h_fin])]
            # a multiplier on a row with h = +inf (inactive by definition) must be zero
            sign += [_inf(np.minimum(z, 0.0)), _inf(z[~h_fin])]
            # only the sign-feasible part of z: the rest is a dual-sign violation, already
            # counted, and would give inf * 0 here
            comp.append(_inf(np.maximum(z[h_fin], 0.0) * (qp.h[h_fin] - Gx[h_fin])))
            gap_terms.append(dot(qp.h[h_fin], z[h_fin]))

        if qp.has_bounds:
            z_box = np.zeros(qp.n) if box is None else box
            z_u = np.maximum(z_box, 0.0)
            z_l = np.maximum(-z_box, 0.0)
            lb_fin = np.isfinite(qp.lb)
            ub_fin = np.isfinite(qp.ub)
            primal.append(_inf(np.maximum(qp.lb - x, 0.0) + np.maximum(x - qp.ub, 0.0)))
            sign += [_inf(z_u[~ub_fin]), _inf(z_l[~lb_fin])]
            comp += [_inf(z_u[ub_fin] * (qp.ub[ub_fin] - x[ub_fin])),
                     _inf(z_l[lb_fin] * (x[lb_fin] - qp.lb[lb_fin]))]
            gap_terms += [dot(qp.ub[ub_fin], z_u[ub_fin]), -dot(qp.lb[lb_fin], z_l[lb_fin])]
        else:
            sign.append(box_inf)  # no bound at all: every bound multiplier must be zero

        primal_abs = _max(*primal)
        primal_scale = _max(*primal_terms)
        stat_abs = _inf(s)
        stat_scale = _max(*stat_terms)
        sign_abs = _max(*sign)
        sign_scale = _max(_inf(z), box_inf)
        comp_abs = _max(*comp)
        # duality gap: cost minus the Lagrangian dual value at (x, y, z, z_box), i.e.
        # x'Px + q'x + b'y + h'z + ub'z_u - lb'z_l
        gap_abs = abs(sum(gap_terms))
        gap_scale = _max(*(abs(t) for t in gap_terms))
        comp_scale = gap_scale

    def rel(value: float, scale: float) -> float:
        if not np.isfinite(value):
            return float("nan") if np.isnan(value) else float("inf")
        return float(value / max(1.0, scale)) if np.isfinite(scale) else float("nan")

    return Residuals(
        primal_abs=primal_abs,
        primal_rel=rel(primal_abs, primal_scale),
        stationarity_abs=stat_abs,
        stationarity_rel=rel(stat_abs, stat_scale),
        dual_sign_abs=sign_abs,
        dual_sign_rel=rel(sign_abs, sign_scale),
        complementarity_abs=comp_abs,
        complementarity_rel=rel(comp_abs, comp_scale),
        gap_abs=gap_abs,
        gap_rel=rel(gap_abs, gap_scale),
    )
