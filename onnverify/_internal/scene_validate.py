"""Validation helpers for :class:`onnverify.Scene`: every check names the field it rejects.

Field names are Python attribute paths (``transforms[3]``); :mod:`onnverify.scene_io` maps
them to JSON paths (``edges[3].transform``) for errors found while reading a file.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError, SceneError, ShapeError


def shape_text(shape: tuple[int, ...]) -> str:
    return "x".join(str(s) for s in shape) if len(shape) > 1 else f"length {shape[0]}"


def reject_complex(value: Any, field: str) -> None:
    """Raise :class:`InvalidValueError` if ``value`` holds complex numbers.

    ``np.array(z, dtype=float)`` drops the imaginary part with only a ComplexWarning (or silently,
    under warning filters), so a complex state, transform or constraint would be solved as a
    different, real problem.
    """
    dtype = getattr(value, "dtype", None)
    if dtype is not None:
        is_complex = np.dtype(dtype).kind == "c"
    elif isinstance(value, complex):
        is_complex = True
    elif isinstance(value, (list, tuple)):
        is_complex = _any_complex(value)
    else:
        is_complex = False
    if is_complex:
        raise InvalidValueError(
            f"{field}: expected real numbers, got complex values (the imaginary part would be "
            "discarded); pass the real part explicitly if that is intended",
            field=field,
        )


def _any_complex(value: Any) -> bool:
    stack = [(value, 0)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (complex, np.complexfloating)):
            return True
        dtype = getattr(item, "dtype", None)
        if dtype is not None and np.dtype(dtype).kind == "c":
            return True
        if isinstance(item, (list, tuple)) and level < 8:
            stack.extend((v, level + 1) for v in item)
    return False


def as_float_array(value: Any, field: str, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a float array of ``shape``; raise naming ``field`` otherwise.

    For stacked arrays (first axis indexes edges or nodes) the first wrong entry is named
    (``transforms[3]: expected 3x3, got 3x2``).
    """
    reject_complex(value, field)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        # Ragged input: find the first entry whose shape differs.
        if isinstance(value, (list, tuple)) and len(shape) > 1:
            for k, entry in enumerate(value):
                try:
                    sub = np.array(entry, dtype=float)
                except (TypeError, ValueError):
                    raise InvalidValueError(
                        f"{field}[{k}]: expected numbers, got {entry!r:.60}", field=f"{field}[{k}]"
                    ) from err
                if sub.shape != tuple(shape[1:]):
                    raise ShapeError(
                        f"{field}[{k}]: expected {shape_text(shape[1:])}, got {shape_text(sub.shape) if sub.ndim else 'a scalar'}",
                        field=f"{field}[{k}]",
                    ) from err
        raise InvalidValueError(
            f"{field}: expected an array of numbers, got {type(value).__name__}", field=field
        ) from err
    if arr.shape != tuple(shape):
        if arr.ndim == len(shape) and arr.shape[0] == shape[0] and len(shape) > 1:
            raise ShapeError(
                f"{field}[0]: expected {shape_text(shape[1:])}, got {shape_text(arr.shape[1:])}",
                field=f"{field}[0]",
            )
        raise ShapeError(
            f"{field}: expected shape {tuple(shape)}, got {arr.shape}", field=field
        )
    check_finite(arr, field)
    return arr


def check_finite(arr: np.ndarray, field: str) -> None:
    """Raise :class:`InvalidValueError` at the first NaN/inf entry, naming its index."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = np.argwhere(bad)[0]
        where = field + "".join(f"[{i}]" for i in idx[:1]) if arr.ndim else field
        kind = "NaN" if np.isnan(arr[tuple(idx)]) else "inf"
        raise InvalidValueError(
            f"{where}: contains {kind} (at index {tuple(int(i) for i in idx)}); every value must be finite",
            field=where,
        )


def check_positive(arr: np.ndarray, field: str) -> None:
    bad = np.flatnonzero(arr <= 0)
    if bad.size:
        k = int(bad[0])
        raise InvalidValueError(
            f"{field}[{k}]: expected a weight > 0, got {arr[k]!r}", field=f"{field}[{k}]"
        )


def check_sparse_finite(M: sp.sparray, field: str) -> None:
    data = M.data if hasattr(M, "data") else np.asarray(M)
    if not np.all(np.isfinite(data)):
        raise InvalidValueError(f"{field}: contains NaN or inf", field=field)


def resolve_edges(edges: Any, node_ids: tuple[str, ...]) -> np.ndarray:
    """Return ``edges`` as an ``(m, 2)`` int array of node indices.

    Accepts an int array of indices or a sequence of ``(source_id, target_id)`` pairs; rejects
    unknown ids, self-loops and duplicate (unordered) pairs, naming the edge.
    """
    n = len(node_ids)
    if isinstance(edges, np.ndarray) and edges.dtype.kind in "iu":
        arr = edges.astype(np.int64)
        if arr.ndim != 2 or (arr.size and arr.shape[1] != 2):
            raise ShapeError(f"edges: expected shape (m, 2), got {arr.shape}", field="edges")
        arr = arr.reshape(-1, 2)
        bad = np.argwhere((arr < 0) | (arr >= n))
        if bad.size:
            k, col = (int(v) for v in bad[0])
            end = ("source", "target")[col]
            raise SceneError(
                f"edges[{k}].{end}: node index {int(arr[k, col])} out of range [0, {n})",
                field=f"edges[{k}].{end}",
            )
    else:
        index = {nid: i for i, nid in enumerate(node_ids)}
        rows = []
        for k, pair in enumerate(edges):
            if len(pair) != 2:
                raise ShapeError(
                    f"edges[{k}]: expected a (source, target) pair, got {pair!r}",
                    field=f"edges[{k}]",
                )
            ends = []
            for end, nid in zip(("source", "target"), pair):
                if isinstance(nid, (int, np.integer)) and not isinstance(nid, bool) and nid not in index:
                    if not 0 <= int(nid) < n:
                        raise SceneError(
                            f"edges[{k}].{end}: node index {int(nid)} out of range [0, {n})",
                            field=f"edges[{k}].{end}",
                        )
                    ends.append(int(nid))
                    continue
                if nid not in index:
                    raise SceneError(
                        f"edges[{k}].{end}: unknown node id {nid!r}; known ids: "
                        + ", ".join(repr(x) for x in node_ids[:8])
                        + (", ..." if n > 8 else ""),
                        field=f"edges[{k}].{end}",
                    )
                ends.append(index[nid])
            rows.append(ends)
        arr = np.array(rows, dtype=np.int64).reshape(-1, 2)
    loops = np.flatnonzero(arr[:, 0] == arr[:, 1])
    if loops.size:
        k = int(loops[0])
        raise SceneError(
            f"edges[{k}]: self-loop on node {node_ids[arr[k, 0]]!r}; an edge must join two different nodes",
            field=f"edges[{k}]",
        )
    lo = np.minimum(arr[:, 0], arr[:, 1])
    hi = np.maximum(arr[:, 0], arr[:, 1])
    keys = lo * max(n, 1) + hi
    order = np.argsort(keys, kind="stable")
    dup = np.flatnonzero(np.diff(keys[order]) == 0)
    if dup.size:
        first, second = sorted((int(order[dup[0]]), int(order[dup[0] + 1])))
        raise SceneError(
            f"edges[{second}]: duplicate of edges[{first}] (both join "
            f"{node_ids[arr[first, 0]]!r} and {node_ids[arr[first, 1]]!r}); "
            "merge them into one edge",
            field=f"edges[{second}]",
        )
    return arr


def check_node_ids(node_ids: Any) -> tuple[str, ...]:
    ids = tuple(map(str, node_ids))
    if not ids:
        raise SceneError("node_ids: a scene needs at least one node", field="node_ids")
    if len(set(ids)) == len(ids):
        return ids
    seen: dict[str, int] = {}  # a duplicate exists: name the first one
    for i, nid in enumerate(ids):
        if nid in seen:
            raise SceneError(
                f"node_ids[{i}]: duplicate id {nid!r} (first at node_ids[{seen[nid]}])",
                field=f"node_ids[{i}]",
            )
        seen[nid] = i
    return ids


def check_blocks(blocks: Any, d: int) -> tuple[tuple[str, int, int], ...]:
    """Return named state blocks (eq:semantic_tensor) as ``(name, start, stop)`` covering
    ``[0, d)`` contiguously; accepts a mapping ``name -> size`` or ``name -> (start, stop)``."""
    if blocks is None:
        return ()
    items = list(blocks.items()) if isinstance(blocks, dict) else list(blocks)
    out = []
    pos = 0
    for name, *spec in items:
        spec = spec[0] if len(spec) == 1 else spec
        if isinstance(spec, (int, np.integer)):
            start, stop = pos, pos + int(spec)
        else:
            start, stop = (int(v) for v in spec)
        if start != pos or stop <= start:
            raise SceneError(
                f"state_blocks[{name!r}]: expected a block starting at {pos} with positive "
                f"size, got [{start}, {stop})",
                field=f"state_blocks.{name}",
            )
        out.append((str(name), start, stop))
        pos = stop
    if out and pos != d:
        raise SceneError(
            f"state_blocks: blocks cover [0, {pos}) but states have dimension {d}",
            field="state_blocks",
        )
    return tuple(out)


def as_sparse(value: Any, field: str, shape: tuple[int, int]) -> sp.csr_array:
    reject_complex(value, field)
    if sp.issparse(value):
        M = sp.csr_array(value, dtype=float)
        if M.shape != shape:
            raise ShapeError(f"{field}: expected shape {shape}, got {M.shape}", field=field)
        check_sparse_finite(M, field)
        return M
    return sp.csr_array(as_float_array(value, field, shape))


def freeze(arr: np.ndarray | None) -> np.ndarray | None:
    if arr is not None:
        arr.setflags(write=False)
    return arr
