"""Semantic maps ``M = {(p_i, c_i)}`` of eq:maps: object positions with class labels.

A map may carry per-object class posteriors ``P_t(c | s_i)`` (one row per object, one column
per class of ``classes``); fusion combines them by the normalized geometric mean of the
appendix ("Semantic Fusion Probability").

JSON format (``SemanticMap.from_file`` / ``to_file``; files written by 0.1.0 carry
``"format": "onnverify.semantic_map", "version": 1`` instead of ``"schema"`` and are still read)::

    {
      "schema": "onnverify.semantic_map/1",
      "name": "pose_a",                      # optional
      "classes": ["Book", "Cup", "Table"],   # required when any object has a posterior
      "objects": [
        {"id": "cup1", "label": "Cup", "position": [0.4, 0.1, 0.8],
         "posterior": [0.05, 0.9, 0.05]},    # optional, aligned with "classes"
        ...
      ]
    }
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from onnverify.errors import FusionError, InvalidValueError, SceneFileError, ShapeError

__all__ = ["SemanticMap"]

_SCHEMA = "onnverify.semantic_map/1"  # the version tag written (onnverify._internal.schema.SCHEMA_TAGS)
_POSTERIOR_ATOL = 1e-6


def _is_number(value: Any) -> bool:
    """A JSON number: int or float, and not a bool (``True`` is an int to Python, not to a file)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True, eq=False)
class SemanticMap:
    """A semantic map (eq:maps): ``positions`` (n x d, d = 2 or 3), ``labels`` (n class names).

    ``posteriors`` (n x K, rows summing to 1) are optional; their columns are named by
    ``classes`` (default: the sorted distinct labels, which must then number K). ``ids`` name
    the objects (default ``"o0", "o1", ...``). Arrays are copied and made read-only.
    """

    positions: np.ndarray
    labels: tuple[str, ...]
    posteriors: np.ndarray | None = None
    classes: tuple[str, ...] | None = None
    ids: tuple[str, ...] | None = None
    name: str = ""

    def __post_init__(self) -> None:
        try:
            P = np.array(self.positions, dtype=float)
        except (TypeError, ValueError) as err:
            raise InvalidValueError(f"positions: expected an (n, d) array of numbers ({err})", field="positions") from err
        if P.ndim == 2 and P.shape[0] == 0 or P.size == 0:
            raise FusionError("positions: expected at least one object, got an empty map", field="positions")
        if P.ndim != 2 or P.shape[1] not in (2, 3):
            raise ShapeError(f"positions: expected shape (n, 2) or (n, 3), got {P.shape}", field="positions")
        bad = np.flatnonzero(~np.all(np.isfinite(P), axis=1))
        if bad.size:
            raise InvalidValueError(
                f"positions[{bad[0]}]: expected finite coordinates, found {P[bad[0]].tolist()}",
                field=f"positions[{bad[0]}]",
            )
        labels = tuple(self.labels)
        if len(labels) != P.shape[0]:
            raise ShapeError(f"labels: expected {P.shape[0]} labels (one per position), got {len(labels)}", field="labels")
        for k, lab in enumerate(labels):
            if not isinstance(lab, str) or not lab:
                raise InvalidValueError(f"labels[{k}]: expected a non-empty class name, got {lab!r}", field=f"labels[{k}]")
        ids = tuple(f"o{k}" for k in range(P.shape[0])) if self.ids is None else tuple(str(i) for i in self.ids)
        if len(ids) != P.shape[0]:
            raise ShapeError(f"ids: expected {P.shape[0]} ids, got {len(ids)}", field="ids")
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise InvalidValueError(f"ids: expected distinct object ids, {dup!r} appears twice", field="ids")
        classes = None if self.classes is None else tuple(self.classes)
        Q = None
        if self.posteriors is not None:
            Q = np.array(self.posteriors, dtype=float)
            if classes is None:
                classes = tuple(sorted(set(labels)))
            if Q.shape != (P.shape[0], len(classes)):
                raise ShapeError(
                    f"posteriors: expected shape ({P.shape[0]}, {len(classes)}) (objects x classes {list(classes)}), "
                    f"got {Q.shape}",
                    field="posteriors",
                )
            bad_rows = np.flatnonzero(
                ~np.all(np.isfinite(Q), axis=1) | np.any(Q < 0, axis=1) | (np.abs(Q.sum(axis=1) - 1) > _POSTERIOR_ATOL)
            )
            if bad_rows.size:
                r = bad_rows[0]
                raise InvalidValueError(
                    f"posteriors[{r}]: expected finite probabilities >= 0 summing to 1, got {Q[r].tolist()}",
                    field=f"posteriors[{r}]",
                )
            Q.setflags(write=False)
        if classes is not None and len(set(classes)) != len(classes):
            raise InvalidValueError(f"classes: expected distinct names, got {list(classes)}", field="classes")
        P.setflags(write=False)
        object.__setattr__(self, "positions", P)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "posteriors", Q)
        object.__setattr__(self, "classes", classes)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "name", str(self.name))

    @property
    def dim(self) -> int:
        """Dimension d of the positions."""
        return int(self.positions.shape[1])

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @classmethod
    def from_arrays(
        cls,
        positions: np.ndarray,
        labels: Sequence[str],
        posteriors: np.ndarray | None = None,
        *,
        classes: Sequence[str] | None = None,
        ids: Sequence[str] | None = None,
        name: str = "",
    ) -> SemanticMap:
        """Build a map from numpy arrays (same validation as the constructor).

        Args:
            positions: (n, d) object positions, d = 2 or 3.
            labels: n class names.
            posteriors: optional (n, K) class posteriors, rows summing to 1.
            classes: names of the K posterior columns (default: sorted distinct labels).
            ids: n distinct object ids (default ``o0, o1, ...``).
            name: a label for reports.
        """
        return cls(
            positions,
            tuple(labels),
            posteriors,
            classes=None if classes is None else tuple(classes),
            ids=None if ids is None else tuple(ids),
            name=name,
        )

    # -- JSON ---------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dictionary of the format in the module docstring."""
        objects = []
        for k in range(len(self)):
            obj: dict[str, Any] = {"id": self.ids[k], "label": self.labels[k], "position": self.positions[k].tolist()}
            if self.posteriors is not None:
                obj["posterior"] = self.posteriors[k].tolist()
            objects.append(obj)
        out: dict[str, Any] = {"schema": _SCHEMA, "name": self.name, "objects": objects}
        if self.classes is not None:
            out["classes"] = list(self.classes)
        return out

    def to_file(self, path: str | Path) -> Path:
        """Write the map to ``path`` in the JSON format of the module docstring; returns the path."""
        p = Path(path)
        p.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        return p

    def to_json(self, path: str | Path) -> Path:
        """Deprecated alias of :meth:`to_file` (every file type has ``from_file``/``to_file`` since 0.2)."""
        import warnings

        warnings.warn("SemanticMap.to_json is deprecated; use SemanticMap.to_file", DeprecationWarning, stacklevel=2)
        return self.to_file(path)

    @classmethod
    def from_dict(cls, data: Any, *, path: str | None = None) -> SemanticMap:
        """Parse ``data`` (the JSON-ready dictionary); a bad field raises ``SceneFileError`` with its JSON path.

        ``path`` names the file in messages.
        """

        def fail(field: str, msg: str) -> SceneFileError:
            where = f" in {path}" if path else ""
            return SceneFileError(f"{field}: {msg}{where}", field=field, path=path)

        if not isinstance(data, dict):
            raise fail("$", f"expected a JSON object, got {type(data).__name__}")
        from onnverify._internal.schema import tag_problem

        bad_tag = tag_problem(data, "semantic_map")
        if bad_tag is not None:
            raise fail(*bad_tag)
        if "name" in data and not isinstance(data["name"], str):
            raise fail("name", f"expected a string, got {data['name']!r:.40}")
        objects = data.get("objects")
        if not isinstance(objects, list):
            raise fail("objects", f"expected a list of objects, got {type(objects).__name__}")
        if not objects:
            raise FusionError(f"objects: expected at least one object, got an empty map{' in ' + path if path else ''}",
                              field="objects")
        classes = data.get("classes")
        if classes is not None and not (isinstance(classes, list) and all(isinstance(c, str) for c in classes)):
            raise fail("classes", "expected a list of class names")
        positions, labels, ids, posteriors = [], [], [], []
        dim = None
        for k, obj in enumerate(objects):
            if not isinstance(obj, dict):
                raise fail(f"objects[{k}]", f"expected an object, got {type(obj).__name__}")
            pos = obj.get("position")
            if not (isinstance(pos, list) and len(pos) in (2, 3) and all(_is_number(v) for v in pos)):
                raise fail(f"objects[{k}].position", f"expected a list of 2 or 3 numbers, got {pos!r:.80}")
            if dim is None:
                dim = len(pos)
            elif len(pos) != dim:
                raise fail(f"objects[{k}].position", f"expected {dim} coordinates like objects[0], got {len(pos)}")
            if "id" in obj and not (isinstance(obj["id"], str) and obj["id"]):
                raise fail(f"objects[{k}].id", f"expected a non-empty string, got {obj['id']!r:.40}")
            label = obj.get("label")
            if not isinstance(label, str) or not label:
                raise fail(f"objects[{k}].label", f"expected a non-empty string, got {label!r}")
            positions.append(pos)
            labels.append(label)
            ids.append(str(obj.get("id", f"o{k}")))
            if "posterior" in obj:
                if classes is None:
                    raise fail(f"objects[{k}].posterior", "a posterior needs the top-level 'classes' list")
                post = obj["posterior"]
                if not (isinstance(post, list) and len(post) == len(classes)):
                    raise fail(f"objects[{k}].posterior", f"expected {len(classes)} probabilities, got {post!r:.80}")
                for j, v in enumerate(post):
                    if not _is_number(v):
                        raise fail(f"objects[{k}].posterior[{j}]", f"expected a number (a bool is not one), got {v!r:.40}")
                posteriors.append(post)
            elif posteriors:
                raise fail(f"objects[{k}].posterior", "expected a posterior (earlier objects have one)")
        if posteriors and len(posteriors) != len(objects):
            raise fail("objects[0].posterior", "expected every object or none to have a posterior")
        try:
            return cls(
                np.array(positions, dtype=float),
                tuple(labels),
                np.array(posteriors, dtype=float) if posteriors else None,
                classes=None if classes is None else tuple(classes),
                ids=tuple(ids),
                name=str(data.get("name", "")),
            )
        except (InvalidValueError, ShapeError) as err:
            # the array's field (posteriors[4]) -> the file's JSON path (objects[4].posterior)
            field = err.field or "objects"
            text = str(err).removeprefix(f"{field}: ")
            for array, key in (("posteriors", "posterior"), ("positions", "position"), ("labels", "label"), ("ids", "id")):
                if field.startswith(f"{array}["):
                    field = f"objects[{field[len(array) + 1:].split(']')[0]}].{key}"
                elif field == array:
                    field = f"objects[*].{key}"
            raise fail(field, text) from err

    @classmethod
    def from_file(cls, path: str | Path) -> SemanticMap:
        """Read a map from the JSON file at ``path`` (format in the module docstring; a 0.1.0
        file tagged ``format``/``version`` is read too)."""
        from onnverify._internal.jsonfile import load_json_file

        p = str(path)
        return cls.from_dict(load_json_file(path, kind="semantic map"), path=p)

    @classmethod
    def from_json(cls, path: str | Path) -> SemanticMap:
        """Deprecated alias of :meth:`from_file` (every file type has ``from_file``/``to_file`` since 0.2)."""
        import warnings

        warnings.warn("SemanticMap.from_json is deprecated; use SemanticMap.from_file", DeprecationWarning, stacklevel=2)
        return cls.from_file(path)

    def with_positions(self, positions: np.ndarray) -> SemanticMap:
        """A copy with new positions (same labels, posteriors, ids)."""
        return SemanticMap(positions, self.labels, self.posteriors, classes=self.classes, ids=self.ids, name=self.name)
