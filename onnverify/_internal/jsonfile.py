"""One strict JSON reader for every file the library loads (scenes, designs, maps, sequences).

The standard library accepts what a data file must not contain: duplicate keys (the last one
silently wins), ``NaN``/``Infinity`` (not JSON), integers of any length (4,300 digits take
quadratic time to convert, and a 309-digit one overflows every float field later), nesting deep
enough to raise RecursionError, and any size. Here each of those is a
:class:`~onnverify.errors.SceneFileError` that names the file and what is wrong, before any
field is read. A format with a JSON Schema (:mod:`onnverify._internal.schema`: scene, design,
semantic map, scene sequence) is then validated against it (types, required and unknown keys,
bounds; a bool is not a number), the error naming the JSON path; what depends on several fields
stays with each format's ``from_dict``. Large scene files are read by
:mod:`onnverify._internal.jsonstream` instead (the same rules and messages, one node or edge at
a time, up to 8x :data:`MAX_FILE_BYTES`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from onnverify.errors import SceneFileError

__all__ = ["MAX_DEPTH", "MAX_FILE_BYTES", "MAX_INT_DIGITS", "load_json_file", "loads_strict"]

#: Largest file read whole, in bytes (a scene of 10^6 edges with 3-d states and offsets is about
#: 370 MB of indented JSON; the streaming scene reader takes files up to 8x this).
MAX_FILE_BYTES = 512 * 2**20
#: Deepest nesting of arrays and objects (scene files need 4).
MAX_DEPTH = 64
#: Longest integer literal (a float field cannot hold more than 309 digits anyway).
MAX_INT_DIGITS = 308


# The loaders' kinds that have a JSON Schema (onnverify/data/schemas/<schema kind>.schema.json).
_SCHEMA_KINDS = {"scene": "scene", "design": "design", "semantic map": "semantic_map", "scene sequence": "sequence"}


class _Reject(ValueError):
    pass


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Reject(f"duplicate key {key!r} in one object (JSON readers disagree on which one wins)")
        out[key] = value
    return out


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _Reject(f"an integer of {len(text.lstrip('-'))} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _no_constant(name: str) -> Any:
    raise _Reject(f"{name} is not JSON (write a finite number, or leave the field out)")


class _Marker:
    """Stands where the first pass refused a value, so a second pass can name its JSON path."""

    def __init__(self, key: str | None = None) -> None:
        self.key = key


def _mark_duplicates(pairs: list[tuple[str, Any]]) -> Any:
    seen: set[str] = set()
    for key, _ in pairs:
        if key in seen:
            return _Marker(key)
        seen.add(key)
    return dict(pairs)


def _mark_int(text: str) -> Any:
    return _Marker() if len(text.lstrip("-")) > MAX_INT_DIGITS else 0


def _rejected_path(text: str) -> str | None:
    """The JSON path of the first value :func:`loads_strict` refuses in ``text`` (``None`` if
    it cannot be found: the text fails to parse before it)."""
    try:
        data = json.loads(text, object_pairs_hook=_mark_duplicates, parse_int=_mark_int,
                          parse_constant=lambda _: _Marker())
    except (ValueError, RecursionError):
        return None
    stack = [(data, "$")]
    while stack:
        node, path = stack.pop()
        if isinstance(node, _Marker):
            return path if node.key is None else f"{path}{_step(node.key)}"
        if isinstance(node, dict):
            stack.extend(reversed([(v, f"{path}{_step(k)}") for k, v in node.items()]))
        elif isinstance(node, list):
            stack.extend(reversed([(v, f"{path}[{i}]") for i, v in enumerate(node)]))
    return None


def _step(key: str) -> str:
    return f".{key}" if key.isidentifier() else f"[{json.dumps(key)}]"


def _depth_path(data: Any) -> tuple[int, str]:
    """The deepest nesting level and the JSON path where it is reached (iterative)."""
    deepest, where = 0, "$"
    stack = [(data, 0, "$")]
    while stack:
        node, depth, path = stack.pop()
        if depth > deepest:
            deepest, where = depth, path
        if depth > MAX_DEPTH:
            break
        if isinstance(node, dict):
            stack.extend((v, depth + 1, f"{path}.{k}") for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, depth + 1, f"{path}[{i}]") for i, v in enumerate(node))
    return deepest, where


def loads_strict(text: str, *, where: str) -> Any:
    """Parse ``text`` with the rules of the module docstring; errors start with ``where``."""
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicates, parse_int=_bounded_int, parse_constant=_no_constant)
    except _Reject as err:
        # a second pass names where: "$.edges[3].weight: NaN is not JSON"
        at = _rejected_path(text)
        if at is None:
            raise SceneFileError(f"{where}: {err}", field="$", path=where) from None
        field = at[2:] if at.startswith("$.") else at
        raise SceneFileError(f"{where}: {at}: {err}", field=field, path=where) from None
    except json.JSONDecodeError as err:
        at_end = err.pos >= len(text.rstrip()) - 1 or err.msg.startswith("Unterminated string")
        hint = " (the file looks truncated)" if at_end else ""
        raise SceneFileError(f"{where}: not valid JSON at line {err.lineno} column {err.colno}: {err.msg}{hint}",
                             field="$", path=where) from err
    except RecursionError:
        raise SceneFileError(f"{where}: nested deeper than Python's JSON reader can go (at most {MAX_DEPTH} levels)",
                             field="$", path=where) from None
    depth, path = _depth_path(data)
    if depth > MAX_DEPTH:
        raise SceneFileError(f"{where}: nested {depth}+ levels deep at {path} (at most {MAX_DEPTH})", field=path, path=where)
    return data


def load_json_file(path: str | Path, *, kind: str) -> Any:
    """Read the ``kind`` file at ``path`` ("scene", "design", "semantic map", "scene sequence"):
    size-checked, strict UTF-8, strict JSON (:func:`loads_strict`), then validated against the
    format's JSON Schema when it has one (:func:`onnverify._internal.schema.validate_document`)."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise SceneFileError(f"{p}: no such {kind} file (cannot read it)", field="$", path=str(p)) from None
    except OSError as err:
        raise SceneFileError(f"{p}: cannot read {kind} file ({err.strerror or err})", field="$", path=str(p)) from err
    if size > MAX_FILE_BYTES:
        raise SceneFileError(f"{p}: {size / 2**20:.0f} MiB, over the {MAX_FILE_BYTES / 2**20:.0f} MiB a {kind} file may have",
                             field="$", path=str(p))
    try:
        raw = p.read_bytes()
    except OSError as err:
        raise SceneFileError(f"{p}: cannot read {kind} file ({err.strerror or err})", field="$", path=str(p)) from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise SceneFileError(f"{p}: not UTF-8 text (byte {err.start}, line {line}: {raw[err.start:err.start + 1]!r})",
                             field="$", path=str(p)) from None
    data = loads_strict(text.removeprefix("\ufeff"), where=str(p))
    schema_kind = _SCHEMA_KINDS.get(kind)
    if schema_kind is not None:
        from onnverify._internal.schema import validate_document

        validate_document(data, schema_kind, where=str(p))
    return data
