"""The streaming reader of large scene files: nodes, edges and constraint rows parsed one at a
time into columns, never the document's list of dicts (issue 17).

:func:`onnverify.scene_io.read_scene` uses it above :data:`STREAM_THRESHOLD_BYTES` (or when
asked, ``stream=True``). It accepts exactly the files the in-memory reader
(:func:`onnverify._internal.jsonfile.load_json_file` + :func:`onnverify.scene_io.scene_from_dict`)
accepts, builds the same :class:`~onnverify.Scene`, and raises the same error (class, message,
``field``) on every file it refuses, in the same order of precedence:

1. size, UTF-8 (a chunked pass over the bytes before any parsing, as the in-memory reader
   decodes the whole file first);
2. strict JSON: ijson's C backend (``yajl2_c``) parses; duplicate keys and nesting deeper than
   :data:`~onnverify._internal.jsonfile.MAX_DEPTH` are detected here. Whatever yajl refuses
   (a syntax error, ``NaN``, an integer beyond 64 bits, a float beyond 1.8e308, which Python's
   reader turns into a 30-digit int or ``inf``), and every duplicate key or depth violation, is
   a file that is not plain JSON: it is handed to the in-memory reader, whose verdict (the
   message naming line and column or the JSON path, or a scene: ``1e30`` written as 31 digits
   is a valid weight) is returned. Above the in-memory cap :data:`MAX_FILE_BYTES` the streaming
   reader raises yajl's message itself (the one place its words differ);
3. the JSON Schema: each node, edge and constraint row is checked on its own by the schema's
   compiled predicates (:func:`onnverify._internal.schema.item_predicate`); the first failure
   of each array is kept and, once the whole file has parsed (a JSON error later in the file
   takes precedence, as it does in memory), the document is validated by
   :func:`~onnverify._internal.schema.validate_document` with each streamed array stood in for
   by a list of the same length (one valid item repeated, the failing ones in place): the
   message, JSON path and rule are the ones the whole document gives;
4. the checks of ``scene_from_dict`` (state lengths against ``state_dim``, transform shapes,
   all-or-none transforms and offsets, term indices, state blocks, anchors) on the columns, in
   its order, then :class:`~onnverify.Scene`'s (duplicate ids, unknown ends, self loops,
   duplicate edges, tau length, closing edges) through the same ``scene_io`` helpers.

Memory: the columns (about 60 bytes an edge with 3-d offsets and no transforms, plus the id
strings) and one item at a time, against about 5 times the file size for the in-memory path
(benchmarks/bench_loader.py: 1.8 GB against 0.67 GB, the scene included, at 10^6 edges).
"""

from __future__ import annotations

import codecs
import re
from array import array
from pathlib import Path
from typing import Any

import numpy as np

from onnverify._internal.jsonfile import MAX_DEPTH, MAX_FILE_BYTES
from onnverify.errors import SceneFileError

__all__ = ["STREAM_MAX_FILE_BYTES", "STREAM_THRESHOLD_BYTES", "read_scene_stream"]

#: Above this size :func:`onnverify.scene_io.read_scene` streams by default. Measured with
#: benchmarks/bench_loader.py (2 loaded cores, medians of 5 fresh processes): at 10^3 edges
#: (0.4 MB) streaming takes 1.05x the in-memory time for the same peak memory, at 3x10^3
#: (1.1 MB) 0.82x the time and 0.98x the memory, at 10^4 (3.7 MB) 0.63x and 0.83x, at 10^6
#: 0.55x and 0.35x: from about 1 MiB it is cheaper in both.
STREAM_THRESHOLD_BYTES = 2**20
#: Largest file the streaming reader reads: 8x the in-memory cap. A 10^7-edge scene is about
#: 3.7 GB of indented JSON and its columns about 1 GB; the cap stops a mistaken path (a disk
#: image, a log) from being parsed for minutes, not a real scene.
STREAM_MAX_FILE_BYTES = 8 * MAX_FILE_BYTES

_STARTS = frozenset({"start_map", "start_array"})
_BOM = b"\xef\xbb\xbf"
_CHUNK = 1 << 22
# a \uD800-\uDBFF escape not followed by a \uDC00-\uDFFF one, or the second without the first
_SURROGATE = re.compile(rb"\\u[dD][89abAB][0-9a-fA-F]{2}(?!\\u[dD][c-fC-F])"
                        rb"|(?<!\\u[dD][89abAB][0-9a-fA-F]{2})\\u[dD][c-fC-F]")
_MAX_BAD_ROWS = 1000  # as many failing rows as validate_document's errors can hold


class _NotPlainJSON(Exception):
    """yajl refused the text, or a duplicate key / too deep a nesting: the in-memory reader decides."""


def _check_utf8(p: Path, where: str) -> bool:
    """The in-memory reader's UTF-8 verdict on the whole file, in chunks of 4 MiB; returns
    whether the text has an unpaired ``\\uD800``-``\\uDFFF`` escape (yajl writes a lone high
    one as ``?``, Python keeps it: such a file goes to the in-memory reader)."""
    decoder = codecs.getincrementaldecoder("utf-8")()
    offset = 0
    surrogate = False
    carry = b""  # the last 18 bytes: 12 not yet examined (an escape and its pair) and 6 before
    with p.open("rb") as f:
        while True:
            chunk = f.read(_CHUNK)
            if not surrogate:
                window = carry + chunk
                found = _SURROGATE.search(window, max(len(carry) - 12, 0))
                surrogate = found is not None and (not chunk or found.start() < len(window) - 12)
                carry = window[-18:]
            try:
                decoder.decode(chunk, final=not chunk)
            except UnicodeDecodeError as err:
                pending = len(err.object) - len(chunk)
                start = offset - pending + err.start
                f.seek(0)
                head = f.read(start + 1)
                line = head[:start].count(b"\n") + 1
                raise SceneFileError(f"{where}: not UTF-8 text (byte {start}, line {line}: {head[start:start + 1]!r})",
                                     field="$", path=where) from None
            if not chunk:
                return surrogate
            offset += len(chunk)


def _build(events: Any, ev: str, depth: int) -> Any:
    """The container value that event ``ev`` opens, at nesting depth ``depth``."""
    if ev == "start_map":
        out: dict[str, Any] = {}
        for ev, key in events:
            if ev == "end_map":
                return out
            if key in out or depth >= MAX_DEPTH:
                raise _NotPlainJSON
            ev, value = next(events)
            out[key] = _build(events, ev, depth + 1) if ev in _STARTS else value
    items: list[Any] = []
    for ev, value in events:
        if ev == "end_array":
            return items
        if depth >= MAX_DEPTH:
            raise _NotPlainJSON
        items.append(_build(events, ev, depth + 1) if ev in _STARTS else value)
    raise _NotPlainJSON  # unreachable: yajl reports the premature end


class _Array:
    """What the parse kept of one streamed array: its length and its first failing items."""

    def __init__(self) -> None:
        self.length = 0
        self.good: Any = None
        self.bad: list[tuple[int, Any]] = []

    def stand_in(self) -> list[Any]:
        """A list of the array's length that validates like it: one good item repeated, the
        failing ones at their indices (a single item when nothing failed)."""
        if not self.bad:
            return [self.good] if self.length else []
        filler = self.good if self.good is not None else self.bad[0][1]
        out = [filler] * self.length
        for k, item in self.bad:
            out[k] = item
        return out


class _Rows(list):
    """Explicit constraint or anchor rows held as columns; ``scene_io._rows_matrix`` calls
    :meth:`to_matrix` with the checks it applies to a list of row objects."""

    def __init__(self) -> None:
        super().__init__()
        self.meta = _Array()
        self.cols = array("q")
        self.vals = array("d")
        self.counts = array("q")
        self.rhs = array("d")
        self.rhs_key: str | None = None
        self.first_float: tuple[int, Any] | None = None  # (flat position, value) of a 3.0 index

    def add(self, row: dict[str, Any], rhs_key: str) -> None:
        terms = row["terms"]
        for idx, coef in terms:
            if type(idx) is int:
                self.cols.append(idx)
            else:  # an integral float: the schema's integer, not scene_from_dict's
                if self.first_float is None:
                    self.first_float = (len(self.cols), idx)
                self.cols.append(-1)
            self.vals.append(coef)
        self.counts.append(len(terms))
        self.rhs.append(row[rhs_key])

    def to_matrix(self, ctx: Any, path: str, n_cols: int, rhs_key: str) -> tuple[Any, np.ndarray]:
        import scipy.sparse as sp

        from onnverify.scene_io import _kind

        cols = np.frombuffer(self.cols, dtype=np.int64) if len(self.cols) else np.zeros(0, np.int64)
        over = np.flatnonzero(cols >= n_cols)
        candidates = [(int(over[0]), int(cols[over[0]]))] if over.size else []
        if self.first_float is not None:
            candidates.append(self.first_float)
        if candidates:
            pos, value = min(candidates, key=lambda c: c[0])
            starts = np.concatenate([[0], np.cumsum(np.frombuffer(self.counts, dtype=np.int64))])
            i = int(np.searchsorted(starts, pos, side="right") - 1)
            raise ctx.fail(f"{path}[{i}].terms[{pos - int(starts[i])}][0]",
                           f"expected an index in [0, {n_cols}), got {_kind(value)}")
        q = len(self.counts)
        counts = np.frombuffer(self.counts, dtype=np.int64) if q else np.zeros(0, np.int64)
        rows = np.repeat(np.arange(q), counts)
        vals = np.frombuffer(self.vals, dtype=float) if len(self.vals) else np.zeros(0)
        M = sp.csr_array((vals.copy(), (rows, cols.copy())), shape=(q, n_cols))
        return M, np.array(self.rhs, dtype=float)


class _Scan:
    """One pass over the file: top-level values, node and edge columns, constraint rows."""

    def __init__(self) -> None:
        from onnverify._internal.schema import item_predicate

        self.node_ok = item_predicate("scene", "properties", "nodes", "items")
        self.edge_ok = item_predicate("scene", "properties", "edges", "items")
        self.row_ok = {
            "constraints": item_predicate("scene", "properties", "constraints", "then", "properties", "rows", "items"),
            "anchors": item_predicate("scene", "properties", "anchors", "then", "properties", "rows", "items"),
        }
        self.top: dict[str, Any] = {}
        self.arrays: dict[str, _Array] = {}
        self.rows: dict[str, _Rows] = {}
        self.failed = False  # a schema failure somewhere: stop building columns
        self.strings: dict[str, str] = {}
        # nodes
        self.ids: list[str] = []
        self.index: dict[str, int] | None = None
        self.labels: list[str] = []
        self.nweights = array("d")
        self.state_len = array("q")
        self.state_flat = array("d")
        # edges
        self.src = array("q")
        self.tgt = array("q")
        self.src_ids: list[str] | None = None  # edges read before the nodes: ends by id
        self.tgt_ids: list[str] | None = None
        self.unknown: tuple[int, str, str, str] | None = None  # (edge, end, source id, target id)
        self.relations: list[str] = []
        self.eweights = array("d")
        self.signal = array("d")
        self.n_t = 0
        self.first_no_t = -1
        self.first_t_rows: int | None = None
        self.t_rows = array("q")
        self.t_cols = array("q")  # -1: rows of different lengths (kept in t_ragged)
        self.t_ragged: dict[int, list[int]] = {}
        self.t_flat = array("d")
        self.n_r = 0
        self.first_no_r = -1
        self.r_len = array("q")
        self.r_flat = array("d")

    # ------------------------------------------------------------------ the pass
    def run(self, events: Any) -> None:
        ev, _ = next(events)
        if ev != "start_map":
            raise _NotPlainJSON  # not an object: the in-memory reader words it
        top = self.top
        for ev, key in events:
            if ev == "end_map":
                break
            if key in top:
                raise _NotPlainJSON
            ev, value = next(events)
            if key in ("nodes", "edges") and ev == "start_array":
                top[key] = self._items(events, key)
            elif key in ("constraints", "anchors") and ev == "start_map":
                top[key] = self._with_rows(events, key)
            else:
                top[key] = _build(events, ev, 1) if ev in _STARTS else value
        for _ in events:  # yajl raises on anything after the document
            pass

    def _items(self, events: Any, key: str) -> _Array:
        meta = self.arrays[key] = _Array()
        ok = self.node_ok if key == "nodes" else self.edge_ok
        take = self._node if key == "nodes" else self._edge
        k = 0
        for ev, value in events:
            if ev == "end_array":
                break
            item = _build(events, ev, 2) if ev in _STARTS else value
            if ok(item):
                if meta.good is None:
                    meta.good = item
                if not self.failed:
                    take(k, item)
            elif not meta.bad:
                meta.bad.append((k, item))
                self.failed = True
            k += 1
        meta.length = k
        if key == "nodes" and not self.failed:
            self.index = {nid: i for i, nid in enumerate(self.ids)}
            if self.src_ids is not None:
                self._resolve_ends()
        return meta

    def _with_rows(self, events: Any, key: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for ev, name in events:
            if ev == "end_map":
                return out
            if name in out:
                raise _NotPlainJSON
            ev, value = next(events)
            if name == "rows" and ev == "start_array":
                out[name] = self._rows(events, key)
            else:
                out[name] = _build(events, ev, 2) if ev in _STARTS else value
        raise _NotPlainJSON

    def _rows(self, events: Any, key: str) -> _Rows:
        rows = self.rows[key] = _Rows()
        meta, ok = rows.meta, self.row_ok[key]
        rhs_key = "tau" if key == "constraints" else "value"
        k = 0
        for ev, value in events:
            if ev == "end_array":
                break
            item = _build(events, ev, 3) if ev in _STARTS else value
            if ok(item):
                if meta.good is None:
                    meta.good = item
                if not meta.bad:
                    rows.add(item, rhs_key)
            elif len(meta.bad) < _MAX_BAD_ROWS:
                meta.bad.append((k, item))
            k += 1
        meta.length = k
        return rows

    def _intern(self, text: str) -> str:
        return self.strings.setdefault(text, text)

    def _node(self, i: int, node: dict[str, Any]) -> None:
        self.ids.append(node["id"])
        self.labels.append(self._intern(node.get("label", "object")))
        self.nweights.append(node.get("weight", 1.0))
        state = node.get("state")
        if state is None:
            self.state_len.append(0)
        else:
            self.state_len.append(len(state))
            self.state_flat.extend(state)

    def _edge(self, k: int, edge: dict[str, Any]) -> None:
        s, t = edge["source"], edge["target"]
        index = self.index
        if index is None:
            if self.src_ids is None:
                self.src_ids, self.tgt_ids = [], []
            self.src_ids.append(s)
            self.tgt_ids.append(t)  # type: ignore[union-attr]
        else:
            si, ti = index.get(s, -1), index.get(t, -1)
            if (si < 0 or ti < 0) and self.unknown is None:
                self.unknown = (k, "source" if si < 0 else "target", s, t)
            self.src.append(si)
            self.tgt.append(ti)
        self.relations.append(self._intern(edge.get("relation", "related")))
        self.eweights.append(edge.get("weight", 1.0))
        self.signal.append(edge.get("signal", 0.0))
        T = edge.get("transform")
        if T is None:
            if self.first_no_t < 0:
                self.first_no_t = k
            self.t_rows.append(0)
            self.t_cols.append(0)
        else:
            self.n_t += 1
            if self.first_t_rows is None:
                self.first_t_rows = len(T)
            lengths = {len(r) for r in T}
            self.t_rows.append(len(T))
            if len(lengths) == 1:
                self.t_cols.append(len(T[0]))
            else:
                self.t_cols.append(-1)
                self.t_ragged[k] = sorted(lengths)
            for r in T:
                self.t_flat.extend(r)
        r = edge.get("offset")
        if r is None:
            if self.first_no_r < 0:
                self.first_no_r = k
            self.r_len.append(0)
        else:
            self.n_r += 1
            self.r_len.append(len(r))
            self.r_flat.extend(r)

    def _resolve_ends(self) -> None:
        index = self.index
        assert index is not None and self.src_ids is not None and self.tgt_ids is not None
        for k, (s, t) in enumerate(zip(self.src_ids, self.tgt_ids)):
            si, ti = index.get(s, -1), index.get(t, -1)
            if (si < 0 or ti < 0) and self.unknown is None:
                self.unknown = (k, "source" if si < 0 else "target", s, t)
            self.src.append(si)
            self.tgt.append(ti)
        self.src_ids = self.tgt_ids = None

    # ------------------------------------------------------------------ after the pass
    def probe(self) -> dict[str, Any]:
        """The document as the schema sees it, streamed arrays stood in for (:meth:`_Array.stand_in`)."""
        doc = dict(self.top)
        for key, meta in self.arrays.items():
            doc[key] = meta.stand_in()
        for key, rows in self.rows.items():
            doc[key] = {**doc[key], "rows": rows.meta.stand_in()}
        return doc

    def scene(self, where: str) -> Any:
        """Build the scene from the columns with ``scene_from_dict``'s checks, in its order."""
        from onnverify import scene_io as io
        from onnverify._internal.budget import check_memory

        ctx = io._Ctx(where)
        doc = self.top
        n, m = self.arrays["nodes"].length, self.arrays["edges"].length
        d = doc.get("state_dim")
        if "state_dim" in doc and (isinstance(d, bool) or not isinstance(d, int) or d < 1):
            raise ctx.fail("state_dim", f"expected an integer >= 1, got {io._kind(d)}")
        state_len = np.frombuffer(self.state_len, dtype=np.int64) if n else np.zeros(0, np.int64)
        has_state = np.flatnonzero(state_len > 0)
        if d is None:
            if has_state.size:
                d = int(state_len[has_state[0]])
            else:
                d = self.first_t_rows if self.first_t_rows else 1
        check_memory(40.0 * (n * d + self.n_t * d * d), field="state_dim",
                     what=f"{n} node states and {self.n_t} transforms of dimension {d}")
        wrong = has_state[state_len[has_state] != d]
        if wrong.size:
            i = int(wrong[0])
            raise ctx.fail(f"nodes[{i}].state", f"expected {d} numbers, got {int(state_len[i])}")
        states = np.zeros((n, d))
        if has_state.size:
            states[has_state] = np.frombuffer(self.state_flat, dtype=float).reshape(-1, d)
        transforms = None
        if self.n_t:
            if self.n_t < m:
                raise ctx.fail(f"edges[{self.first_no_t}].transform",
                               "missing: when one edge has a transform, every edge needs one")
            rows = np.frombuffer(self.t_rows, dtype=np.int64)
            cols = np.frombuffer(self.t_cols, dtype=np.int64)
            bad = np.flatnonzero((rows != d) | (cols != d))
            if bad.size:
                k = int(bad[0])
                shown = (f"{rows[k]}x{cols[k]}" if cols[k] >= 0
                         else f"{rows[k]} rows of lengths {self.t_ragged[k]}")
                raise ctx.fail(f"edges[{k}].transform", f"expected {d}x{d}, got {shown}")
            transforms = np.frombuffer(self.t_flat, dtype=float).reshape(m, d, d).copy()
        offsets = None
        if self.n_r:
            if self.n_r < m:
                raise ctx.fail(f"edges[{self.first_no_r}].offset",
                               "missing: when one edge has an offset, every edge needs one")
            lengths = np.frombuffer(self.r_len, dtype=np.int64)
            bad = np.flatnonzero(lengths != d)
            if bad.size:
                k = int(bad[0])
                raise ctx.fail(f"edges[{k}].offset", f"expected {d} numbers, got {int(lengths[k])}")
            offsets = np.frombuffer(self.r_flat, dtype=float).reshape(m, d).copy()
        probe = dict(doc)
        for key, rows_ in self.rows.items():
            probe[key] = {**doc[key], "rows": rows_}
        blocks = io._blocks(ctx, probe, d)
        C, tau, kind = io._constraints(ctx, probe, m)
        anchors = io._anchors(ctx, probe, self.ids, states, n, d)
        levels, name, metadata = io._tail(ctx, probe)
        if self.unknown is not None:
            # Scene names the first unknown end (after any duplicate id): hand it the pairs up
            # to that edge, by id, as scene_from_dict does
            k, _, s, t = self.unknown
            edges: Any = [(self.ids[a], self.ids[b]) for a, b in zip(self.src[:k], self.tgt[:k])] + [(s, t)]
        else:
            edges = np.stack([np.frombuffer(self.src, dtype=np.int64), np.frombuffer(self.tgt, dtype=np.int64)],
                             axis=1) if m else np.zeros((0, 2), dtype=np.int64)
        return io._build_scene(
            ctx, probe, node_ids=tuple(self.ids), edges=edges, states=states,
            node_labels=tuple(self.labels), node_weights=np.array(self.nweights, dtype=float),
            relations=tuple(self.relations), edge_weights=np.array(self.eweights, dtype=float),
            transforms=transforms, offsets=offsets, x_hat=np.array(self.signal, dtype=float),
            C=C, tau=tau, anchors=anchors, levels=tuple(levels), state_blocks=blocks,
            name=name, constraints_kind=kind if C is not None else None,
            anchors_kind="explicit" if anchors is not None else None, metadata=metadata,
        )


def _in_memory(p: Path, where: str, reason: str) -> Any:
    """The in-memory reader's verdict on a file that is not plain JSON (see the module docstring)."""
    from onnverify._internal.jsonfile import load_json_file
    from onnverify.scene_io import scene_from_dict

    if p.stat().st_size <= MAX_FILE_BYTES:
        return scene_from_dict(load_json_file(p, kind="scene"), source=where)
    raise SceneFileError(f"{where}: not plain JSON ({reason}); a file over {MAX_FILE_BYTES / 2**20:.0f} MiB "
                         "is only read by the streaming reader, which cannot say more", field="$", path=where)


def read_scene_stream(path: str | Path) -> Any:
    """Read the scene file at ``path`` in one streaming pass (the module docstring says how it
    matches the in-memory reader).

    Args:
        path: a JSON scene file, at most :data:`STREAM_MAX_FILE_BYTES`.

    Returns:
        The :class:`~onnverify.Scene`, equal to what ``scene_from_dict(load_json_file(path))``
        builds.

    Raises:
        SceneFileError: the error the in-memory reader raises on this file (its message names
            the file and the JSON path).
    """
    import ijson

    p = Path(path)
    where = str(p)
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise SceneFileError(f"{p}: no such scene file (cannot read it)", field="$", path=where) from None
    except OSError as err:
        raise SceneFileError(f"{p}: cannot read scene file ({err.strerror or err})", field="$", path=where) from err
    if size > STREAM_MAX_FILE_BYTES:
        raise SceneFileError(f"{p}: {size / 2**20:.0f} MiB, over the {STREAM_MAX_FILE_BYTES / 2**20:.0f} MiB a scene "
                             "file may have (streaming reader)", field="$", path=where)
    try:
        if _check_utf8(p, where):
            return _in_memory(p, where, "a surrogate escape")
        scan = _Scan()
        with p.open("rb") as f:
            if f.read(3) != _BOM:
                f.seek(0)
            try:
                scan.run(ijson.basic_parse(f, use_float=True, buf_size=1 << 20))
            except (_NotPlainJSON, ijson.JSONError, UnicodeDecodeError, RecursionError) as err:
                reason = str(err).splitlines()[0] if str(err) else "a duplicate key or nesting deeper than allowed"
                return _in_memory(p, where, reason)
    except OSError as err:
        raise SceneFileError(f"{p}: cannot read scene file ({err.strerror or err})", field="$", path=where) from err
    from onnverify._internal.schema import validate_document

    validate_document(scan.probe(), "scene", where=where)
    if scan.failed or any(r.meta.bad for r in scan.rows.values()):
        # a fast-path predicate stricter than jsonschema refused an item jsonschema accepts
        return _in_memory(p, where, "an item the fast schema check refused")
    return scan.scene(where)
