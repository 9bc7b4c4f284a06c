"""Validation of the plain-array and scene-like inputs every topology function accepts.

A *graph input* is either an ``(m, 2)`` integer edge array (with ``n_nodes`` and optional
per-edge / per-node arrays beside it) or any object with the attributes of
:class:`onnverify.scene.Scene` (``edges``, ``states``, ``edge_weights``, ``node_weights``,
``C``, ``tau``, ``n_nodes``). The scene class is never imported here: duck typing keeps
``onnverify.topology`` usable without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from onnverify.errors import InvalidValueError, SceneError, ShapeError

__all__ = ["Graph", "as_float_array", "is_scene_like", "resolve_graph"]


@dataclass(frozen=True)
class Graph:
    """A validated simple undirected graph: ``edges`` (m, 2) int64, weights, node count."""

    edges: np.ndarray
    n_nodes: int
    edge_weight: np.ndarray
    node_weight: np.ndarray
    source: Any = None  # the scene the graph was read from, when there was one

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])


def is_scene_like(obj: Any) -> bool:
    """True for an object that carries its own edges (a Scene, a WeightedGraph)."""
    return hasattr(obj, "edges") and hasattr(obj, "n_nodes") and not isinstance(obj, np.ndarray)


def as_float_array(value: Any, *, field: str, shape: tuple[int | None, ...], positive: bool = False,
                   nonnegative: bool = False) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape`` (None = any length), or a clear error."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"{field}: expected an array of numbers, got {type(value).__name__}",
                                field=field) from err
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "x".join("?" if s is None else str(s) for s in shape)
        raise ShapeError(f"{field}: expected shape ({want}), got {arr.shape}", field=field,
                         expected=shape, found=arr.shape)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidValueError(f"{field}[{', '.join(map(str, idx))}]: expected a finite number, got "
                                f"{float(arr[idx])!r}", field=field, index=idx)
    if positive and (arr <= 0).any():
        idx = int(np.flatnonzero(arr.ravel() <= 0)[0])
        raise InvalidValueError(f"{field}[{idx}]: expected a weight > 0 (eq:forman_ricci takes "
                                f"square roots of weights), got {float(arr.ravel()[idx])!r}", field=field, index=idx)
    if nonnegative and (arr < 0).any():
        idx = int(np.flatnonzero(arr.ravel() < 0)[0])
        raise InvalidValueError(f"{field}[{idx}]: expected a value >= 0, got {float(arr.ravel()[idx])!r}",
                                field=field, index=idx)
    return arr


def _as_edges(edges: Any, n_nodes: int | None, *, check_simple: bool) -> tuple[np.ndarray, int]:
    try:
        raw = np.asarray(edges)
    except (TypeError, ValueError) as err:
        raise ShapeError(f"edges: expected an (m, 2) integer array, got {type(edges).__name__}",
                         field="edges") from err
    if raw.size == 0:
        raw = raw.reshape(0, 2)
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise ShapeError(f"edges: expected an (m, 2) integer array, got shape {raw.shape}", field="edges",
                         found=raw.shape)
    if raw.dtype.kind == "f":
        if not np.isfinite(raw).all() or (raw != np.round(raw)).any():
            raise InvalidValueError("edges: expected integer node indices, got non-integer values",
                                    field="edges")
    elif raw.dtype.kind not in "iu":
        raise InvalidValueError(f"edges: expected integer node indices, got dtype {raw.dtype}", field="edges")
    e = raw.astype(np.int64, copy=False)
    if e.size and e.min() < 0:
        raise InvalidValueError(f"edges: node indices must be >= 0, found {int(e.min())}", field="edges")
    top = int(e.max()) + 1 if e.size else 0
    if n_nodes is None:
        n = top
    else:
        if isinstance(n_nodes, bool) or int(n_nodes) != n_nodes or n_nodes < 0:
            raise InvalidValueError(f"n_nodes: expected an integer >= 0, got {n_nodes!r}", field="n_nodes")
        n = int(n_nodes)
        if top > n:
            raise InvalidValueError(f"edges: node index {top - 1} out of range for n_nodes={n}",
                                    field="edges")
    if check_simple and e.size:
        loops = np.flatnonzero(e[:, 0] == e[:, 1])
        if loops.size:
            k = int(loops[0])
            raise SceneError(f"edges[{k}]: self-loop ({e[k, 0]}, {e[k, 1]}) is not allowed", field="edges",
                             index=k)
        lo = np.minimum(e[:, 0], e[:, 1])
        hi = np.maximum(e[:, 0], e[:, 1])
        key = lo * max(n, 1) + hi
        order = np.argsort(key, kind="stable")
        dup = np.flatnonzero(key[order][1:] == key[order][:-1])
        if dup.size:
            a, b = int(order[dup[0]]), int(order[dup[0] + 1])
            raise SceneError(f"edges[{b}]: duplicate of edges[{a}] ({e[a, 0]}, {e[a, 1]}); the graph must be "
                             f"simple (a duplicate would count as a cycle)", field="edges", index=b)
    return e, n


def resolve_graph(edges: Any, edge_weight: Any = None, node_weight: Any = None, *,
                  n_nodes: int | None = None, check_simple: bool = True) -> Graph:
    """Validate a graph given as arrays or as a scene-like object (weights default to 1)."""
    source = None
    if is_scene_like(edges):
        source = edges
        if edge_weight is None:
            edge_weight = getattr(source, "edge_weights", None)
        if node_weight is None:
            node_weight = getattr(source, "node_weights", None)
        if n_nodes is None:
            n_nodes = int(getattr(source, "n_nodes"))
        edges = source.edges
    e, n = _as_edges(edges, n_nodes, check_simple=check_simple)
    m = e.shape[0]
    we = np.ones(m) if edge_weight is None else as_float_array(edge_weight, field="edge_weight", shape=(m,),
                                                               positive=True)
    wv = np.ones(n) if node_weight is None else as_float_array(node_weight, field="node_weight", shape=(n,),
                                                               positive=True)
    return Graph(edges=e, n_nodes=n, edge_weight=we, node_weight=wv, source=source)
