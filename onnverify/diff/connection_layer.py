"""The connection-consistency layer (CCL, Theorem 2) as a differentiable layer.

``f(r, w, a[, T]) = argmin 1/2 sum_e w_e ||T_e f_j - f_i - r_e||^2  s.t.  A f = a``
(eq:connection_objective, eq:onn_gauge_anchoring). With the residual operator ``D`` (rows
``T_e f_j - f_i``), ``W`` the weights repeated ``d`` times and ``e = D f - r``, the KKT system
``D'W e + A'lambda = 0``, ``A f = a`` (eq:augmented_system) differentiates to

.. math::

    \\begin{bmatrix} L_{conn} & A^T \\\\ A & 0 \\end{bmatrix}
    \\begin{bmatrix} df \\\\ d\\lambda \\end{bmatrix} =
    \\begin{bmatrix} D^T W dr - D^T dW e - dD^T W e - D^T W\\,dD f \\\\ da \\end{bmatrix},

``dD`` holding ``dT_e`` in the block of edge ``e = (i, j)`` and node ``j``. The KKT matrix is
symmetric: the VJP solves ``K (p, q) = (g, 0)`` once with the forward factor and reads off
``g_r = W D p``, ``g_w[e] = -<(D p)_e, e_e>``, ``g_a = q`` and
``g_T[e] = -(W e)_e p_j' - (W D p)_e f_j'``.

The map is differentiable wherever the KKT matrix is nonsingular, i.e. the anchors fix the
gauge (``ker L_conn ∩ ker A = {0}``, thm:gauge_uniqueness) and ``A`` has full row rank; the
verdict rests on ``lambda_min(L_conn + A'A)`` from
:func:`onnverify.programs.connection_diagnostics`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify._internal.program_factor import symmetric_factor
from onnverify.diff._core import (
    FORWARD_RESIDUAL_TOL,
    Differentiability,
    Layer,
    LayerState,
    as_data,
    index_text,
)
from onnverify.errors import InvalidValueError

__all__ = ["ConnectionLayer", "ConnectionState", "connection"]

# lambda_min(L_conn + A'A) relative to its largest diagonal entry below which K counts as singular
_SINGULAR_REL = 1e-10


class _Factor:
    """``K = [[D'WD, A'], [A, 0]]`` for one ``(w, T)``, factored once."""

    def __init__(self, layer, w: np.ndarray, T: np.ndarray) -> None:
        self.w, self.T = w, T
        self.D = layer._operator(T)
        self.wrep = np.repeat(w, layer.d)
        self.L = sp.csc_array(self.D.T @ sp.csr_array(self.D.multiply(self.wrep[:, None])))
        self.L = sp.csc_array((self.L + self.L.T) * 0.5)
        self.A, self.AT = layer.A, layer.AT
        K = sp.bmat([[self.L, self.AT], [self.A, None]], format="csc")
        self.N, self.k = self.L.shape[0], self.A.shape[0]
        try:
            self.lu = symmetric_factor(K)
        except RuntimeError:
            self.lu = None

    def solve(self, top: np.ndarray, bottom: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sol = self.lu.solve(np.concatenate([top, bottom]))
        return sol[: self.N], sol[self.N:]

    def residual(self, f, lam, top, bottom) -> dict:
        Lf, Atl = self.L @ f, self.AT @ lam
        stat = np.abs(Lf + Atl - top).max(initial=0.0)
        prim = np.abs(self.A @ f - bottom).max(initial=0.0)
        s_scale = 1.0 + max(np.abs(Lf).max(initial=0.0), np.abs(Atl).max(initial=0.0), np.abs(top).max(initial=0.0))
        return {"stationarity_rel": float(stat / s_scale),
                "primal_rel": float(prim / (1.0 + np.abs(bottom).max(initial=0.0)))}


class ConnectionLayer(Layer):
    """CCL ``f(offsets, weights, anchors[, transforms])``, differentiable.

    Attributes:
        scene: the scene (graph, anchor matrix ``A``; transforms unless they are data).
        data_shapes: ``{"offsets": (m, d), "weights": (m,), "anchors": (k,)}`` and, with
            ``transforms=True``, ``"transforms": (m, d, d)``.
        output_shape: ``(n, d)``: ``f`` node by node.
    """

    def __init__(self, scene, *, transforms: bool = False) -> None:
        scene.require_connected(program="onnverify.diff.connection")
        self.scene = scene
        self.m, self.n, self.d = scene.n_edges, scene.n_nodes, scene.state_dim
        A, a = scene.anchors
        self.A = sp.csr_array(A)
        self.AT = sp.csr_array(self.A.T)
        self.k = self.A.shape[0]
        self.edges = np.asarray(scene.edges, dtype=np.int64)
        self.T0 = np.array(scene.transforms_or_identity, dtype=float)
        self.with_transforms = bool(transforms)
        self.data_names = ("offsets", "weights", "anchors") + (("transforms",) if transforms else ())
        self._shapes = {"offsets": (self.m, self.d), "weights": (self.m,), "anchors": (self.k,)}
        if transforms:
            self._shapes["transforms"] = (self.m, self.d, self.d)
        self._output_shape = (self.n, self.d)
        m, d = self.m, self.d
        kk = np.arange(d)
        src, tgt = self.edges[:, 0], self.edges[:, 1]
        rows_i = (np.arange(m)[:, None] * d + kk[None, :]).ravel()
        cols_i = (src[:, None] * d + kk[None, :]).ravel()
        rows_t = np.broadcast_to(np.arange(m)[:, None, None] * d + kk[None, :, None], (m, d, d)).ravel()
        cols_t = np.broadcast_to(tgt[:, None, None] * d + kk[None, None, :], (m, d, d)).ravel()
        self._rows = np.concatenate([rows_i, rows_t])
        self._cols = np.concatenate([cols_i, cols_t])

    def _operator(self, T: np.ndarray) -> sp.csr_array:
        """``D`` (``(m d) x (n d)``, rows ``T_e f_j - f_i``), as
        :func:`onnverify._internal.program_connection.assemble` builds it."""
        data = np.concatenate([-np.ones(self.m * self.d), np.asarray(T, dtype=float).ravel()])
        return sp.csr_array((data, (self._rows, self._cols)), shape=(self.m * self.d, self.n * self.d))

    def _gauge_error(self, w: np.ndarray, T: np.ndarray):
        from onnverify.programs.connection import _gauge_error, build_connection

        scene = self.scene.with_(edge_weights=w, transforms=T)
        return _gauge_error(build_connection(scene, check_anchors=False))

    def forward(self, offsets: Any, weights: Any, anchors: Any, transforms: Any = None) -> ConnectionState:
        """Solve the CCL at the data (any may carry a leading batch axis).

        Raises:
            GaugeError: the anchors leave the gauge free at these weights/transforms.
            InvalidValueError, ShapeError: bad data; a weight ``<= 0``.
        """
        data = (offsets, weights, anchors) + ((transforms,) if self.with_transforms else ())
        if transforms is not None and not self.with_transforms:
            raise InvalidValueError("transforms: this layer was built with transforms=False; build "
                                    "it with onnverify.diff.connection(scene, transforms=True)",
                                    field="transforms")
        arrays, flags, batch = self._batch(data)
        r, w, a = arrays[:3]
        T = arrays[3] if self.with_transforms else self.T0
        bad = np.argwhere(w <= 0)
        if bad.size:
            raise InvalidValueError(f"weights{index_text(bad[0])}: expected a weight > 0, got "
                                    f"{w[tuple(bad[0])]:.6g}", field="weights")
        shared = not (flags[1] or (self.with_transforms and flags[3]))
        B = 1 if batch is None else batch
        rb = np.broadcast_to(r, (B, self.m, self.d))
        ab = np.broadcast_to(a, (B, self.k))
        wb = np.broadcast_to(w, (B, self.m))
        Tb = np.broadcast_to(T, (B, self.m, self.d, self.d))
        factors, fs, lams, res = [], [], [], []
        for i in range(B):
            if shared and factors:
                fac = factors[0]
            else:
                fac = _Factor(self, wb[i], Tb[i])
                if fac.lu is None:
                    raise self._gauge_error(wb[i], Tb[i])
                factors.append(fac)
            top = fac.D.T @ (fac.wrep * rb[i].ravel())
            f, lam = fac.solve(top, ab[i])
            if not np.all(np.isfinite(f)):
                raise self._gauge_error(wb[i], Tb[i])
            fs.append(f)
            lams.append(lam)
            res.append(fac.residual(f, lam, top, ab[i]))
        residuals = {key: max(r_[key] for r_ in res) for key in res[0]}
        x = np.array(fs).reshape(B, self.n, self.d)
        lam = np.array(lams)
        if batch is None:
            x, lam = x[0], lam[0]
        return ConnectionState(self, x, lam, batch, residuals, rb, wb, Tb, flags, factors, shared)

    def differentiability(self, offsets: Any, weights: Any, anchors: Any,
                          transforms: Any = None) -> Differentiability:
        """Whether ``f`` is differentiable at the data: the KKT matrix is nonsingular
        (``lambda_min(L_conn + A'A)`` against ``1e-10`` of its scale, ``A`` of full row rank) and
        the forward solve is accurate. Batched weights/transforms: the worst item."""
        from onnverify.errors import GaugeError
        from onnverify.programs.connection import build_connection, connection_diagnostics

        w, wb_flag = as_data(weights, "weights", (self.m,))
        if transforms is None or not self.with_transforms:
            T, tb_flag = self.T0, False
        else:
            T, tb_flag = as_data(transforms, "transforms", (self.m, self.d, self.d))
        ws = w if wb_flag else w[None]
        Ts = T if tb_flag else T[None]
        B = max(ws.shape[0], Ts.shape[0])
        worst = None
        for i in range(B):
            wi, Ti = ws[min(i, ws.shape[0] - 1)], Ts[min(i, Ts.shape[0] - 1)]
            if np.any(wi <= 0):
                k = int(np.argmin(wi))
                return Differentiability(False, f"weights[{k}] = {wi[k]:.6g} <= 0", "exact",
                                         float(wi[k]), {"field": "weights", "where": f"edge {k}"})
            diag = connection_diagnostics(build_connection(self.scene.with_(edge_weights=wi, transforms=Ti),
                                                           check_anchors=False))
            scale = max(1.0, float(np.max(np.abs(_Factor(self, wi, Ti).L.diagonal()), initial=0.0)))
            margin = diag.lambda_min / scale
            details = {"lambda_min": diag.lambda_min, "kernel_dim": diag.kernel_dim,
                       "anchor_rank": diag.anchor_rank, "kkt_condition": diag.kkt_condition,
                       "where": "anchors", "field": "anchors"}
            if not diag.kkt_invertible or margin <= _SINGULAR_REL:
                return Differentiability(
                    False, f"the gauge-anchored KKT matrix is singular: lambda_min(L_conn + A'A) = "
                    f"{diag.lambda_min:.3g}, dim ker L_conn = {diag.kernel_dim}, rank A = "
                    f"{diag.anchor_rank} of {diag.anchor_rows} rows; the anchors do not fix the gauge",
                    "numerical", float(margin), details)
            if worst is None or margin < worst[0]:
                worst = (margin, details)
        try:
            st = self.forward(offsets, weights, anchors, *((transforms,) if self.with_transforms else ()))
        except GaugeError as err:  # pragma: no cover - diagnostics above decide first
            return Differentiability(False, str(err), "numerical", 0.0, {"field": "anchors"})
        top = max(st.residuals.values())
        if top > FORWARD_RESIDUAL_TOL:
            return Differentiability(None, f"the forward solve is inaccurate (relative KKT residual "
                                     f"{top:.3g})", "none", float(worst[0]), worst[1])
        return Differentiability(True, f"the anchors fix the gauge: lambda_min(L_conn + A'A) = "
                                 f"{worst[1]['lambda_min']:.3g} ({worst[0]:.3g} relative)", "numerical",
                                 float(worst[0]), {**worst[1], "residuals": st.residuals})


class ConnectionState(LayerState):
    """A CCL forward solve: ``x`` (``f`` as ``(n, d)``), anchor multipliers, factor(s)."""

    def __init__(self, layer, x, lam, batch, residuals, rb, wb, Tb, flags, factors, shared) -> None:
        """Built by :meth:`ConnectionLayer.forward`: ``layer``, ``x``, ``batch``, ``residuals`` as in
        :class:`LayerState`; ``lam`` the anchor multipliers; ``rb``, ``wb``, ``Tb`` the data per
        item; ``flags`` which were batched; ``factors`` the KKT factor(s), ``shared`` by all items
        or one per item."""
        self.layer, self.x, self.multipliers, self.batch, self.residuals = layer, x, lam, batch, residuals
        self._r, self._w, self._T, self._flags = rb, wb, Tb, flags
        self._factors, self._shared = factors, shared

    @property
    def f(self) -> np.ndarray:
        """``f`` node by node (the same array as ``x``)."""
        return self.x

    def _factor(self, i: int) -> _Factor:
        return self._factors[0 if self._shared else i]

    def _item_parts(self, i: int):
        fac = self._factor(i)
        f = (self.x if self.batch is None else self.x[i]).ravel()
        e = fac.D @ f - self._r[i].ravel()
        return fac, f, e

    def vjp(self, g_x: Any) -> tuple[np.ndarray, ...]:
        """Cotangents ``(g_offsets, g_weights, g_anchors[, g_transforms])`` for ``g_x`` (the
        cotangent of ``f``, shape ``(n, d)``): one solve with the forward factor per item."""
        g = self._cotangent(g_x)
        self._require_accurate()
        L = self.layer
        B = 1 if self.batch is None else self.batch
        G = g.reshape(B, -1)
        tgt = L.edges[:, 1]
        out = [[], [], [], []]
        for i in range(B):
            fac, f, e = self._item_parts(i)
            p, q = fac.solve(G[i], np.zeros(L.k))
            Dp = fac.D @ p
            WDp = fac.wrep * Dp
            out[0].append(WDp.reshape(L.m, L.d))
            out[1].append(-(Dp * e).reshape(L.m, L.d).sum(axis=1))
            out[2].append(q)
            if L.with_transforms:
                We = (fac.wrep * e).reshape(L.m, L.d)
                P, F = p.reshape(L.n, L.d), f.reshape(L.n, L.d)
                out[3].append(-np.einsum("ek,el->ekl", We, P[tgt])
                              - np.einsum("ek,el->ekl", WDp.reshape(L.m, L.d), F[tgt]))
        k = len(L.data_names)
        grads = [np.array(c) for c in out[:k]]
        if self.batch is None:
            grads = [c[0] for c in grads]
        return self._reduce(grads, self._flags)

    def jvp(self, doffsets: Any = None, dweights: Any = None, danchors: Any = None,
            dtransforms: Any = None) -> np.ndarray:
        """``df`` (shape of ``x``) for tangents of the data (``None``: zero)."""
        L = self.layer
        tangents = (doffsets, dweights, danchors) + ((dtransforms,) if L.with_transforms else ())
        ts = self._tangents(tangents)
        self._require_accurate()
        B = 1 if self.batch is None else self.batch
        dr, dw, da = (np.reshape(t, (B,) + L._shapes[n]) for t, n in zip(ts[:3], L.data_names))
        dT = np.reshape(ts[3], (B, L.m, L.d, L.d)) if L.with_transforms else None
        tgt = L.edges[:, 1]
        out = []
        for i in range(B):
            fac, f, e = self._item_parts(i)
            We = fac.wrep * e
            rhs = fac.D.T @ (fac.wrep * dr[i].ravel() - np.repeat(dw[i], L.d) * e)
            if dT is not None:
                F = f.reshape(L.n, L.d)
                dDf = np.einsum("ekl,el->ek", dT[i], F[tgt]).ravel()
                back = np.zeros((L.n, L.d))
                np.add.at(back, tgt, np.einsum("ekl,ek->el", dT[i], We.reshape(L.m, L.d)))
                rhs = rhs - back.ravel() - fac.D.T @ (fac.wrep * dDf)
            df, _ = fac.solve(rhs, da[i])
            out.append(df.reshape(L.n, L.d))
        return out[0] if self.batch is None else np.array(out)


def connection(scene, *, transforms: bool = False) -> ConnectionLayer:
    """The differentiable CCL of ``scene`` (module docstring).

    Args:
        scene: the scene (graph, anchors ``A``, and its transforms unless they are data).
        transforms: also take the transforms ``T_e`` as data (``(m, d, d)``; the derivative in
            them is exact, meant for small ``d``).

    Raises:
        ConnectivityError: the graph is disconnected.
    """
    return ConnectionLayer(scene, transforms=transforms)
