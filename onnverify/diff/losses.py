"""The paper's losses as differentiable functions of a scene's data, with analytic gradients.

Each function returns a :class:`LossGradient`: the value and the gradient with respect to every
datum it depends on, in closed form (no autodiff, no finite differences), so the JAX and PyTorch
wrappers in :mod:`onnverify.layers` stay thin.

- :func:`ricci_loss`: ``L_ricci = sum_e Ric_F(e)^2`` (eq:onn_ricci_loss) with ``Ric_F`` of
  eq:forman_ricci (:func:`onnverify.topology.forman_ricci`), as a function of the edge weights
  ``w(e)`` and vertex weights ``w(v)``; ``centered=True`` gives the curvature-variance
  ``L_ricci-internal = sum_e (Ric_F(e) - mean Ric_F)^2``.
- :func:`context_loss`: ``L_context = ||C x - tau||^2`` (eq:onn_context_loss).
- :func:`consensus_loss`: ``L_consensus = L(x) + 1/2 <x, L1 x>`` (eq:onn_consensus_loss) with the
  scene's task ``L(x) = 1/2 ||x - x_hat||_W^2``.
- :func:`connection_loss`: ``L_connection = 1/2 sum w_ij ||T_ij S_j - S_i - r_ij||^2``
  (eq:onn_connection_loss; ``r_ij = 0`` as in the paper unless the scene has offsets).
- :func:`total_loss`: ``L_total = l_cons L_consensus + l_conn L_connection + l_ctx L_context
  + l_ricci L_ricci`` (eq:onn_unified_loss has weights 1, 1, 1 and no Ricci term, the defaults).

Derivation of the Ricci gradient. With ``s_v = sum_{e ~ v} w(e)^{-1/2}`` (see
:mod:`onnverify.topology.curvature`), ``Ric_e = 2 (w_i + w_j) - sqrt(w_e) (w_i s_i + w_j s_j)``, so
for an upstream ``g = dL/dRic``: ``dL/dw(v) = sum_{e ~ v} g_e (2 - sqrt(w_e) s_v)`` and
``dL/dw(f) = -g_f (w_i s_i + w_j s_j) / (2 sqrt(w_f)) - (a_{i_f} + a_{j_f}) / (2 w_f^{3/2})`` with
``a_v = -w(v) sum_{e ~ v} g_e sqrt(w_e)`` (the path through ``s_v``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError, ShapeError
from onnverify.topology._internal.graph_input import as_float_array, resolve_graph

__all__ = [
    "LossGradient",
    "connection_loss",
    "consensus_loss",
    "context_loss",
    "forman_ricci_vjp",
    "ricci_loss",
    "total_loss",
]


@dataclass(frozen=True)
class LossGradient:
    """A loss value and its gradient with respect to each named datum.

    Attributes:
        value: the loss, a float.
        gradient: ``{name: dL/d name}``, each array of the datum's shape (``"x"``,
            ``"edge_weights"``, ``"node_weights"``, ``"tau"``, ``"x_hat"``, ``"states"``).
        terms: for :func:`total_loss`, the value of each (unweighted) term; else empty.
    """

    value: float
    gradient: Mapping[str, np.ndarray]
    terms: Mapping[str, float] = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.terms is None:
            object.__setattr__(self, "terms", {})


def _scene_array(value: Any, scene: Any, attr: str, field: str, shape: tuple[int | None, ...], **kw: Any) -> np.ndarray:
    if value is None:
        value = getattr(scene, attr, None)
        if value is None:
            raise InvalidValueError(f"{field}=None and the scene has no {attr}", field=field)
    return as_float_array(value, field=field, shape=shape, **kw)


def forman_ricci_vjp(edges: Any, g_ricci: Any, edge_weight: Any = None, node_weight: Any = None, *,
                     n_nodes: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Ric_F`` of eq:forman_ricci and the vector-Jacobian product ``g' dRic/d(w(e), w(v))``.

    Args:
        edges: an ``(m, 2)`` edge array or a scene-like object (as :func:`onnverify.topology.forman_ricci`).
        g_ricci: ``(m,)`` upstream gradient ``dL/dRic_F``.
        edge_weight: ``(m,)`` positive ``w(e)`` (default: the scene's, or 1).
        node_weight: ``(n,)`` positive ``w(v)`` (default: the scene's, or 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).

    Returns:
        ``(ricci, g_edge_weight, g_node_weight)`` of shapes ``(m,)``, ``(m,)``, ``(n,)``.
    """
    g = resolve_graph(edges, edge_weight, node_weight, n_nodes=n_nodes)
    up = as_float_array(g_ricci, field="g_ricci", shape=(g.n_edges,))
    if g.n_edges == 0:
        return np.zeros(0), np.zeros(0), np.zeros(g.n_nodes)
    i, j, n = g.edges[:, 0], g.edges[:, 1], g.n_nodes
    we, wv = g.edge_weight, g.node_weight
    rw = np.sqrt(we)
    s = np.bincount(i, 1.0 / rw, minlength=n) + np.bincount(j, 1.0 / rw, minlength=n)
    wi, wj = wv[i], wv[j]
    ric = 2.0 * (wi + wj) - rw * (wi * s[i] + wj * s[j])
    g_node = np.bincount(i, up * (2.0 - rw * s[i]), minlength=n) + np.bincount(j, up * (2.0 - rw * s[j]), minlength=n)
    a = -wv * (np.bincount(i, up * rw, minlength=n) + np.bincount(j, up * rw, minlength=n))
    g_edge = -up * (wi * s[i] + wj * s[j]) / (2.0 * rw) - (a[i] + a[j]) / (2.0 * we * rw)
    return ric, g_edge, g_node


def ricci_loss(edges: Any, edge_weight: Any = None, node_weight: Any = None, *, n_nodes: int | None = None,
               centered: bool = False) -> LossGradient:
    """``L_ricci = sum_e Ric_F(e)^2`` (eq:onn_ricci_loss) and its gradient in ``w(e)``, ``w(v)``.

    Args:
        edges: an ``(m, 2)`` edge array or a scene-like object.
        edge_weight: ``(m,)`` positive edge weights (default: the scene's, or 1).
        node_weight: ``(n,)`` positive vertex weights (default: the scene's, or 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
        centered: the variance form ``sum_e (Ric_F(e) - mean)^2`` (``L_ricci-internal``).

    Returns:
        A :class:`LossGradient` with gradients ``"edge_weights"`` ``(m,)`` and ``"node_weights"`` ``(n,)``.
    """
    g = resolve_graph(edges, edge_weight, node_weight, n_nodes=n_nodes)
    ric = forman_ricci_vjp(g.edges, np.zeros(g.n_edges), g.edge_weight, g.node_weight, n_nodes=g.n_nodes)[0]
    r = ric - ric.mean() if (centered and ric.size) else ric
    # d/dRic of sum (Ric - mean)^2 is 2 (Ric - mean): the mean's own term sums to zero.
    _, g_edge, g_node = forman_ricci_vjp(g.edges, 2.0 * r, g.edge_weight, g.node_weight, n_nodes=g.n_nodes)
    return LossGradient(float(r @ r), {"edge_weights": g_edge, "node_weights": g_node})


def _constraints(C: Any, n_cols: int) -> sp.csr_array:
    try:
        M = sp.csr_array(C, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"C: expected a (q, m) matrix, got {type(C).__name__}", field="C") from err
    if M.ndim != 2 or M.shape[1] != n_cols:
        raise ShapeError(f"C: expected shape (q, {n_cols}), got {M.shape}", field="C")
    if not np.all(np.isfinite(M.data)):
        raise InvalidValueError("C: expected finite entries", field="C")
    return M


def context_loss(x: Any, C: Any, tau: Any) -> LossGradient:
    """``L_context = ||C x - tau||^2`` (eq:onn_context_loss); gradients ``2 C'(Cx - tau)`` and ``-2 (Cx - tau)``.

    Args:
        x: ``(m,)`` edge signal.
        C: ``(q, m)`` constraint matrix (dense or sparse).
        tau: ``(q,)`` right-hand side.

    Returns:
        A :class:`LossGradient` with gradients ``"x"`` and ``"tau"``.
    """
    x = as_float_array(x, field="x", shape=(None,))
    M = _constraints(C, x.size)
    t = as_float_array(tau, field="tau", shape=(M.shape[0],))
    r = M @ x - t
    return LossGradient(float(r @ r), {"x": 2.0 * (M.T @ r), "tau": -2.0 * r})


def consensus_loss(x: Any, scene: Any, *, x_hat: Any = None, edge_weights: Any = None) -> LossGradient:
    """``L_consensus = 1/2 ||x - x_hat||_W^2 + 1/2 <x, L1 x>`` (eq:onn_consensus_loss), ``W = diag(w)``.

    Args:
        x: ``(m,)`` edge signal.
        scene: the scene (its ``B1``, with ``L1 = B1 B1'``, and defaults for the data below).
        x_hat: ``(m,)`` observed signal (default ``scene.x_hat``).
        edge_weights: ``(m,)`` positive ``w`` (default ``scene.edge_weights``).

    Returns:
        A :class:`LossGradient` with gradients ``"x"``, ``"x_hat"``, ``"edge_weights"``.
    """
    m = scene.n_edges
    x = as_float_array(x, field="x", shape=(m,))
    xh = _scene_array(x_hat, scene, "x_hat", "x_hat", (m,))
    w = _scene_array(edge_weights, scene, "edge_weights", "edge_weights", (m,), positive=True)
    d = x - xh
    Bx = scene.B1.T @ x
    value = 0.5 * float(d @ (w * d)) + 0.5 * float(Bx @ Bx)
    return LossGradient(value, {"x": w * d + scene.B1 @ Bx, "x_hat": -w * d, "edge_weights": 0.5 * d * d})


def connection_loss(states: Any, scene: Any, *, edge_weights: Any = None, transforms: Any = None,
                    offsets: Any = None) -> LossGradient:
    """``L_connection = 1/2 sum_(i,j) w_ij ||T_ij S_j - S_i - r_ij||^2`` (eq:onn_connection_loss).

    Edge ``e = (i, j) = scene.edges[e]``; ``r_ij = 0`` unless the scene (or ``offsets``) has them.

    Args:
        states: ``(n, d)`` node states ``S``.
        scene: the scene (edges; defaults for the data below).
        edge_weights: ``(m,)`` positive ``w_ij`` (default ``scene.edge_weights``).
        transforms: ``(m, d, d)`` ``T_ij`` (default the scene's, identity where absent).
        offsets: ``(m, d)`` ``r_ij`` (default the scene's, zeros where absent).

    Returns:
        A :class:`LossGradient` with gradients ``"states"``, ``"edge_weights"``, ``"offsets"``.
    """
    n, m, dim = scene.n_nodes, scene.n_edges, scene.state_dim
    S = as_float_array(states, field="states", shape=(n, dim))
    w = _scene_array(edge_weights, scene, "edge_weights", "edge_weights", (m,), positive=True)
    T = as_float_array(scene.transforms_or_identity if transforms is None else transforms, field="transforms", shape=(m, dim, dim))
    r = as_float_array(scene.offsets_or_zero if offsets is None else offsets, field="offsets", shape=(m, dim))
    i, j = scene.edges[:, 0], scene.edges[:, 1]
    res = np.einsum("eab,eb->ea", T, S[j]) - S[i] - r
    wr = w[:, None] * res
    g_S = np.zeros_like(S)
    np.add.at(g_S, j, np.einsum("eab,ea->eb", T, wr))
    np.add.at(g_S, i, -wr)
    value = 0.5 * float(np.sum(w * np.sum(res * res, axis=1)))
    return LossGradient(value, {"states": g_S, "edge_weights": 0.5 * np.sum(res * res, axis=1), "offsets": -wr})


def total_loss(x: Any, scene: Any, *, states: Any = None, x_hat: Any = None, edge_weights: Any = None,
               node_weights: Any = None, tau: Any = None, lambda_consensus: float = 1.0,
               lambda_connection: float = 1.0, lambda_context: float = 1.0, lambda_ricci: float = 0.0) -> LossGradient:
    """``L_total`` of eq:onn_unified_loss with weights, plus an optional Ricci term.

    ``L_total = lambda_consensus L_consensus(x) + lambda_connection L_connection(S)
    + lambda_context L_context(x) + lambda_ricci L_ricci(w(e), w(v))``. The edge weights ``w`` are
    one datum shared by the three terms that use them (``W``, ``w_ij``, ``w(e)``), so their
    gradient is the weighted sum of the terms' gradients.

    Args:
        x: ``(m,)`` edge signal.
        scene: the scene (graph, ``C``, and defaults for every datum below).
        states: ``(n, d)`` node states (default ``scene.states``).
        x_hat: ``(m,)`` observed signal (default ``scene.x_hat``).
        edge_weights: ``(m,)`` positive (default ``scene.edge_weights``).
        node_weights: ``(n,)`` positive (default ``scene.node_weights``).
        tau: ``(q,)`` (default ``scene.tau``).
        lambda_consensus: weight of ``L_consensus`` (paper: 1), >= 0.
        lambda_connection: weight of ``L_connection`` (paper: 1), >= 0.
        lambda_context: weight of ``L_context`` (paper: 1), >= 0.
        lambda_ricci: weight of ``L_ricci`` (paper: not in eq:onn_unified_loss, 0), >= 0.

    Returns:
        A :class:`LossGradient` with gradients ``"x"``, ``"states"``, ``"x_hat"``,
        ``"edge_weights"``, ``"node_weights"``, ``"tau"`` and the four unweighted ``terms``.
    """
    lam = {}
    for name, v in (("lambda_consensus", lambda_consensus), ("lambda_connection", lambda_connection),
                    ("lambda_context", lambda_context), ("lambda_ricci", lambda_ricci)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v) or v < 0:
            raise InvalidValueError(f"{name}={v!r}: expected a finite number >= 0", field=name)
        lam[name] = float(v)
    m, n = scene.n_edges, scene.n_nodes
    w = _scene_array(edge_weights, scene, "edge_weights", "edge_weights", (m,), positive=True)
    wv = _scene_array(node_weights, scene, "node_weights", "node_weights", (n,), positive=True)
    S = _scene_array(states, scene, "states", "states", (n, scene.state_dim))
    t = _scene_array(tau, scene, "tau", "tau", (scene.n_constraints,))
    cons = consensus_loss(x, scene, x_hat=x_hat, edge_weights=w)
    conn = connection_loss(S, scene, edge_weights=w)
    ctx = context_loss(x, scene.C, t)
    ric = ricci_loss(scene.edges, w, wv, n_nodes=n)
    lc, ln, lx, lr = lam["lambda_consensus"], lam["lambda_connection"], lam["lambda_context"], lam["lambda_ricci"]
    value = lc * cons.value + ln * conn.value + lx * ctx.value + lr * ric.value
    grad = {
        "x": lc * cons.gradient["x"] + lx * ctx.gradient["x"],
        "states": ln * conn.gradient["states"],
        "x_hat": lc * cons.gradient["x_hat"],
        "edge_weights": lc * cons.gradient["edge_weights"] + ln * conn.gradient["edge_weights"] + lr * ric.gradient["edge_weights"],
        "node_weights": lr * ric.gradient["node_weights"],
        "tau": lx * ctx.gradient["tau"],
    }
    terms = {"consensus": cons.value, "connection": conn.value, "context": ctx.value, "ricci": ric.value}
    return LossGradient(float(value), grad, terms)
