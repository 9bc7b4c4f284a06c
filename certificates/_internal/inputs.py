"""A certificate's serialized input stored once: canonical JSON, a SHA-256 digest, compressed bytes.

At the scale of a scene graph a claim's input is the whole scene (10^5 edges: about 10^6
numbers), and some fifty certificates of a ``certify`` run carry it, many of them the very
same input. Held as Python lists and dicts each copy costs some 60 bytes a number; pickled
back from a claim process, decoded, then deep-copied and indented into ``report.json`` it was
copied again several times (7.2 GB in the parent at 10^5 edges). Here an input is serialized
once, in the process that built it, as the canonical JSON text of ``{"data": ..., "kind": ...}``
(keys sorted, no spaces, strict JSON: numpy as lists, non-finite floats as ``"inf"``/``"-inf"``/
``"nan"``), identified by ``"sha256:" + sha256(text)`` and kept zlib-compressed
(:class:`StoredInput`). Unpickling a :class:`StoredInput` whose digest this process already
holds returns the object it holds (a weak registry by digest), so the certificates of one run
that share an input share one stored copy, and report writers copy its text to the file as is.

In ``report.json`` (schema ``onnverify.report/1``) an input whose text is larger than
:data:`INLINE_INPUT_BYTES` is written once, in the top-level ``inputs`` table keyed by its
digest; the certificates (and a REFUTED certificate's ``counterexample``) that use it carry
``{"kind", "digest", "bytes"}`` without ``data``. Smaller inputs stay inline (``data``) with
their digest. :func:`resolve_inputs` turns either form back into inline ``data``.
"""

from __future__ import annotations

import enum
import hashlib
import json
import math
import weakref
import zlib
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

__all__ = [
    "INLINE_INPUT_BYTES",
    "StoredInput",
    "canonical_json",
    "certificate_json",
    "input_entry",
    "jsonable",
    "live_stored_inputs",
    "resolve_inputs",
    "store_input",
]

#: An input whose canonical JSON is larger than this (bytes) is written once in ``report.json``'s
#: ``inputs`` table instead of inline in each certificate (a paper example is far smaller; a
#: scene of 10^3 edges is already some 250 kB).
INLINE_INPUT_BYTES = 16384
_ZLIB_LEVEL = 1  # 2.9x smaller than the text for a scene, at ~35 MB/s: a fraction of the claim's time

_REGISTRY: weakref.WeakValueDictionary[str, StoredInput] = weakref.WeakValueDictionary()


def jsonable(value: Any) -> Any:
    """A strict-JSON copy of ``value`` (numpy to Python, non-finite floats to strings)."""
    if value is None or isinstance(value, (bool, str, int)):
        return value
    if isinstance(value, enum.Enum):
        return jsonable(value.value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        if math.isfinite(number):
            return number
        return "nan" if math.isnan(number) else ("inf" if number > 0 else "-inf")
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, StoredInput):
        return {"kind": value.kind, "data": value.data()}
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [jsonable(v) for v in value]
    # A value a claim forgot to encode: keep the report, say what it was.
    return repr(value)


def canonical_json(kind: Any, data: Any) -> bytes:
    """The canonical text of an input: ``{"data": ..., "kind": ...}`` as strict JSON with sorted
    keys and no spaces (what :attr:`StoredInput.digest` is the SHA-256 of)."""
    return json.dumps({"data": jsonable(data), "kind": jsonable(kind)}, sort_keys=True, separators=(",", ":"),
                      allow_nan=False).encode("utf-8")


class StoredInput(Mapping[str, Any]):
    """A certificate's input (``{"kind": ..., "data": ...}``) held as compressed canonical JSON.

    It reads as the mapping it stores: ``input["kind"]``, and ``input["data"]`` decoded afresh
    on each access (JSON values: lists, dicts, floats; non-finite numbers as the strings
    ``"inf"``, ``"-inf"``, ``"nan"``, exactly what ``report.json`` holds and replays from).

    Attributes:
        kind: the input kind (``"scene"``, ``"consensus"``, ...).
        digest: ``"sha256:"`` and the hex SHA-256 of the canonical JSON text.
        size_bytes: the length of that text in bytes.
    """

    __slots__ = ("kind", "digest", "size_bytes", "_packed", "__weakref__")

    def __init__(self, kind: str, digest: str, size_bytes: int, packed: bytes) -> None:
        self.kind = kind
        self.digest = digest
        self.size_bytes = int(size_bytes)
        self._packed = packed

    @classmethod
    def of(cls, kind: str, data: Any) -> StoredInput:
        """The stored form of the input ``{"kind": kind, "data": data}``: the object this process
        already holds for its digest, else a new one."""
        text = canonical_json(kind, data)
        digest = "sha256:" + hashlib.sha256(text).hexdigest()
        held = _REGISTRY.get(digest)
        if held is not None:
            return held
        made = cls(kind, digest, len(text), zlib.compress(text, _ZLIB_LEVEL))
        _REGISTRY[digest] = made
        return made

    def text(self) -> bytes:
        """The canonical JSON text of ``{"data": ..., "kind": ...}`` (its SHA-256 is the digest)."""
        return zlib.decompress(self._packed)

    def data(self) -> Any:
        """The input's data, decoded from the stored text (a fresh object on each call)."""
        return json.loads(self.text())["data"]

    def __getitem__(self, key: str) -> Any:
        if key == "kind":
            return self.kind
        if key == "data":
            return self.data()
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(("kind", "data"))

    def __len__(self) -> int:
        return 2

    def __eq__(self, other: object) -> bool:
        if isinstance(other, StoredInput):
            return self.digest == other.digest
        return super().__eq__(other)

    def __hash__(self) -> int:
        return hash(self.digest)

    def write_text(self, fh: Any, *, chunk_bytes: int = 1 << 20) -> None:
        """Write :meth:`text` to the text file ``fh`` piece by piece (it is ASCII: strict JSON
        with every non-ASCII character escaped), never holding the whole text."""
        unpack = zlib.decompressobj()
        for start in range(0, len(self._packed), chunk_bytes):
            fh.write(unpack.decompress(self._packed[start:start + chunk_bytes]).decode("ascii"))
        fh.write(unpack.flush().decode("ascii"))

    def __repr__(self) -> str:
        return f"StoredInput(kind={self.kind!r}, digest={self.digest[:19]}..., {self.size_bytes} bytes)"

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return _restore, (self.kind, self.digest, self.size_bytes, self._packed)


def _restore(kind: str, digest: str, size_bytes: int, packed: bytes) -> StoredInput:
    """Unpickle: the object this process already holds for ``digest``, else a new one."""
    held = _REGISTRY.get(digest)
    if held is not None:
        return held
    made = StoredInput(kind, digest, size_bytes, packed)
    _REGISTRY[digest] = made
    return made


def store_input(value: Mapping[str, Any] | None) -> StoredInput | Mapping[str, Any] | None:
    """``value`` (an input ``{"kind", "data"}``) as a :class:`StoredInput`; ``None``, a mapping
    without data (``data: None``: the input could not be built) or one that is not an input
    is returned as it is."""
    if value is None or isinstance(value, StoredInput):
        return value
    if not isinstance(value, Mapping) or value.get("data") is None or set(value) - {"kind", "data"}:
        return value
    return StoredInput.of(value.get("kind"), value["data"])


def live_stored_inputs() -> dict[str, int]:
    """The :class:`StoredInput` objects alive in this process, by digest (how many objects
    hold each: 1 for every digest while inputs are stored once)."""
    import gc

    counts: dict[str, int] = {}
    for obj in gc.get_objects():
        # by the object's type, not isinstance: isinstance reads __class__, which a weakref
        # proxy to a dead object answers with ReferenceError
        if issubclass(type(obj), StoredInput):
            counts[obj.digest] = counts.get(obj.digest, 0) + 1
    return counts


def input_entry(value: Mapping[str, Any] | None, table: dict[str, StoredInput]) -> dict[str, Any] | None:
    """The ``report.json`` form of a certificate's ``input`` (or ``counterexample``): inline
    ``{"kind", "data", "digest", "bytes"}`` when its text is at most :data:`INLINE_INPUT_BYTES`,
    else ``{"kind", "digest", "bytes"}`` with the stored input added to ``table`` (by digest).
    A mapping without data (``data: None``) is written as it is."""
    if value is None:
        return None
    stored = store_input(value)
    if not isinstance(stored, StoredInput):
        return jsonable(dict(stored))
    entry: dict[str, Any] = {"kind": stored.kind}
    if stored.size_bytes <= INLINE_INPUT_BYTES:
        entry["data"] = stored.data()
    else:
        table.setdefault(stored.digest, stored)
    entry.update(digest=stored.digest, bytes=stored.size_bytes)
    return entry


def certificate_json(cert: Any, table: dict[str, StoredInput]) -> dict[str, Any]:
    """``cert.to_dict()`` with ``input`` and ``counterexample`` in their ``report.json`` form
    (:func:`input_entry`; large inputs filed into ``table``), without decoding a stored input."""
    from dataclasses import replace

    out = replace(cert, input={}, counterexample=None).to_dict()
    out["input"] = input_entry(cert.input, table)
    out["counterexample"] = input_entry(cert.counterexample, table)
    return out


def resolve_inputs(document: Mapping[str, Any], *, verify: bool = True) -> dict[str, Any]:
    """A ``report.json`` document (or one certificate's JSON) with every certificate's
    ``input`` and ``counterexample`` carrying its ``data`` inline, looked up by digest in the
    report's ``inputs`` table where it was stored there. A document written before the table
    existed (every input inline) comes back unchanged. Certificates that share an input share
    one decoded object. With ``verify``, each table entry's digest is recomputed from its data.

    Raises:
        certificates.errors.ReportError: a certificate names a digest the table does not hold,
            or (``verify``) a table entry's or an inline input's data does not hash to its digest.
    """
    from certificates.errors import ReportError

    table = document.get("inputs") or {}
    if not isinstance(table, Mapping):
        raise ReportError(f"inputs: expected an object keyed by digest, got {type(table).__name__}", field="inputs")
    decoded: dict[str, Any] = {}

    def entry_data(digest: str, where: str) -> Any:
        if digest not in decoded:
            stored = table.get(digest)
            if not isinstance(stored, Mapping) or "data" not in stored:
                raise ReportError(f"{where}.digest={digest!r}: no such input in the report's inputs table "
                                  f"({len(table)} stored)", field=f"{where}.digest")
            if verify:
                again = "sha256:" + hashlib.sha256(canonical_json(stored.get("kind"), stored["data"])).hexdigest()
                if again != digest:
                    raise ReportError(f"inputs[{digest!r}]: its data hashes to {again}, not to its key (the file "
                                      "was altered)", field=f"inputs.{digest}")
            decoded[digest] = stored["data"]
        return decoded[digest]

    def resolved(value: Any, where: str) -> Any:
        if not isinstance(value, Mapping) or not isinstance(value.get("digest"), str):
            return value
        if "data" not in value:
            return {**value, "data": entry_data(value["digest"], where)}
        if verify and value["data"] is not None:  # an inline input with its digest: checked the same way
            again = "sha256:" + hashlib.sha256(canonical_json(value.get("kind"), value["data"])).hexdigest()
            if again != value["digest"]:
                raise ReportError(f"{where}: its data hashes to {again}, not to its digest {value['digest']!r} "
                                  "(the file was altered)", field=f"{where}.digest")
        return value

    def certificate(cert: Any, where: str) -> Any:
        if not isinstance(cert, Mapping):
            return cert
        out = dict(cert)
        for key in ("input", "counterexample"):
            if key in out:
                out[key] = resolved(out[key], f"{where}.{key}")
        return out

    out = dict(document)
    if isinstance(out.get("certificates"), list):
        out["certificates"] = [certificate(c, f"certificates[{i}]") for i, c in enumerate(out["certificates"])]
    if isinstance(out.get("findings"), list):
        out["findings"] = [{**f, "witness": certificate(f["witness"], f"findings[{i}].witness")}
                           if isinstance(f, Mapping) and isinstance(f.get("witness"), Mapping) else f
                           for i, f in enumerate(out["findings"])]
    if "claim" in out:
        out = certificate(out, "certificate")
    return out
