"""Bad input files: every bundled example (scenes, designs, maps, a sequence) mutated with a fixed
seed, and the file-level cases issue 14 lists ("tracebacks and unclear messages").

A mutation that changes a value's JSON type (a bool or a string for a number, a list for a
scalar, an unknown node id, a duplicate key, a truncated or non-UTF-8 file, 400-digit integers,
nesting 100 deep) must be refused with a named error naming the mutated path or its parent; a
mutation that keeps the type (another number, a dropped or added key) may load or be refused, but
never with a traceback.
"""

from __future__ import annotations

import copy
import json
import random
from collections.abc import Iterator
from typing import Any

from benchmarks.reliability.checks import cli_error, cli_ok, named_error, value
from benchmarks.reliability.harness import ROOT, Case

SCENES = {"tabletop": ROOT / "examples/scenes/tabletop.json", "sensor_network": ROOT / "examples/scenes/sensor_network.json"}
DESIGNS = {p.stem: p for p in sorted((ROOT / "examples/designs").glob("*.json"))}
MAPS = {p.stem: p for p in sorted((ROOT / "examples/maps").glob("*.json"))}

LOADERS = {
    "scene": "from onnverify import Scene\ns = Scene.from_file('input.json')\nresult = {'loaded': s.n_nodes}",
    "design": "from onnverify.ortsf import LoopDesign\nd = LoopDesign.from_file('input.json')\nresult = {'loaded': True}",
    "map": "from onnverify.fusion.semantic_map import SemanticMap\nm = SemanticMap.from_file('input.json')\nresult = {'loaded': True}",
    "sequence": "from onnverify import SceneSequence\nq = SceneSequence.from_file('input.json')\nresult = {'loaded': len(q.scenes)}",
}


def _fmt(path: tuple[Any, ...]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _prefixes(path: tuple[Any, ...]) -> tuple[str, ...]:
    """The path and its parents down to two components, as the error may name either."""
    keep = max(1, min(2, len(path)))
    return tuple(_fmt(path[:k]) for k in range(len(path), keep - 1, -1))


def _leaves(doc: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[tuple[Any, ...], Any]]:
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _leaves(v, (*path, i))
    yield path, doc


def _free(path: tuple[Any, ...]) -> bool:
    return "metadata" in path or "description" in path


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> Any:
    doc = copy.deepcopy(doc)
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return doc


def _drop(doc: Any, path: tuple[Any, ...]) -> Any:
    doc = copy.deepcopy(doc)
    node = doc
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]
    return doc


def _numbers(doc: Any) -> list[tuple[Any, ...]]:
    return [p for p, v in _leaves(doc) if p and not _free(p) and isinstance(v, (int, float)) and not isinstance(v, bool)]


def _strings(doc: Any) -> list[tuple[Any, ...]]:
    return [p for p, v in _leaves(doc) if p and not _free(p) and isinstance(v, str) and p[-1] not in ("format", "schema")]


def _lists(doc: Any) -> list[tuple[Any, ...]]:
    return [p for p, v in _leaves(doc) if p and not _free(p) and isinstance(v, list) and v]


def _keys(doc: Any) -> list[tuple[Any, ...]]:
    return [p for p, _ in _leaves(doc) if p and not _free(p) and isinstance(p[-1], str)]


# operator -> (make(doc, rng) -> (bytes, path or None), must the loader refuse?)
def _op_value(kind: str):
    def make(doc: Any, rng: random.Random) -> tuple[bytes, tuple[Any, ...] | None]:
        if kind in ("bool", "string_number", "list_for_number", "bigint", "nan_token", "huge", "negative", "zero",
                    "null"):
            path = rng.choice(_numbers(doc))
            new: Any = {"bool": True, "string_number": "1.5", "list_for_number": [1.0, 2.0], "bigint": "@BIGINT@",
                        "nan_token": "@NAN@", "huge": 1e308, "negative": -1.0, "zero": 0, "null": None}[kind]
            text = json.dumps(_set(doc, path, new))
            text = text.replace('"@BIGINT@"', "9" * 400).replace('"@NAN@"', "NaN")
            return text.encode(), path
        if kind == "number_for_string":
            path = rng.choice(_strings(doc))
            return json.dumps(_set(doc, path, 7)).encode(), path
        if kind == "object_for_list":
            path = rng.choice(_lists(doc))
            return json.dumps(_set(doc, path, {"a": 1})).encode(), path
        if kind == "deep":
            path = rng.choice(_numbers(doc))
            return json.dumps(_set(doc, path, "@DEEP@")).replace('"@DEEP@"', "[" * 100 + "1" + "]" * 100).encode(), path
        if kind == "drop_key":
            path = rng.choice(_keys(doc))
            return json.dumps(_drop(doc, path)).encode(), path
        if kind == "unknown_node":
            path = rng.choice([p for p in _strings(doc) if p[-1] in ("source", "target")])  # IndexError: none here
            return json.dumps(_set(doc, path, "no-such-node-id")).encode(), path
        raise AssertionError(kind)

    return make


def _op_text(kind: str):
    def make(doc: Any, rng: random.Random) -> tuple[bytes, tuple[Any, ...] | None]:
        text = json.dumps(doc, indent=1)
        if kind == "truncate":
            cut = rng.randrange(len(text) // 4, 3 * len(text) // 4)
            return text[:cut].encode(), None
        if kind == "bad_utf8":
            at = text.index('"', rng.randrange(len(text) // 2)) + 1
            return text[:at].encode() + b"\xff\xfe" + text[at:].encode(), None
        if kind == "dup_key":
            return text.replace("{", '{"format": "x", ', 1).encode() if '"format"' in text else text.replace(
                "{", '{"schema": "x", ', 1).encode(), None
        if kind == "not_object":
            return json.dumps([doc]).encode(), None
        if kind == "empty":
            return b"", None
        raise AssertionError(kind)

    return make


# (operator, refuse?) ; refuse=False: load or a named error, never a traceback
OPERATORS: list[tuple[str, Any, bool]] = [
    *[(k, _op_value(k), True) for k in ("bool", "string_number", "list_for_number", "bigint", "nan_token",
                                          "number_for_string", "object_for_list", "deep", "unknown_node")],
    *[(k, _op_value(k), False) for k in ("huge", "negative", "zero", "null", "drop_key")],
    *[(k, _op_text(k), True) for k in ("truncate", "bad_utf8", "dup_key", "not_object", "empty")],
]


def _bases() -> dict[str, tuple[str, Any]]:
    docs: dict[str, tuple[str, Any]] = {}
    for name, path in SCENES.items():
        docs[f"scene:{name}"] = ("scene", json.loads(path.read_text()))
    for name, path in DESIGNS.items():
        docs[f"design:{name}"] = ("design", json.loads(path.read_text()))
    for name, path in MAPS.items():
        docs[f"map:{name}"] = ("map", json.loads(path.read_text()))
    tabletop = json.loads(SCENES["tabletop"].read_text())
    docs["sequence:tabletop2"] = ("sequence", {"format": "onnverify-scene-sequence", "version": 1, "times_s": [0.0, 0.1],
                                                "scenes": [tabletop, copy.deepcopy(tabletop)]})
    return docs


def mutation_cases(*, seed: int = 14, per_operator: int = 1) -> list[Case]:
    """Every bundled example file, each operator applied ``per_operator`` times (seeded targets)."""
    cases = []
    rng = random.Random(seed)
    for base, (kind, doc) in _bases().items():
        cases.append(Case(  # the unmutated file loads: the mutations below start from a valid document
            id=f"mutate/{base}/baseline", klass="tracebacks", title=f"{base} as bundled", truth="loads",
            check=value(lambda v: None if isinstance(v, dict) and "loaded" in v else f"returned {v!r}"),
            code=LOADERS[kind], files={"input.json": json.dumps(doc)}))
        for op_index, (op, make, refuse) in enumerate(OPERATORS):
            seen: set[bytes] = set()
            for k in range(per_operator):
                try:
                    content, path = make(doc, rng)
                except (IndexError, ValueError):  # nothing of that type in this file
                    continue
                if content in seen:
                    continue
                seen.add(content)
                where = _fmt(path) if path else "the file"
                fields = _prefixes(path) if path and op != "drop_key" else ()
                if refuse:
                    check = named_error(*fields, location_ok=op in ("nan_token", "bigint", "deep"))
                    truth = f"refused: a named error naming {where}"
                else:
                    check = named_error(*fields, accept_result=lambda v: isinstance(v, dict) and "loaded" in v)
                    truth = f"loaded, or a named error naming {where}"
                cases.append(Case(
                    id=f"mutate/{base}/{op}/{k}", klass="tracebacks", title=f"{base}: {op} at {where}",
                    truth=truth, check=check, code=LOADERS[kind], files={"input.json": content},
                    timeout_s=60,
                ))
    return cases


def _scene_doc() -> dict[str, Any]:
    return json.loads(SCENES["tabletop"].read_text())


def _design_doc() -> dict[str, Any]:
    return json.loads(DESIGNS["servo_delay"].read_text())


def _deep(levels: int) -> str:
    return "[" * levels + "]" * levels


def _sub(text: Any, old: Any, new: Any) -> Any:
    """``text`` with its first ``old`` replaced; an error if ``old`` is absent, so that a case whose
    base file changed can never silently test the unmodified file (a bundled scene lost its
    ``"version": 1`` tag once, and the 400-digit case then loaded the intact file)."""
    if old not in text:
        raise AssertionError(f"reliability corpus: {old!r} not in the base document; update the case")
    return text.replace(old, new, 1)


def issue_cases() -> list[Case]:
    """The lines of issue 14's "tracebacks and unclear messages"."""
    scene = _scene_doc()
    design = _design_doc()
    one_node = json.dumps({"format": "onnverify-scene", "version": 1, "nodes": [{"id": "a", "state": [1.0]}], "edges": []})
    tabletop, servo = str(SCENES["tabletop"]), str(DESIGNS["servo_delay"])
    out: list[Case] = []

    def add(id_: str, title: str, truth: str, check, **kw) -> None:
        out.append(Case(id=f"issue/{id_}", klass="tracebacks", title=title, truth=truth, check=check, **kw))

    for kind, base in (("scene", json.dumps(scene)), ("design", json.dumps(design))):
        add(f"{kind}-nested-100000", f"{kind} file nested 100000 deep", "named error (nesting)", named_error(),
            code=LOADERS[kind], files={"input.json": _deep(100_000)})
        add(f"{kind}-int-400-digits", f"{kind} file with a 400-digit integer", "named error naming the field",
            named_error(), code=LOADERS[kind], files={"input.json": _sub(base, '"state_dim": 8', '"state_dim": ' + "1" * 400)
                                                      if kind == "scene" else _sub(base, '"delay_s": 0.02', '"delay_s": ' + "2" * 400)})
        add(f"{kind}-invalid-utf8", f"invalid UTF-8 in a {kind} file", "named error giving the byte",
            named_error(), code=LOADERS[kind], files={"input.json": _sub(base.encode(), b'"name": "', b'"name": "\xe9')})
        add(f"{kind}-string-metadata", f"string metadata in a {kind} file", "named error naming metadata",
            named_error("metadata"), code=LOADERS[kind], files={"input.json": json.dumps({**json.loads(base), "metadata": "notes"})})
        add(f"{kind}-duplicate-keys", f"duplicate JSON keys in a {kind} file", "named error naming the key",
            named_error("duplicate key"), code=LOADERS[kind], files={"input.json": _sub(base, '{', '{"name": "first", ')})
    add("scene-version-true", '"version": true', "named error naming version", named_error("version"),
        code=LOADERS["scene"], files={"input.json": json.dumps({**scene, "version": True})})
    add("scene-state-dim-null", '"state_dim": null', "named error naming state_dim", named_error("state_dim"),
        code=LOADERS["scene"], files={"input.json": json.dumps({**scene, "state_dim": None})})
    for program in ("penalty", "projection", "consensus"):
        add(f"solve-single-node-{program}", f"single-node scene, solve --program {program}", "exit 2 naming edges",
            cli_error("edges"), argv=["solve", "one.json", "--program", program], files={"one.json": one_node})
    for program in ("connection", "hierarchy"):
        add(f"solve-single-node-{program}", f"single-node scene, solve --program {program}", "exit 0 (no edge needed)",
            cli_ok(), argv=["solve", "one.json", "--program", program], files={"one.json": one_node})
    for label, target in (("directory", "{work}"), ("missing-parent", "{work}/no/such/r.json"), ("empty", ""),
                          ("proc", "/proc/onnverify-no-such/r.json")):
        add(f"solve-json-{label}", f"solve --json to a bad path ({label})", "exit 2 naming --json", cli_error("--json"),
            argv=["solve", tabletop, "--program", "projection", "--json", target])
    bad_signal = copy.deepcopy(scene)
    bad_signal["edges"][2]["signal"] = 1e300
    for program in ("projection", "consensus", "penalty"):
        add(f"solve-overflow-signal-{program}", f"edges[2].signal = 1e300, solve --program {program}",
            "exit 2 naming edges[2].signal, not the QP's q", _not_q(cli_error("edges[2].signal")),
            argv=["solve", "s.json", "--program", program], files={"s.json": json.dumps(bad_signal)})
    bad_offset = copy.deepcopy(scene)
    bad_offset["edges"][2]["offset"] = [1e300] * len(bad_offset["edges"][2].get("offset", [0.0] * scene["state_dim"]))
    bad_offset["edges"][2]["weight"] = 1e10
    add("solve-overflow-offset-connection", "edges[2].offset = 1e300, solve --program connection",
        "exit 2 naming edges[2].offset", _not_q(cli_error("edges[2].offset")),
        argv=["solve", "s.json", "--program", "connection"], files={"s.json": json.dumps(bad_offset)})
    for backend in ("cvxpy:nonsense", "osq", "casadi:qpoase", ""):
        add(f"certify-unknown-backend-{backend or 'empty'}", f"certify --backend {backend!r}",
            "exit 2 naming --backend with the nearest names", cli_error("backend"),
            argv=["certify", tabletop, "--claims", "T1.fixed_point", "--backend", backend, "--no-progress",
                  "--report", "{work}/rep"])
        add(f"solve-unknown-backend-{backend or 'empty'}", f"solve --backend {backend!r}", "exit 2 naming backend",
            cli_error("backend"), argv=["solve", tabletop, "--program", "projection", "--backend", backend])
    for alias in ("proxqp", "OSQP", "casadi"):
        add(f"certify-alias-{alias}", f"certify accepts the alias {alias!r} that solve accepts", "exit 0",
            cli_ok(), argv=["certify", tabletop, "--claims", "T1.fixed_point", "--backend", alias, "--no-progress",
                            "--workers", "1", "--report", "{work}/rep"], timeout_s=120)
        add(f"solve-alias-{alias}", f"solve accepts the alias {alias!r}", "exit 0", cli_ok(),
            argv=["solve", tabletop, "--program", "consensus", "--backend", alias])
    add("backends-lists-aliases", "onnverify backends lists the aliases", "exit 0, proxqp listed",
        cli_ok(lambda r: None if "proxqp" in r.stdout else "the alias proxqp is not listed"), argv=["backends"])
    # nothing on the console from the bundled examples, with every backend
    for program, backend in (("projection", None), ("penalty", None), ("consensus", "osqp"), ("consensus", "proxsuite"),
                             ("projection", "cvxpy"), ("consensus", "casadi:qpoases"), ("consensus", "casadi:osqp"),
                             ("consensus", "casadi:proxqp"), ("consensus", "casadi:qrqp"), ("consensus", "casadi:highs"),
                             ("connection", None), ("hierarchy", None)):
        for name, path in list(SCENES.items())[:1]:
            argv = ["solve", str(path), "--program", program] + (["--backend", backend] if backend else [])
            add(f"quiet-solve-{name}-{program}-{backend or 'default'}", f"solve {name} --program {program} "
                f"--backend {backend or 'default'} prints no warning or solver log", "exit 0, quiet", cli_ok(),
                argv=argv)
    add("quiet-certify-bundled", "certify tabletop --design servo_delay prints no warning or solver log",
        "exit 0, quiet", cli_ok(), argv=["certify", tabletop, "--design", servo, "--no-progress", "--workers", "2",
                                         "--report", "{work}/rep"], timeout_s=240)
    return out


def _not_q(inner):
    def check(run):
        outcome, detail = inner(run)
        if outcome.value == "OK" and ("q:" in run.stderr or "q[" in run.stderr):
            from benchmarks.reliability.harness import Outcome

            return Outcome.UNCLEAR, f"names the QP's internal q: {run.stderr.strip()[-200:]!r}"
        return outcome, detail

    return check


def cases() -> list[Case]:
    """This module's cases."""
    return issue_cases() + mutation_cases()
