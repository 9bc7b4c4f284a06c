"""The JSON Schemas (Draft 2020-12) of the library's file formats, and validation against them.

The schemas ship as package data (``onnverify/data/schemas/KIND.schema.json``) so that users can
point their editors at them (``onnverify schema scene --out scene.schema.json``). Every file
loader validates a document against its schema before its ``from_dict`` builds the object; the
``from_dict`` functions keep the checks a schema cannot express (state lengths equal
``state_dim``, edge ends are known node ids, one ``tau`` per cycle, times increase) and their own
field checks, since they are also called on documents that never were files (replayed
certificates).

A schema error becomes :class:`~onnverify.errors.SceneFileError` (for a design's coefficients
:class:`~onnverify.errors.ControlDesignError`, for its delay :class:`~onnverify.errors.DelayError`:
the classes its loader raised before) whose message names the file, the JSON path and the rule
in words (``tabletop.json: $.edges[3].weight: expected a number > 0, got the number -1``) and
whose ``field`` is the path without ``$.`` (``edges[3].weight``), as the loaders' own errors
have it.
"""

from __future__ import annotations

import copy
import functools
import json
import numbers
import re
from collections.abc import Iterable
from importlib import resources
from typing import Any

from onnverify.errors import ControlDesignError, DelayError, InvalidValueError, OnnverifyError, SceneFileError

__all__ = ["KINDS", "LEGACY_TAGS", "SCHEMA_TAGS", "schema_for", "tag_problem", "validate_document"]

#: The file formats with a schema (``report`` is written, never loaded, by the library).
KINDS = ("design", "report", "scene", "semantic_map", "sequence")

# The names the loaders use in messages ("semantic map", "scene sequence") -> schema kinds.
_ALIASES = {"map": "semantic_map", "semantic map": "semantic_map", "scene sequence": "sequence"}
# Schemas that refer to another by its $id, embedded under $defs so each document stands alone.
_EMBEDS = {"sequence": ("scene",)}

# Errors kept for best_match (a document with a million bad entries must not hold them all).
_MAX_ERRORS = 1000
_DESIGN_COEFFICIENTS = re.compile(r"^(plant|controller|compensator)\.(num|den)\b")
# The version-tag fields: "schema" (every format), and the 0.1.0 "format" + "version" still read.
_TAGS = ("format", "schema", "version")

#: The one version tag of each file format: ``"schema": "onnverify.<kind>/<major>"``. One key
#: names both what the file is and the major version of its layout, so a reader (an editor, a
#: CI step, ``onnverify schema``) knows which JSON Schema applies from one string; the design
#: and report files, the ones other tools already consume, had this form in 0.1.0.
SCHEMA_TAGS: dict[str, str] = {
    "design": "onnverify.design/1",
    "report": "onnverify.report/1",
    "scene": "onnverify.scene/1",
    "semantic_map": "onnverify.semantic_map/1",
    "sequence": "onnverify.sequence/1",
}
#: The 0.1.0 tags ``"format"`` + ``"version"`` (scenes, maps, sequences), still read; never written.
LEGACY_TAGS: dict[str, tuple[str, int]] = {
    "scene": ("onnverify-scene", 1),
    "semantic_map": ("onnverify.semantic_map", 1),
    "sequence": ("onnverify-scene-sequence", 1),
}


def tag_problem(doc: Any, kind: str) -> tuple[str, str] | None:
    """The first wrong version tag of the document ``doc`` of format ``kind``, as ``(field,
    message)``, or ``None``: ``schema`` must be :data:`SCHEMA_TAGS` ``[kind]`` where present,
    and the 0.1.0 ``format``/``version`` their :data:`LEGACY_TAGS` values where present (all
    are optional; a document may carry the new tag, the old ones, or both)."""
    name = _canonical(kind)
    tag = SCHEMA_TAGS[name]
    if "schema" in doc and doc["schema"] != tag:
        return "schema", f"expected {tag!r}, got {_got(doc['schema'])}"
    legacy = LEGACY_TAGS.get(name)
    if legacy is None:  # design and report files had "schema" in 0.1.0 already
        return None
    fmt, version = legacy
    if "format" in doc and doc["format"] != fmt:
        return "format", f"expected {fmt!r}, got {_got(doc['format'])}"
    if "version" in doc and (isinstance(doc["version"], bool) or doc["version"] != version):
        return "version", f"expected {version}, got {_got(doc['version'])}"
    return None
_TYPE_WORDS = {
    "array": "a list", "boolean": "a boolean", "integer": "an integer", "null": "null",
    "number": "a number", "object": "an object", "string": "a string",
}
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _canonical(kind: str) -> str:
    if not isinstance(kind, str):
        raise InvalidValueError(f"kind={kind!r}: expected one of {', '.join(KINDS)}", field="kind")
    name = _ALIASES.get(kind, kind)
    if name not in KINDS:
        raise InvalidValueError(f"kind={kind!r}: no schema of that name; expected one of {', '.join(KINDS)}",
                                field="kind")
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
        InvalidValueError: ``kind`` names no schema.
    """
    return copy.deepcopy(_bundled(_canonical(kind)))


def validate_document(data: Any, kind: str, *, where: str | None = None) -> None:
    """Check the parsed JSON document ``data`` against the schema of ``kind``.

    Args:
        data: the document as :func:`json.loads` returns it.
        kind: the file format (see :func:`schema_for`).
        where: the file, named at the start of the message (``None``: no file).

    Raises:
        InvalidValueError: ``kind`` names no schema.
        SceneFileError: a violation: at the first failing value in document order (the
            version tags first), the most relevant one (``jsonschema.exceptions.best_match``);
            its ``field`` the JSON path of the value without ``$.`` (``"$"`` for the whole
            document), ``details`` holding ``path`` (``where``), ``rule`` (the schema keyword)
            and ``schema`` (the kind). For a design's coefficients it is a
            :class:`~onnverify.errors.ControlDesignError`, for its delay a
            :class:`~onnverify.errors.DelayError` (the classes the loader raised before).
    """
    name = _canonical(kind)
    checker = _checker(name)
    if checker is not None:
        failed = checker.locate(data, [])
        if failed is None:
            return
        # Only the failing node goes through jsonschema, on its own keywords (its children
        # passed): a missing key at the top of a 200 MB scene is explained without walking it.
        steps, node = failed
        for schema in (node.shallow, node.schema):
            error = _best_error(_validator_of(schema), _at(data, steps))
            if error is not None:
                _raise(error, steps, data, name, where)
    # No fast checker, or one more conservative than jsonschema: jsonschema has the last word.
    error = _best_error(_validator(name), data)
    if error is not None:
        _raise(error, [], data, name, where)


def _best_error(validator: Any, instance: Any) -> Any:
    from jsonschema.exceptions import best_match

    errors, tags = [], []
    for err in validator.iter_errors(instance):
        # A wrong format tag says the file is not of this kind at all: report it before the rest.
        if len(err.absolute_path) == 1 and err.absolute_path[0] in _TAGS:
            tags.append(err)
        elif len(errors) < _MAX_ERRORS:
            errors.append(err)
    return best_match(tags or errors)


def _raise(error: Any, prefix_steps: list[Any], data: Any, name: str, where: str | None) -> None:
    steps, text = _explain(error, prefix_steps, data, name)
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
    if isinstance(value, numbers.Integral):
        return f"the number {int(value)!r:.40}"
    if isinstance(value, numbers.Real):  # numpy scalars too, written as the number they hold
        return f"the number {float(value)!r:.40}"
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


def _explain(error: Any, prefix_steps: list[Any], root: Any, kind: str) -> tuple[list[Any], str]:
    """The JSON path steps and the plain-words rule of one ``ValidationError`` raised on the
    value of ``root`` at ``prefix_steps``."""
    steps = [*prefix_steps, *error.absolute_path]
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
        options = [_expected(_resolve(s, _bundled(kind))) for s in value]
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


# ---------------------------------------------------------------------------- fast path
# jsonschema walks a document keyword by keyword (about 30 us a number on a loaded machine, and
# more through each $ref), so a 2.5 MB scene took 6-7 times as long to validate as to parse and
# build. A valid document (the common case) is instead accepted by predicates compiled from
# the schema with its $refs inlined; a document they reject goes back to jsonschema, on the
# smallest failing node only, for the error. The predicates may only be stricter than
# jsonschema, never looser: when jsonschema finds nothing wrong where they failed, the whole
# document is validated by jsonschema, which decides. tests/unit/test_json_schemas.py checks
# that they agree with jsonschema.
class _Unsupported(Exception):
    """A schema keyword the compiler does not know: that schema has no fast path."""


_IGNORED = frozenset({"$schema", "$id", "$defs", "title", "description", "default", "examples", "$comment"})


def _inline(schema: Any, base: dict[str, Any], registry: dict[str, dict[str, Any]]) -> Any:
    """``schema`` with every ``$ref`` replaced by its target (the schemas are not recursive)."""
    if isinstance(schema, list):
        return [_inline(s, base, registry) for s in schema]
    if not isinstance(schema, dict):
        return schema
    if "$id" in schema:
        base = registry.get(schema["$id"], schema)
    out = {k: _inline(v, base, registry) for k, v in schema.items() if k not in ("$ref", "$defs")}
    ref = schema.get("$ref")
    if ref is None:
        return out
    if ref.startswith("#/$defs/"):
        target, target_base = base["$defs"][ref.removeprefix("#/$defs/")], base
    elif ref in registry:
        target = target_base = registry[ref]
    else:
        raise _Unsupported(ref)
    resolved = _inline(target, target_base, registry)
    if set(out) <= _IGNORED:
        return {**resolved, **{k: v for k, v in out.items() if k == "description"}}
    return {"allOf": [resolved], **out}


@functools.cache
def _inlined(kind: str) -> dict[str, Any]:
    schema = _bundled(kind)
    registry = {s["$id"]: s for s in [schema, *schema.get("$defs", {}).values()] if isinstance(s, dict) and "$id" in s}
    return _inline(schema, schema, registry)


def _is_number(x: Any) -> bool:
    t = type(x)
    return t is float or t is int


def _is_integer(x: Any) -> bool:
    t = type(x)
    return t is int or (t is float and x.is_integer())


_TYPE_TESTS = {
    "number": _is_number, "integer": _is_integer, "string": lambda x: type(x) is str,
    "array": lambda x: type(x) is list, "object": lambda x: type(x) is dict,
    "boolean": lambda x: type(x) is bool, "null": lambda x: x is None,
}


def _same(x: Any, value: Any) -> bool:
    """JSON equality of a scalar ``x`` and a scalar ``value`` (1 == 1.0, true != 1)."""
    if isinstance(value, bool) or isinstance(x, bool):
        return type(x) is bool and type(value) is bool and x is value
    if _is_number(value):
        return _is_number(x) and x == value
    if value is None or isinstance(value, str):
        return x is value if value is None else (type(x) is str and x == value)
    raise _Unsupported("const/enum of a list or object")


class _Node:
    """One compiled schema: ``ok(x)`` decides it, ``locate(x, steps)`` finds the deepest node
    that fails (``None`` when ``x`` passes)."""

    def __init__(self, schema: Any) -> None:
        self.schema = schema
        self.props: dict[str, _Node] = {}
        self.additional: _Node | None = None
        self.prefix: list[_Node] = []
        self.items: _Node | None = None
        self.shallow = _shallow(schema)
        if schema is True or schema is False:
            self.local = lambda x, _v=schema: _v
            self.ok = self.local
            return
        if not isinstance(schema, dict):
            raise _Unsupported(repr(schema))
        checks: list[Any] = []
        for key, value in schema.items():
            if key in _IGNORED:
                continue
            checks.append(self._keyword(key, value, schema))
        self.props = {k: _Node(v) for k, v in schema.get("properties", {}).items()}
        # the version tags first, so a file of another kind is reported as that
        self.props = dict(sorted(self.props.items(), key=lambda kv: kv[0] not in _TAGS))
        extra = schema.get("additionalProperties")
        if isinstance(extra, dict):
            self.additional = _Node(extra)
        self.prefix = [_Node(s) for s in schema.get("prefixItems", [])]
        if "items" in schema:
            self.items = _Node(schema["items"])
        local = [c for c in checks if c is not None]
        self.local = lambda x: all(c(x) for c in local)
        props, additional, prefix, items = self.props, self.additional, self.prefix, self.items
        item_ok = items.ok if items is not None else None
        n_prefix = len(prefix)

        def children_ok(x: Any) -> bool:
            t = type(x)
            if t is dict:
                for k, v in x.items():
                    node = props.get(k)
                    if node is not None:
                        if not node.ok(v):
                            return False
                    elif additional is not None and not additional.ok(v):
                        return False
            elif t is list:
                for node, v in zip(prefix, x):
                    if not node.ok(v):
                        return False
                if item_ok is not None:
                    for i in range(n_prefix, len(x)):
                        if not item_ok(x[i]):
                            return False
            return True

        has_children = bool(props or additional or prefix or items)
        if has_children:
            self.ok = lambda x: all(c(x) for c in local) and children_ok(x)
        elif len(local) == 1:
            self.ok = local[0]
        else:
            self.ok = self.local

    def _keyword(self, key: str, value: Any, schema: dict[str, Any]) -> Any:
        """The predicate of one keyword at this node (``None`` for the ones checked through children)."""
        if key in ("properties", "prefixItems", "items", "then", "else"):
            return None
        if key == "additionalProperties":
            if value is False:
                allowed = frozenset(schema.get("properties", {}))
                return lambda x: type(x) is not dict or all(k in allowed for k in x)
            if value is True or isinstance(value, dict):
                return None
        if key == "type":
            tests = [_TYPE_TESTS[t] for t in ([value] if isinstance(value, str) else value)]
            return tests[0] if len(tests) == 1 else (lambda x: any(t(x) for t in tests))
        if key == "const":
            _same(value, value)  # raises _Unsupported for a list or object
            return lambda x: _same(x, value)
        if key == "enum":
            for v in value:
                _same(v, v)
            return lambda x: any(_same(x, v) for v in value)
        if key == "required":
            return lambda x: type(x) is not dict or all(k in x for k in value)
        if key in ("minItems", "maxItems"):
            op = (lambda n: n >= value) if key == "minItems" else (lambda n: n <= value)
            return lambda x: type(x) is not list or op(len(x))
        if key == "minLength":
            return lambda x: type(x) is not str or len(x) >= value
        if key in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"):
            op = {"minimum": lambda x: x >= value, "exclusiveMinimum": lambda x: x > value,
                  "maximum": lambda x: x <= value, "exclusiveMaximum": lambda x: x < value}[key]
            return lambda x: not _is_number(x) or op(x)
        if key == "uniqueItems":
            if value is not True:
                return None
            # strings only; anything else is left to jsonschema (a stricter answer is allowed)
            return lambda x: type(x) is not list or (all(type(v) is str for v in x) and len(set(x)) == len(x))
        if key == "not":
            inner = _Node(value)
            return lambda x: not inner.ok(x)
        if key == "allOf":
            nodes = [_Node(s) for s in value]
            return lambda x: all(n.ok(x) for n in nodes)
        if key == "oneOf":
            nodes = [_Node(s) for s in value]
            return lambda x: sum(1 for n in nodes if n.ok(x)) == 1
        if key == "if":
            cond = _Node(value)
            then = _Node(schema.get("then", True))
            other = _Node(schema.get("else", True))
            return lambda x: then.ok(x) if cond.ok(x) else other.ok(x)
        if key == "propertyNames":
            inner = _Node(value)
            return lambda x: type(x) is not dict or all(inner.ok(k) for k in x)
        raise _Unsupported(key)

    def locate(self, x: Any, steps: list[Any]) -> tuple[list[Any], _Node] | None:
        if not self.local(x):
            return steps, self
        if type(x) is dict:
            for k, node in self.props.items():
                if k in x and not node.ok(x[k]):
                    return node.locate(x[k], [*steps, k])
            if self.additional is not None:
                for k, v in x.items():
                    if k not in self.props and not self.additional.ok(v):
                        return self.additional.locate(v, [*steps, k])
        elif type(x) is list:
            for i, (node, v) in enumerate(zip(self.prefix, x)):
                if not node.ok(v):
                    return node.locate(v, [*steps, i])
            if self.items is not None:
                for i in range(len(self.prefix), len(x)):
                    if not self.items.ok(x[i]):
                        return self.items.locate(x[i], [*steps, i])
        return None


def _shallow(schema: Any) -> Any:
    """``schema`` without what its children must meet (each property, item and additional value
    accepted): the keywords ``_Node.local`` decides."""
    if not isinstance(schema, dict):
        return schema
    out = dict(schema)
    if "properties" in out:
        out["properties"] = {k: True for k in out["properties"]}
    for key in ("items", "prefixItems"):
        if key in out:
            out[key] = [True] * len(out[key]) if key == "prefixItems" else True
    if isinstance(out.get("additionalProperties"), dict):
        out["additionalProperties"] = True
    return out


@functools.cache
def _checker(kind: str) -> _Node | None:
    try:
        return _Node(_inlined(kind))
    except (_Unsupported, KeyError):
        return None


_VALIDATORS: dict[int, Any] = {}


def _validator_of(schema: Any) -> Any:
    """A jsonschema validator of one inlined node (cached: the inlined schemas live forever)."""
    from jsonschema import Draft202012Validator

    found = _VALIDATORS.get(id(schema))
    if found is None or found.schema is not schema:
        found = _VALIDATORS[id(schema)] = Draft202012Validator(schema)
    return found


def item_predicate(kind: str, *path: str) -> Any:
    """The compiled fast-path predicate (``value -> bool``) of the subschema of ``kind`` at the
    schema path ``path`` (``"properties"``, ``"items"``, ``"then"`` ... keys of the inlined
    schema), or ``None`` when that format has no fast path. The streaming scene reader
    (:mod:`onnverify._internal.jsonstream`) checks each node, edge and constraint row with it;
    like every fast-path predicate it may be stricter than jsonschema, never looser."""
    if _checker(_canonical(kind)) is None:
        return None
    schema: Any = _inlined(_canonical(kind))
    for step in path:
        schema = schema[step]
    node = _PREDICATES.get(id(schema))
    if node is None or node.schema is not schema:
        node = _PREDICATES[id(schema)] = _Node(schema)
    return node.ok


_PREDICATES: dict[int, _Node] = {}
