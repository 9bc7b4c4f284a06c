"""Fusion of two semantic maps by the program eq:fusion_obj with the gate eq:correspondence.

Reading of the paper's objective. Summing only over gated pairs rewards matching nothing, so
each object of map A left unmatched pays the gate's price ``eps^2``:

    J(T, M) = sum_{(i,j) in M} [ ||T(p_i^A) - p_j^B||^2 + lam L(c_i^A, c_j^B) ] + eps^2 (n_A - |M|)

over transforms ``T`` (rigid, or similarity with ``scale=True``) and one-to-one partial
matchings ``M``; ``L`` is the 0/1 label loss eq:label_loss. A pair can only be in an optimal
``M`` if its cost is below ``eps^2``, hence ``||T(p_i) - p_j|| < eps`` (eq:correspondence),
and a label conflict is never matched once ``lam >= eps^2``.

``J`` is minimized by block-coordinate descent: the optimal matching for fixed ``T``
(:func:`onnverify.fusion._internal.assignment.assign`) alternates with the closed-form Umeyama
transform for fixed ``M``. Each step minimizes ``J`` over one block, so the recorded
``J(T_k) = min_M J(T_k, M)`` never increases. Descent stops at the first round that does not
lower ``J`` by more than ``rtol * max(J, eps^2)``; it reaches a local minimum, so the
start matters: an ``init`` transform, or else label-consistent RANSAC over point triplets
(:mod:`onnverify.fusion._internal.ransac`), which recovers misalignments far larger than ``eps``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from onnverify.errors import FusionError, InvalidValueError
from onnverify.fusion._internal.assignment import assign
from onnverify.fusion._internal.ransac import ransac_hypotheses
from onnverify.fusion.posterior import fuse_posteriors
from onnverify.fusion.semantic_map import SemanticMap
from onnverify.fusion.transform import RigidTransform, estimate_transform

__all__ = ["FusionResult", "LabelConflict", "fuse"]


@dataclass(frozen=True)
class LabelConflict:
    """A matched pair whose labels differ, and the label the fused map keeps.

    Attributes:
        index_a: object index in map A.
        index_b: object index in map B.
        label_a: its label in map A.
        label_b: its label in map B.
        fused_label: the label of the fused object (posterior argmax, or ``label_b``).
    """

    index_a: int
    index_b: int
    label_a: str
    label_b: str
    fused_label: str


@dataclass(frozen=True, eq=False)
class FusionResult:
    """Result of :func:`fuse`: the transform ``T*`` (A's frame -> B's frame), correspondences, fused map.

    Attributes:
        map_a, map_b: the input maps (A is moved onto B).
        eps: gating radius of eq:correspondence; lam: weight of eq:label_loss.
        transform: ``T*``; ``rotation``, ``translation``, ``scale`` are its parts.
        matches: (k, 2) read-only array of index pairs ``(i, j)`` (object i of A, object j of B).
        match_costs: their ``||T p_i - q_j||^2 + lam L(c_i, c_j)``.
        objective_history: ``J(T_k)`` after round k (round 0: the start); never increases.
        label_conflicts: matched pairs whose labels differ (:class:`LabelConflict`).
        fused: B's objects, matched ones merged with their A partner (mean position, fused
            posterior), then A's unmatched objects moved into B's frame.
        sources: ``sources[f] = (i, j)``, where fused object f came from (-1: absent there).
        converged: descent stopped because ``J`` stopped decreasing (not at ``max_iter``).
        n_iter: rounds of descent run.
        initialization: ``"given"`` (``init=``), ``"ransac"`` or ``"identity"`` (tiny maps).
        n_hypotheses: RANSAC hypotheses scored (0 unless ``initialization == "ransac"``).
    """

    map_a: SemanticMap
    map_b: SemanticMap
    eps: float
    lam: float
    transform: RigidTransform
    matches: np.ndarray
    match_costs: np.ndarray
    objective_history: tuple[float, ...]
    label_conflicts: tuple[LabelConflict, ...]
    fused: SemanticMap
    sources: tuple[tuple[int, int], ...]
    converged: bool
    n_iter: int
    initialization: str
    n_hypotheses: int

    @property
    def rotation(self) -> np.ndarray:
        """``R`` of ``T*``."""
        return self.transform.rotation

    @property
    def translation(self) -> np.ndarray:
        """``t`` of ``T*``."""
        return self.transform.translation

    @property
    def scale(self) -> float:
        """``s`` of ``T*`` (1 for a rigid fit)."""
        return self.transform.scale

    @property
    def objective(self) -> float:
        """``J(T*)``: the smallest value of the history (the last one, unless rounding made the
        final round's value larger by a few ulps; ``T*`` is the transform that attained it)."""
        return min(self.objective_history)


def _check_positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"{name}: expected a number, got {value!r}", field=name) from err
    if not np.isfinite(v) or v <= 0:
        raise FusionError(f"{name}: expected a finite value > 0, got {value!r}", field=name)
    return v


def _descend(A, ca, tree_b, cb, T0, *, eps, lam, scale, max_iter, tolerance):
    T = T0
    matches, costs, J = assign(T.apply(A), ca, tree_b, cb, eps=eps, lam=lam)
    history = [J]
    best = (T, matches, costs, J)
    converged = False
    for _ in range(max_iter):
        if matches.shape[0] == 0:
            converged = True  # nothing to fit: J = n_A eps^2 is constant near T
            break
        T_new = estimate_transform(A[matches[:, 0]], tree_b.data[matches[:, 1]], scale=scale)
        m_new, c_new, J_new = assign(T_new.apply(A), ca, tree_b, cb, eps=eps, lam=lam)
        history.append(J_new)
        if J_new < best[3]:
            best = (T_new, m_new, c_new, J_new)
        if J - J_new <= tolerance * max(J, eps * eps) or np.array_equal(m_new, matches):
            converged = True
            break
        T, matches, costs, J = T_new, m_new, c_new, J_new
    return best, history, converged


def _fuse_maps(map_a: SemanticMap, map_b: SemanticMap, T: RigidTransform, matches: np.ndarray):
    TA = T.apply(map_a.positions)
    classes = None
    if map_a.posteriors is not None and map_b.posteriors is not None:
        classes = tuple(sorted(set(map_a.classes) | set(map_b.classes)))

    def embed(m: SemanticMap, rows) -> np.ndarray:
        out = np.zeros((len(rows), len(classes)))
        cols = [classes.index(c) for c in m.classes]
        out[:, cols] = m.posteriors[rows]
        return out

    partner = dict(zip(matches[:, 0].tolist(), matches[:, 1].tolist()))
    partner_b = {j: i for i, j in partner.items()}
    positions, labels, ids, sources, posts = [], [], [], [], []
    conflicts = []
    fused_post = None
    if classes is not None and matches.shape[0]:
        pa = embed(map_a, matches[:, 0])
        pb = embed(map_b, matches[:, 1])
        fused_post = dict(zip(matches[:, 1].tolist(), fuse_posteriors(np.stack([pa, pb]))))
    for j in range(len(map_b)):
        i = partner_b.get(j, -1)
        label_b = map_b.labels[j]
        if i < 0:
            positions.append(map_b.positions[j])
            labels.append(label_b)
            if classes is not None:
                posts.append(embed(map_b, [j])[0])
        else:
            positions.append(0.5 * (TA[i] + map_b.positions[j]))
            if classes is not None:
                post = fused_post[j]
                posts.append(post)
                label = classes[int(np.argmax(post))]
            else:
                label = label_b  # without posteriors the reference map B is trusted
            labels.append(label)
            if map_a.labels[i] != label_b:
                conflicts.append(LabelConflict(i, j, map_a.labels[i], label_b, label))
        ids.append(map_b.ids[j])
        sources.append((i, j))
    taken = set(ids)
    for i in range(len(map_a)):
        if i in partner:
            continue
        positions.append(TA[i])
        labels.append(map_a.labels[i])
        if classes is not None:
            posts.append(embed(map_a, [i])[0])
        new_id = map_a.ids[i] if map_a.ids[i] not in taken else f"a:{map_a.ids[i]}"
        ids.append(new_id)
        taken.add(new_id)
        sources.append((i, -1))
    fused = SemanticMap(
        np.array(positions),
        tuple(labels),
        np.array(posts) if classes is not None else None,
        classes=classes,
        ids=tuple(ids),
        name=f"fused({map_a.name},{map_b.name})",
    )
    return fused, tuple(sources), tuple(conflicts)


def fuse(
    map_a: SemanticMap,
    map_b: SemanticMap,
    *,
    eps: float,
    lam: float,
    scale: bool = False,
    init: RigidTransform | None = None,
    max_iter: int = 100,
    rtol: float = 1e-12,
    seed: int = 0,
    ransac_samples: int = 64,
    ransac_neighbours: int = 8,
    max_hypotheses: int = 4096,
    scale_range: tuple[float, float] = (0.5, 2.0),
    tolerance: float | None = None,
) -> FusionResult:
    """Fuse ``map_a`` into ``map_b``: ``T* = argmin_T J(T)`` (eq:fusion_obj, gate eq:correspondence).

    Args:
        map_a, map_b: the semantic maps (eq:maps), of the same dimension.
        eps: gating radius in map units (> 0); an unmatched object of A costs ``eps^2``.
        lam: weight (>= 0) of the label loss eq:label_loss; ``lam >= eps^2`` forbids conflicts.
        scale: fit a similarity ``s R p + t`` instead of a rigid transform.
        init: start transform; default: label-consistent RANSAC over point triplets.
        max_iter: most rounds of descent per start.
        rtol: stop when a round lowers ``J`` by at most ``rtol * max(J, eps^2)`` (relative).
        seed: seed of the RANSAC sampler (results are deterministic for a seed).
        ransac_samples: triplets of A sampled; ransac_neighbours: a triplet's other two
            objects are among the first object's ``ransac_neighbours`` nearest neighbours.
        max_hypotheses: most triplet matches scored (a random subset beyond it).
        scale_range: ``(min, max)`` scale a similarity hypothesis may have.
        tolerance: deprecated name of ``rtol`` (0.1.x; warns).

    Without ``init`` each of the three best RANSAC hypotheses is refined and the lowest ``J``
    wins. Maps with fewer than 3 objects start from
    the identity. Posteriors of matched objects fuse by the normalized geometric mean.
    Raises ``FusionError`` for maps of different dimension, ``eps <= 0``, ``lam < 0``, or
    when no hypothesis aligns any label-consistent triplet (pass ``init``).
    """
    from onnverify._internal.deprecation import renamed_keyword

    rtol = renamed_keyword("fuse", "tolerance", tolerance, "rtol", rtol, 1e-12)
    if not isinstance(map_a, SemanticMap) or not isinstance(map_b, SemanticMap):
        raise FusionError(
            f"map_a, map_b: expected SemanticMap, got {type(map_a).__name__} and {type(map_b).__name__}",
            field="map_a",
        )
    if map_a.dim != map_b.dim:
        raise FusionError(
            f"map_b: expected positions of dimension {map_a.dim} like map_a, got {map_b.dim}", field="map_b"
        )
    eps = _check_positive("eps", eps)
    try:
        lam_f = float(lam)
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"lam: expected a number, got {lam!r}", field="lam") from err
    if not np.isfinite(lam_f) or lam_f < 0:
        raise FusionError(f"lam: expected a finite value >= 0, got {lam!r}", field="lam")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise InvalidValueError(f"max_iter: expected an integer >= 1, got {max_iter!r}", field="max_iter")
    smin, smax = scale_range
    if not (0 < smin <= smax < np.inf):
        raise InvalidValueError(f"scale_range: expected 0 < min <= max, got {scale_range!r}", field="scale_range")
    if init is not None and (not isinstance(init, RigidTransform) or init.dim != map_a.dim):
        raise FusionError(f"init: expected a RigidTransform of dimension {map_a.dim}, got {init!r}", field="init")

    names = {c: k for k, c in enumerate(sorted(set(map_a.labels) | set(map_b.labels)))}
    ca = np.array([names[c] for c in map_a.labels])
    cb = np.array([names[c] for c in map_b.labels])
    A, B = map_a.positions, map_b.positions
    tree_b = cKDTree(B)
    n_hyp = 0
    if init is not None:
        starts, how = [init], "given"
    elif len(map_a) < 3 or len(map_b) < 3:
        starts, how = [RigidTransform.identity(map_a.dim)], "identity"
    else:
        rng = np.random.default_rng(seed)
        starts, n_hyp, why = ransac_hypotheses(
            A, ca, B, cb, tree_b, eps=eps, scale=scale, scale_range=(smin, smax), rng=rng,
            n_samples=ransac_samples, neighbours=ransac_neighbours, max_hypotheses=max_hypotheses, n_best=3,
        )
        how = "ransac"
        if not starts:
            raise FusionError(
                f"{why} (eps={eps:g}); the maps may not overlap: pass init= with a rough transform",
                field="map_a",
            )
    runs = [
        _descend(A, ca, tree_b, cb, T0, eps=eps, lam=lam_f, scale=scale, max_iter=max_iter, tolerance=rtol)
        for T0 in starts
    ]
    (T, matches, costs, _J), history, converged = min(runs, key=lambda run: run[0][3])
    fused, sources, conflicts = _fuse_maps(map_a, map_b, T, matches)
    matches.setflags(write=False)
    costs.setflags(write=False)
    return FusionResult(
        map_a=map_a, map_b=map_b, eps=eps, lam=lam_f, transform=T, matches=matches, match_costs=costs,
        objective_history=tuple(history), label_conflicts=conflicts, fused=fused, sources=sources,
        converged=converged, n_iter=len(history) - 1, initialization=how, n_hypotheses=n_hyp,
    )
