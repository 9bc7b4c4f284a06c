"""The consensus fixed point (Theorem 1) as a differentiable layer.

The projection-consensus iteration ``x_{k+1} = P_C(x_k - eta (W (x_k - x_hat) + L1 x_k))``
(eq:projection_consensus_op) converges for ``eta`` in ``(0, 2/(L + ||L1||))``, ``L = max w``, to
the minimizer of ``E(x) = 1/2 ||x - x_hat||_W^2 + 1/2 x'L1 x`` over ``{C x = tau}``
(eq:consensus_energy). Its KKT system ``(W + L1) x - W x_hat + C'y = 0``, ``Cx = tau``
differentiates to ``[[W + L1, C'], [C, 0]] (dx, dy) = (W dx_hat - (x - x_hat) dw, 0)``.

The fixed point does not depend on ``eta``: any fixed point of ``x = P_C(x - eta grad E(x))``
with ``eta > 0`` satisfies the same KKT system. Its derivative in ``eta`` is therefore exactly
zero inside the admissible interval; outside it the iteration has no limit to differentiate and
the layer raises :class:`~onnverify.errors.StepSizeError`.

The factor is that of the reduced Hessian ``B1r'(W + L1)B1r`` when ``C`` spans the cycle space
(the structured solver's), else of the KKT matrix.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.diff._core import Differentiability, LayerState, as_data
from onnverify.diff._kkt import EqualityKKT
from onnverify.diff.projection_layer import _EqualityLayer
from onnverify.errors import StepSizeError

__all__ = ["ConsensusLayer", "ConsensusState", "consensus"]


class ConsensusLayer(_EqualityLayer):
    """Theorem 1's fixed point ``x(x_hat, weights, eta)``, differentiable.

    Attributes:
        scene: the scene (graph, ``C``, ``tau``; ``L1 = B1 B1'``).
        data_shapes: ``{"x_hat": (m,), "weights": (m,), "eta": ()}``.
        norm_L1: ``||L1||_2`` used in the step bound.
    """

    data_names = ("x_hat", "weights", "eta")
    _name = "consensus"

    def __init__(self, scene) -> None:
        super().__init__(scene)
        self._shapes = {"x_hat": (self.m,), "weights": (self.m,), "eta": ()}
        self.tau = np.asarray(scene.tau, dtype=float)
        self.L1 = sp.csr_array(scene.L1)
        self.norm_L1 = float(scene.norm_L1.value)

    def _kkt(self, w: np.ndarray) -> EqualityKKT:
        P = sp.csr_array(sp.diags_array(w) + self.L1)
        return EqualityKKT(self.C, P=P, affine=self.affine)

    def eta_max(self, weights: Any) -> float | np.ndarray:
        """``2 / (max w + ||L1||)`` (def:energy_operator), per batch item."""
        w = np.asarray(weights, dtype=float)
        return 2.0 / (w.max(axis=-1) + self.norm_L1)

    def _check_eta(self, eta: np.ndarray, w: np.ndarray) -> None:
        bound, eta = np.broadcast_arrays(np.asarray(self.eta_max(w)), eta)
        bad = np.flatnonzero(~((eta > 0) & (eta < bound)).ravel())
        if bad.size:
            k = int(bad[0])
            where = "" if eta.ndim == 0 else f"[{k}]"
            raise StepSizeError(
                f"eta{where}: expected a step in (0, 2/(L + ||L1||)) = (0, {bound.ravel()[k]:.6g}) "
                f"(L = max weight, ||L1|| = {self.norm_L1:.6g}), got {eta.ravel()[k]:.6g}; outside it "
                "the iteration has no fixed point to differentiate", field="eta",
                bound=float(bound.ravel()[k]))

    def forward(self, x_hat: Any, weights: Any, eta: Any) -> ConsensusState:
        """Solve for the fixed point at the data (any may carry a leading batch axis).

        Raises:
            StepSizeError: ``eta`` outside ``(0, 2/(max w + ||L1||))``.
            InvalidValueError, ShapeError: bad data; a weight ``<= 0``.
        """
        (xh, w, eta_a), flags, batch = self._batch((x_hat, weights, eta))
        self._check_weights(w)
        self._check_eta(eta_a, w)
        factors = self._factors(w, flags[1], batch)
        a = w * xh if batch is None else np.broadcast_to(w * xh, (batch, self.m))
        b = self.tau if batch is None else np.broadcast_to(self.tau, (batch, self.q))
        x, y = self._solve_items(factors, batch, a, b)
        res = self._residuals(factors, x, y, a, b)
        return ConsensusState(self, x, y, batch, res, xh, w, eta_a, flags, factors)

    def differentiability(self, x_hat: Any, weights: Any, eta: Any) -> Differentiability:
        """Whether the fixed point is differentiable at the data: ``W > 0`` (then ``W + L1`` is
        positive definite), ``C`` of full row rank, ``eta`` admissible, an accurate solve."""
        w, _ = as_data(weights, "weights", (self.m,))
        e, _ = as_data(eta, "eta", ())
        if not np.all(w > 0):
            return self._diff_verdict(w, {"stationarity_rel": 0.0, "primal_rel": 0.0})
        try:
            self._check_eta(e, w)
        except StepSizeError as err:
            return Differentiability(False, str(err), "exact", float("nan"),
                                     {"field": "eta", "where": "eta"})
        st = self.forward(x_hat, weights, eta)
        return self._diff_verdict(w, st.residuals)


class ConsensusState(LayerState):
    """A consensus forward solve: ``x``, multipliers ``y``, the factor(s)."""

    def __init__(self, layer, x, y, batch, residuals, xh, w, eta, flags, factors) -> None:
        """Built by :meth:`ConsensusLayer.forward`: ``layer``, ``x``, ``y``, ``batch``, ``residuals``
        as in :class:`LayerState`; ``xh``, ``w``, ``eta`` the data; ``flags`` which were batched;
        ``factors`` the KKT factor(s)."""
        self.layer, self.x, self.y, self.batch, self.residuals = layer, x, y, batch, residuals
        self._xh, self._w, self._eta, self._flags, self._factors = xh, w, eta, flags, factors

    def vjp(self, g_x: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(g_x_hat, g_weights, g_eta)``; ``g_eta`` is exactly zero (module docstring)."""
        g = self._cotangent(g_x)
        self._require_accurate()
        p, _ = self.layer._solve_items(self._factors, self.batch, g, None)
        r = self.x - self._xh
        return self._reduce([self._w * p, -r * p, np.zeros_like(self._eta)], self._flags)

    def jvp(self, dx_hat: Any = None, dweights: Any = None, deta: Any = None) -> np.ndarray:
        """``dx`` for tangents of ``(x_hat, weights, eta)`` (``eta`` contributes nothing)."""
        dxh, dw, _ = self._tangents((dx_hat, dweights, deta))
        self._require_accurate()
        a = self._w * dxh - (self.x - self._xh) * dw
        dx, _ = self.layer._solve_items(self._factors, self.batch, a, None)
        return dx


def consensus(scene) -> ConsensusLayer:
    """The differentiable consensus fixed point of ``scene`` (module docstring).

    Raises:
        ConnectivityError, ConstraintError: as :func:`onnverify.programs.build_consensus`.
    """
    return ConsensusLayer(scene)
