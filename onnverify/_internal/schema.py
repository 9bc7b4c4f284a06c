"""The JSON Schemas (Draft 2020-12) of the library's file formats, and validation against them.

The schemas ship as package data (``onnverify/data/schemas/KIND.schema.json``) so that users can
point their editors at them (``onnverify schema scene --out scene.schema.json``). Every file
loader validates a document against its schema before its ``from_dict`` builds the object; the
``from_dict`` functions keep the checks a schema cannot express (state lengths equal
``state_dim``, edge ends are known node ids, one ``tau`` per cycle, times increase) and their own
field checks, since they are also called on documents that never were files (replayed
certificates).

A schema error becomes :class:`~onnverify.errors.SceneFileError` whose message names the file,
the JSON path and the rule in words (``tabletop.json: $.edges[3].weight: expected a number > 0,
got the number -1``) and whose ``field`` is the path without ``$.`` (``edges[3].weight``), as
the loaders' own errors have it.
"""

from __future__ import annotations

import copy
import functools
import json
import re
from collections.abc import Iterable
from importlib import resources
from typing import Any

from onnverify.errors import ControlDesignError, DelayError, OnnverifyError, SceneFileError

__all__ = ["KINDS", "schema_for", "validate_document"]

#: The file formats with a schema (``report`` is written, never loaded, by the library).
KINDS = ("design", "report", "scene", "semantic_map", "sequence")

# The names the loaders use in messages ("semantic map", "scene sequence") -> schema kinds.
_ALIASES = {"map": "semantic_map", "semantic map": "semantic_map", "scene sequence": "sequence"}
# Schemas that refer to another by its $id, embedded under $defs so each document stands alone.
_EMBEDS = {"sequence": ("scene",)}

# Errors kept for best_match (a document with a million bad entries must not hold them all).
_MAX_ERRORS = 1000
_DESIGN_COEFFICIENTS = re.compile(r"^(plant|controller|compensator)\.(num|den)\b")
# The version-tag fields of the formats (scene, map, sequence: format + version; design, report: schema).
_TAGS = ("format", "schema", "version")
_TYPE_WORDS = {
    "array": "a list", "boolean": "a boolean", "integer": "an integer", "null": "null",
    "number": "a number", "object": "an object", "string": "a string",
}
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _canonical(kind: str) -> str:
    if not isinstance(kind, str):
        raise SceneFileError(f"kind={kind!r}: expected one of {', '.join(KINDS)}", field="kind")
    name = _ALIASES.get(kind, kind)
    if name not in KINDS:
        raise SceneFileError(f"kind={kind!r}: no schema of that name; expected one of {', '.join(KINDS)}", field="kind")
    return name


@functools.cache
def _packaged(kind: str) -> dict[str, Any]:
    text = resources.files("onnverify").joinpath("data", "schemas", f"{kind}.schema.json").read_text(encoding="utf-8")
    return json.loads(text)


@functools.cache
def _bundled(kind: str) -> dict[str, Any]:
    schema = copy.deepcopy(_packaged(kind))
    for other in _EMBEDS.get(kind, ()):
        embedded = copy.deepcopy(_packaged(other))
        embedded.pop("$schema", None)
        schema.setdefault("$defs", {})[other] = embedded
    return schema


@functools.cache
def _validator(kind: str) -> Any:
    from jsonschema import Draft202012Validator

    return Draft202012Validator(_bundled(kind))


def schema_for(kind: str) -> dict[str, Any]:
    """The JSON Schema (Draft 2020-12) of the file format ``kind``, self-contained.

    Args:
        kind: one of :data:`KINDS` (``"scene"``, ``"design"``, ``"semantic_map"``,
            ``"sequence"``, ``"report"``); ``"map"`` and the loaders' names ("semantic map",
            "scene sequence") are accepted too.

    Returns:
        A fresh copy of the schema; a schema that refers to another (a sequence's scenes)
        carries it under ``$defs``, so the document validates on its own in an editor.

    Raises:
        SceneFileError: ``kind`` names no schema.
    """
    return copy.deepcopy(_bundled(_canonical(kind)))


def validate_document(data: Any, kind: str, *, where: str | None = None) -> None:
    """Check the parsed JSON document ``data`` against the schema of ``kind``.

    Args:
        data: the document as :func:`json.loads` returns it.
        kind: the file format (see :func:`schema_for`).
        where: the file, named at the start of the message (``None``: no file).

    Raises:
        SceneFileError: the most relevant violation (``jsonschema.exceptions.best_match``), its
            ``field`` the JSON path of the bad value without ``$.`` (``"$"`` for the whole
            document), ``details`` holding ``rule`` (the schema keyword) and ``schema``.
    """
    from jsonschema.exceptions import best_match

    name = _canonical(kind)
    errors, tags = [], []
    for err in _validator(name).iter_errors(data):
        # A wrong format tag says the file is not of this kind at all: report it before the rest.
        if len(err.absolute_path) == 1 and err.absolute_path[0] in _TAGS:
            tags.append(err)
        elif len(errors) < _MAX_ERRORS:
            errors.append(err)
    error = best_match(tags or errors)
    if error is None:
        return
    steps, text = _explain(error, data, _bundled(name), name)
    path = _json_path(steps)
    field = path[2:] if path.startswith("$.") else path
    prefix = f"{where}: " if where else ""
    raise _error_class(name, field, error.validator)(
        f"{prefix}{path}: {text}", field=field, path=where, rule=error.validator, schema=name
    )


def _error_class(kind: str, field: str, rule: str) -> type[OnnverifyError]:
    """The class the format's loader raised for this field before it had a schema, so that
    callers who catch it keep working: a design's coefficients are a ControlDesignError, its
    delay a DelayError; everything else a SceneFileError."""
    if kind == "design" and rule not in ("required", "additionalProperties"):
        if _DESIGN_COEFFICIENTS.match(field):
            return ControlDesignError
        if field == "delay_s" and rule != "type":
            return DelayError
    return SceneFileError


# ---------------------------------------------------------------------------- messages
def _json_path(steps: Iterable[Any]) -> str:
    out = "$"
    for step in steps:
        if isinstance(step, int):
            out += f"[{step}]"
        elif _IDENTIFIER.match(str(step)):
            out += f".{step}"
        else:
            out += f"[{json.dumps(str(step))}]"
    return out


def _got(value: Any) -> str:
    """``value`` in words, as the loaders write it (``the number -1``, ``a boolean``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r:.40}"
    if isinstance(value, str):
        return f"the string {value!r:.40}"
    if isinstance(value, list):
        return "an empty list" if not value else f"a list of length {len(value)}"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _expected(schema: Any) -> str:
    """What ``schema`` accepts, in words: ``a number > 0``, ``a non-empty string``."""
    if not isinstance(schema, dict):
        return "nothing here" if schema is False else "a value"
    if "const" in schema:
        return repr(schema["const"])
    if "enum" in schema:
        return "one of " + ", ".join(repr(v) for v in schema["enum"])
    types = schema.get("type")
    types = [types] if isinstance(types, str) else list(types or [])
    words = [_TYPE_WORDS.get(t, t) for t in types]
    if "string" in types and schema.get("minLength") == 1:
        words[types.index("string")] = "a non-empty string"
    bounds = [f"{op} {schema[key]!r}" for key, op in
              (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="), ("exclusiveMaximum", "<"))
              if key in schema]
    text = " or ".join(words) if words else "a value"
    return f"{text} {' and '.join(bounds)}" if bounds else text


def _resolve(schema: Any, root: dict[str, Any]) -> Any:
    """Follow a local ``{"$ref": "#/$defs/x"}`` in ``root`` (anything else is returned as is)."""
    ref = schema.get("$ref", "") if isinstance(schema, dict) else ""
    if ref.startswith("#/$defs/"):
        return root.get("$defs", {}).get(ref.removeprefix("#/$defs/"), schema)
    return schema


def _items(n: int) -> str:
    return f"{n} entr{'y' if n == 1 else 'ies'}"


def _explain(error: Any, root: Any, schema_root: dict[str, Any], kind: str) -> tuple[list[Any], str]:
    """The JSON path steps and the plain-words rule of one ``ValidationError``."""
    steps = list(error.absolute_path)
    rule, value, schema, instance = error.validator, error.validator_value, error.schema, error.instance
    if rule == "required":
        missing = next((k for k in value if isinstance(instance, dict) and k not in instance), value[0])
        needs = f" (an object with {' and '.join(repr(k) for k in value)})" if len(value) > 1 else ""
        return [*steps, missing], f"missing required key{needs}"
    if rule == "additionalProperties" and value is False and isinstance(instance, dict):
        allowed = sorted(schema.get("properties", {}))
        extra = sorted(set(instance) - set(allowed))
        word = "field" if kind == "design" else "key"  # the words the loaders have always used
        return [*steps, extra[0]], f"unknown {word}; allowed {word}s: {', '.join(allowed)}"
    if rule == "not" and value == {}:
        # a key forbidden in this context (the if/then branches of a `kind`)
        parent = _at(root, steps[:-1])
        kind = parent.get("kind") if isinstance(parent, dict) else None
        context = f" with kind {kind!r}" if isinstance(kind, str) else ""
        return steps, f"not allowed{context}" + (f"; {schema['description']}" if "description" in schema else "")
    if rule in ("type", "minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum", "minLength", "const", "enum"):
        return steps, f"expected {_expected(schema)}, got {_got(instance)}"
    if rule == "minItems":
        if not instance:
            return steps, f"expected at least {_items(value)}, got an empty list"
        return steps, f"expected at least {_items(value)}, got {len(instance)}"
    if rule == "maxItems":
        return steps, f"expected at most {_items(value)}, got {len(instance)}"
    if rule == "uniqueItems":
        seen: list[Any] = []
        for item in instance:
            if item in seen:
                return steps, f"expected distinct entries, {item!r:.40} appears twice"
            seen.append(item)
    if rule == "oneOf":
        options = [_expected(_resolve(s, schema_root)) for s in value]
        return steps, f"expected {' or '.join(options)}, got {_got(instance)}"
    return steps, error.message[:200]


def _at(root: Any, steps: list[Any]) -> Any:
    """The value of ``root`` at the JSON path ``steps`` (``None`` if it is not there)."""
    node = root
    for step in steps:
        try:
            node = node[step]
        except (KeyError, IndexError, TypeError):
            return None
    return node
