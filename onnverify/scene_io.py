"""JSON scene files: the schema, its validation (messages give the JSON path of the bad
field, ``edges[3].transform: expected 3x3, got 3x2``), and the round trip
``Scene -> dict -> Scene`` that certificates use to replay their inputs.

The schema is documented field by field in the README ("JSON scene schema") and shipped as a
JSON Schema (``onnverify/data/schemas/scene.schema.json``, ``onnverify schema scene``), which
:func:`read_scene` checks before :func:`scene_from_dict` runs; ``scene_from_dict`` keeps its own
checks for documents that were never files. Documents carry ``"schema": "onnverify.scene/1"``
(:data:`SCHEMA`); files written by 0.1.0, tagged ``"format": "onnverify-scene"`` and
``"version": 1``, are still read.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.errors import OnnverifyError, SceneFileError

__all__ = [
    "FORMAT",
    "SCHEMA",
    "VERSION",
    "read_scene",
    "scene_from_dict",
    "scene_to_dict",
    "write_scene",
]

#: The version tag written (``"schema"``); see :data:`onnverify._internal.schema.SCHEMA_TAGS`.
SCHEMA = "onnverify.scene/1"
#: The 0.1.0 tags ``"format"`` and ``"version"``, still read, no longer written.
FORMAT = "onnverify-scene"
VERSION = 1

_TOP_KEYS = {
    "schema", "format", "version", "name", "state_dim", "state_blocks", "nodes", "edges",
    "constraints", "anchors", "levels", "metadata",
}
_NODE_KEYS = {"id", "label", "state", "weight"}
_EDGE_KEYS = {"id", "source", "target", "relation", "weight", "signal", "transform", "offset"}


class _Ctx:
    def __init__(self, source: str | None) -> None:
        self.source = source

    def fail(self, path: str, message: str) -> SceneFileError:
        where = f"{self.source}: " if self.source else ""
        return SceneFileError(f"{where}{path}: {message}", field=path, path=self.source)


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r:.40}"
    if isinstance(value, list):
        return f"a list of length {len(value)}"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _number(ctx: _Ctx, value: Any, path: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ctx.fail(path, f"expected a number, got {_kind(value)}")
    if not math.isfinite(value):
        raise ctx.fail(path, f"expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise ctx.fail(path, f"expected a number > 0, got {value!r}")
    return float(value)


def _vector(ctx: _Ctx, value: Any, path: str, length: int | None) -> list[float]:
    if not isinstance(value, list):
        raise ctx.fail(path, f"expected a list of numbers, got {_kind(value)}")
    if length is not None and len(value) != length:
        raise ctx.fail(path, f"expected {length} numbers, got {len(value)}")
    return [_number(ctx, v, f"{path}[{i}]") for i, v in enumerate(value)]


def _matrix(ctx: _Ctx, value: Any, path: str, rows: int, cols: int) -> list[list[float]]:
    shape_ok = isinstance(value, list) and all(isinstance(r, list) for r in value)
    if not shape_ok:
        raise ctx.fail(path, f"expected a {rows}x{cols} matrix (list of rows), got {_kind(value)}")
    got_cols = {len(r) for r in value}
    if len(value) != rows or got_cols != {cols}:
        shown = f"{len(value)}x{got_cols.pop()}" if len(got_cols) == 1 else f"{len(value)} rows of lengths {sorted(got_cols)}"
        raise ctx.fail(path, f"expected {rows}x{cols}, got {shown}")
    return [[_number(ctx, v, f"{path}[{i}][{j}]") for j, v in enumerate(r)] for i, r in enumerate(value)]


def _string(ctx: _Ctx, value: Any, path: str) -> str:
    if not isinstance(value, str) or not value:
        raise ctx.fail(path, f"expected a non-empty string, got {_kind(value)}")
    return value


def _object(ctx: _Ctx, value: Any, path: str, allowed: set[str]) -> dict:
    if not isinstance(value, dict):
        raise ctx.fail(path, f"expected an object, got {_kind(value)}")
    extra = sorted(set(value) - allowed)
    if extra:
        raise ctx.fail(
            f"{path}.{extra[0]}" if path else extra[0],
            f"unknown key; allowed keys: {', '.join(sorted(allowed))}",
        )
    return value


def _terms(ctx: _Ctx, value: Any, path: str, n_cols: int) -> tuple[list[int], list[float]]:
    if not isinstance(value, list):
        raise ctx.fail(path, f"expected a list of [index, coefficient] pairs, got {_kind(value)}")
    cols, vals = [], []
    for k, pair in enumerate(value):
        p = f"{path}[{k}]"
        if not (isinstance(pair, list) and len(pair) == 2):
            raise ctx.fail(p, f"expected an [index, coefficient] pair, got {_kind(pair)}")
        idx, coef = pair
        if isinstance(idx, bool) or not isinstance(idx, int) or not 0 <= idx < n_cols:
            raise ctx.fail(f"{p}[0]", f"expected an index in [0, {n_cols}), got {_kind(idx)}")
        cols.append(idx)
        vals.append(_number(ctx, coef, f"{p}[1]"))
    return cols, vals


def _rows_matrix(ctx: _Ctx, rows: Any, path: str, n_cols: int, rhs_key: str):
    if not isinstance(rows, list):
        raise ctx.fail(path, f"expected a list of rows, got {_kind(rows)}")
    streamed = getattr(rows, "to_matrix", None)
    if streamed is not None:  # rows read by the streaming reader, held as columns
        return streamed(ctx, path, n_cols, rhs_key)
    r_idx, c_idx, vals, rhs = [], [], [], []
    for i, row in enumerate(rows):
        p = f"{path}[{i}]"
        row = _object(ctx, row, p, {"terms", rhs_key})
        if "terms" not in row or rhs_key not in row:
            missing = "terms" if "terms" not in row else rhs_key
            raise ctx.fail(f"{p}.{missing}", "missing required key")
        cols, v = _terms(ctx, row["terms"], f"{p}.terms", n_cols)
        r_idx += [i] * len(cols)
        c_idx += cols
        vals += v
        rhs.append(_number(ctx, row[rhs_key], f"{p}.{rhs_key}"))
    M = sp.csr_array((vals, (r_idx, c_idx)), shape=(len(rows), n_cols))
    return M, np.array(rhs)


# Python field names raised by Scene -> JSON paths in the document.
_FIELD_MAP = [
    (re.compile(r"^states\[(\d+)\]"), r"nodes[\1].state"),
    (re.compile(r"^states$"), "nodes[*].state"),
    (re.compile(r"^node_weights\[(\d+)\]"), r"nodes[\1].weight"),
    (re.compile(r"^node_ids\[(\d+)\]"), r"nodes[\1].id"),
    (re.compile(r"^transforms\[(\d+)\]"), r"edges[\1].transform"),
    (re.compile(r"^offsets\[(\d+)\]"), r"edges[\1].offset"),
    (re.compile(r"^x_hat\[(\d+)\]"), r"edges[\1].signal"),
    (re.compile(r"^edge_weights\[(\d+)\]"), r"edges[\1].weight"),
    (re.compile(r"^tau"), "constraints.tau"),
    (re.compile(r"^C$"), "constraints.rows"),
    (re.compile(r"^anchors"), "anchors"),
    (re.compile(r"^state_blocks.*"), "state_blocks"),
]


def _json_path(field: str | None) -> str | None:
    if field is None:
        return None
    for pattern, repl in _FIELD_MAP:
        if pattern.search(field):
            return pattern.sub(repl, field)
    return field


def scene_from_dict(data: Any, *, source: str | None = None):
    """Validate a scene document and build the :class:`~onnverify.Scene` it describes.

    Raises :class:`~onnverify.errors.SceneFileError` whose ``field`` is the JSON path of the
    first bad value.
    """
    ctx = _Ctx(source)
    doc = _object(ctx, data, "", _TOP_KEYS) if isinstance(data, dict) else None
    if doc is None:
        raise ctx.fail("$", f"expected a JSON object at the top level, got {_kind(data)}")
    from onnverify._internal.schema import tag_problem

    bad_tag = tag_problem(doc, "scene")
    if bad_tag is not None:
        raise ctx.fail(*bad_tag)
    for key in ("nodes", "edges"):
        if key not in doc:
            raise ctx.fail(key, "missing required key")
        if not isinstance(doc[key], list):
            raise ctx.fail(key, f"expected a list, got {_kind(doc[key])}")
    if not doc["nodes"]:
        raise ctx.fail("nodes", "expected at least one node, got an empty list")
    nodes = [_object(ctx, v, f"nodes[{i}]", _NODE_KEYS) for i, v in enumerate(doc["nodes"])]
    edges = [_object(ctx, v, f"edges[{k}]", _EDGE_KEYS) for k, v in enumerate(doc["edges"])]
    ids = []
    for i, node in enumerate(nodes):
        if "id" not in node:
            raise ctx.fail(f"nodes[{i}].id", "missing required key")
        ids.append(_string(ctx, node["id"], f"nodes[{i}].id"))
    d = doc.get("state_dim")
    if "state_dim" in doc and (isinstance(d, bool) or not isinstance(d, int) or d < 1):
        raise ctx.fail("state_dim", f"expected an integer >= 1, got {_kind(d)}")
    if d is None:
        first = next((n["state"] for n in nodes if "state" in n), None)
        if first is None:
            first_t = next((e["transform"] for e in edges if "transform" in e), None)
            d = len(first_t) if isinstance(first_t, list) and first_t else 1
        else:
            d = len(first) if isinstance(first, list) and first else 1
    from onnverify._internal.budget import check_memory

    # Python lists of floats cost about 32 bytes an entry while they are built, arrays 8 after
    n_t = sum(1 for e in edges if isinstance(e, dict) and "transform" in e)
    check_memory(40.0 * (len(nodes) * d + n_t * d * d), field="state_dim",
                 what=f"{len(nodes)} node states and {n_t} transforms of dimension {d}")
    states = [
        _vector(ctx, n["state"], f"nodes[{i}].state", d) if "state" in n else [0.0] * d
        for i, n in enumerate(nodes)
    ]
    labels = [
        _string(ctx, n["label"], f"nodes[{i}].label") if "label" in n else "object"
        for i, n in enumerate(nodes)
    ]
    nweights = [
        _number(ctx, n["weight"], f"nodes[{i}].weight", positive=True) if "weight" in n else 1.0
        for i, n in enumerate(nodes)
    ]
    pairs, relations, eweights, signal = [], [], [], []
    for k, e in enumerate(edges):
        for end in ("source", "target"):
            if end not in e:
                raise ctx.fail(f"edges[{k}].{end}", "missing required key")
        if "id" in e:
            _string(ctx, e["id"], f"edges[{k}].id")
        pairs.append((_string(ctx, e["source"], f"edges[{k}].source"),
                      _string(ctx, e["target"], f"edges[{k}].target")))
        relations.append(_string(ctx, e["relation"], f"edges[{k}].relation") if "relation" in e else "related")
        eweights.append(_number(ctx, e["weight"], f"edges[{k}].weight", positive=True) if "weight" in e else 1.0)
        signal.append(_number(ctx, e["signal"], f"edges[{k}].signal") if "signal" in e else 0.0)
    has_t = [("transform" in e) for e in edges]
    transforms = None
    if any(has_t):
        if not all(has_t):
            k = has_t.index(False)
            raise ctx.fail(f"edges[{k}].transform", "missing: when one edge has a transform, every edge needs one")
        transforms = [_matrix(ctx, e["transform"], f"edges[{k}].transform", d, d) for k, e in enumerate(edges)]
    has_r = [("offset" in e) for e in edges]
    offsets = None
    if any(has_r):
        if not all(has_r):
            k = has_r.index(False)
            raise ctx.fail(f"edges[{k}].offset", "missing: when one edge has an offset, every edge needs one")
        offsets = [_vector(ctx, e["offset"], f"edges[{k}].offset", d) for k, e in enumerate(edges)]
    blocks = _blocks(ctx, doc, d)
    m, n = len(edges), len(nodes)
    C, tau, kind = _constraints(ctx, doc, m)
    anchors = _anchors(ctx, doc, ids, states, n, d)
    levels, name, metadata = _tail(ctx, doc)
    return _build_scene(
        ctx, doc, node_ids=tuple(ids), edges=pairs, states=np.array(states).reshape(n, d),
        node_labels=tuple(labels), node_weights=nweights, relations=tuple(relations),
        edge_weights=eweights, transforms=transforms, offsets=offsets, x_hat=signal,
        C=C, tau=tau, anchors=anchors, levels=tuple(levels), state_blocks=blocks,
        name=name, constraints_kind=kind if C is not None else None,
        anchors_kind="explicit" if anchors is not None else None, metadata=metadata,
    )


# The parts of scene_from_dict after the nodes and edges: shared with the streaming reader
# (onnverify._internal.jsonstream), which builds the node and edge columns itself.
def _blocks(ctx: _Ctx, doc: dict, d: int) -> list[tuple[str, int]] | None:
    blocks = None
    if "state_blocks" in doc:
        raw = doc["state_blocks"]
        if not isinstance(raw, list):
            raise ctx.fail("state_blocks", f"expected a list of {{name, size}} objects, got {_kind(raw)}")
        blocks = []
        for i, b in enumerate(raw):
            b = _object(ctx, b, f"state_blocks[{i}]", {"name", "size"})
            size = b.get("size")
            if isinstance(size, bool) or not isinstance(size, int) or size < 1:
                raise ctx.fail(f"state_blocks[{i}].size", f"expected an integer >= 1, got {_kind(size)}")
            blocks.append((_string(ctx, b.get("name"), f"state_blocks[{i}].name"), size))
        if sum(s for _, s in blocks) != d:
            raise ctx.fail("state_blocks", f"block sizes sum to {sum(s for _, s in blocks)}, expected state_dim {d}")
    return blocks


def _constraints(ctx: _Ctx, doc: dict, m: int):
    C = tau = None
    kind = None
    if "constraints" in doc:
        cons = _object(ctx, doc["constraints"], "constraints", {"kind", "tau", "rows", "closing_edges"})
        kind = cons.get("kind", "fundamental")
        if kind == "fundamental":
            if "rows" in cons:
                raise ctx.fail("constraints.rows", "not allowed with kind 'fundamental' (use kind 'explicit')")
            tau = _vector(ctx, cons["tau"], "constraints.tau", None) if "tau" in cons else None
        elif kind == "explicit":
            if "rows" not in cons:
                raise ctx.fail("constraints.rows", "missing required key for kind 'explicit'")
            for key, why in (("tau", "each row carries its own tau"), ("closing_edges", "explicit rows are not fundamental cycles")):
                if key in cons:
                    raise ctx.fail(f"constraints.{key}", f"not allowed with kind 'explicit'; {why}")
            C, tau = _rows_matrix(ctx, cons["rows"], "constraints.rows", m, "tau")
        else:
            raise ctx.fail("constraints.kind", f"expected 'fundamental' or 'explicit', got {_kind(kind)}")
    return C, tau, kind


def _anchors(ctx: _Ctx, doc: dict, ids: list[str], states: Any, n: int, d: int):
    anchors = None
    if "anchors" in doc:
        anc = _object(ctx, doc["anchors"], "anchors", {"kind", "nodes", "rows"})
        akind = anc.get("kind", "nodes")
        if akind == "nodes" and "rows" in anc:
            raise ctx.fail("anchors.rows", "not allowed with kind 'nodes'; rows need kind 'explicit'")
        if akind == "explicit" and "nodes" in anc:
            raise ctx.fail("anchors.nodes", "not allowed with kind 'explicit'; explicit anchors are given by rows")
        if akind == "nodes":
            names = anc.get("nodes")
            if not isinstance(names, list) or not names:
                raise ctx.fail("anchors.nodes", f"expected a non-empty list of node ids, got {_kind(names)}")
            r_idx, c_idx = [], []
            vals = []
            for j, name in enumerate(names):
                if name not in ids:
                    raise ctx.fail(f"anchors.nodes[{j}]", f"unknown node id {name!r}")
                i = ids.index(name)
                r_idx += list(range(j * d, (j + 1) * d))
                c_idx += list(range(i * d, (i + 1) * d))
                vals += states[i]
            A = sp.csr_array((np.ones(len(r_idx)), (r_idx, c_idx)), shape=(len(names) * d, n * d))
            anchors = (A, np.array(vals))
        elif akind == "explicit":
            if "rows" not in anc:
                raise ctx.fail("anchors.rows", "missing required key for kind 'explicit'")
            anchors = _rows_matrix(ctx, anc["rows"], "anchors.rows", n * d, "value")
        else:
            raise ctx.fail("anchors.kind", f"expected 'nodes' or 'explicit', got {_kind(akind)}")
    return anchors


def _tail(ctx: _Ctx, doc: dict) -> tuple[list[str], str, Any]:
    levels = doc.get("levels", [])
    if not isinstance(levels, list):
        raise ctx.fail("levels", f"expected a list of level names, got {_kind(levels)}")
    levels = [_string(ctx, v, f"levels[{i}]") for i, v in enumerate(levels)]
    name = _string(ctx, doc["name"], "name") if "name" in doc else "scene"
    metadata = doc.get("metadata", {})
    if not isinstance(metadata, dict):
        raise ctx.fail("metadata", f"expected an object, got {_kind(metadata)}")
    return levels, name, metadata


def _build_scene(ctx: _Ctx, doc: dict, **fields: Any):
    """``Scene(**fields)``, its errors named by their JSON paths, then the claimed closing edges checked."""
    from onnverify.scene import Scene

    C = fields["C"]
    try:
        scene = Scene(**fields)
    except SceneFileError:
        raise
    except OnnverifyError as err:
        path = _json_path(err.field) or "$"
        text = str(err)
        if err.field and text.startswith(err.field):
            text = text[len(err.field):].lstrip(": ")
        if path == "constraints.tau" and "expected shape" in text:
            q = (C.shape[0] if C is not None else None)
            text = f"{text} (one value per {'row' if q is not None else 'fundamental cycle'})"
        raise ctx.fail(path, text) from err
    claimed = doc.get("constraints", {}).get("closing_edges") if isinstance(doc.get("constraints"), dict) else None
    if claimed is not None and C is None:
        actual = [int(e) for e in scene.forest.nontree_edges]
        if claimed != actual:
            raise ctx.fail(
                "constraints.closing_edges",
                f"expected {actual} (the closing edge of each fundamental cycle of this graph, "
                f"which fixes the order of tau), got {claimed!r}; the edges changed since the "
                "file was written: re-derive tau or delete closing_edges",
            )
    return scene


def scene_to_dict(scene) -> dict[str, Any]:
    """Return the scene as a JSON-serializable document (``scene_from_dict`` inverts it)."""
    nodes = []
    for i, nid in enumerate(scene.node_ids):
        nodes.append({
            "id": nid, "label": scene.node_labels[i],
            "state": [float(v) for v in scene.states[i]], "weight": float(scene.node_weights[i]),
        })
    edges = []
    for e, (s, t) in enumerate(scene.edges):
        item: dict[str, Any] = {
            "source": scene.node_ids[s], "target": scene.node_ids[t],
            "relation": scene.relations[e], "weight": float(scene.edge_weights[e]),
            "signal": float(scene.x_hat[e]),
        }
        if scene.transforms is not None:
            item["transform"] = scene.transforms[e].tolist()
        if scene.offsets is not None:
            item["offset"] = scene.offsets[e].tolist()
        edges.append(item)
    doc: dict[str, Any] = {
        "schema": SCHEMA, "name": scene.name,
        "state_dim": scene.state_dim, "nodes": nodes, "edges": edges,
    }
    if scene.state_blocks:
        doc["state_blocks"] = [{"name": b, "size": stop - start} for b, start, stop in scene.state_blocks]
    if scene.constraints_kind == "fundamental":
        doc["constraints"] = {
            "kind": "fundamental", "tau": [float(v) for v in scene.tau],
            "closing_edges": [int(e) for e in scene.forest.nontree_edges],
        }
    else:
        doc["constraints"] = {"kind": "explicit", "rows": _sparse_rows(scene.C, scene.tau, "tau")}
    if scene.anchors_kind != "default":
        A, a = scene.anchors
        doc["anchors"] = {"kind": "explicit", "rows": _sparse_rows(A, a, "value")}
    if scene.levels:
        doc["levels"] = list(scene.levels)
    if scene.metadata:
        doc["metadata"] = scene.metadata
    return doc


def _sparse_rows(M, rhs, key: str) -> list[dict[str, Any]]:
    return list(_iter_sparse_rows(M, rhs, key))


def _iter_sparse_rows(M, rhs, key: str):
    M = sp.csr_array(M)
    indptr, indices, data = M.indptr.tolist(), M.indices.tolist(), M.data.tolist()
    rhs = [float(v) for v in rhs]
    for i in range(M.shape[0]):
        lo, hi = indptr[i], indptr[i + 1]
        yield {"terms": [[c, v] for c, v in zip(indices[lo:hi], data[lo:hi])], key: rhs[i]}


def read_scene(path: str | Path, *, stream: bool | None = None):
    """Read and validate a JSON scene file; errors name the file and the JSON path.

    Args:
        path: the scene file.
        stream: ``True`` parses the nodes, edges and constraint rows one at a time into
            columns (:mod:`onnverify._internal.jsonstream`: memory about a tenth of the
            in-memory path's at 10^6 edges, files up to 4 GiB); ``False`` parses the whole
            document first (files up to 512 MiB); ``None`` (default) streams files larger
            than ``STREAM_THRESHOLD_BYTES`` (1 MiB, about 3,000 edges, where streaming
            becomes cheaper in time and memory). Both accept the same files, build equal
            scenes and raise the same errors.

    Returns:
        The :class:`~onnverify.Scene`.

    Raises:
        SceneFileError: the file cannot be read, is not strict JSON, fails the scene schema
            or describes an invalid scene; ``field`` is the JSON path of the first bad value.
    """
    from onnverify._internal import jsonstream
    from onnverify._internal.jsonfile import load_json_file

    path = Path(path)
    if stream is None:
        try:
            stream = path.stat().st_size > jsonstream.STREAM_THRESHOLD_BYTES
        except OSError:
            stream = False  # the in-memory reader words the error
    if stream:
        return jsonstream.read_scene_stream(path)
    data = load_json_file(path, kind="scene")
    return scene_from_dict(data, source=str(path))


def write_scene(scene, path: str | Path) -> Path:
    """Write ``scene`` as an indented JSON scene file and return the path.

    The bytes are those of ``json.dumps(scene_to_dict(scene), indent=2)`` plus a newline, but
    the nodes, edges and constraint rows are formatted and written a block at a time, so the
    document is never held as dicts (at 10^5 edges it adds a tenth of the memory that building
    the document first did, in half the time: benchmarks/bench_loader.py).
    """
    path = Path(path)
    with path.open("w", encoding="utf-8", newline="\n") as f:
        block: list[str] = []
        for piece in _scene_pieces(scene):
            block.append(piece)
            if len(block) >= 4096:
                f.write("".join(block))
                block.clear()
        f.write("".join(block))
    return path


def _pad(level: int) -> str:
    return "\n" + "  " * level


def _dump(value: Any, level: int) -> str:
    """``json.dumps(value, indent=2)`` nested ``level`` levels deep."""
    return json.dumps(value, indent=2).replace("\n", _pad(level))


def _vec(values: list[float], level: int) -> str:
    if not values:
        return "[]"
    pad = _pad(level + 1)
    return "[" + ",".join([pad + float.__repr__(v) for v in values]) + _pad(level) + "]"


def _array_pieces(items, level: int):
    """The text of a JSON array at ``level`` whose items (already formatted one level deeper)
    come from ``items``, as json.dumps(indent=2) writes it (``[]`` when empty)."""
    pad = _pad(level + 1)
    first = True
    for text in items:
        yield ("[" if first else ",") + pad + text
        first = False
    yield "[]" if first else _pad(level) + "]"


def _scene_pieces(scene):
    """The text of ``json.dumps(scene_to_dict(scene), indent=2) + "\\n"``, a piece at a time."""
    from json.encoder import encode_basestring_ascii as enc

    ids = [enc(v) for v in scene.node_ids]
    p3 = _pad(3)

    def nodes():
        states, weights = scene.states.tolist(), scene.node_weights.tolist()
        for i, nid in enumerate(ids):
            yield (f'{{{p3}"id": {nid},{p3}"label": {enc(scene.node_labels[i])},{p3}"state": {_vec(states[i], 3)},'
                   f'{p3}"weight": {float.__repr__(weights[i])}{_pad(2)}}}')

    def edges():
        E, weights, signal = scene.edges.tolist(), scene.edge_weights.tolist(), scene.x_hat.tolist()
        T = scene.transforms.tolist() if scene.transforms is not None else None
        r = scene.offsets.tolist() if scene.offsets is not None else None
        for e, (s, t) in enumerate(E):
            text = (f'{{{p3}"source": {ids[s]},{p3}"target": {ids[t]},{p3}"relation": {enc(scene.relations[e])},'
                    f'{p3}"weight": {float.__repr__(weights[e])},{p3}"signal": {float.__repr__(signal[e])}')
            if T is not None:
                rows = ",".join([_pad(4) + _vec(row, 4) for row in T[e]])
                text += f',{p3}"transform": ' + ("[" + rows + p3 + "]" if T[e] else "[]")
            if r is not None:
                text += f',{p3}"offset": {_vec(r[e], 3)}'
            yield text + _pad(2) + "}"

    def rows(M, rhs, key):
        return (_dump(row, 3) for row in _iter_sparse_rows(M, rhs, key))

    def entry(key: str, first: bool = False) -> str:
        return ("{" if first else ",") + _pad(1) + json.dumps(key) + ": "

    yield entry("schema", first=True) + _dump(SCHEMA, 1)
    yield entry("name") + _dump(scene.name, 1)
    yield entry("state_dim") + _dump(scene.state_dim, 1)
    yield entry("nodes")
    yield from _array_pieces(nodes(), 1)
    yield entry("edges")
    yield from _array_pieces(edges(), 1)
    if scene.state_blocks:
        blocks = [{"name": b, "size": stop - start} for b, start, stop in scene.state_blocks]
        yield entry("state_blocks") + _dump(blocks, 1)
    yield entry("constraints")
    if scene.constraints_kind == "fundamental":
        yield _dump({"kind": "fundamental", "tau": [float(v) for v in scene.tau],
                     "closing_edges": [int(e) for e in scene.forest.nontree_edges]}, 1)
    else:
        yield "{" + _pad(2) + '"kind": "explicit",' + _pad(2) + '"rows": '
        yield from _array_pieces(rows(scene.C, scene.tau, "tau"), 2)
        yield _pad(1) + "}"
    if scene.anchors_kind != "default":
        A, a = scene.anchors
        yield entry("anchors") + "{" + _pad(2) + '"kind": "explicit",' + _pad(2) + '"rows": '
        yield from _array_pieces(rows(A, a, "value"), 2)
        yield _pad(1) + "}"
    if scene.levels:
        yield entry("levels") + _dump(list(scene.levels), 1)
    if scene.metadata:
        yield entry("metadata") + _dump(scene.metadata, 1)
    yield "\n}\n"
