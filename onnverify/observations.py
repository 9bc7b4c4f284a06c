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

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from onnverify.errors import InvalidValueError
from onnverify.fusion import FusionResult, SemanticMap
from onnverify.ontology import PAPER_RULES, InferenceSet, Rule, apply_rules
from onnverify.scene import Scene

__all__ = ["ObservedScene", "Relation", "RelationThresholds", "compute_relations", "scene_from_fusion", "scene_from_map"]


@dataclass(frozen=True)
class RelationThresholds:
    """Thresholds of the geometric relations (module docstring); lengths in map units."""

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


def compute_relations(smap: SemanticMap, thresholds: RelationThresholds = RelationThresholds()) -> tuple[Relation, ...]:
    """The relations On, LeftOf, Near of the module docstring, one per object pair, sorted by (source, target)."""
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
    the rule ``inferences``, the ``relations`` it was built from, and the source ``map``."""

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
) -> ObservedScene:
    """Build the Scene of ``smap`` (module docstring) and apply ``rules`` to a fixed point."""
    if not isinstance(smap, SemanticMap):
        raise InvalidValueError(f"smap: expected a SemanticMap, got {type(smap).__name__}", field="smap")
    if signal not in ("distance", "height"):
        raise InvalidValueError(f"signal: expected 'distance' or 'height', got {signal!r}", field="signal")
    if signal == "height" and smap.dim != 3:
        raise InvalidValueError("signal: 'height' needs a 3-D map", field="signal")
    relations = compute_relations(smap, thresholds)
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
    scene, inferences = apply_rules(scene, rules, engine=engine)
    return ObservedScene(scene, inferences, relations, smap, thresholds)


def scene_from_fusion(result: FusionResult, **kwargs) -> ObservedScene:
    """``scene_from_map(result.fused, **kwargs)``: the scene of a fused map (eq:fusion_obj)."""
    return scene_from_map(result.fused, **kwargs)

