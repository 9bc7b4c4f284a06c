"""Timed scenes and their transition maps: the piecewise-static cochain bundle of
def:piecewise_static.

Between scene ``k`` and ``k+1`` the edge signal is carried by ``x_{k+1} = phi_k x_k + o_k``:

* a *kept* edge (same two node ids in both scenes) carries its value, with sign ``-1`` when
  its orientation is reversed (a 1-cochain changes sign with orientation);
* a *removed* edge drops;
* an *added* edge gets the documented initial value: the new scene's own ``x_hat`` on that
  edge (``added_edge_init="signal"``, the default) or zero (``"zero"``); this enters through
  the offset ``o_k``, so ``phi_k`` itself is linear (sparse, entries ``+-1``).

Nodes correspond by id unless explicit correspondences are given.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError, SceneError, SceneFileError, ShapeError

__all__ = ["SceneSequence", "TransitionMap"]

#: The version tag written (``"schema"``; onnverify._internal.schema.SCHEMA_TAGS).
SEQUENCE_SCHEMA = "onnverify.sequence/1"
#: The 0.1.0 tag (``"format"``, with ``"version": 1``), still read, no longer written.
SEQUENCE_FORMAT = "onnverify-scene-sequence"


@dataclass(frozen=True, eq=False)
class TransitionMap:
    """``phi_k`` from scene ``k`` to scene ``k+1`` (def:piecewise_static).

    Attributes:
        index: ``k``.
        matrix: ``(m_{k+1}, m_k)`` sparse ``phi_k``.
        offset: ``(m_{k+1},)`` initial values of added edges (zero elsewhere).
        kept: ``(K, 2)`` int64 pairs ``(new_edge, old_edge)`` of edge indices.
        signs: ``(K,)`` ``+1`` per kept pair, ``-1`` where the orientation is reversed.
        added: indices of the edges of scene ``k+1`` with no predecessor.
        removed: indices of the edges of scene ``k`` with no successor.
        node_map: ``(n_k,)`` index in scene ``k+1`` of each node of scene ``k`` (``-1``: removed).
    """

    index: int
    matrix: sp.csr_array
    offset: np.ndarray
    kept: np.ndarray
    signs: np.ndarray
    added: np.ndarray
    removed: np.ndarray
    node_map: np.ndarray

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``phi_k x + o_k``."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.matrix.shape[1],):
            raise ShapeError(
                f"x: expected shape ({self.matrix.shape[1]},), got {x.shape}", field="x"
            )
        return self.matrix @ x + self.offset

    @property
    def operator_norm(self) -> float:
        """``||phi_k||_2``: 1 when any edge is kept (a partial signed permutation), else 0."""
        return 1.0 if self.kept.shape[0] else 0.0


def _edge_keys(scene) -> dict[frozenset, tuple[int, tuple[str, str]]]:
    ids = scene.node_ids
    out = {}
    for e, (s, t) in enumerate(scene.edges):
        out[frozenset((ids[s], ids[t]))] = (e, (ids[s], ids[t]))
    return out


@dataclass(frozen=True, eq=False)
class SceneSequence:
    """Scenes at strictly increasing times ``times_s`` with their transition maps
    (the piecewise-static cochain bundle of def:piecewise_static).

    Scene ``k`` holds on ``[t_k, t_{k+1})`` (the last interval is open). The transition maps
    ``phi_k`` (:attr:`transitions`, :class:`TransitionMap`) are built and validated at
    construction; an unknown node id, a wrong count or a bad time raises an error from
    :mod:`onnverify.errors` naming the field.

    Attributes:
        scenes: the :class:`~onnverify.Scene` of each interval, in time order (at least one).
        times_s: ``t_k``, the start time of each interval, in seconds, finite and strictly
            increasing; one per scene (stored as floats).
        added_edge_init: initial value of an edge present in scene ``k+1`` but not in scene
            ``k`` (entered through the offset ``o_k``): ``"signal"`` (default) takes the new
            scene's ``x_hat`` on that edge, ``"zero"`` starts it at 0.
        node_correspondences: ``None`` (default: nodes correspond by id), or one mapping
            ``{old_id: new_id}`` per transition (``len(scenes) - 1`` of them) renaming nodes of
            scene ``k`` to nodes of scene ``k+1``; ids not in the mapping correspond by id.
    """

    scenes: tuple
    times_s: tuple
    added_edge_init: str = "signal"
    node_correspondences: tuple | None = None

    def __post_init__(self) -> None:
        from onnverify.scene import Scene

        scenes = tuple(self.scenes)
        if not scenes:
            raise SceneError("scenes: a sequence needs at least one scene", field="scenes")
        for k, s in enumerate(scenes):
            if not isinstance(s, Scene):
                raise SceneError(f"scenes[{k}]: expected a Scene, got {type(s).__name__}", field=f"scenes[{k}]")
        times = tuple(float(t) for t in self.times_s)
        if len(times) != len(scenes):
            raise ShapeError(
                f"times_s: expected {len(scenes)} times (one per scene), got {len(times)}", field="times_s"
            )
        for k, t in enumerate(times):
            if not math.isfinite(t):
                raise InvalidValueError(f"times_s[{k}]: expected a finite time, got {t!r}", field=f"times_s[{k}]")
            if k and t <= times[k - 1]:
                raise InvalidValueError(
                    f"times_s[{k}]: times must increase strictly, got {t!r} after {times[k - 1]!r}",
                    field=f"times_s[{k}]",
                )
        if self.added_edge_init not in ("signal", "zero"):
            raise InvalidValueError(
                f"added_edge_init: expected 'signal' or 'zero', got {self.added_edge_init!r}",
                field="added_edge_init",
            )
        corr = self.node_correspondences
        if corr is not None:
            corr = tuple(dict(c) for c in corr)
            if len(corr) != len(scenes) - 1:
                raise ShapeError(
                    f"node_correspondences: expected {len(scenes) - 1} mappings (one per transition), got {len(corr)}",
                    field="node_correspondences",
                )
        object.__setattr__(self, "scenes", scenes)
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "node_correspondences", corr)
        object.__setattr__(self, "_transitions", tuple(self._build(k) for k in range(len(scenes) - 1)))

    def __len__(self) -> int:
        return len(self.scenes)

    @property
    def transitions(self) -> tuple[TransitionMap, ...]:
        """``(phi_0, ..., phi_{K-2})``."""
        return self._transitions  # type: ignore[attr-defined]

    @property
    def durations_s(self) -> np.ndarray:
        """Length of each interval but the last (which is open)."""
        return np.diff(np.array(self.times_s))

    def _build(self, k: int) -> TransitionMap:
        old, new = self.scenes[k], self.scenes[k + 1]
        rename = None if self.node_correspondences is None else self.node_correspondences[k]
        for oid in (rename or {}):
            if str(oid) not in old.node_ids:
                raise SceneError(
                    f"node_correspondences[{k}]: unknown node id {oid!r} in scenes[{k}]",
                    field=f"node_correspondences[{k}]",
                )
        for nid in (rename or {}).values():
            if str(nid) not in new.node_ids:
                raise SceneError(
                    f"node_correspondences[{k}]: unknown node id {nid!r} in scenes[{k + 1}]",
                    field=f"node_correspondences[{k}]",
                )

        def mapped(node_id: str) -> str:
            return str(rename.get(node_id, node_id)) if rename else node_id

        new_index = {nid: i for i, nid in enumerate(new.node_ids)}
        node_map = np.array([new_index.get(mapped(nid), -1) for nid in old.node_ids], dtype=np.int64)
        new_keys = _edge_keys(new)
        kept, signs, removed = [], [], []
        for e, (s, t) in enumerate(old.edges):
            a, b = mapped(old.node_ids[s]), mapped(old.node_ids[t])
            hit = new_keys.get(frozenset((a, b)))
            if hit is None:
                removed.append(e)
                continue
            ne, (ns, _) = hit
            kept.append((ne, e))
            signs.append(1.0 if ns == a else -1.0)
        kept_a = np.array(kept, dtype=np.int64).reshape(-1, 2)
        signs_a = np.array(signs)
        M = sp.csr_array(
            (signs_a, (kept_a[:, 0], kept_a[:, 1])), shape=(new.n_edges, old.n_edges)
        )
        added = np.setdiff1d(np.arange(new.n_edges), kept_a[:, 0])
        offset = np.zeros(new.n_edges)
        if self.added_edge_init == "signal":
            offset[added] = new.x_hat[added]
        return TransitionMap(
            index=k, matrix=M, offset=offset, kept=kept_a, signs=signs_a, added=added,
            removed=np.array(removed, dtype=np.int64), node_map=node_map,
        )

    def carry(self, x0: np.ndarray) -> list[np.ndarray]:
        """Carry an edge signal of scene 0 through every transition (no re-solve between):
        ``[x_0, phi_0 x_0 + o_0, ...]``."""
        xs = [np.asarray(x0, dtype=float)]
        for T in self.transitions:
            xs.append(T.apply(xs[-1]))
        return xs

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "schema": SEQUENCE_SCHEMA, "times_s": list(self.times_s),
            "added_edge_init": self.added_edge_init, "scenes": [s.to_dict() for s in self.scenes],
        }
        if self.node_correspondences is not None:
            doc["node_correspondences"] = [dict(c) for c in self.node_correspondences]
        return doc

    @classmethod
    def from_dict(cls, data: Any, *, source: str | None = None) -> SceneSequence:
        from onnverify.scene_io import scene_from_dict

        where = f"{source}: " if source else ""
        if not isinstance(data, dict):
            raise SceneFileError(f"{where}$: expected a JSON object", field="$")
        from onnverify._internal.schema import tag_problem

        bad_tag = tag_problem(data, "sequence")
        if bad_tag is not None:
            raise SceneFileError(f"{where}{bad_tag[0]}: {bad_tag[1]}", field=bad_tag[0])
        for key in ("scenes", "times_s"):
            if not isinstance(data.get(key), list):
                raise SceneFileError(f"{where}{key}: expected a list", field=key)
        for k, t in enumerate(data["times_s"]):
            if isinstance(t, bool) or not isinstance(t, (int, float)):
                raise SceneFileError(f"{where}times_s[{k}]: expected a number of seconds, got {t!r:.40}",
                                     field=f"times_s[{k}]")
        if "added_edge_init" in data and not isinstance(data["added_edge_init"], str):
            raise SceneFileError(f"{where}added_edge_init: expected 'signal' or 'zero', got {data['added_edge_init']!r:.40}",
                                 field="added_edge_init")
        corr = data.get("node_correspondences")
        if corr is not None:
            if not isinstance(corr, list):
                raise SceneFileError(f"{where}node_correspondences: expected a list of objects, got {corr!r:.40}",
                                     field="node_correspondences")
            for k, c in enumerate(corr):
                if not isinstance(c, dict) or not all(isinstance(v, str) for v in c.values()):
                    raise SceneFileError(f"{where}node_correspondences[{k}]: expected an object mapping node ids to "
                                         f"node ids, got {c!r:.40}", field=f"node_correspondences[{k}]")
        scenes = []
        for k, doc in enumerate(data["scenes"]):
            try:
                scenes.append(scene_from_dict(doc))
            except SceneFileError as err:
                raise SceneFileError(f"{where}scenes[{k}].{err.field}: {str(err).split(': ', 1)[-1]}",
                                     field=f"scenes[{k}].{err.field}") from err
        try:
            return cls(scenes=tuple(scenes), times_s=tuple(data["times_s"]),
                       added_edge_init=data.get("added_edge_init", "signal"),
                       node_correspondences=data.get("node_correspondences"))
        except (TypeError, ValueError) as err:
            if isinstance(err, SceneFileError):
                raise
            field = getattr(err, "field", None) or "$"
            raise SceneFileError(f"{where}{err}", field=field) from err

    @classmethod
    def from_file(cls, path: str | Path) -> SceneSequence:
        """Read a JSON scene-sequence file (``"schema": "onnverify.sequence/1"``, or the 0.1.0
        tags ``"format": "onnverify-scene-sequence"``, ``"version": 1``)."""
        from onnverify._internal.jsonfile import load_json_file

        path = Path(path)
        return cls.from_dict(load_json_file(path, kind="scene sequence"), source=str(path))

    def to_file(self, path: str | Path) -> Path:
        """Write the sequence as an indented JSON file tagged ``"schema": "onnverify.sequence/1"``; returns the path."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        return path
