"""The exact penalty of Theorem 5 as a differentiable layer.

``x(rho, x_hat, tau) = argmin 1/2 ||x - x_hat||_W^2 + rho ||C x - tau||`` (eq:penalty_function),
``W = diag(scene.edge_weights)`` fixed, norm ``"l2"`` (the paper's) or ``"l1"``. Let ``lambda*``
be the multiplier of the constrained problem (CPL at ``(x_hat, tau)``, sign
``W(x - x_hat) + C'lambda = 0``).

l2. *Feasible regime* ``||lambda*||_2 < rho``: ``x`` is the CPL solution (Theorem 5), so its
derivative is CPL's in ``(x_hat, tau)`` and zero in ``rho``. *Infeasible regime*
``||lambda*||_2 > rho``: ``r = Cx - tau != 0`` and ``x`` solves the smooth equation
``F = W(x - x_hat) + rho C'u = 0``, ``u = r/||r||``. With ``H = (rho/||r||)(I - u u')``,
``J = dF/dx = W + C'H C`` (positive definite) and

.. math:: dx = J^{-1}\\,(W\\,dx_{hat} + C^T H\\,d\\tau - C^T u\\,d\\rho).

``J = (W + a C'C) - a v v'`` (``a = rho/||r||``, ``v = C'u``) is solved by one sparse LDL' of
``W + a C'C`` and a Sherman-Morrison correction. At ``||lambda*||_2 = rho`` the map has a kink:
not differentiable.

l1. Locally the solution is that of ``min 1/2||x - x_hat||_W^2 + rho sigma_N'(C_N x)  s.t.
C_A x = tau_A`` with ``A = {i : (Cx - tau)_i = 0}`` and ``sigma_N = sign(Cx - tau)_N``, whose KKT
system ``[[W, C_A'], [C_A, 0]] (dx, dy) = (W dx_hat - drho C_N' sigma_N, dtau_A)`` gives the
derivative, provided strict complementarity holds: ``|y_i| < rho`` on ``A`` and ``r_i != 0``
off it. Where it fails (margin below ``KINK_TOL``) the layer raises
:class:`~onnverify.errors.NotDifferentiableError` naming the constraint.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify._internal.program_factor import spd_factor
from onnverify.diff._core import FORWARD_RESIDUAL_TOL, Differentiability, Layer, LayerState
from onnverify.diff._kkt import EqualityKKT
from onnverify.errors import InvalidValueError

__all__ = ["KINK_TOL", "PenaltyLayer", "PenaltyState", "penalty"]

#: relative margin (``|rho - ||lambda*|||/rho``, ``(rho - |y_i|)/rho``, ``|r_i|``) below which a
#: point counts as a kink of the solution map
KINK_TOL = 1e-8

_MAX_ACTIVE_SET_FIXES = 50


class PenaltyLayer(Layer):
    """Theorem 5's penalty solution ``x(rho, x_hat, tau)``, differentiable.

    Attributes:
        scene: the scene (graph, ``C``, ``W = diag(edge_weights)``).
        norm: ``"l2"`` or ``"l1"``.
        data_shapes: ``{"rho": (), "x_hat": (m,), "tau": (q,)}``.
    """

    data_names = ("rho", "x_hat", "tau")

    def __init__(self, scene, norm: str = "l2") -> None:
        from onnverify._internal.program_affine import AffineSet
        from onnverify._internal.program_constraints import analyze_constraints

        if norm not in ("l2", "l1"):
            raise InvalidValueError(f"norm: expected 'l2' or 'l1', got {norm!r}", field="norm")
        scene.require_connected(program="onnverify.diff.penalty")
        self.scene, self.norm = scene, norm
        self.analysis = analyze_constraints(scene, program="onnverify.diff.penalty")
        self.affine = AffineSet(scene, self.analysis)
        self.C = sp.csr_array(scene.C)
        self.CT = sp.csr_array(self.C.T)
        self.m, self.q = scene.n_edges, scene.n_constraints
        self.w = np.asarray(scene.edge_weights, dtype=float)
        self.cpl = EqualityKKT(self.C, p_diag=self.w, affine=self.affine)
        self._shapes = {"rho": (), "x_hat": (self.m,), "tau": (self.q,)}
        self._output_shape = (self.m,)

    # ---------------------------------------------------------------- forward, one item
    def _item(self, rho: float, xh: np.ndarray, t: np.ndarray) -> dict:
        if not rho > 0:
            raise InvalidValueError(f"rho: expected a penalty weight > 0, got {rho:.6g}", field="rho")
        xc, lam = self.cpl.solve(self.w * xh, t)
        dual = np.linalg.norm(lam, 2 if self.norm == "l2" else np.inf)
        if dual <= rho:  # Theorem 5: the constrained minimizer is the penalty minimizer
            res = self.cpl.residual(xc, lam, self.w * xh, t)
            active = np.ones(self.q, dtype=bool)
            if self.norm == "l2":
                margin, where = (rho - dual) / rho, "||lambda*||_2 < rho"
            else:
                k = int(np.argmax(np.abs(lam))) if self.q else -1
                margin = (rho - dual) / rho
                where = f"constraint {k} (|lambda_{k}| = {dual:.6g}, rho = {rho:.6g})"
            return dict(regime="feasible", x=xc, y=lam, kkt=self.cpl, active=active,
                        sigma=np.zeros(0), margin=float(margin), where=where, residuals=res,
                        rho=rho, xh=xh, t=t, dual=float(dual))
        if self.norm == "l2":
            return self._l2_infeasible(rho, xh, t, float(dual))
        return self._l1_active_set(rho, xh, t, float(dual))

    def _program_solution(self, rho, xh, t) -> np.ndarray:
        from onnverify.programs import build_penalty, solve

        scene = self.scene.with_(x_hat=xh, tau=t)
        program = build_penalty(scene, float(rho), self.norm)
        backend = "structured" if self.norm == "l2" else "proxsuite"
        return np.asarray(solve(program, backend=backend, tolerance="high").x, dtype=float)

    def _l2_parts(self, x, rho, t):
        r = self.C @ x - t
        nr = float(np.linalg.norm(r))
        u = r / nr
        a = rho / nr
        v = self.CT @ u
        J0 = sp.csc_array(sp.diags_array(self.w) + a * (self.CT @ self.C))
        fac = spd_factor(J0)
        J0v = fac.solve(v)
        denom = 1.0 - a * float(v @ J0v)

        def Jsolve(z: np.ndarray) -> np.ndarray:
            y = fac.solve(z)
            return y + a * J0v * float(J0v @ z) / denom

        return r, nr, u, a, Jsolve

    def _l2_infeasible(self, rho, xh, t, dual) -> dict:
        x = self._program_solution(rho, xh, t)
        margin = (dual - rho) / rho
        if margin <= KINK_TOL:
            # ||Cx - tau|| ~ margin: J = W + C'HC blows up like 1/||Cx - tau||; no derivative here
            return dict(regime="kink", x=x, margin=float(margin), rho=rho, xh=xh, t=t, dual=dual,
                        where=f"||lambda*||_2 = {dual:.6g} ~ rho = {rho:.6g}",
                        residuals={"stationarity_rel": 0.0, "primal_rel": 0.0})
        def stationarity(z):
            r = self.C @ z - t
            return self.w * (z - xh) + rho * (self.CT @ (r / np.linalg.norm(r)))

        F = stationarity(x)
        for _ in range(3):  # Newton on F(x) = W(x - x_hat) + rho C'u, kept while ||F|| drops
            step = self._l2_parts(x, rho, t)[4](F)
            x_new = x - step
            F_new = stationarity(x_new)
            if not np.linalg.norm(F_new) < np.linalg.norm(F):
                break
            x, F = x_new, F_new
        r, nr, u, a, Jsolve = self._l2_parts(x, rho, t)
        F = self.w * (x - xh) + rho * (self.CT @ u)
        scale = 1.0 + max(np.abs(self.w * (x - xh)).max(initial=0.0), rho)
        res = {"stationarity_rel": float(np.abs(F).max(initial=0.0) / scale), "primal_rel": 0.0}
        return dict(regime="infeasible", x=x, r=r, nr=nr, u=u, a=a, Jsolve=Jsolve, margin=float(margin),
                    where=f"||lambda*||_2 = {dual:.6g} > rho = {rho:.6g}", residuals=res,
                    rho=rho, xh=xh, t=t, dual=dual)

    def _l1_active_set(self, rho, xh, t, dual) -> dict:
        x = self._program_solution(rho, xh, t)
        r = self.C @ x - t
        tscale = 1.0 + float(np.abs(t).max(initial=0.0)) + float(np.abs(self.C @ x).max(initial=0.0))
        active = np.abs(r) <= 1e-7 * tscale
        sigma = np.sign(r)
        for _ in range(_MAX_ACTIVE_SET_FIXES):
            N = ~active
            CA, CN = self.C[active], self.C[N]
            kkt = EqualityKKT(CA, p_diag=self.w)
            a = self.w * xh - rho * (sp.csr_array(CN.T) @ sigma[N])
            x, y = kkt.solve(a, t[active])
            r = self.C @ x - t
            over = np.flatnonzero(active)[np.abs(y) > rho]
            wrong = np.flatnonzero(N)[np.sign(r[N]) != sigma[N]]
            if over.size == 0 and wrong.size == 0:
                break
            # release the multiplier that leaves the box, add the row whose sign flipped
            if over.size:
                yfull = np.zeros(self.q)
                yfull[active] = y
                sigma[over] = np.sign(yfull[over])
                active[over] = False
            if wrong.size:
                active[wrong] = True
        else:
            return dict(regime="l1", x=x, kkt=None, active=active, sigma=sigma, y=None,
                        margin=float("nan"), where="active set", rho=rho, xh=xh, t=t, dual=dual,
                        residuals={"stationarity_rel": float("inf"), "primal_rel": float("inf")})
        res = kkt.residual(x, y, a, t[active])
        N = ~active
        m_act = (rho - np.abs(y)) / rho
        m_off = np.abs(r[N]) / tscale
        cands = []
        if m_act.size:
            i = int(np.argmin(m_act))
            cands.append((float(m_act[i]), f"constraint {int(np.flatnonzero(active)[i])} (active, "
                          f"|y| = {abs(y[i]):.6g} vs rho = {rho:.6g})"))
        if m_off.size:
            i = int(np.argmin(m_off))
            cands.append((float(m_off[i]), f"constraint {int(np.flatnonzero(N)[i])} (inactive, "
                          f"|Cx - tau| = {abs(r[N][i]):.3g})"))
        margin, where = min(cands) if cands else (float("inf"), "no constraints")
        return dict(regime="l1", x=x, y=y, kkt=kkt, active=active, sigma=sigma[N], margin=margin,
                    where=where, residuals=res, rho=rho, xh=xh, t=t, dual=dual)

    def forward(self, rho: Any, x_hat: Any, tau: Any) -> PenaltyState:
        """Solve the penalty at the data (any may carry a leading batch axis).

        Raises:
            InvalidValueError, ShapeError: bad data; ``rho <= 0``.
        """
        (rh, xh, t), flags, batch = self._batch((rho, x_hat, tau))
        if batch is None:
            items = [self._item(float(rh), xh, t)]
        else:
            rb, xb, tb = (np.broadcast_to(v, (batch,) + self._shapes[n]) for v, n in
                          zip((rh, xh, t), self.data_names))
            items = [self._item(float(rb[i]), xb[i], tb[i]) for i in range(batch)]
        x = items[0]["x"] if batch is None else np.array([it["x"] for it in items])
        res = {k: max(it["residuals"][k] for it in items) for k in items[0]["residuals"]}
        return PenaltyState(self, x, batch, res, items, flags)

    def _verdict(self, it: dict) -> Differentiability:
        details = {"regime": it["regime"], "residuals": it["residuals"], "where": it["where"],
                   "dual_norm": it["dual"], "rho": it["rho"]}
        if it["regime"] == "l1" or self.norm == "l1":
            details["active"] = np.flatnonzero(it["active"]).tolist()
        worst = max(it["residuals"].values())
        if not worst <= FORWARD_RESIDUAL_TOL:
            return Differentiability(None, f"the forward solve is inaccurate (relative residual "
                                     f"{worst:.3g}); the active set is not known", "none",
                                     it["margin"], details)
        if it["margin"] <= KINK_TOL:
            what = ("||lambda*||_2 = rho: the feasible and infeasible regimes meet"
                    if self.norm == "l2" else "no strict complementarity")
            return Differentiability(False, f"not differentiable: {what} at {it['where']} "
                                     f"(margin {it['margin']:.3g} <= {KINK_TOL:g})", "numerical",
                                     it["margin"], {**details, "field": "rho"})
        return Differentiability(True, f"{it['regime']} regime, strict margin {it['margin']:.3g} at "
                                 f"{it['where']}", "numerical", it["margin"], details)

    def differentiability(self, rho: Any, x_hat: Any, tau: Any) -> Differentiability:
        """Whether ``x`` is differentiable at the data (the worst batch item when batched): the
        regime's strict margin against ``KINK_TOL``, from recomputed residuals."""
        st = self.forward(rho, x_hat, tau)
        verdicts = [self._verdict(it) for it in st._items]
        order = {False: 0, None: 1, True: 2}
        return min(verdicts, key=lambda v: (order[v.differentiable], v.margin))


class PenaltyState(LayerState):
    """A penalty forward solve: ``x`` and, per item, its regime and factor."""

    def __init__(self, layer, x, batch, residuals, items, flags) -> None:
        """Built by :meth:`PenaltyLayer.forward`: ``layer``, ``x``, ``batch``, ``residuals`` as in
        :class:`LayerState`; ``items`` the regime and factor of each batch item; ``flags`` which
        data were batched."""
        self.layer, self.x, self.batch, self.residuals = layer, x, batch, residuals
        self._items, self._flags = items, flags

    def _require(self) -> None:
        for it in self._items:
            self.layer._verdict(it).require()

    def _vjp_item(self, it: dict, g: np.ndarray):
        L = self.layer
        if it["regime"] == "infeasible":
            p = it["Jsolve"](g)
            Cp = L.C @ p
            u, a = it["u"], it["a"]
            gt = a * (Cp - u * float(u @ Cp))
            return -float(u @ Cp), L.w * p, gt
        if it["regime"] == "feasible":
            p, qv = it["kkt"].solve(g, None)
            return 0.0, L.w * p, qv
        p, qv = it["kkt"].solve(g, None)
        N = ~it["active"]
        gt = np.zeros(L.q)
        gt[it["active"]] = qv
        grho = -float(it["sigma"] @ (L.C[N] @ p))
        return grho, L.w * p, gt

    def vjp(self, g_x: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(g_rho, g_x_hat, g_tau)`` for the cotangent ``g_x`` (module docstring).

        Raises:
            NotDifferentiableError: a kink (no strict complementarity, ``||lambda*|| = rho``) or an
                inaccurate forward solve.
        """
        g = self._cotangent(g_x)
        self._require()
        rows = [self._vjp_item(it, g if self.batch is None else g[i]) for i, it in enumerate(self._items)]
        if self.batch is None:
            grho, gx, gt = rows[0]
            return self._reduce([np.asarray(grho), gx, gt], self._flags)
        grho, gx, gt = (np.array(c) for c in zip(*rows))
        return self._reduce([grho, gx, gt], self._flags)

    def _jvp_item(self, it: dict, drho: float, dxh: np.ndarray, dt: np.ndarray) -> np.ndarray:
        L = self.layer
        if it["regime"] == "infeasible":
            u, a = it["u"], it["a"]
            Hdt = a * (dt - u * float(u @ dt))
            return it["Jsolve"](L.w * dxh + L.CT @ Hdt - drho * (L.CT @ u))
        if it["regime"] == "feasible":
            return it["kkt"].solve(L.w * dxh, dt)[0]
        N = ~it["active"]
        rhs = L.w * dxh - drho * (sp.csr_array(L.C[N].T) @ it["sigma"])
        return it["kkt"].solve(rhs, dt[it["active"]])[0]

    def jvp(self, drho: Any = None, dx_hat: Any = None, dtau: Any = None) -> np.ndarray:
        """``dx`` for tangents of ``(rho, x_hat, tau)`` (``None``: zero).

        Raises:
            NotDifferentiableError: as :meth:`vjp`.
        """
        dr, dxh, dt = self._tangents((drho, dx_hat, dtau))
        self._require()
        if self.batch is None:
            return self._jvp_item(self._items[0], float(dr), dxh, dt)
        return np.array([self._jvp_item(it, float(dr[i]), dxh[i], dt[i]) for i, it in enumerate(self._items)])


def penalty(scene, norm: str = "l2") -> PenaltyLayer:
    """The differentiable exact penalty of ``scene`` (module docstring), data ``(rho, x_hat, tau)``.

    Raises:
        InvalidValueError: ``norm`` is not ``"l2"``/``"l1"``.
        ConnectivityError, ConstraintError: as :func:`onnverify.programs.build_penalty` (``C``
            must have full row rank here).
    """
    return PenaltyLayer(scene, norm)

