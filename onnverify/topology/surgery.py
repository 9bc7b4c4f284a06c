"""Discrete topological neck surgery (alg:neck_surgery), with every choice the paper leaves open.

Phase 1, neck detection: the 1-cycles of ``G_C(t)`` with ``pers(gamma) = death - birth < eps_neck``.
A cycle of the bare graph never dies (no 2-simplices), so persistence is computed on the
**clique complex up to dimension 2** of the filtration ``f_t`` (eq:filtration_function, vertex
convention ``"zero"``): a cycle dies when triangles fill it. Only finite, non-zero bars can be
unstable. The cycle ``gamma`` of a bar is represented by its birth edge (gudhi's persistence
pair) plus a shortest path between its ends in the sublevel graph at its birth value without
that edge: a cycle born at that value.

Phase 2, curvature validation, exactly as written: ``gamma`` is validated when
``mean_{e in gamma} |Ric_F(e)| > mean_E Ric_F + 2 sigma_Ric`` (``sigma_Ric`` the population
standard deviation over all edges). Note that the left side takes absolute values and the right
side does not.

Phase 3, surgical correction. "Minimum cut edges ``E_cut`` of ``E_gamma``": removing one edge
breaks a cycle, so ``E_cut`` is one edge, the one of largest ``|Ric_F|`` on ``gamma`` (it is on a
cycle, so never a bridge: connectivity is kept). A cycle that an earlier cut already broke is
skipped. ``E_new`` is empty (the paper does not say what to add). "Update edge weights to
minimize curvature variance": with ``reweight=True`` the remaining edge weights are moved
within ``[w / weight_ratio, w * weight_ratio]`` by L-BFGS-B on ``L_ricci-internal`` from the
current weights (it never ends above its start).

The theorem's three properties (thm:neck_surgery) are claims, not guarantees of this code;
:mod:`certificates` measures them (claim ``NS.surgery``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from onnverify.errors import InvalidValueError
from onnverify.topology._internal.graph_input import resolve_graph
from onnverify.topology.curvature import forman_ricci, ricci_internal_loss
from onnverify.topology.filtration import edge_filtration
from onnverify.topology.persistence import simplex_tree

__all__ = ["NeckCycle", "SurgeryResult", "neck_surgery"]


@dataclass(frozen=True)
class NeckCycle:
    """One short-lived 1-cycle ``gamma`` of Phase 1 and what Phases 2-3 did with it (alg:neck_surgery).

    Values are those of ``f_t`` (eq:filtration_function) on the clique complex; edge indices
    are rows of the input ``edges``.

    Attributes:
        birth: the filtration value at which ``gamma`` appears (its birth edge enters).
        death: the value at which triangles fill ``gamma`` (finite: only finite bars are kept).
        persistence: ``pers(gamma) = death - birth``, with ``0 < pers(gamma) < eps_neck``.
        birth_edge: index of the edge that closes ``gamma`` (gudhi's persistence pair).
        edge_indices: ``E_gamma``, the sorted indices of the edges of ``gamma``: the birth edge
            plus a shortest path between its ends in the sublevel graph at ``birth``.
        ric_avg: ``Ric_avg = mean_{e in E_gamma} |Ric_F(e)|`` (eq:forman_ricci), Phase 2.
        validated: ``Ric_avg > mean_E Ric_F + 2 sigma_Ric`` (the threshold of
            :attr:`SurgeryResult.threshold`).
        cut_edge: index of the edge removed for ``gamma`` in Phase 3 (the edge of ``E_gamma``
            with the largest ``|Ric_F|``, ties to the smaller index); ``None`` when ``gamma`` was
            not validated, or was already broken by an earlier cut.
    """

    birth: float
    death: float
    persistence: float
    birth_edge: int
    edge_indices: tuple[int, ...]
    ric_avg: float
    validated: bool
    cut_edge: int | None  # the edge removed for it, None if validated but already broken / not validated


@dataclass(frozen=True)
class SurgeryResult:
    """The corrected graph ``G'_C(t) = (V, E minus E_cut)`` of alg:neck_surgery and what changed.

    Scene-like (``edges``, weights, ``n_nodes``, ``states``), so every topology function
    accepts it. ``C`` and ``tau`` of the input are not carried: removing edges changes the
    cycle space, so the caller rebuilds them for ``G'``.

    Attributes:
        edges: ``(m', 2)`` int64 edges of ``G'``, the input edges minus ``E_cut``, in input order.
        edge_weights: ``(m',)`` weights ``w(e) > 0`` of ``G'``; after the Phase 3 update when
            ``reweighted`` (each within ``[w / weight_ratio, w * weight_ratio]`` of its input
            value), otherwise the input weights.
        node_weights: ``(n,)`` vertex weights ``w(v)``, unchanged.
        n_nodes: ``n``, unchanged (surgery removes edges only, never vertices).
        states: the node states ``S_i(t)`` as given (``(n, d)``, or ``(n,)``), unchanged.
        removed: sorted indices (into the input edges) of ``E_cut``, one per validated cycle
            that was still intact.
        kept: ``(m',)`` int64, ``kept[k]`` is the input index of ``edges[k]``.
        cycles: every Phase 1 neck (``0 < pers < eps_neck``), validated or not, sorted by
            ``(birth, birth_edge)``.
        threshold: the Phase 2 bound ``mean_E Ric_F + 2 sigma_Ric`` on the input graph
            (population standard deviation; 0 for an edgeless graph).
        eps_neck: the persistence threshold ``eps_neck`` the cycles were selected with, in the
            units of ``f_t``.
        reweighted: True when the weight update ran (``reweight=True`` and at least one edge
            was removed).
        optimizer_success: L-BFGS-B's success flag for the weight update; ``False`` also when
            its result was not finite or not better than the start (the input weights are then
            kept); ``None`` when no update ran.
        loss_before: ``L_ricci-internal = sum_e (Ric_F(e) - mean Ric_F)^2`` of the input graph.
        loss_after: the same loss on ``G'`` with its final weights; not guaranteed below
            ``loss_before`` (cutting an edge changes the curvature of its neighbours).
        source: the scene-like input, or ``None`` for plain arrays.
    """

    edges: np.ndarray
    edge_weights: np.ndarray
    node_weights: np.ndarray
    n_nodes: int
    states: np.ndarray
    removed: tuple[int, ...]
    kept: np.ndarray
    cycles: tuple[NeckCycle, ...]
    threshold: float
    eps_neck: float
    reweighted: bool
    optimizer_success: bool | None
    loss_before: float
    loss_after: float
    source: Any = None


def _node_csr(nodes: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(ptr, idx)`` with ``idx[ptr[v]:ptr[v + 1]]`` the positions ``k`` where ``nodes[k] == v``, ascending."""
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(nodes, minlength=n), out=ptr[1:])
    return ptr, np.argsort(nodes, kind="stable")


def _gather(ptr: np.ndarray, idx: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The positions listed for each of ``nodes`` (node after node, each list ascending) and, for
    each, the rank in ``nodes`` of the node it was listed for."""
    counts = ptr[nodes + 1] - ptr[nodes]
    offsets = np.repeat(ptr[nodes] - (np.cumsum(counts) - counts), counts)
    return idx[offsets + np.arange(offsets.size)], np.repeat(np.arange(nodes.size), counts)


class _CurvatureVariance:
    """``z -> L_ricci-internal`` of ``Ric_F`` at ``w(e) = exp(z_e)`` (eq:forman_ricci): the objective of
    the Phase 3 weight update, bit for bit ``ricci_internal_loss(forman_ricci(edges, exp(z), ...))``.

    L-BFGS-B without a gradient takes forward differences: ``m`` evaluations per gradient at
    points that differ from the current iterate in one coordinate, each ``O(m)`` through
    :func:`forman_ricci`'s validation and two ``bincount``s (``O(m^2)`` per gradient). A point that
    differs from the last fully evaluated one (the base) in at most :attr:`PATCH_MAX` weights
    ``K`` is evaluated by redoing only what ``K`` changes, with the same floating-point operations
    in the same order: ``1 / sqrt(w)`` on ``K`` (correctly rounded, elementwise); ``s_v`` at the
    ends of ``K`` as the same sequential ``bincount`` sums over the same edges in the same
    (ascending) order; ``Ric_F`` on the edges at those ends by forman_ricci's elementwise
    expression (in Python floats when ``|K| = 1``: the same IEEE operations); then the loss of the
    whole vector with :func:`ricci_internal_loss`'s arithmetic (``np.exp`` runs on the whole ``z``,
    as in the reference). ``O(m)`` numpy and ``O(degree)`` Python per difference instead of
    ``O(m)`` Python-level validation. Every full evaluation is compared with :func:`forman_ricci`
    and :func:`ricci_internal_loss` themselves: on any difference every later call is the
    reference computation. The iterates, and so the updated weights, are those of the reference.
    """

    PATCH_MAX = 64

    def __init__(self, edges: np.ndarray, node_w: np.ndarray, n: int) -> None:
        self.edges, self.node_w, self.n = edges, node_w, n
        self.i, self.j = edges[:, 0], edges[:, 1]
        self.wi, self.wj = node_w[self.i], node_w[self.j]
        self.by_i, self.by_j = _node_csr(self.i, n), _node_csr(self.j, n)
        ptr, idx = _node_csr(np.concatenate([self.i, self.j]), n)
        self.at_node = (ptr, idx % max(edges.shape[0], 1))  # the edges at each node
        # the same lists as Python lists, for the one-weight differences of a gradient
        per_node = [[idx[ptr[v]:ptr[v + 1]].tolist() for v in range(n)] for ptr, idx in (self.by_i, self.by_j)]
        self.lists = (self.i.tolist(), self.j.tolist(), self.wi.tolist(), self.wj.tolist(), *per_node)
        self.mirrored = True  # False once a full evaluation differed from forman_ricci's
        self.base: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.base_lists: tuple[list[float], list[float], list[float]] | None = None

    def reference(self, z: np.ndarray) -> float:
        """The loss as the weight update wrote it first: forman_ricci, then ricci_internal_loss."""
        return ricci_internal_loss(forman_ricci(self.edges, np.exp(z), self.node_w, n_nodes=self.n))

    def _ric(self, sqrt_w: np.ndarray, s: np.ndarray, e: Any) -> np.ndarray:
        i, j, wi, wj = self.i[e], self.j[e], self.wi[e], self.wj[e]
        return 2.0 * (wi + wj) - sqrt_w * (wi * s[i] + wj * s[j])  # forman_ricci's expression

    def __call__(self, z: np.ndarray) -> float:
        if not self.mirrored:
            return self.reference(z)
        w = np.exp(z)
        if self.base is not None:
            changed = np.flatnonzero(w != self.base[0])  # a NaN differs too
            fresh = w[changed]
            if changed.size <= self.PATCH_MAX and np.all(np.isfinite(fresh) & (fresh > 0)):
                value = self._patched(w, changed)
                if math.isfinite(value):
                    return value
        value = self.reference(z)  # raises as forman_ricci does on a weight that is not finite and > 0
        inv_sqrt = 1.0 / np.sqrt(w)
        s_i = np.bincount(self.i, inv_sqrt, minlength=self.n)
        s_j = np.bincount(self.j, inv_sqrt, minlength=self.n)
        s = s_i + s_j
        ric = self._ric(np.sqrt(w), s, slice(None))
        d = ric - ric.mean()
        if not (np.array_equal(ric, forman_ricci(self.edges, w, self.node_w, n_nodes=self.n))
                and float(np.dot(d, d)) == value):
            self.mirrored = False  # forman_ricci no longer computes as mirrored here
            return value
        self.base = (w, inv_sqrt, s, ric)
        self.base_lists = (inv_sqrt.tolist(), np.sqrt(w).tolist(), s.tolist())
        return value

    def _one_weight(self, w: np.ndarray, k: int) -> np.ndarray:
        """``Ric_F`` when only ``w[k]`` differs from the base, in Python floats: the same IEEE
        operations (``+ * /`` and ``sqrt`` are correctly rounded) in the same order as above."""
        assert self.base is not None and self.base_lists is not None
        i, j, wi, wj, by_i, by_j = self.lists
        inv0, sqrt0, s0 = self.base_lists
        wk = float(w[k])
        inv_k, sqrt_k = 1.0 / math.sqrt(wk), math.sqrt(wk)
        s: dict[int, float] = {}
        for v in (i[k], j[k]):
            s_i = 0.0
            for p in by_i[v]:
                s_i += inv_k if p == k else inv0[p]
            s_j = 0.0
            for p in by_j[v]:
                s_j += inv_k if p == k else inv0[p]
            s[v] = s_i + s_j
        ric = self.base[3].copy()
        for v in (i[k], j[k]):
            for e in (*by_i[v], *by_j[v]):
                a, b = i[e], j[e]
                sq = sqrt_k if e == k else sqrt0[e]
                ric[e] = 2.0 * (wi[e] + wj[e]) - sq * (wi[e] * s.get(a, s0[a]) + wj[e] * s.get(b, s0[b]))
        return ric

    def _patched(self, w: np.ndarray, changed: np.ndarray) -> float:
        assert self.base is not None
        _, inv0, s0, ric = self.base
        if changed.size == 1:
            ric = self._one_weight(w, int(changed[0]))
        elif changed.size:
            inv_sqrt = inv0.copy()
            inv_sqrt[changed] = 1.0 / np.sqrt(w[changed])
            ends = np.unique(np.concatenate([self.i[changed], self.j[changed]]))
            # bincount adds each node's terms in the order given, from 0.0: as the full ones do
            s_i, s_j = (np.bincount(rank, inv_sqrt[pos], minlength=ends.size)
                        for pos, rank in (_gather(*self.by_i, ends), _gather(*self.by_j, ends)))
            s = s0.copy()
            s[ends] = s_i + s_j
            near = np.unique(_gather(*self.at_node, ends)[0])
            ric = ric.copy()
            ric[near] = self._ric(np.sqrt(w[near]), s, near)
        d = ric - ric.mean()  # ricci_internal_loss's arithmetic
        return float(np.dot(d, d))


def _adjacency(edges: np.ndarray, n: int) -> tuple[list[int], list[int], list[int]]:
    """``(ptr, neighbour, edge)``: node ``v``'s neighbours ``neighbour[ptr[v]:ptr[v + 1]]`` through the
    edges ``edge[...]``, in ascending edge index: the order of ``networkx.Graph.adj[v]`` when the
    edges are added in index order (a simple graph: no self-loop, no duplicate)."""
    m = edges.shape[0]
    ends = np.concatenate([edges[:, 0], edges[:, 1]])
    other = np.concatenate([edges[:, 1], edges[:, 0]])
    eid = np.concatenate([np.arange(m), np.arange(m)])
    order = np.lexsort((eid, ends))
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=ptr[1:])
    return ptr.tolist(), other[order].tolist(), eid[order].tolist()


def _shortest_path(adjacency: tuple[list[int], list[int], list[int]], level: list[float], b: float, skip: int,
                   source: int, target: int) -> list[int] | None:
    """A shortest path ``source -> target`` in the sublevel graph ``{e : level[e] <= b, e != skip}``, or
    ``None``: ``networkx.bidirectional_shortest_path`` (what ``nx.shortest_path`` runs unweighted) on
    that graph, step for step, so the same path, ties included. Breadth-first from both ends
    one whole level at a time, the smaller fringe first (the forward one on equal sizes), the
    neighbours in adjacency order; it stops at the first neighbour already reached from the
    other side and joins the two predecessor chains there."""
    if source == target:
        return [source]
    ptr, nbr, eid = adjacency
    pred: dict[int, int | None] = {source: None}
    succ: dict[int, int | None] = {target: None}
    forward, reverse = [source], [target]
    meet = None
    while forward and reverse and meet is None:
        grow, seen, other = (pred, forward, succ) if len(forward) <= len(reverse) else (succ, reverse, pred)
        fringe: list[int] = []
        for v in seen:
            for p in range(ptr[v], ptr[v + 1]):
                k = eid[p]
                if k == skip or not level[k] <= b:
                    continue
                x = nbr[p]
                if x not in grow:
                    fringe.append(x)
                    grow[x] = v
                if x in other:
                    meet = x
                    break
            if meet is not None:
                break
        if grow is pred:
            forward = fringe
        else:
            reverse = fringe
    if meet is None:
        return None
    path: list[int] = []
    w: int | None = meet
    while w is not None:
        path.append(w)
        w = pred[w]
    path.reverse()
    w = succ[path[-1]]
    while w is not None:
        path.append(w)
        w = succ[w]
    return path


def _reweight(edges: np.ndarray, w: np.ndarray, node_w: np.ndarray, n: int, ratio: float) -> tuple[np.ndarray, bool]:
    from scipy.optimize import minimize

    if edges.shape[0] == 0:
        return w, True
    log_w0 = np.log(w)
    loss = _CurvatureVariance(edges, node_w, n)  # the same floats as the reference, O(degree) per difference
    bounds = [(lw - np.log(ratio), lw + np.log(ratio)) for lw in log_w0]
    res = minimize(loss, log_w0, method="L-BFGS-B", bounds=bounds, options={"maxiter": 200})
    if not np.all(np.isfinite(res.x)) or loss.reference(res.x) > loss.reference(log_w0):
        return w, False  # never return weights worse than the start
    return np.exp(res.x), bool(res.success)


def neck_surgery(edges: Any, states: Any = None, *, eps_neck: float, alpha: float = 1.0, beta: float = 1.0,
                 edge_weight: Any = None, node_weight: Any = None, n_nodes: int | None = None,
                 reweight: bool = True, weight_ratio: float = 4.0) -> SurgeryResult:
    """Run alg:neck_surgery on the graph (arrays or a scene) and return the corrected graph.

    Args:
        edges: ``(m, 2)`` edges or a scene-like object.
        states: ``(n, d)`` node states for ``f_t`` (from the scene when omitted).
        eps_neck: the persistence threshold ``eps_neck > 0``.
        alpha, beta: the coefficients of eq:filtration_function.
        reweight: whether to do the weight update of Phase 3.
        weight_ratio: how far (multiplicatively) the weight update may move each weight.
        edge_weight: ``(m,)`` positive edge weights (default 1).
        node_weight: ``(n,)`` positive vertex weights (default 1).
        n_nodes: number of vertices (default ``edges.max() + 1``).
    """
    if not (isinstance(eps_neck, (int, float, np.floating)) and np.isfinite(eps_neck) and eps_neck > 0):
        raise InvalidValueError(f"eps_neck={eps_neck!r}: expected a finite threshold > 0", field="eps_neck")
    if not (np.isfinite(weight_ratio) and weight_ratio >= 1):
        raise InvalidValueError(f"weight_ratio={weight_ratio!r}: expected a number >= 1", field="weight_ratio")
    g = resolve_graph(edges, edge_weight, node_weight, n_nodes=n_nodes)
    f = edge_filtration(g.edges, states if states is not None else getattr(edges, "states", None), alpha=alpha,
                        beta=beta, edge_weight=g.edge_weight, node_weight=g.node_weight, n_nodes=g.n_nodes)
    ric = f.curvature
    assert ric is not None
    st = simplex_tree(f, 2)
    st.compute_persistence(persistence_dim_max=True)
    key = {(min(a, b), max(a, b)): k for k, (a, b) in enumerate(g.edges.tolist())}
    adjacency, level = _adjacency(g.edges, g.n_nodes), f.values.tolist()
    threshold = float(ric.mean() + 2.0 * ric.std()) if ric.size else 0.0
    found: list[tuple[float, float, int, tuple[int, ...], float, bool]] = []
    for birth_s, death_s in st.persistence_pairs():
        if len(birth_s) != 2 or len(death_s) != 3:
            continue
        b, d = st.filtration(birth_s), st.filtration(death_s)
        if not (0 < d - b < eps_neck):
            continue
        e0 = key[(min(birth_s), max(birth_s))]
        # every edge present at level b except the birth edge (gudhi breaks ties its own way)
        path = _shortest_path(adjacency, level, b, e0, int(g.edges[e0, 0]), int(g.edges[e0, 1]))
        if path is None:  # pragma: no cover - a birth edge always closes a cycle
            continue
        cyc = tuple(sorted({e0, *(key[(min(u, v), max(u, v))] for u, v in zip(path[:-1], path[1:]))}))
        ric_avg = float(np.abs(ric[list(cyc)]).mean())
        found.append((float(b), float(d), e0, cyc, ric_avg, ric_avg > threshold))
    found.sort(key=lambda c: (c[0], c[2]))
    removed: list[int] = []
    cut_set: set[int] = set()
    cycles: list[NeckCycle] = []
    for b, d, e0, cyc, ric_avg, ok in found:
        cut = None
        if ok and cut_set.isdisjoint(cyc):
            cut = max(cyc, key=lambda k: (abs(ric[k]), -k))
            removed.append(cut)
            cut_set.add(cut)
        cycles.append(NeckCycle(b, d, d - b, e0, cyc, ric_avg, ok, cut))
    kept = np.setdiff1d(np.arange(g.n_edges), np.array(removed, dtype=np.int64))
    new_edges = g.edges[kept]
    new_w = g.edge_weight[kept]
    optimizer_success: bool | None = None
    if reweight and removed:
        new_w, optimizer_success = _reweight(new_edges, new_w, g.node_weight, g.n_nodes, weight_ratio)
    loss_after = ricci_internal_loss(forman_ricci(new_edges, new_w, g.node_weight, n_nodes=g.n_nodes))
    s = np.asarray(states if states is not None else getattr(edges, "states"), dtype=np.float64)
    return SurgeryResult(edges=new_edges, edge_weights=new_w, node_weights=g.node_weight, n_nodes=g.n_nodes,
                         states=s, removed=tuple(sorted(removed)), kept=kept, cycles=tuple(cycles),
                         threshold=threshold, eps_neck=float(eps_neck), reweighted=bool(reweight and removed),
                         optimizer_success=optimizer_success, loss_before=ricci_internal_loss(ric),
                         loss_after=loss_after, source=g.source)
