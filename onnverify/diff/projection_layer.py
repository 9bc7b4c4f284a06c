"""The cycle-constraint projection layer (CPL) as a differentiable layer.

``x(x_hat, w, tau) = argmin 1/2 ||x - x_hat||_W^2  s.t.  C x = tau`` (eq:contextual_constraint),
``W = diag(w)``. Its KKT system ``W (x - x_hat) + C'y = 0``, ``C x = tau`` differentiates to

.. math::

    \\begin{bmatrix} W & C^T \\\\ C & 0 \\end{bmatrix}
    \\begin{bmatrix} dx \\\\ dy \\end{bmatrix} =
    \\begin{bmatrix} W\\,dx_{hat} - \\mathrm{diag}(x - x_{hat})\\,dw \\\\ d\\tau \\end{bmatrix},

so ``dx/dx_hat = I - W^-1 C'(C W^-1 C')^-1 C`` (the W-orthogonal projector onto ``ker C``).
The KKT matrix is symmetric, so the VJP solves it once with right-hand side ``(g, 0)``:
``(p, q) = K^-1 (g, 0)``, ``g_x_hat = W p``, ``g_w = -(x - x_hat) * p``, ``g_tau = q``.

Both solve with the factor of the forward solve: when ``C`` spans the cycle space (the
fundamental cycles, or any cycle basis), the grounded weighted graph Laplacian ``B1r' W B1r``;
otherwise the Schur complement ``C W^-1 C'``. The map is differentiable wherever the forward
solution is unique: ``w > 0`` and ``C`` of full row rank (checked when the layer is built).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from onnverify.diff._core import (
    FORWARD_RESIDUAL_TOL,
    index_text,
    Differentiability,
    Layer,
    LayerState,
    as_data,
)
from onnverify.diff._kkt import EqualityKKT

__all__ = ["ProjectionLayer", "ProjectionState", "projection"]


class _EqualityLayer(Layer):
    """Shared by CPL and consensus: ``min 1/2 x'(W + H0)x - (W x_hat)'x  s.t.  Cx = tau`` with a
    fixed ``H0`` (``0`` for CPL, ``L1`` for consensus), data ``x_hat``, ``w`` and a third datum."""

    _name = "projection"

    def __init__(self, scene) -> None:
        from onnverify._internal.program_affine import AffineSet
        from onnverify._internal.program_constraints import analyze_constraints

        scene.require_connected(program=f"onnverify.diff.{self._name}")
        self.scene = scene
        self.analysis = analyze_constraints(scene, program=f"onnverify.diff.{self._name}")
        self.affine = AffineSet(scene, self.analysis)
        self.C = scene.C
        self.m = scene.n_edges
        self.q = scene.n_constraints
        self._output_shape = (self.m,)

    def _kkt(self, w: np.ndarray) -> EqualityKKT:
        return EqualityKKT(self.C, p_diag=w, affine=self.affine)

    def _check_weights(self, w: np.ndarray) -> None:
        from onnverify.errors import InvalidValueError

        bad = np.argwhere(w <= 0)
        if bad.size:
            idx = tuple(bad[0])
            raise InvalidValueError(
                f"weights{index_text(idx)}: expected a weight > 0 (W must be positive definite), got "
                f"{w[idx]:.6g}", field="weights")

    def _factors(self, w: np.ndarray, w_batched: bool, batch: int | None) -> list[EqualityKKT]:
        if w_batched:
            return [self._kkt(w[i]) for i in range(batch)]
        return [self._kkt(w)]

    def _solve_items(self, factors, batch, a, b):
        """Solve item by item when each has its factor, else all rows at once."""
        if len(factors) == 1:
            return factors[0].solve(a, b)
        us, vs = zip(*(f.solve(a[i], None if b is None else b[i]) for i, f in enumerate(factors)))
        return np.array(us), np.array(vs)

    def _residuals(self, factors, x, y, a, b) -> dict:
        if len(factors) == 1:
            return factors[0].residual(x, y, a, b)
        res = [f.residual(x[i], y[i], a[i], None if b is None else b[i]) for i, f in enumerate(factors)]
        return {k: max(r[k] for r in res) for k in res[0]}

    def _diff_verdict(self, w: np.ndarray, residuals: dict, where_extra: dict | None = None) -> Differentiability:
        details = {"residuals": residuals, "route": "laplacian" if self.affine.laplacian else "schur",
                   "constraints": self.analysis.method, **(where_extra or {})}
        worst = max(residuals.values())
        wmin = float(np.min(w)) if w.size else float("inf")
        if not np.all(w > 0):
            k = int(np.argmin(w.reshape(-1, self.m).min(axis=0)))
            return Differentiability(False, f"weights[{k}] = {wmin:.6g} <= 0: W is not positive "
                                     "definite, the minimizer is not unique", "exact", wmin,
                                     {**details, "field": "weights", "where": f"edge {k}"})
        if worst > FORWARD_RESIDUAL_TOL:
            return Differentiability(None, f"the forward solve is inaccurate (relative KKT residual "
                                     f"{worst:.3g} > {FORWARD_RESIDUAL_TOL:g})", "none", wmin, details)
        # C has full row rank (checked at build: by structure for fundamental cycles, by the
        # pivots of an LU or a QR against a tolerance otherwise) and W > 0: K is nonsingular.
        rigor = "exact" if self.analysis.method in ("fundamental", "empty") else "numerical"
        return Differentiability(True, f"W > 0 (smallest weight {wmin:.6g}) and C has full row "
                                 "rank: the KKT matrix is nonsingular", rigor, wmin, details)


class ProjectionLayer(_EqualityLayer):
    """CPL ``x(x_hat, weights, tau)`` (eq:contextual_constraint), differentiable.

    Attributes:
        scene: the scene (its graph and ``C``; ``x_hat``, ``weights`` and ``tau`` are data).
        data_shapes: ``{"x_hat": (m,), "weights": (m,), "tau": (q,)}``.
    """

    data_names = ("x_hat", "weights", "tau")

    def __init__(self, scene) -> None:
        super().__init__(scene)
        self._shapes = {"x_hat": (self.m,), "weights": (self.m,), "tau": (self.q,)}

    def forward(self, x_hat: Any, weights: Any, tau: Any) -> ProjectionState:
        """Solve CPL at the data (any may carry a leading batch axis).

        Raises:
            ShapeError, InvalidValueError: bad data (names it); a weight ``<= 0``.
        """
        (xh, w, t), flags, batch = self._batch((x_hat, weights, tau))
        self._check_weights(w)
        factors = self._factors(w, flags[1], batch)
        a = w * xh if batch is None else np.broadcast_to(w * xh, (batch, self.m))
        b = t if batch is None else np.broadcast_to(t, (batch, self.q))
        x, y = self._solve_items(factors, batch, a, b)
        res = self._residuals(factors, x, y, a, b)
        return ProjectionState(self, x, y, batch, res, xh, w, t, flags, factors)

    def differentiability(self, x_hat: Any, weights: Any, tau: Any) -> Differentiability:
        """Whether ``x`` is differentiable at the data: ``W > 0``, ``C`` of full row rank, and an
        accurate forward solve (its KKT residuals recomputed)."""
        w, _ = as_data(weights, "weights", (self.m,))
        if not np.all(w > 0):
            return self._diff_verdict(w, {"stationarity_rel": 0.0, "primal_rel": 0.0})
        st = self.forward(x_hat, weights, tau)
        return self._diff_verdict(w, st.residuals)


class ProjectionState(LayerState):
    """A CPL forward solve: ``x``, the multipliers ``y`` of ``Cx = tau``, and the factor(s)."""

    def __init__(self, layer, x, y, batch, residuals, xh, w, t, flags, factors) -> None:
        """Built by :meth:`ProjectionLayer.forward`: ``layer``, ``x``, ``y``, ``batch``, ``residuals``
        as in :class:`LayerState`; ``xh``, ``w``, ``t`` the data; ``flags`` which were batched;
        ``factors`` the KKT factor(s)."""
        self.layer, self.x, self.y, self.batch, self.residuals = layer, x, y, batch, residuals
        self._xh, self._w, self._t, self._flags, self._factors = xh, w, t, flags, factors

    def vjp(self, g_x: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(g_x_hat, g_weights, g_tau)`` for the cotangent ``g_x``: one more solve with the
        forward factor (``p, q = K^-1 (g, 0)``; ``g_x_hat = W p``, ``g_w = -(x - x_hat) p``,
        ``g_tau = q``).

        Raises:
            NotDifferentiableError: the forward solve was inaccurate (numerically singular KKT).
        """
        g = self._cotangent(g_x)
        self._require_accurate()
        L = self.layer
        p, q = L._solve_items(self._factors, self.batch, g, None)
        r = self.x - self._xh
        return self._reduce([self._w * p, -r * p, q], self._flags)

    def jvp(self, dx_hat: Any = None, dweights: Any = None, dtau: Any = None) -> np.ndarray:
        """``dx`` for tangents of the data (``None``: zero): ``K (dx, dy) = (W dx_hat - (x -
        x_hat) dw, dtau)``, one solve with the forward factor."""
        dxh, dw, dt = self._tangents((dx_hat, dweights, dtau))
        self._require_accurate()
        a = self._w * dxh - (self.x - self._xh) * dw
        dx, _ = self.layer._solve_items(self._factors, self.batch, a, dt)
        return dx


def projection(scene) -> ProjectionLayer:
    """The differentiable CPL of ``scene`` (its graph and constraint matrix ``C``).

    ``layer.forward(x_hat, weights, tau).x`` is ``argmin 1/2 ||x - x_hat||_W^2 s.t. Cx = tau``;
    ``state.vjp(g)`` and ``state.jvp(...)`` differentiate it (module docstring).

    Raises:
        ConnectivityError: the graph is disconnected.
        ConstraintError: ``C`` is rank-deficient (names the rows).
    """
    return ProjectionLayer(scene)
