"""Scenes from observations: a (fused) semantic map, relations computed from geometry, rules.

Relations (``RelationThresholds``, all distances in map units, metres in the examples), for
objects ``a != b`` at positions ``p_a, p_b``:

* ``On(a, b)`` (3-D maps only): ``on_min_height_m < p_a[up] - p_b[up] <= on_height_m`` and the distance
  across the up axis ``||(p_a - p_b) without up|| <= on_radius_m`` ("a rests on b"; the minimum
  gap keeps objects standing side by side on one surface, at heights that differ by noise, apart);
* ``LeftOf(a, b)``: ``||p_a - p_b|| <= near_m`` and ``p_a[lateral] < p_b[lateral] - left_margin_m``
  (only near pairs, so the graph stays sparse; the lateral axis is the map's x axis unless set);
* ``Near(a, b)``: ``||p_a - p_b|| <= near_m``.

A Scene holds one edge per node pair, so each pair keeps its first relation in the order On,
LeftOf, Near (a LeftOf edge therefore also means Near). On and LeftOf edges point from ``a``
to ``b``; a Near edge points from the lower to the higher node index.

Scene built from a map: node ids and labels from the map, state ``S_i`` = position (block
``"position"``) followed by the class posterior (block ``"class_posterior"``) when the map
has one, edge signal ``x_hat`` = the distance between the two objects (``signal="distance"``)
or the height difference ``p_t[up] - p_s[up]`` (``signal="height"``; a potential difference,
so consistent around every cycle, ``C x_hat = 0``). The rules are then applied to the scene
(:func:`onnverify.ontology.apply_rules`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from onnverify.errors import InvalidValueError
from onnverify.fusion import FusionResult, RigidTransform, SemanticMap, fuse, fuse_posteriors
from onnverify.ontology import PAPER_RULES, InferenceSet, Rule, apply_rules
from onnverify.scene import Scene
from onnverify.sequence import SceneSequence

__all__ = [
    "ObservedScene",
    "ObservedSequence",
    "Relation",
    "RelationThresholds",
    "compute_relations",
    "scene_from_fusion",
    "scene_from_map",
    "sequence_from_frames",
    "split_components",
]


@dataclass(frozen=True)
class RelationThresholds:
    """Thresholds of the geometric relations (module docstring); lengths in map units.

    Attributes:
        near_m: ``Near``/``LeftOf`` radius.
        on_height_m, on_min_height_m: range of the height gap of ``On``.
        on_radius_m: largest distance across the up axis for ``On``.
        left_margin_m: lateral margin of ``LeftOf``.
        up_axis, lateral_axis: coordinate indices of "up" and of "left to right".
    """

    near_m: float = 0.5
    on_height_m: float = 0.3
    on_min_height_m: float = 0.02
    on_radius_m: float = 0.3
    left_margin_m: float = 0.05
    up_axis: int = 2
    lateral_axis: int = 0

    def __post_init__(self) -> None:
        for name in ("near_m", "on_height_m", "on_radius_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InvalidValueError(f"{name}: expected a finite value > 0, got {v!r}", field=name)
        if not (np.isfinite(self.on_min_height_m) and 0 <= self.on_min_height_m < self.on_height_m):
            raise InvalidValueError(
                f"on_min_height_m: expected 0 <= value < on_height_m={self.on_height_m}, got {self.on_min_height_m!r}",
                field="on_min_height_m",
            )
        if not (np.isfinite(self.left_margin_m) and self.left_margin_m >= 0):
            raise InvalidValueError(f"left_margin_m: expected a finite value >= 0, got {self.left_margin_m!r}",
                                    field="left_margin_m")
        for name in ("up_axis", "lateral_axis"):
            if getattr(self, name) not in (0, 1, 2):
                raise InvalidValueError(f"{name}: expected 0, 1 or 2, got {getattr(self, name)!r}", field=name)
        if self.up_axis == self.lateral_axis:
            raise InvalidValueError("lateral_axis: expected an axis different from up_axis", field="lateral_axis")


@dataclass(frozen=True)
class Relation:
    """``relation(source, target)`` between objects (indices into the map), with their distance."""

    source: int
    target: int
    relation: str
    distance: float


def compute_relations(smap: SemanticMap, *, thresholds: RelationThresholds = RelationThresholds()) -> tuple[Relation, ...]:
    """The relations On, LeftOf, Near between objects of ``smap``, one per pair, sorted by (source, target).

    ``thresholds`` fixes the geometry (module docstring).
    """
    th = thresholds
    P = smap.positions
    d = smap.dim
    if th.lateral_axis >= d or (d == 3 and th.up_axis >= d):
        raise InvalidValueError(f"thresholds: axes must be < the map dimension {d}", field="thresholds")
    radius = max(th.near_m, float(np.hypot(th.on_height_m, th.on_radius_m)))
    pairs = cKDTree(P).query_pairs(radius, output_type="ndarray")
    out = []
    for i, j in pairs.tolist():
        diff = P[i] - P[j]
        dist = float(np.linalg.norm(diff))
        rel = None
        if d == 3:
            across = float(np.linalg.norm(np.delete(diff, th.up_axis)))
            dz = float(diff[th.up_axis])
            if across <= th.on_radius_m and th.on_min_height_m < abs(dz) <= th.on_height_m:
                rel = (i, j, "On") if dz > 0 else (j, i, "On")
        if rel is None and dist <= th.near_m:
            dx = float(diff[th.lateral_axis])
            if dx < -th.left_margin_m:
                rel = (i, j, "LeftOf")
            elif dx > th.left_margin_m:
                rel = (j, i, "LeftOf")
            else:
                rel = (min(i, j), max(i, j), "Near")
        if rel is not None:
            out.append(Relation(rel[0], rel[1], rel[2], dist))
    return tuple(sorted(out, key=lambda r: (r.source, r.target)))


@dataclass(frozen=True, eq=False)
class ObservedScene:
    """A scene built from a semantic map: the ``scene`` (with inferred facts in its metadata),
    the rule ``inferences``, the ``relations`` it was built from, the source ``map`` and the
    ``thresholds`` used."""

    scene: Scene
    inferences: InferenceSet
    relations: tuple[Relation, ...]
    map: SemanticMap
    thresholds: RelationThresholds


def scene_from_map(
    smap: SemanticMap,
    *,
    thresholds: RelationThresholds = RelationThresholds(),
    rules: Iterable[Rule] = PAPER_RULES,
    signal: str = "distance",
    name: str | None = None,
    engine: str = "join",
    known_classes: Iterable[str] = (),
) -> ObservedScene:
    """Build the Scene of ``smap`` (module docstring) and apply ``rules`` to a fixed point.

    Args:
        smap: the (fused) semantic map.
        thresholds: geometry of the relations.
        rules: rules applied to the scene (default: the paper's two).
        signal: edge signal ``x_hat``: ``"distance"`` or ``"height"`` (3-D maps).
        name: scene name (default: the map's name).
        engine: rule matcher, ``"join"`` or ``"sparql"``.
        known_classes: classes of your ontology absent from this map (no warning).
    """
    if not isinstance(smap, SemanticMap):
        raise InvalidValueError(f"smap: expected a SemanticMap, got {type(smap).__name__}", field="smap")
    if signal not in ("distance", "height"):
        raise InvalidValueError(f"signal: expected 'distance' or 'height', got {signal!r}", field="signal")
    if signal == "height" and smap.dim != 3:
        raise InvalidValueError("signal: 'height' needs a 3-D map", field="signal")
    relations = compute_relations(smap, thresholds=thresholds)
    P = smap.positions
    states = P if smap.posteriors is None else np.hstack([P, smap.posteriors])
    blocks = [("position", smap.dim)] + ([] if smap.posteriors is None else [("class_posterior", len(smap.classes))])
    starts = np.cumsum([0] + [b[1] for b in blocks])
    if signal == "distance":
        x_hat = [r.distance for r in relations]
    else:
        x_hat = [P[r.target, thresholds.up_axis] - P[r.source, thresholds.up_axis] for r in relations]
    scene = Scene(
        node_ids=smap.ids,
        edges=np.array([(r.source, r.target) for r in relations], dtype=np.int64).reshape(-1, 2),
        states=states,
        node_labels=smap.labels,
        relations=tuple(r.relation for r in relations),
        x_hat=np.array(x_hat, dtype=float),
        state_blocks=tuple((b[0], int(starts[k]), int(starts[k + 1])) for k, b in enumerate(blocks)),
        name=name or smap.name or "observed",
        metadata={"observation": {"map": smap.name, "signal": signal, "thresholds": thresholds.__dict__.copy()}},
    )
    scene, inferences = apply_rules(scene, rules, engine=engine, known_classes=known_classes)
    return ObservedScene(scene, inferences, relations, smap, thresholds)


def split_components(observed: ObservedScene, *, rules: Iterable[Rule] | None = None) -> tuple[ObservedScene, ...]:
    """One ObservedScene per connected component of ``observed.scene`` (largest first).

    The ONN layers need connected scenes; objects far from all others form components of
    their own. Each part is rebuilt from its objects with the same thresholds, signal and
    ``rules`` (default: those of ``observed``), so a rule whose body joins objects of two
    components without any relation between them does not fire on the parts.
    """
    if not isinstance(observed, ObservedScene):
        raise InvalidValueError(f"observed: expected an ObservedScene, got {type(observed).__name__}", field="observed")
    labels = np.asarray(observed.scene.component_labels)
    rules = observed.inferences.rules if rules is None else tuple(rules)
    signal = observed.scene.metadata.get("observation", {}).get("signal", "distance")
    m = observed.map
    parts = []
    for comp in sorted(set(labels.tolist()), key=lambda c: (-int(np.sum(labels == c)), int(np.argmax(labels == c)))):
        idx = np.flatnonzero(labels == comp)
        sub = SemanticMap(
            m.positions[idx], tuple(m.labels[i] for i in idx), None if m.posteriors is None else m.posteriors[idx],
            classes=m.classes, ids=tuple(m.ids[i] for i in idx), name=f"{observed.scene.name}[{m.ids[idx[0]]}]",
        )
        parts.append(scene_from_map(sub, thresholds=observed.thresholds, rules=rules, signal=signal,
                                    known_classes=set(m.labels) | set(observed.scene.relations)))
    return tuple(parts)


def scene_from_fusion(result: FusionResult, **kwargs) -> ObservedScene:
    """``scene_from_map(result.fused, **kwargs)``: the scene of a fused map (eq:fusion_obj)."""
    return scene_from_map(result.fused, **kwargs)



@dataclass(frozen=True, eq=False)
class ObservedSequence:
    """Scenes from a sequence of observation frames: the ``sequence`` (a SceneSequence whose
    node ids are track ids, so its transition maps phi_k follow the objects), each frame's
    :class:`ObservedScene`, the fusion that registered frame k (``None`` for frame 0) and the
    pose ``T_k`` (frame k -> world, the world being frame 0's coordinates).

    Attributes:
        sequence: the SceneSequence; frames: one ObservedScene per frame;
        fusions: ``fusions[k]`` registered frame k (``None`` for frame 0);
        poses: ``poses[k] = T_k``.
    """

    sequence: SceneSequence
    frames: tuple[ObservedScene, ...]
    fusions: tuple[FusionResult | None, ...]
    poses: tuple[RigidTransform, ...]

    def explain(self, *, candidate_class: str = "CandidateForPickUp") -> Any:
        """The explainability map over the frames (:func:`onnverify.explain.explain_frames`) for ``candidate_class``."""
        from onnverify.explain import explain_frames

        return explain_frames(self.frames, times_s=self.sequence.times_s, candidate_class=candidate_class,
                              fusions=self.fusions)


def sequence_from_frames(
    frames: Sequence[SemanticMap],
    times_s: Sequence[float],
    *,
    eps: float,
    lam: float,
    thresholds: RelationThresholds = RelationThresholds(),
    rules: Iterable[Rule] = PAPER_RULES,
    scale: bool = False,
    signal: str = "distance",
    warm_start: bool = False,
    seed: int = 0,
) -> ObservedSequence:
    """Track objects through observation frames and build one scene per frame.

    Frame 0 defines the world coordinates and the first tracks (its object ids). Frame k is
    fused (eq:fusion_obj) into the map of every track so far (each at its last world position);
    a matched object continues its track (keeps the track's id), an unmatched one starts a new
    track (its own id, suffixed ``@k`` if that id was used before). Frame k's scene holds the
    objects seen in frame k at their world positions ``T_k(p)``; where every frame carries
    posteriors over the same classes, a track's label is the argmax of the normalized
    geometric mean of all its posteriors so far (appendix "Semantic Fusion Probability").
    Args:
        frames: the observation frames, each in its own (camera) coordinates.
        times_s: start time of each frame in seconds, strictly increasing.
        eps, lam, scale, seed: passed to :func:`onnverify.fusion.fuse`.
        thresholds, rules, signal: passed to :func:`scene_from_map`.
        warm_start: start each fusion from the previous pose instead of RANSAC (for small
            motions between frames).
    """
    frames = tuple(frames)
    if not frames:
        raise InvalidValueError("frames: expected at least one SemanticMap", field="frames")
    for k, f in enumerate(frames):
        if not isinstance(f, SemanticMap):
            raise InvalidValueError(f"frames[{k}]: expected a SemanticMap, got {type(f).__name__}", field=f"frames[{k}]")
    rules = tuple(rules)
    with_post = all(f.posteriors is not None for f in frames) and len({f.classes for f in frames}) == 1
    classes = frames[0].classes if with_post else None
    # A class seen in some frame is part of the ontology even in frames where it is absent.
    seen_classes = {c for f in frames for c in f.labels} | set(classes or ())
    # track id -> [last world position, label, posterior history]
    tracks: dict[str, list] = {}
    used: set[str] = set()
    observed, fusions, poses = [], [], []
    for k, f in enumerate(frames):
        if k == 0:
            T, result, track_of = RigidTransform.identity(f.dim), None, {}
        else:
            ref_ids = tuple(tracks)
            ref = SemanticMap(np.array([tracks[t][0] for t in ref_ids]), tuple(tracks[t][1] for t in ref_ids),
                              ids=ref_ids, name="tracks")
            result = fuse(f, ref, eps=eps, lam=lam, scale=scale, init=poses[-1] if warm_start else None, seed=seed)
            T = result.transform
            track_of = {i: ref_ids[j] for i, j in result.matches.tolist()}
        world = T.apply(f.positions)
        ids, labels, posts = [], [], []
        for i in range(len(f)):
            tid = track_of.get(i)
            if tid is None:
                tid = f.ids[i] if f.ids[i] not in used else f"{f.ids[i]}@{k}"
                n = 1
                while tid in used:  # an id like "x@2" may itself be taken
                    tid, n = f"{f.ids[i]}@{k}.{n}", n + 1
                tracks[tid] = [None, None, []]
                used.add(tid)
            track = tracks[tid]
            track[0] = world[i]
            if with_post:
                track[2].append(f.posteriors[i])
                post = fuse_posteriors(np.array(track[2]))
                track[1] = classes[int(np.argmax(post))]
                posts.append(post)
            else:
                track[1] = f.labels[i]
            ids.append(tid)
            labels.append(track[1])
        wmap = SemanticMap(world, tuple(labels), np.array(posts) if with_post else None, classes=classes,
                           ids=tuple(ids), name=f.name or f"frame{k}")
        observed.append(scene_from_map(wmap, thresholds=thresholds, rules=rules, signal=signal,
                                       name=f.name or f"frame{k}", known_classes=seen_classes))
        fusions.append(result)
        poses.append(T)
    seq = SceneSequence(tuple(o.scene for o in observed), tuple(times_s))
    return ObservedSequence(seq, tuple(observed), tuple(fusions), tuple(poses))
