"""The contextual topology distance ``D_context(t1, t2)`` (eq:contextual_distance).

``D_context = d_PH(G_C(t1), G_C(t2)) + ||C(t1) - C(t2)||_F + ||tau(t1) - tau(t2)||_2``.

``d_PH`` compares the diagrams of each scene's own filtration ``f_t`` (eq:filtration_function,
bare graph, ``H0`` and ``H1``, vertex convention ``"zero"``), so it is defined for any two
scenes. The two other terms compare ``C`` column by column and ``tau`` entry by entry, so they
need the same cycles over the same edges:

* the same undirected edge set listed in a different order (or with reversed orientations) is
  aligned to scene ``a``: ``C_b``'s columns are permuted and a column is negated where the edge
  is reversed (an edge signal changes sign with its orientation);
* different edge sets, or ``C`` of different shapes, or ``tau`` of different lengths raise
  :class:`onnverify.errors.ShapeError`: without an edge correspondence (a ``SceneSequence``'s
  transition map) the Frobenius term is not defined.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from onnverify.errors import InvalidValueError, ShapeError
from onnverify.topology._internal.graph_input import as_float_array, resolve_graph
from onnverify.topology.diagram_distance import ph_distance
from onnverify.topology.filtration import edge_filtration
from onnverify.topology.persistence import diagrams

__all__ = ["ContextDistance", "context_distance"]


@dataclass(frozen=True)
class ContextDistance:
    """The three terms of ``D_context(t1, t2)`` (eq:contextual_distance) and their sum.

    ``float(result)`` is ``total``. Every term is a non-negative real; the sum adds quantities
    of different units (filtration values, entries of ``C``, units of ``tau``), exactly as the
    paper's definition does, so compare terms separately when the units matter.

    Attributes:
        total: ``D_context = d_ph + c_frobenius + tau_norm``.
        d_ph: ``d_PH(G_C(t1), G_C(t2))``, the bottleneck distance between the ``H0``/``H1``
            diagrams of the two scenes' filtrations ``f_t`` (eq:filtration_function): the max
            over dimensions, or the ``dim_weights``-weighted sum. In the units of ``f_t``
            (``alpha`` times state units plus ``beta`` times ``|Ric_F|``).
        c_frobenius: ``||C(t1) - C(t2)||_F`` after aligning ``scene_b``'s edges to
            ``scene_a``'s order (columns permuted, negated for a reversed edge).
        tau_norm: ``||tau(t1) - tau(t2)||_2``, in the units of ``tau``.
        scene_a: the scene at ``t1`` the distance was computed from (not copied).
        scene_b: the scene at ``t2`` (not copied).
    """

    total: float
    d_ph: float
    c_frobenius: float
    tau_norm: float
    scene_a: Any
    scene_b: Any

    def __float__(self) -> float:
        return self.total


def _dense(mat: Any, field: str) -> np.ndarray:
    if mat is None:
        raise InvalidValueError(f"{field}: eq:contextual_distance needs the cycle constraints C and tau, got None",
                                field=field)
    if hasattr(mat, "toarray"):
        mat = mat.toarray()
    return np.asarray(mat, dtype=np.float64)


def _align(edges_a: np.ndarray, edges_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column permutation and signs taking scene b's edges to scene a's order."""
    if edges_a.shape != edges_b.shape:
        raise ShapeError(f"scene_b.edges: {edges_b.shape[0]} edges, scene_a has {edges_a.shape[0]}; "
                         f"||C1 - C2||_F needs the same edge set", field="scene_b.edges")
    key_b = {(min(u, v), max(u, v)): k for k, (u, v) in enumerate(edges_b.tolist())}
    perm = np.empty(edges_a.shape[0], dtype=np.int64)
    sign = np.ones(edges_a.shape[0])
    for k, (u, v) in enumerate(edges_a.tolist()):
        j = key_b.get((min(u, v), max(u, v)))
        if j is None:
            raise ShapeError(f"scene_b.edges: no edge ({u}, {v}) (scene_a.edges[{k}]); ||C1 - C2||_F needs the same "
                             f"edge set (align the scenes through a SceneSequence correspondence)",
                             field="scene_b.edges", index=k)
        perm[k] = j
        if edges_b[j, 0] != u:
            sign[k] = -1.0
    return perm, sign


def context_distance(scene_a: Any, scene_b: Any, *, alpha: float = 1.0, beta: float = 1.0,
                     dim_weights: Sequence[float] | None = None) -> ContextDistance:
    """``D_context(t1, t2)`` of eq:contextual_distance between two scene-like objects.

    Each scene needs ``edges``, ``states``, ``n_nodes``, ``C``, ``tau`` (weights optional).
    ``d_PH`` is :func:`~onnverify.topology.diagram_distance.ph_distance` (max over ``H0``, ``H1``
    unless ``dim_weights`` are given) of the two scenes' diagrams.

    Args:
        scene_a, scene_b: the scenes at ``t1`` and ``t2``.
        alpha, beta: the coefficients of eq:filtration_function.
        dim_weights: weights of the dimensions in ``d_PH`` (default: the max).
    """
    for name, sc in (("scene_a", scene_a), ("scene_b", scene_b)):
        for attr in ("edges", "states", "n_nodes", "C", "tau"):
            if not hasattr(sc, attr):
                raise InvalidValueError(f"{name}.{attr}: missing (expected a Scene or an object with edges, "
                                        f"states, n_nodes, C, tau)", field=f"{name}.{attr}")
    ga, gb = resolve_graph(scene_a), resolve_graph(scene_b)
    fa = edge_filtration(scene_a, alpha=alpha, beta=beta)
    fb = edge_filtration(scene_b, alpha=alpha, beta=beta)
    d_ph = ph_distance(diagrams(fa), diagrams(fb), dim_weights=dim_weights)
    ca, cb = _dense(scene_a.C, "scene_a.C"), _dense(scene_b.C, "scene_b.C")
    ta = as_float_array(_dense(scene_a.tau, "scene_a.tau").ravel(), field="scene_a.tau", shape=(None,))
    tb = as_float_array(_dense(scene_b.tau, "scene_b.tau").ravel(), field="scene_b.tau", shape=(None,))
    perm, sign = _align(ga.edges, gb.edges)
    if ca.ndim != 2 or ca.shape[1] != ga.n_edges:
        raise ShapeError(f"scene_a.C: expected (r, {ga.n_edges}), got {ca.shape}", field="scene_a.C")
    if cb.shape != ca.shape:
        raise ShapeError(f"scene_b.C: shape {cb.shape} differs from scene_a.C {ca.shape}", field="scene_b.C")
    if tb.shape != ta.shape:
        raise ShapeError(f"scene_b.tau: length {tb.size} differs from scene_a.tau {ta.size}", field="scene_b.tau")
    as_float_array(ca, field="scene_a.C", shape=(None, None))
    as_float_array(cb, field="scene_b.C", shape=(None, None))
    cb_aligned = cb[:, perm] * sign[None, :]
    c_fro = float(np.linalg.norm(ca - cb_aligned, "fro"))
    tau_norm = float(np.linalg.norm(ta - tb))
    return ContextDistance(total=d_ph + c_fro + tau_norm, d_ph=d_ph, c_frobenius=c_fro, tau_norm=tau_norm,
                           scene_a=scene_a, scene_b=scene_b)
